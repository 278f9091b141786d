//! CSV → MCAP → CSV round trip on a KITTI excerpt, cross-checked with the
//! independent Python `mcap` reader (tests/python/check_mcap.py).

use std::path::{Path, PathBuf};
use std::process::Command;

use mountnet_core::csv_reader::{read_csv, write_csv, CsvOptions};
use mountnet_core::drive::Drive;
use mountnet_core::mcap_io::{read_drive, read_drive_mcap, write_drive_mcap};

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().unwrap()
}

struct TempDir(PathBuf);

impl TempDir {
    fn new() -> Self {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        let d = std::env::temp_dir().join(format!("mountnet-mcap-it-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        TempDir(d)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn assert_same(a: &Drive, b: &Drive, what: &str) {
    assert_eq!(a.samples.len(), b.samples.len(), "{what}: sample count");
    for (i, (x, y)) in a.samples.iter().zip(&b.samples).enumerate() {
        assert_eq!(x, y, "{what}: sample {i}");
    }
    assert_eq!(a.speed.len(), b.speed.len(), "{what}: speed count");
    for (i, (x, y)) in a.speed.iter().zip(&b.speed).enumerate() {
        assert!(x == y || (x.is_nan() && y.is_nan()), "{what}: speed {i}: {x} vs {y}");
    }
}

/// Sum of acc z as the Python reader computes it: each JSON number parsed as f64.
fn json_sum_acc_z(d: &Drive) -> f64 {
    d.samples.iter().map(|s| serde_json::to_string(&s.acc[2]).unwrap().parse::<f64>().unwrap()).sum()
}

fn python_check(root: &Path, mcap: &Path, drive: &Drive) {
    if std::env::var("MOUNTNET_SKIP_PYTHON").as_deref() == Ok("1") {
        eprintln!("note: MOUNTNET_SKIP_PYTHON=1, skipping the Python MCAP cross-check");
        return;
    }
    let hint = "the Python cross-check needs python3 with the mcap package: pip install mcap zstandard \
                (or set MOUNTNET_SKIP_PYTHON=1 to skip it)";
    let out = Command::new("python3")
        .arg(root.join("tests/python/check_mcap.py"))
        .arg(mcap)
        .current_dir(root)
        .output()
        .unwrap_or_else(|e| panic!("cannot run python3 ({e}); {hint}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    match out.status.code() {
        Some(0) => {}
        Some(2) => panic!("python3 has no 'mcap' module; {hint}"),
        _ => panic!("check_mcap.py failed ({}): {}", out.status, stderr.trim()),
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("check_mcap.py printed no JSON ({e}): {}", String::from_utf8_lossy(&out.stdout)));
    assert_eq!(v["count"].as_u64(), Some(drive.samples.len() as u64), "python count: {v}");
    assert_eq!(v["first_t_ns"].as_u64(), Some(drive.samples[0].t_ns), "python first t_ns: {v}");
    assert_eq!(v["last_t_ns"].as_u64(), Some(drive.samples.last().unwrap().t_ns), "python last t_ns: {v}");
    let sum = v["sum_acc_z"].as_f64().unwrap();
    let want = json_sum_acc_z(drive);
    assert!((sum - want).abs() <= 1e-9 * (1.0 + want.abs()), "python sum acc_z {sum} vs rust {want}");
    assert_eq!(v["license"].as_str(), Some(drive.meta.license.as_str()), "python license: {v}");
}

fn round_trip(root: &Path, csv: &Path, tmp: &Path) {
    let opts = CsvOptions::default();
    let name = csv.file_stem().unwrap().to_string_lossy().into_owned();
    let original = read_drive(csv, &opts).unwrap();
    assert!(!original.meta.license.is_empty(), "{name}: the manifest gives the licence");
    assert!(original.meta.attribution.contains("KITTI"), "{name}: KITTI attribution");

    let mcap = tmp.join(format!("{name}.mcap"));
    assert_eq!(write_drive_mcap(&original, &mcap).unwrap(), 0, "{name}: nothing skipped");
    let from_mcap = read_drive_mcap(&mcap).unwrap();
    assert_same(&original, &from_mcap, &format!("{name} csv→mcap"));
    assert_eq!(from_mcap.meta, original.meta, "{name}: metadata");
    // read_drive dispatches on the extension.
    assert_same(&original, &read_drive(&mcap, &opts).unwrap(), &format!("{name} read_drive(mcap)"));

    let csv2 = tmp.join(format!("{name}.csv"));
    write_csv(&from_mcap, std::fs::File::create(&csv2).unwrap()).unwrap();
    let again = read_csv(&csv2, &opts).unwrap();
    assert_same(&original, &again, &format!("{name} csv→mcap→csv"));

    python_check(root, &mcap, &from_mcap);
}

#[test]
fn mcap_round_trip_kitti_fixture() {
    let root = workspace_root();
    let tmp = TempDir::new();
    round_trip(&root, &root.join("tests/fixtures/kitti_0009_cut.csv"), &tmp.0);
}

#[test]
fn mcap_round_trip_kitti_full_drive_when_present() {
    let root = workspace_root();
    let full = root.join("../shared/data/kitti/2011_09_26_drive_0009_extract.csv");
    if !full.is_file() {
        eprintln!("note: {} not found, skipped", full.display());
        return;
    }
    let tmp = TempDir::new();
    round_trip(&root, &full, &tmp.0);
}
