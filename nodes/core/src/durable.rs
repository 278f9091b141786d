//! Durability across a power cut, which in a car is every switch-off of a box
//! without a battery of its own.
//!
//! A file's data reaches the disk with `File::sync_all`/`sync_data`, but a new
//! name (a created or renamed file) lives in its folder, which is flushed
//! separately: until then a power cut can leave the old name, or none.

use std::path::Path;

/// The folder that holds `path`; a bare file name means the current folder.
pub fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// Flush the folder that holds `path` ([`folder_of`]), so that a file
/// created or renamed there keeps its name after a power cut.
pub fn sync_folder_of(path: &Path) -> std::io::Result<()> {
    std::fs::File::open(folder_of(path))?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_folder_of_a_file_is_flushed_and_a_missing_folder_is_an_error() {
        let d = std::env::temp_dir().join(format!("mountnet-durable-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        let f = d.join("x.mcap");
        std::fs::write(&f, "x").unwrap();
        sync_folder_of(&f).unwrap();
        sync_folder_of(Path::new("bare-name.mcap")).unwrap();
        assert_eq!(folder_of(Path::new("bare-name.mcap")), Path::new("."));
        assert_eq!(folder_of(&f), d.as_path());
        let e = sync_folder_of(&d.join("no-such-folder").join("x.mcap")).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::NotFound);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
