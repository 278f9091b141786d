//! Helpers shared by the tests that start the real multi-process pipeline.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The project root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `mountnet` binary; the node binaries must sit next to it (`cargo build --workspace`).
pub fn mountnet_bin() -> PathBuf {
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_mountnet"));
    let dir = bin.parent().unwrap();
    for n in ["acquire", "preprocess", "infer", "smooth"] {
        let b = dir.join(format!("mountnet-{n}"));
        assert!(b.exists(), "{} is missing: run `cargo build --workspace` before the tests", b.display());
    }
    bin
}

/// iceoryx2 service names are global on the machine: one pipeline test at a time.
pub struct PipelineLock(std::fs::File);

/// Take the machine-wide pipeline test lock (blocks).
pub fn pipeline_lock() -> PipelineLock {
    use std::os::unix::io::AsRawFd;
    let f = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open("/tmp/mountnet-pipeline-test.lock").unwrap();
    let rc = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX) };
    assert_eq!(rc, 0, "flock failed");
    PipelineLock(f)
}

/// A unique temporary folder.
pub fn tmpdir(tag: &str) -> PathBuf {
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
    let d = std::env::temp_dir().join(format!("mountnet-{tag}-{}-{nanos}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Write a replay config for `drive` at `speed`.
pub fn replay_config(dir: &Path, drive: &Path, speed: f64) -> PathBuf {
    let p = dir.join("pipeline.toml");
    std::fs::write(&p, format!("[source]\nkind = \"replay\"\nfile = \"{}\"\nspeed = {speed}\n", drive.display())).unwrap();
    p
}

/// Kills the child on drop (a failing test leaves no processes behind).
pub struct ChildGuard(pub Option<Child>);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            unsafe {
                libc::kill(c.id() as i32, libc::SIGTERM);
            }
            std::thread::sleep(std::time::Duration::from_millis(300));
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Start `mountnet run` with piped stdout and stderr.
pub fn start_run(config: &Path, extra: &[&str]) -> ChildGuard {
    let c = Command::new(mountnet_bin())
        .arg("run")
        .arg("--config")
        .arg(config)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    ChildGuard(Some(c))
}
