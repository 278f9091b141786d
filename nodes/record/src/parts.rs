//! The recording's files on disk: one file, or with `[record] split_s` a new
//! part every so often, each a finished MCAP file of its own; with
//! `[record] keep_mb` the oldest parts are removed to stay under that size.
//!
//! Nothing is overwritten. A single file that exists already is moved aside to
//! `<stem>.<n>.<ext>`. Parts are numbered `<stem>-0001.<ext>`, `-0002`, …, each
//! recorder start going on after the highest number in the folder, so that a
//! part a crash left unfinished stays for `mountnet recover`.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};

/// The recording's files.
pub struct FileParts {
    /// The configured path: the file, or the pattern of the parts.
    path: PathBuf,
    split: bool,
    /// Remove the oldest finished parts while all of them exceed this (0 = keep all).
    keep_bytes: u64,
    /// The open file and its path.
    open: Option<(PathBuf, File)>,
    /// Files opened so far.
    pub opened: u32,
    /// Parts removed by `keep_mb`.
    pub removed: u32,
}

/// A file name's stem and extension (with its dot, or empty).
fn stem_ext(path: &Path) -> (String, String) {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|s| format!(".{}", s.to_string_lossy())).unwrap_or_default();
    (stem, ext)
}

/// The number of a part file name `<stem>-NNNN<ext>`, if it is one.
fn part_number(name: &str, stem: &str, ext: &str) -> Option<u32> {
    let digits = name.strip_prefix(stem)?.strip_prefix('-')?.strip_suffix(ext)?;
    (digits.len() >= 4 && digits.bytes().all(|b| b.is_ascii_digit())).then(|| digits.parse().ok()).flatten()
}

impl FileParts {
    /// The files of a recording at `path`: split in parts or not, keeping at
    /// most `keep_mb` MB of finished parts (0 = all).
    pub fn new(path: PathBuf, split: bool, keep_mb: f64) -> Self {
        FileParts { path, split, keep_bytes: (keep_mb * 1e6) as u64, open: None, opened: 0, removed: 0 }
    }

    /// The parts in the folder, oldest (lowest number) first.
    fn existing_parts(&self) -> Result<Vec<(u32, PathBuf)>> {
        let (stem, ext) = stem_ext(&self.path);
        let dir = mountnet_core::durable::folder_of(&self.path);
        let mut v = Vec::new();
        for entry in std::fs::read_dir(&dir).with_context(|| format!("{}: cannot list the folder", dir.display()))? {
            let entry = entry.with_context(|| format!("{}: cannot list the folder", dir.display()))?;
            if let Some(n) = entry.file_name().to_str().and_then(|name| part_number(name, &stem, &ext)) {
                v.push((n, entry.path()));
            }
        }
        v.sort();
        Ok(v)
    }

    /// Where the next file goes.
    fn next_path(&self) -> Result<PathBuf> {
        if !self.split {
            if let Some(to) = move_aside(&self.path)? {
                eprintln!("record: moved the existing {} aside to {}", self.path.display(), to.display());
            }
            return Ok(self.path.clone());
        }
        let (stem, ext) = stem_ext(&self.path);
        let n = self.existing_parts()?.last().map_or(1, |(n, _)| n + 1);
        Ok(self.path.with_file_name(format!("{stem}-{n:04}{ext}")))
    }

    /// Create the next file, flush its folder (so that its name survives a power
    /// cut), and return its writer.
    pub fn open_next(&mut self) -> Result<BufWriter<File>> {
        let path = self.next_path()?;
        let file = File::create(&path).with_context(|| format!("{}: cannot create", path.display()))?;
        if let Err(e) = mountnet_core::durable::sync_folder_of(&path) {
            eprintln!("record: warning: {}: cannot flush its folder to disk ({e}); a power cut may lose the file's name", path.display());
        }
        let second = file.try_clone().with_context(|| format!("{}: cannot open it a second time", path.display()))?;
        self.open = Some((path, second));
        self.opened += 1;
        Ok(BufWriter::with_capacity(1 << 16, file))
    }

    /// The open file's path.
    pub fn current(&self) -> &Path {
        self.open.as_ref().map_or(&self.path, |(p, _)| p)
    }

    /// A second handle on the open file, with its path (for the sync thread).
    pub fn handle(&self) -> std::io::Result<(PathBuf, File)> {
        match &self.open {
            Some((p, f)) => f.try_clone().map(|f| (p.clone(), f)).map_err(|e| std::io::Error::new(e.kind(), format!("{}: no second handle on it: {e}", p.display()))),
            None => Err(std::io::Error::other("no file is open")),
        }
    }

    /// A finished file's writer (summary and footer written): write it out and
    /// flush it to disk; then, with `keep_mb`, remove the oldest parts beyond it.
    /// Returns the file's size.
    pub fn close(&mut self, w: BufWriter<File>, path: &Path) -> Result<u64> {
        if self.open.as_ref().is_some_and(|(p, _)| p == path) {
            self.open = None;
        }
        let file = w.into_inner().map_err(|e| anyhow!("{}: cannot write: {}", path.display(), e.error()))?;
        file.sync_all().with_context(|| format!("{}: cannot sync", path.display()))?;
        let bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
        if self.split && self.keep_bytes > 0 {
            self.remove_oldest()?;
        }
        Ok(bytes)
    }

    /// Remove the oldest parts while the finished ones (all but the open one)
    /// take more than `keep_mb`. The newest finished part always stays, even
    /// when it alone is larger.
    fn remove_oldest(&mut self) -> Result<()> {
        let open = self.open.as_ref().map(|(p, _)| p.clone());
        let parts: Vec<(PathBuf, u64)> = self
            .existing_parts()?
            .into_iter()
            .filter(|(_, p)| Some(p) != open.as_ref())
            .map(|(_, p)| {
                let len = std::fs::metadata(&p).map(|m| m.len()).unwrap_or(0);
                (p, len)
            })
            .collect();
        let mut total: u64 = parts.iter().map(|(_, l)| l).sum();
        for (p, len) in parts.iter().take(parts.len().saturating_sub(1)) {
            if total <= self.keep_bytes {
                break;
            }
            std::fs::remove_file(p).with_context(|| format!("{}: cannot remove an old part", p.display()))?;
            eprintln!("record: removed the oldest part {} ({len} bytes) to keep the finished parts under {} MB", p.display(), self.keep_bytes as f64 / 1e6);
            total -= len;
            self.removed += 1;
        }
        Ok(())
    }
}

/// Move an existing `path` aside to the first free `<stem>.<n>.<ext>`; returns where.
pub fn move_aside(path: &Path) -> Result<Option<PathBuf>> {
    if !path.exists() {
        return Ok(None);
    }
    let (stem, ext) = stem_ext(path);
    for n in 1.. {
        let to = path.with_file_name(format!("{stem}.{n}{ext}"));
        if !to.exists() {
            std::fs::rename(path, &to).with_context(|| format!("{}: cannot move the existing file aside to {}", path.display(), to.display()))?;
            return Ok(Some(to));
        }
    }
    unreachable!()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn tmpdir(tag: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        let d = std::env::temp_dir().join(format!("mountnet-parts-{tag}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn an_existing_file_is_moved_aside_not_overwritten() {
        let d = tmpdir("aside");
        let p = d.join("run.mcap");
        assert_eq!(move_aside(&p).unwrap(), None);
        std::fs::write(&p, "first").unwrap();
        assert_eq!(move_aside(&p).unwrap(), Some(d.join("run.1.mcap")));
        std::fs::write(&p, "second").unwrap();
        assert_eq!(move_aside(&p).unwrap(), Some(d.join("run.2.mcap")));
        assert_eq!(std::fs::read_to_string(d.join("run.1.mcap")).unwrap(), "first");
        assert!(!p.exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn part_names_are_the_stem_a_dash_and_four_or_more_digits() {
        assert_eq!(part_number("run-0001.mcap", "run", ".mcap"), Some(1));
        assert_eq!(part_number("run-12345.mcap", "run", ".mcap"), Some(12345));
        for other in ["run.mcap", "run-01.mcap", "run-000a.mcap", "run-0001.mcap.tmp", "runx-0001.mcap", "run.1.mcap"] {
            assert_eq!(part_number(other, "run", ".mcap"), None, "{other}");
        }
    }

    #[test]
    fn parts_go_on_after_the_highest_number_and_the_oldest_go_beyond_keep_mb() {
        let d = tmpdir("split");
        // A part a crashed recorder left, and a file that is not a part.
        std::fs::write(d.join("run-0007.mcap"), vec![0u8; 300]).unwrap();
        std::fs::write(d.join("run.mcap"), "not a part").unwrap();
        // Keep 0.001 MB = 1000 bytes of finished parts.
        let mut parts = FileParts::new(d.join("run.mcap"), true, 0.001);
        let mut names = Vec::new();
        for _ in 0..4 {
            let mut w = parts.open_next().unwrap();
            let p = parts.current().to_path_buf();
            assert_eq!(parts.handle().unwrap().0, p, "the sync thread gets the open part");
            w.write_all(&[1u8; 400]).unwrap();
            names.push(p.file_name().unwrap().to_string_lossy().into_owned());
            assert_eq!(parts.close(w, &p).unwrap(), 400);
        }
        assert_eq!(names, ["run-0008.mcap", "run-0009.mcap", "run-0010.mcap", "run-0011.mcap"]);
        // 300 + 4 × 400 bytes were written; the oldest went while the rest exceeded 1000.
        let left: Vec<String> = parts.existing_parts().unwrap().iter().map(|(_, p)| p.file_name().unwrap().to_string_lossy().into_owned()).collect();
        assert_eq!(left, ["run-0010.mcap", "run-0011.mcap"]);
        assert_eq!(parts.removed, 3);
        assert_eq!(std::fs::read_to_string(d.join("run.mcap")).unwrap(), "not a part", "only parts are removed");
        // keep_mb below one part: the newest finished part stays all the same.
        let mut small = FileParts::new(d.join("small.mcap"), true, 0.0001);
        for _ in 0..2 {
            let mut w = small.open_next().unwrap();
            w.write_all(&[1u8; 400]).unwrap();
            let p = small.current().to_path_buf();
            small.close(w, &p).unwrap();
            assert!(p.exists(), "the newest part {} was removed", p.display());
        }
        assert_eq!(small.existing_parts().unwrap().len(), 1);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_single_file_moves_the_old_one_aside_and_keeps_every_file() {
        let d = tmpdir("single");
        std::fs::write(d.join("run.mcap"), "old").unwrap();
        let mut parts = FileParts::new(d.join("run.mcap"), false, 0.001);
        let mut w = parts.open_next().unwrap();
        w.write_all(&[1u8; 5000]).unwrap();
        let p = parts.current().to_path_buf();
        assert_eq!(p, d.join("run.mcap"));
        parts.close(w, &p).unwrap();
        assert_eq!(std::fs::read_to_string(d.join("run.1.mcap")).unwrap(), "old");
        assert_eq!(std::fs::metadata(d.join("run.mcap")).unwrap().len(), 5000);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
