//! Errors for reading drives: each names the file and, where there is one, the line.

use std::fmt;
use std::path::{Path, PathBuf};

/// A problem with an input file, located as precisely as possible.
#[derive(Debug, thiserror::Error)]
pub struct InputError {
    /// The file.
    pub path: PathBuf,
    /// 1-based line (CSV) or record index, when known.
    pub line: Option<u64>,
    /// What is wrong.
    pub message: String,
}

impl InputError {
    /// An error about the whole file.
    pub fn file(path: &Path, message: impl Into<String>) -> Self {
        InputError { path: path.to_path_buf(), line: None, message: message.into() }
    }
    /// An error at one line of the file.
    pub fn line(path: &Path, line: u64, message: impl Into<String>) -> Self {
        InputError { path: path.to_path_buf(), line: Some(line), message: message.into() }
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{}: {}", self.path.display(), l, self.message),
            None => write!(f, "{}: {}", self.path.display(), self.message),
        }
    }
}
