//! MountNet end to end through the `mountnet` command: the shipped models'
//! accuracy on `recordings/` (drives that training never saw), the sign
//! convention, bad weights files, and a training smoke run.

use std::path::PathBuf;
use std::process::{Command, Output};

mod common;
use common::{root, tmpdir};
use mountnet_core::convention::wrap_deg as wrap;

fn mountnet(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mountnet")).args(args).output().expect("run mountnet")
}

fn recording(name: &str) -> String {
    root().join("recordings").join(name).display().to_string()
}

fn final_yaw(args: &[&str]) -> f64 {
    let out = mountnet(args);
    assert!(out.status.success(), "failed: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let last: serde_json::Value = serde_json::from_str(text.lines().last().expect("some lines")).unwrap();
    last["yaw_deg"].as_f64().expect("a final estimate")
}

/// The shipped default model on the two bundled drives (both in the
/// split's test subset, never trained on), at mountings around the full
/// circle. Bounds: the measured final errors (README: 0.0° on 0047, 8.7° on
/// 0029, whose 1.6 s gap and short turns leave it less to go on) plus about
/// 2°, so a regression in the model, the fusion or the preprocessing fails.
#[test]
fn shipped_default_model_is_accurate_on_the_recordings() {
    for (drive, bound) in [("kitti_2011_10_03_drive_0047.mcap", 2.5), ("kitti_2011_09_26_drive_0029.mcap", 11.0)] {
        for rot in [-150.0, -60.0, 0.0, 45.0, 120.0, 179.0] {
            let r = format!("{rot}");
            let y = final_yaw(&["estimate", &recording(drive), "--estimator", "mountnet", "--rotate-deg", &r, "--json"]);
            let err = wrap(y - rot);
            assert!(err.abs() < bound, "{drive} rotated {rot}°: final {y:.1}°, error {err:.1}° (bound {bound}°)");
        }
    }
}

/// Rotate by +30° and the estimate moves by +30° (the convention), for both shipped models.
#[test]
fn estimates_turn_with_the_mounting() {
    for model in ["default", "paper"] {
        let d = recording("kitti_2011_10_03_drive_0047.mcap");
        let a = final_yaw(&["estimate", &d, "--estimator", "mountnet", "--model", model, "--json"]);
        let b = final_yaw(&["estimate", &d, "--estimator", "mountnet", "--model", model, "--rotate-deg", "30", "--json"]);
        let moved = wrap(b - a);
        let tol = if model == "default" { 1.0 } else { 15.0 };
        assert!((moved - 30.0).abs() < tol, "{model}: moved {moved:.2}° for a +30° rotation");
    }
}

/// `--model` names a MountNet model, so it runs the MountNet estimator
/// (until stop 25 it was ignored without `--estimator mountnet`), and a
/// model or weights file named for the classical estimator is refused.
#[test]
fn a_model_named_runs_mountnet_and_a_model_for_classical_is_refused() {
    let d = recording("kitti_2011_10_03_drive_0047.mcap");
    let implied = mountnet(&["estimate", &d, "--model", "paper", "--json"]);
    let explicit = mountnet(&["estimate", &d, "--estimator", "mountnet", "--model", "paper", "--json"]);
    let classical = mountnet(&["estimate", &d, "--json"]);
    assert!(implied.status.success() && explicit.status.success() && classical.status.success());
    assert_eq!(implied.stdout, explicit.stdout, "--model paper alone is not the paper model");
    assert_ne!(implied.stdout, classical.stdout, "--model paper alone ran the classical estimator");
    for (args, what) in [(&["--model", "paper"][..], "--model paper"), (&["--weights", "models/none.safetensors"][..], "--weights models/none.safetensors")] {
        let out = mountnet(&[&["estimate", &d, "--estimator", "classical"][..], args].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(&format!("{what} needs --estimator mountnet: the classical estimator runs no model")) && !err.contains("panicked"), "{err}");
    }
}

#[test]
fn bad_weights_files_fail_with_one_clear_line() {
    let d = tmpdir("badweights");
    let garbage = d.join("garbage.safetensors");
    std::fs::write(&garbage, b"\x10\x00\x00\x00\x00\x00\x00\x00{not json at all}").unwrap();
    let missing = d.join("missing.safetensors");
    for f in [&garbage, &missing] {
        let out = mountnet(&["estimate", &recording("kitti_2011_10_03_drive_0047.mcap"), "--weights", &f.display().to_string()]);
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(f.file_name().unwrap().to_str().unwrap()), "no file name in: {err}");
        assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// The bundled drives copied into `d/data` (0047 to train on, 0029 to
/// validate on) and their split file: the data folder and the split.
fn training_data(d: &std::path::Path) -> (PathBuf, PathBuf) {
    let data = d.join("data");
    std::fs::create_dir_all(&data).unwrap();
    for f in ["kitti_2011_10_03_drive_0047.mcap", "kitti_2011_09_26_drive_0029.mcap"] {
        std::fs::copy(root().join("recordings").join(f), data.join(f)).unwrap();
    }
    let split = d.join("split.json");
    std::fs::write(&split, r#"{"train":["kitti_2011_10_03_drive_0047"],"val":["kitti_2011_09_26_drive_0029"],"test":[]}"#).unwrap();
    (data, split)
}

/// `mountnet train` for one epoch of 4-item batches on `training_data`'s
/// drives, writing `out`, plus `extra` arguments.
fn train_one_epoch(data: &std::path::Path, split: &std::path::Path, out: &str, extra: &[&str]) -> std::process::Output {
    let (data, split) = (data.display().to_string(), split.display().to_string());
    let mut a = vec!["train", "--data", &data, "--out", out, "--split", &split, "--epochs", "1", "--augment-copies", "0", "--batch", "4"];
    a.extend_from_slice(extra);
    mountnet(&a)
}

/// `mountnet train` for a few steps on the bundled drives writes weights,
/// a JSON report and a PNG, resumes from its checkpoint, and `estimate
/// --weights` runs what it wrote.
#[test]
fn training_smoke_run_writes_weights_report_and_resumes() {
    let d = tmpdir("train");
    let (data, split) = training_data(&d);
    let out_w: PathBuf = d.join("m.safetensors");
    let args = |epochs: &str, resume: bool| {
        let mut v = vec!["train".to_string(), "--data".into(), data.display().to_string(), "--out".into(), out_w.display().to_string(), "--split".into(), split.display().to_string(), "--epochs".into(), epochs.into(), "--max-steps".into(), "2".into(), "--augment-copies".into(), "0".into(), "--batch".into(), "4".into()];
        if resume {
            v.push("--resume".into());
        }
        v
    };
    let a1: Vec<String> = args("1", false);
    let out = mountnet(&a1.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("s/epoch"), "{stderr}");
    for f in ["m.safetensors", "m.report.json", "m.curves.png", "m.ckpt/last.safetensors", "m.ckpt/state.json"] {
        assert!(d.join(f).exists(), "{f} missing");
    }
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("m.report.json")).unwrap()).unwrap();
    assert_eq!(report["report"]["epochs"].as_array().unwrap().len(), 1);
    // Resume to two epochs: one more epoch is run, the first is kept.
    let a2: Vec<String> = args("2", true);
    let out = mountnet(&a2.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("m.report.json")).unwrap()).unwrap();
    let epochs = report["report"]["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 2);
    assert_eq!(epochs[1]["epoch"], 2);
    // The written weights run.
    let y = final_yaw(&["estimate", &recording("kitti_2011_10_03_drive_0047.mcap"), "--weights", &out_w.display().to_string(), "--json"]);
    assert!(y.is_finite());
    std::fs::remove_dir_all(&d).ok();
}

/// `--window-s` trains the paper's model on longer windows (its Fig. 10):
/// the file records the window, `estimate --weights` runs it, and a window
/// the model cannot take fails with one line before any data is read.
#[test]
fn training_a_longer_paper_window_records_it_and_bad_windows_fail_clearly() {
    let d = tmpdir("train-long");
    let (data, split) = training_data(&d);
    let out_w = d.join("long.safetensors").display().to_string();
    let train = |model: &str, window: &str| train_one_epoch(&data, &split, &out_w, &["--model", model, "--window-s", window, "--max-steps", "2"]);
    let out = train("paper", "10");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("long.report.json")).unwrap()).unwrap();
    assert_eq!(report["report"]["config"]["window_s"], 10.0);
    let y = final_yaw(&["estimate", &recording("kitti_2011_10_03_drive_0047.mcap"), "--estimator", "mountnet", "--model", "paper", "--weights", &out_w, "--json"]);
    assert!(y.is_finite());
    for (model, window, says) in [("default", "10", "equivariant model runs on 5 s windows only"), ("paper", "7.3", "multiple of 0.5 s"), ("paper", "90", "multiple of 0.5 s")] {
        let out = train(model, window);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains("--window-s") && stderr.contains(says) && !stderr.contains("panicked"), "{model} {window}: {stderr}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// `--early-s` trains on the items near the start of each segment only: the
/// report records it, an epoch has fewer items than without it, and a bad
/// value fails with one line before any data is read.
#[test]
fn early_phase_training_takes_fewer_items_and_bad_values_fail_clearly() {
    let d = tmpdir("train-early");
    let (data, split) = training_data(&d);
    let out_w = d.join("early.safetensors").display().to_string();
    let train = |extra: &[&str]| train_one_epoch(&data, &split, &out_w, extra);
    let steps = |extra: &[&str]| {
        let out = train(extra);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("early.report.json")).unwrap()).unwrap();
        let c = &report["report"]["config"];
        (c["early_s"].as_f64().unwrap(), c["item_hop"].as_u64().unwrap(), report["report"]["epochs"][0]["steps"].as_u64().unwrap())
    };
    let (early, hop, early_steps) = steps(&["--early-s", "6", "--item-hop", "10"]);
    let (all, _, all_steps) = steps(&["--item-hop", "10"]);
    assert_eq!((early, hop, all), (6.0, 10, 0.0));
    assert!(early_steps > 0 && early_steps < all_steps, "{early_steps} steps with --early-s 6, {all_steps} without");
    for (extra, says) in [(&["--early-s", "-1"][..], "--early-s -1"), (&["--early-s", "NaN"][..], "--early-s NaN"), (&["--item-hop", "7"][..], "--item-hop 7: must be a multiple of 5")] {
        let out = train(extra);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(says) && !stderr.contains("panicked") && stderr.lines().count() == 1, "{extra:?}: {stderr}");
    }
    std::fs::remove_dir_all(&d).ok();
}
