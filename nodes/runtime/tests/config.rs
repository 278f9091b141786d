//! `config/pipeline.toml`'s `[state]` table: relative paths resolve against
//! the project root like the others, and a misspelt key names itself; and
//! `[record]`'s fsync interval.

use mountnet_runtime::config::PipelineFile;

/// A project folder with `config/pipeline.toml` holding `text`.
fn project(name: &str, text: &str) -> std::path::PathBuf {
    let root = std::env::temp_dir().join(format!("mountnet-config-{name}-{}", std::process::id()));
    std::fs::create_dir_all(root.join("config")).unwrap();
    std::fs::write(root.join("config/pipeline.toml"), text).unwrap();
    root
}

const SOURCE: &str = "[source]\nkind = \"replay\"\nfile = \"recordings/x.mcap\"\n";

#[test]
fn the_level_file_resolves_against_the_project_root() {
    let root = project("state", &format!("{SOURCE}[state]\nlevel_file = \"state/level.json\"\n"));
    let f = PipelineFile::load(&root.join("config/pipeline.toml")).unwrap();
    let want = root.canonicalize().unwrap().join("state/level.json");
    assert_eq!(f.state.level_file.as_deref(), Some(want.as_path()));
    // Absent: no file, always a cold start.
    std::fs::write(root.join("config/pipeline.toml"), SOURCE).unwrap();
    assert_eq!(PipelineFile::load(&root.join("config/pipeline.toml")).unwrap().state.level_file, None);
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn a_misspelt_state_key_names_the_line_and_key() {
    let root = project("state-bad", &format!("{SOURCE}[state]\nlevel_fil = \"s.json\"\n"));
    let e = format!("{:#}", PipelineFile::load(&root.join("config/pipeline.toml")).unwrap_err());
    assert!(e.contains("pipeline.toml:5") && e.contains("level_fil") && e.contains("level_file"), "{e}");
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn the_recordings_fsync_interval_defaults_to_2_s_and_is_range_checked() {
    let root = project("record-sync", &format!("{SOURCE}[record]\nfile = \"r.mcap\"\nimu_raw = true\n"));
    let cfg = root.join("config/pipeline.toml");
    assert_eq!(PipelineFile::load(&cfg).unwrap().record.sync_s, mountnet_runtime::config::DEFAULT_SYNC_S);
    assert_eq!(mountnet_runtime::config::DEFAULT_SYNC_S, 2.0);
    for (v, ok) in [("0", true), ("0.5", true), ("-1", false), ("nan", false), ("inf", false)] {
        std::fs::write(&cfg, format!("{SOURCE}[record]\nfile = \"r.mcap\"\nimu_raw = true\nsync_s = {v}\n")).unwrap();
        match PipelineFile::load(&cfg) {
            Ok(f) => assert!(ok, "sync_s = {v} was taken: {}", f.record.sync_s),
            Err(e) => {
                let e = format!("{e:#}");
                assert!(!ok, "sync_s = {v}: {e}");
                assert!(e.contains("pipeline.toml") && e.contains("key 'record.sync_s'") && e.contains("≥ 0"), "{e}");
            }
        }
    }
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn split_s_and_keep_mb_are_range_checked_and_keep_mb_needs_split_s() {
    let root = project("record-split", SOURCE);
    let cfg = root.join("config/pipeline.toml");
    let cases = [
        ("", None),
        ("split_s = 600\nkeep_mb = 500", None),
        ("split_s = 0.5", Some("key 'record.split_s'")),
        ("split_s = -1", Some("key 'record.split_s'")),
        ("split_s = 60\nkeep_mb = -1", Some("key 'record.keep_mb'")),
        ("split_s = 60\nkeep_mb = nan", Some("key 'record.keep_mb'")),
        ("keep_mb = 100", Some("needs record.split_s")),
    ];
    for (extra, want) in cases {
        std::fs::write(&cfg, format!("{SOURCE}[record]\nfile = \"r.mcap\"\nimu_raw = true\n{extra}\n")).unwrap();
        match (PipelineFile::load(&cfg), want) {
            (Ok(f), None) => assert!(f.record.check().is_ok()),
            (Err(e), Some(w)) => assert!(format!("{e:#}").contains(w), "{extra}: {e:#}"),
            (r, w) => panic!("{extra}: got {:?}, wanted an error with {w:?}", r.map(|f| f.record)),
        }
    }
    std::fs::remove_dir_all(&root).ok();
}
