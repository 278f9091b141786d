//! The `mountnet` command line: the JSON contract of `estimate`, the sign
//! convention end to end, import round trips and the bad-input errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use mountnet_core::convention::wrap_deg as wrap;

mod common;
use common::{root, tmpdir};

fn recording(name: &str) -> PathBuf {
    root().join("recordings").join(name)
}

const CLEAN: &str = "kitti_2011_10_03_drive_0047.mcap";
const GLITCHY: &str = "kitti_2011_09_26_drive_0029.mcap";

fn mountnet(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_mountnet")).args(args).output().expect("run mountnet")
}

fn json_lines(out: &Output) -> Vec<serde_json::Value> {
    assert!(out.status.success(), "failed: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout.clone())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("not JSON: {l}: {e}")))
        .collect()
}

fn final_yaw(lines: &[serde_json::Value]) -> f64 {
    lines.last().unwrap()["yaw_deg"].as_f64().expect("a final estimate")
}

#[test]
fn json_contract_one_object_per_half_second() {
    let f = recording(CLEAN);
    let lines = json_lines(&mountnet(&["estimate", f.to_str().unwrap(), "--json"]));
    // 87.3 s of data: one step every 0.5 s.
    assert!((170..=176).contains(&lines.len()), "{} lines", lines.len());
    let mut prev_t: Option<f64> = None;
    for l in &lines {
        let obj = l.as_object().unwrap();
        let keys: Vec<&str> = obj.keys().map(|k| k.as_str()).collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(sorted, ["raw_deg", "state", "t_s", "yaw_deg"], "keys {keys:?}");
        let t = obj["t_s"].as_f64().unwrap();
        if let Some(p) = prev_t {
            assert!((t - p - 0.5).abs() < 1e-6, "step {p} -> {t}");
        }
        prev_t = Some(t);
        let state = obj["state"].as_str().unwrap();
        assert!(["warming_up", "tracking", "stationary"].contains(&state), "state {state}");
        for k in ["raw_deg", "yaw_deg"] {
            if let Some(v) = obj[k].as_f64() {
                assert!(v > -180.0 && v <= 180.0, "{k} {v} outside (-180, 180]");
            } else {
                assert!(obj[k].is_null());
            }
        }
    }
    // The first 5 s warm up without an estimate; then it tracks.
    for l in &lines[..9] {
        assert_eq!(l["state"], "warming_up");
        assert!(l["yaw_deg"].is_null() && l["raw_deg"].is_null());
    }
    assert!(lines.iter().any(|l| l["state"] == "tracking"));
    // The known mounting is 0: the classical estimate ends near it.
    assert!(final_yaw(&lines).abs() < 5.0, "final {}", final_yaw(&lines));
}

#[test]
fn rotating_by_plus_30_moves_the_estimate_by_plus_30() {
    let f = recording(CLEAN);
    let f = f.to_str().unwrap();
    let base = final_yaw(&json_lines(&mountnet(&["estimate", f, "--json"])));
    for d in [30.0, -75.0, 150.0] {
        let ds = format!("{d}");
        let y = final_yaw(&json_lines(&mountnet(&["estimate", f, "--json", "--rotate-deg", &ds])));
        let moved = wrap(y - base);
        assert!((moved - d).abs() < 1.0, "rotate {d}: moved by {moved}");
    }
}

/// The opt-in vertical-curvature evidence reaches the estimator from the
/// command line, and keeps the sign convention on a real drive.
#[test]
fn vertical_evidence_flags_change_the_estimate_and_keep_the_convention() {
    let f = recording(CLEAN);
    let f = f.to_str().unwrap();
    let on = ["--vertical-correlation-steps", "16", "--vertical-min-vote", "4"];
    let plain = json_lines(&mountnet(&["estimate", f, "--json"]));
    let with: Vec<&str> = ["estimate", f, "--json"].into_iter().chain(on).collect();
    let vertical = json_lines(&mountnet(&with));
    assert_eq!(plain.len(), vertical.len());
    assert_ne!(plain, vertical, "the vertical evidence changed nothing");
    let base = final_yaw(&vertical);
    assert!(base.abs() < 5.0, "final {base} (known mounting 0)");
    for d in [30.0, -120.0] {
        let ds = format!("{d}");
        let args: Vec<&str> = with.iter().copied().chain(["--rotate-deg", &ds]).collect();
        let moved = wrap(final_yaw(&json_lines(&mountnet(&args))) - base);
        assert!((moved - d).abs() < 1.0, "rotate {d}: moved by {moved}");
    }
}

/// `--param` reaches any stage parameter, equals its dedicated flag, and
/// names a bad key or value in a one-line error.
#[test]
fn param_overrides_reach_the_stages_and_bad_ones_are_named() {
    let f = recording(CLEAN);
    let f = f.to_str().unwrap();
    let plain = json_lines(&mountnet(&["estimate", f, "--json"]));
    let by_flag = json_lines(&mountnet(&["estimate", f, "--json", "--vertical-correlation-steps", "16"]));
    let by_param = json_lines(&mountnet(&["estimate", f, "--json", "--param", "classical.vertical_correlation_steps=16"]));
    assert_eq!(by_flag, by_param);
    assert_ne!(plain, by_param, "the parameter changed nothing");
    let short = json_lines(&mountnet(&["estimate", f, "--json", "--param", "smoother.n=20"]));
    assert_ne!(plain, short, "smoother.n changed nothing");
    assert_clean_error(&mountnet(&["estimate", f, "--param", "classical.no_such_key=1"]), &["--param", "classical.no_such_key"]);
    assert_clean_error(&mountnet(&["estimate", f, "--param", "smoother.n=many"]), &["--param", "smoother.n=many", "invalid type"]);
    assert_clean_error(&mountnet(&["estimate", f, "--param", "classical"]), &["--param", "KEY=VALUE"]);
    assert_clean_error(&mountnet(&["estimate", f, "--param", "classical.lowpass_s=-1"]), &["--param", "classical.lowpass_s = -1", "from 0 (off) to 5 s"]);
    assert_clean_error(&mountnet(&["eval", "--data", "recordings", "--param", "classical.memory_s=0"]), &["classical.memory_s = 0", "above 0"]);
    assert_clean_error(&mountnet(&["estimate", f, "--param", "motion.lowpass_s=9"]), &["--param", "motion.lowpass_s = 9", "from 0 (off) to 5 s"]);
    // The motion detector's moving average reaches the stage: on this drive it changes the answer.
    let lowpassed = json_lines(&mountnet(&["estimate", f, "--json", "--param", "motion.lowpass_s=0.5", "--param", "motion.acc_h_std_m_s2=0.3"]));
    assert_ne!(plain, lowpassed, "motion.lowpass_s changed nothing");
}

#[test]
fn summary_reports_angle_convergence_and_drops() {
    let f = recording(GLITCHY);
    let out = mountnet(&["estimate", f.to_str().unwrap()]);
    assert!(out.status.success());
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(s.contains("final yaw:"), "{s}");
    assert!(s.contains("converged:"), "{s}");
    assert!(s.contains("repeated or backwards timestamps"), "{s}");
    assert!(s.contains("1 gap over 0.2 s"), "{s}");
    // Its one gap (1.6 s) is shorter than the levelling's restart_gap_s.
    assert!(!s.contains("levelling restarted"), "{s}");
    assert!(s.contains("\nre-mounts:  none detected\n"), "{s}");
    // The yaw-rate bias line: this drive never stands, so any bias comes from the most common yaw rate.
    assert!(s.lines().any(|l| l.starts_with("gyro:       ") && (l.contains("most common yaw rate") || l.contains("no yaw-rate bias learned"))), "{s}");
    let off = String::from_utf8(mountnet(&["estimate", f.to_str().unwrap(), "--param", "motion.yaw_bias_mode_s=0"]).stdout).unwrap();
    assert!(off.contains("gyro:       no yaw-rate bias learned"), "{off}");
}

/// `estimate` says when the estimator declared a re-mount. KITTI
/// 2011_10_03_drive_0027 from `../shared/data` loses 10 s at 225 s, and from
/// 235 s its readings are turned by −70° about up (a mounting of −70°): a
/// box re-mounted while nothing was logged. The fresh statistics started
/// after the gap find it (`classical.gap_restart_s`); with that off, and on
/// the drive without a re-mount, none is reported.
#[test]
fn estimate_reports_the_remounts_it_detected() {
    let src = root().join("../shared/data/kitti/2011_10_03_drive_0027_extract.csv");
    let Ok(text) = std::fs::read_to_string(&src) else {
        eprintln!("note: {} not found, skipped", src.display());
        return;
    };
    let (s, c) = (-70f64).to_radians().sin_cos();
    let mut csv = String::new();
    for (i, line) in text.lines().enumerate() {
        let mut f: Vec<String> = line.split(',').map(str::to_owned).collect();
        let t: f64 = if i == 0 { 0.0 } else { f[0].parse().unwrap() };
        if i > 0 && (225.0..235.0).contains(&t) {
            continue;
        }
        if i > 0 && t >= 235.0 {
            // Acceleration (columns 1, 2) and angular rate (4, 5) about z.
            for (x, y) in [(1, 2), (4, 5)] {
                let (a, b): (f64, f64) = (f[x].parse().unwrap(), f[y].parse().unwrap());
                f[x] = format!("{}", c * a - s * b);
                f[y] = format!("{}", s * a + c * b);
            }
        }
        csv.push_str(&f.join(","));
        csv.push('\n');
    }
    let dir = tmpdir("estimate_remounts");
    let path = write(&dir, "remounted.csv", csv.as_bytes());
    let summary = |extra: &[&str]| {
        let out = mountnet(&[&["estimate", path.to_str().unwrap()], extra].concat());
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8(out.stdout).unwrap()
    };
    let line = |s: &str, key: &str| s.lines().find(|l| l.starts_with(key)).unwrap_or_else(|| panic!("no {key} line in {s}")).to_owned();
    let on = summary(&[]);
    let remounts = line(&on, "re-mounts:  ");
    let at: f64 = remounts.split("the last at t = ").nth(1).and_then(|r| r.split(' ').next()).and_then(|t| t.parse().ok()).unwrap_or_else(|| panic!("{remounts}"));
    assert!(remounts.starts_with("re-mounts:  1 detected"), "{on}");
    // The first window after the gap needs 5 s of samples; the fit 5 s more.
    assert!((235.0..255.0).contains(&at), "{on}");
    let fin: f64 = line(&on, "final yaw:").split_whitespace().nth(2).and_then(|y| y.trim_end_matches('°').parse().ok()).unwrap();
    assert!(wrap(fin + 70.0).abs() < 5.0, "{on}");
    // The box was turned about up, not tilted: the levelling keeps its up
    // direction across the gap, and says so.
    assert!(line(&on, "input:").ends_with("; levelling restarted after 1 gap over 5 s: 1 kept the up direction from before the gap"), "{on}");
    let off = summary(&["--param", "classical.gap_restart_s=0", "--param", "classical.change_memory_s=0"]);
    assert_eq!(line(&off, "re-mounts:  "), "re-mounts:  none detected", "{off}");
}

#[test]
fn estimate_reports_the_pull_aways_from_rest() {
    // KITTI 0047 rolls at 3.5 m/s at its start, slowing so smoothly
    // (−0.2 m/s²) that the motion detector calls windows of it still, and
    // speeds up from 4 s: a speed change forward, counted. Since stop 25 the
    // first window's still start (`pull_away_still_start_s`) is a second
    // candidate, and the shake guard drops it: the box shook as much while
    // "still" as after.
    let f = recording(CLEAN);
    let f = f.to_str().unwrap();
    let s = String::from_utf8(mountnet(&["estimate", f]).stdout).unwrap();
    assert!(
        s.contains("\nevidence:   pull-aways from rest: 1 counted, 1 not (0 cut short, 0 under the least speed, 0 slowed on the way, 1 shook at rest as much as after)\n"),
        "{s}"
    );
    let no_start = String::from_utf8(mountnet(&["estimate", f, "--param", "classical.pull_away_still_start_s=0"]).stdout).unwrap();
    assert!(no_start.contains("\nevidence:   pull-aways from rest: 1 counted\n"), "{no_start}");
    // Off, the line is not there.
    let off = String::from_utf8(mountnet(&["estimate", f, "--param", "classical.pull_away_s=0"]).stdout).unwrap();
    assert!(off.contains("final yaw:") && !off.contains("evidence:"), "{off}");
    assert_clean_error(&mountnet(&["estimate", f, "--param", "classical.pull_away_sigma_deg=0"]), &["--param", "classical.pull_away_sigma_deg = 0", "above 0"]);
}

#[test]
fn import_then_estimate_gives_the_same_numbers_as_the_csv() {
    let d = tmpdir("import");
    // Export a recording to CSV through the library's writer by way of a CLI round trip:
    // MCAP -> (estimate) and CSV fixture -> import -> MCAP -> (estimate) must agree.
    let csv = root().join("tests/fixtures/kitti_0009_cut.csv");
    let mcap = d.join("cut.mcap");
    let out = mountnet(&["import", csv.to_str().unwrap(), "--out", mcap.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let a = mountnet(&["estimate", csv.to_str().unwrap(), "--json"]);
    let b = mountnet(&["estimate", mcap.to_str().unwrap(), "--json"]);
    assert!(a.status.success() && b.status.success());
    assert!(!a.stdout.is_empty());
    assert_eq!(a.stdout, b.stdout);
    std::fs::remove_dir_all(&d).ok();
}

/// Bad input: exit non-zero with one line that names the file (and the line).
fn assert_clean_error(out: &Output, must_contain: &[&str]) {
    assert!(!out.status.success(), "expected failure");
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "expected one line, got: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"), "{err}");
    for m in must_contain {
        assert!(err.contains(m), "'{m}' missing from: {err}");
    }
}

fn write(dir: &Path, name: &str, text: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn bad_inputs_give_one_line_errors() {
    let d = tmpdir("bad");
    let missing = d.join("nope.csv");
    assert_clean_error(&mountnet(&["estimate", missing.to_str().unwrap()]), &["nope.csv", "cannot open"]);

    let empty = write(&d, "empty.csv", b"");
    assert_clean_error(&mountnet(&["estimate", empty.to_str().unwrap()]), &["empty.csv", "empty"]);

    let header_only = write(&d, "header.csv", b"t_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s\n");
    assert_clean_error(&mountnet(&["estimate", header_only.to_str().unwrap()]), &["header.csv", "no data rows"]);

    let mut short = String::from("t_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s\n");
    for i in 0..200 {
        short.push_str(&format!("{},0,0,9.8,0,0,0\n", i as f64 * 0.01));
    }
    let short_p = write(&d, "short.csv", short.as_bytes());
    assert_clean_error(&mountnet(&["estimate", short_p.to_str().unwrap()]), &["short.csv", "too short"]);

    let mut bad_num = short.clone();
    bad_num.push_str("2.0,0,zero,9.8,0,0,0\n");
    let bad_num_p = write(&d, "badnum.csv", bad_num.as_bytes());
    assert_clean_error(&mountnet(&["estimate", bad_num_p.to_str().unwrap()]), &["badnum.csv:202:", "acc_y_m_s2", "not a number"]);

    let mut ragged = short.clone();
    ragged.push_str("2.0,0,9.8\n");
    let ragged_p = write(&d, "ragged.csv", ragged.as_bytes());
    assert_clean_error(&mountnet(&["estimate", ragged_p.to_str().unwrap()]), &["ragged.csv:202:", "fields"]);

    let f = recording(CLEAN);
    assert_clean_error(&mountnet(&["estimate", short_p.to_str().unwrap(), "--time-col", "time"]), &["short.csv:1:", "unknown column 'time'"]);

    // A quoted header with a newline (found by the CSV fuzzer) still gives one line.
    let nl = write(&d, "newline.csv", b"\"a\nb\",c\n1,2\n");
    assert_clean_error(&mountnet(&["estimate", nl.to_str().unwrap()]), &["newline.csv:1:", "unknown column"]);

    let unit = mountnet(&["estimate", f.to_str().unwrap(), "--acc-unit", "furlongs"]);
    assert!(!unit.status.success());
    assert!(String::from_utf8_lossy(&unit.stderr).contains("unknown acceleration unit 'furlongs'"));

    let garbage = write(&d, "garbage.mcap", b"\x89MCAP0\r\nthis is not an mcap file at all");
    assert_clean_error(&mountnet(&["estimate", garbage.to_str().unwrap()]), &["garbage.mcap"]);

    let bytes = std::fs::read(&f).unwrap();
    let cut = write(&d, "cut.mcap", &bytes[..2000]);
    assert_clean_error(&mountnet(&["estimate", cut.to_str().unwrap()]), &["cut.mcap"]);

    // A weights file that is not one (here an MCAP file) names the file and says why.
    assert_clean_error(&mountnet(&["estimate", f.to_str().unwrap(), "--weights", garbage.to_str().unwrap()]), &["garbage.mcap", "not a safetensors"]);
    assert_clean_error(&mountnet(&["eval", "--data", missing.to_str().unwrap()]), &["nope.csv"]);
    assert_clean_error(&mountnet(&["estimate", f.to_str().unwrap(), "--estimator", "mountnet", "--handover-min-confidence", "1.5"]), &["--handover-min-confidence 1.5", "from 0 to 1"]);
    assert_clean_error(&mountnet(&["estimate", f.to_str().unwrap(), "--estimator", "mountnet", "--classical-weight", "-1"]), &["--classical-weight -1", "0 or more"]);
    assert_clean_error(&mountnet(&["estimate", f.to_str().unwrap(), "--estimator", "mountnet", "--param", "mountnet.handover_min_confidence=3"]), &["--param mountnet.handover_min_confidence=3", "from 0 to 1"]);
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn units_and_column_options_read_other_logs() {
    // The same drive written in g, deg/s, ms with other column names reads to the same estimate.
    let d = tmpdir("units");
    let src = std::fs::read_to_string(root().join("tests/fixtures/kitti_0009_cut.csv")).unwrap();
    let mut other = String::from("time_ms;ax;ay;az;gx;gy;gz\n");
    for line in src.lines().skip(1) {
        let v: Vec<f64> = line.split(',').take(7).map(|x| x.parse().unwrap()).collect();
        let g = 9.80665;
        let r = 180.0 / std::f64::consts::PI;
        other.push_str(&format!("{};{};{};{};{};{};{}\n", v[0] * 1e3, v[1] / g, v[2] / g, v[3] / g, v[4] * r, v[5] * r, v[6] * r));
    }
    let p = write(&d, "other.csv", other.as_bytes());
    let a = json_lines(&mountnet(&["estimate", root().join("tests/fixtures/kitti_0009_cut.csv").to_str().unwrap(), "--json"]));
    let b = json_lines(&mountnet(&[
        "estimate", p.to_str().unwrap(), "--json", "--delimiter", ";", "--time-col", "time_ms", "--time-unit", "ms",
        "--acc-cols", "ax,ay,az", "--gyro-cols", "gx,gy,gz", "--acc-unit", "g", "--gyro-unit", "deg/s", "--speed-col", "",
    ]));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x["state"], y["state"]);
        match (x["yaw_deg"].as_f64(), y["yaw_deg"].as_f64()) {
            (Some(p), Some(q)) => assert!(wrap(p - q).abs() < 0.01, "{p} vs {q}"),
            (None, None) => {}
            other => panic!("estimates differ: {other:?}"),
        }
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn eval_writes_table_json_and_plots() {
    let d = tmpdir("eval");
    let out = mountnet(&["eval", "--data", root().join("recordings").to_str().unwrap(), "--rotations", "2", "--seed", "7", "--out", d.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = String::from_utf8(out.stdout).unwrap();
    assert!(table.contains("MAE") && table.contains("mid-drive change"), "{table}");
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d.join("eval.json")).unwrap()).unwrap();
    // Each error-at-time figure says over how many runs it is taken.
    let at = &report["overall"]["at"];
    let counts: Vec<String> = (0..4).map(|i| format!("{}/{}", at[i]["n"], at[i]["of"])).collect();
    assert!(table.contains(&format!("runs with an estimate at 5/10/20/30 s: {}", counts.join(" "))), "{table}");
    assert_eq!(report["drives"], 2);
    assert_eq!(report["overall"]["runs"], 4);
    assert!(report["overall"]["smoothed"]["mae"].as_f64().unwrap().is_finite());
    assert_eq!(report["change"]["runs"], 2);
    for png in ["error_vs_time.png", "drives/kitti_2011_10_03_drive_0047.png"] {
        let b = std::fs::read(d.join(png)).unwrap_or_else(|e| panic!("{png}: {e}"));
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n", "{png} is not a PNG");
    }
    // The same seed gives the same report.
    let d2 = tmpdir("eval2");
    let out2 = mountnet(&["eval", "--data", root().join("recordings").to_str().unwrap(), "--rotations", "2", "--seed", "7", "--out", d2.to_str().unwrap(), "--no-plots", "--traces"]);
    assert!(out2.status.success());
    assert_eq!(std::fs::read(d.join("eval.json")).unwrap(), std::fs::read(d2.join("eval.json")).unwrap());
    // --traces: every run step by step; the report's smoothed MAE is theirs.
    let traces: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d2.join("traces.json")).unwrap()).unwrap();
    let runs = traces["runs"].as_array().unwrap();
    assert_eq!((runs.len(), traces["change_runs"].as_array().unwrap().len()), (4, 2));
    let errs: Vec<f64> = runs
        .iter()
        .flat_map(|r| r["steps"].as_array().unwrap())
        .filter_map(|s| Some(wrap(s["yaw_deg"].as_f64()? - s["truth_deg"].as_f64().unwrap()).abs()))
        .collect();
    let mae = errs.iter().sum::<f64>() / errs.len() as f64;
    assert!((mae - report["overall"]["smoothed"]["mae"].as_f64().unwrap()).abs() < 1e-9, "traces give {mae}");
    for c in traces["change_runs"].as_array().unwrap() {
        let steps = c["steps"].as_array().unwrap();
        let (first, last) = (steps[0]["truth_deg"].as_f64().unwrap(), steps[steps.len() - 1]["truth_deg"].as_f64().unwrap());
        assert!(wrap(first - last).abs() >= 30.0 - 1e-9, "a change run's truth moved by {}", wrap(first - last));
    }
    // --reset-at-change: the same constant runs; the change runs start afresh at the change.
    let d3 = tmpdir("eval3");
    let out3 = mountnet(&["eval", "--data", root().join("recordings").to_str().unwrap(), "--rotations", "2", "--seed", "7", "--out", d3.to_str().unwrap(), "--no-plots", "--reset-at-change"]);
    assert!(out3.status.success(), "{}", String::from_utf8_lossy(&out3.stderr));
    let table3 = String::from_utf8(out3.stdout).unwrap();
    assert!(table3.contains("reset at the change") && table3.contains("within 10 s"), "{table3}");
    let report3: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(d3.join("eval.json")).unwrap()).unwrap();
    assert_eq!((report3["reset_at_change"].as_bool(), report["reset_at_change"].as_bool()), (Some(true), Some(false)));
    // The change line gives the median with its unit, or "never" without one
    // (seed 7: the plain change runs are not all back, the reset ones are).
    let medians: Vec<String> = [(&table, &report), (&table3, &report3)]
        .into_iter()
        .map(|(t, r)| {
            let says = r["change"]["back_under_8deg"]["median_s"].as_f64().map_or("never".to_string(), |m| format!("{m:.1} s"));
            assert!(t.contains(&format!("back under 8° after median {says} (")), "{says}: {t}");
            says
        })
        .collect();
    assert!(medians[0] == "never" && medians[1].ends_with(" s"), "{medians:?}");
    assert_eq!(report3["overall"], report["overall"]);
    assert_ne!(report3["change"]["after_change"], report["change"]["after_change"], "the reset changed nothing after the change");
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&d2).ok();
    std::fs::remove_dir_all(&d3).ok();
}

/// An eval with `extra` fails with an error (no panic) that says each of `says`.
fn assert_eval_refuses(dir: &std::path::Path, extra: &[&str], says: &[&str]) {
    let out = eval_recordings(dir, extra);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && says.iter().all(|s| err.contains(s)) && !err.contains("panicked"), "{extra:?}: {err}");
}

/// The `eval.json` an eval wrote to `dir`.
fn eval_json(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("eval.json")).unwrap()).unwrap()
}

/// `mountnet eval` over the two recordings, one rotation, seed 7, into `dir`,
/// with `extra` arguments.
fn eval_recordings(dir: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let data = root().join("recordings");
    let mut args = vec!["eval", "--data", data.to_str().unwrap(), "--rotations", "1", "--seed", "7", "--no-plots", "--out", dir.to_str().unwrap()];
    args.extend_from_slice(extra);
    mountnet(&args)
}

/// `eval --gyro-bias X,Y,Z`: the report says what was added, a yaw-rate bias
/// moves the estimates of the two recordings (they never stand still, so
/// nothing can learn it), and a malformed value is a one-line error.
#[test]
fn eval_gyro_bias_is_added_to_every_sample_and_checked() {
    let (d, d2) = (tmpdir("eval-bias0"), tmpdir("eval-bias"));
    let (plain, biased) = (eval_recordings(&d, &[]), eval_recordings(&d2, &["--gyro-bias", "0,0,-0.05"]));
    assert!(plain.status.success() && biased.status.success(), "{}", String::from_utf8_lossy(&biased.stderr));
    let (r0, r1) = (eval_json(&d), eval_json(&d2));
    assert_eq!(r0["gyro_bias_rad_s"], serde_json::Value::Null);
    assert_eq!(r1["gyro_bias_rad_s"], serde_json::json!([0.0, 0.0, -0.05]));
    assert_ne!(r0["overall"]["smoothed"], r1["overall"]["smoothed"], "a 0.05 rad/s yaw-rate bias changed nothing");
    for bad in ["0,1", "0,0,nan"] {
        assert_eval_refuses(&d, &["--gyro-bias", bad], &["--gyro-bias", "three finite rates"]);
    }
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&d2).ok();
}

/// `eval --change-turn-s S`: the change runs turn the box over S seconds and
/// the gyro sees it; the report says so, the constant runs are the same, the
/// change runs are followed differently from the instant unseen change, and
/// a value out of range or with `--reset-at-change` is a one-line error.
#[test]
fn eval_change_turn_is_seen_by_the_gyro_and_checked() {
    let (d, d2) = (tmpdir("eval-turn0"), tmpdir("eval-turn"));
    let (instant, seen) = (eval_recordings(&d, &[]), eval_recordings(&d2, &["--change-turn-s", "1"]));
    assert!(instant.status.success() && seen.status.success(), "{}", String::from_utf8_lossy(&seen.stderr));
    let table = String::from_utf8_lossy(&seen.stdout);
    assert!(table.contains("the box turned in 1 s, seen"), "{table}");
    let (r0, r1) = (eval_json(&d), eval_json(&d2));
    assert_eq!((r0["change_turn_s"].as_f64(), r1["change_turn_s"].as_f64()), (Some(0.0), Some(1.0)));
    assert_eq!(r0["overall"], r1["overall"]);
    assert_eq!(r1["change"]["runs"].as_u64(), Some(2));
    assert_ne!(r0["change"]["after_change"], r1["change"]["after_change"], "a turn the gyro saw changed nothing after the change");
    for bad in [&["--change-turn-s", "11"][..], &["--change-turn-s", "nan"], &["--change-turn-s", "1", "--reset-at-change"]] {
        assert_eval_refuses(&d, bad, &["--change-turn-s"]);
    }
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&d2).ok();
}

/// `eval --change-gap-s S`: every run loses S seconds at half the drive, the
/// change runs' box is turned in the gap; the report says so, the constant
/// runs differ from those without a gap, the change runs are still made, and
/// a value out of range or with `--change-turn-s` or `--restart-mid-drive` is
/// a one-line error. (What the gap restart does with it is tested on a long
/// drive in `nodes/core/tests/real_drives.rs`.)
#[test]
fn eval_change_gap_drops_data_at_half_and_is_checked() {
    let (d, d2) = (tmpdir("eval-gap0"), tmpdir("eval-gap"));
    let (plain, gap) = (eval_recordings(&d, &[]), eval_recordings(&d2, &["--change-gap-s", "10"]));
    assert!(plain.status.success() && gap.status.success(), "{}", String::from_utf8_lossy(&gap.stderr));
    let table = String::from_utf8_lossy(&gap.stdout);
    assert!(table.contains("every run loses 10 s of data at half the drive"), "{table}");
    assert!(table.contains("the box turned during a 10 s gap in the data; times from its end"), "{table}");
    let (r0, r1) = (eval_json(&d), eval_json(&d2));
    assert_eq!((r0["change_gap_s"].as_f64(), r1["change_gap_s"].as_f64()), (Some(0.0), Some(10.0)));
    assert_ne!(r0["overall"], r1["overall"], "10 s missing at half changed no constant run");
    // A change run needs 15 s after the gap: the 45 s recording 0029 has 12.5 s.
    assert_eq!((r0["change"]["runs"].as_u64(), r1["change"]["runs"].as_u64()), (Some(2), Some(1)));
    for bad in [&["--change-gap-s", "121"][..], &["--change-gap-s", "nan"], &["--change-gap-s", "5", "--change-turn-s", "1"], &["--change-gap-s", "5", "--restart-mid-drive", "cold"]] {
        assert_eval_refuses(&d, bad, &["--change-gap-s"]);
    }
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&d2).ok();
}

/// `eval --change-at-stop`: the change comes in the middle of a standstill
/// (0029 stands from 21.2 s to 27.9 s; 0047's one standstill is at its end,
/// so it is skipped), one change run per rotation, and a gap there is
/// inserted, not cut out: the constant runs differ from those without it.
#[test]
fn eval_change_at_stop_puts_the_change_in_a_standstill() {
    let (d, d2, d3) = (tmpdir("eval-stop"), tmpdir("eval-stop-gap"), tmpdir("eval-stop-half"));
    let data = root().join("recordings");
    let eval3 = |dir: &std::path::Path, extra: &[&str]| {
        let mut args = vec!["eval", "--data", data.to_str().unwrap(), "--rotations", "3", "--seed", "7", "--no-plots", "--out", dir.to_str().unwrap()];
        args.extend_from_slice(extra);
        mountnet(&args)
    };
    let (stop, gap) = (eval3(&d, &["--change-at-stop"]), eval3(&d2, &["--change-at-stop", "--change-gap-s", "10"]));
    assert!(stop.status.success() && gap.status.success(), "{}", String::from_utf8_lossy(&gap.stderr));
    let table = String::from_utf8_lossy(&gap.stdout);
    assert!(table.contains("the change comes in the middle of a standstill (--change-at-stop, after a 10 s gap inserted there, for every run): the car stood on for a median 3.3 s after it (3.3–3.3 s over 1 drive)"), "{table}");
    assert!(table.contains("the same timed from driving off (the standstill's end): back under 8° after median"), "{table}");
    let (r, rg) = (eval_json(&d), eval_json(&d2));
    assert_eq!((r["drives"].as_u64(), r["change"]["runs"].as_u64()), (Some(1), Some(3)));
    assert!(r["skipped"][0].as_str().unwrap().contains("kitti_2011_10_03_drive_0047.mcap: no standstill of 3 s with 15 s of data before and after it (--change-at-stop)"), "{}", r["skipped"]);
    let stood_on = r["change_at_stop"][0].as_f64().unwrap();
    assert!((stood_on - 3.35).abs() < 0.1, "stood on {stood_on} s");
    // The same runs timed from driving off, 3.35 s after the change: no
    // run is back later than from the change.
    let (from_change, from_off) = (&r["change"]["back_under_8deg"], &r["change_from_drive_off"]["back_under_8deg"]);
    assert_eq!(r["change_from_drive_off"]["runs"].as_u64(), Some(3));
    assert_eq!(from_change["fraction"], from_off["fraction"]);
    if let (Some(a), Some(b)) = (from_change["mean_reached_s"].as_f64(), from_off["mean_reached_s"].as_f64()) {
        assert!(b <= a && b >= a - stood_on - 0.01, "from the change {a} s, from driving off {b} s");
    }
    // The gap is inserted: the drive is 10 s longer, and its constant runs change.
    let dur = |r: &serde_json::Value| r["per_drive"][0]["duration_s"].as_f64().unwrap();
    assert!((dur(&rg) - dur(&r) - 10.0).abs() < 0.05, "{} {}", dur(&rg), dur(&r));
    assert_ne!(r["overall"], rg["overall"], "the gap at the stop changed no constant run");
    // Without the flag the change comes at half the drive, one run a drive.
    let half = eval3(&d3, &[]);
    assert!(half.status.success());
    assert_eq!(eval_json(&d3)["change"]["runs"].as_u64(), Some(2));
    assert!(eval_json(&d3)["change_at_stop"].is_null());
    let out = eval_recordings(&d, &["--change-at-stop", "--restart-mid-drive", "cold"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--change-at-stop does not apply") && !err.contains("panicked"), "{err}");
    // A drive without a reference speed has no standstill to find, and
    // says so; with no drive left, the reasons are the error.
    let nospeed = tmpdir("eval-stop-nospeed");
    let csv = root().join("tests/fixtures/kitti_0009_cut.csv");
    let mcap = nospeed.join("nospeed.mcap");
    let import = mountnet(&["import", csv.to_str().unwrap(), "--out", mcap.to_str().unwrap(), "--speed-col", "", "--mount-yaw-deg", "0"]);
    assert!(import.status.success(), "{}", String::from_utf8_lossy(&import.stderr));
    let out = mountnet(&["eval", "--data", nospeed.to_str().unwrap(), "--change-at-stop", "--no-plots", "--out", nospeed.join("out").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("no drive could be evaluated (skipped ") && err.contains("nospeed.mcap: no reference speed to find a standstill by (--change-at-stop)") && !err.contains("panicked"),
        "{err}"
    );
    std::fs::remove_dir_all(&nospeed).ok();
    for d in [d, d2, d3] {
        std::fs::remove_dir_all(&d).ok();
    }
}

/// `eval` sums what became of its runs' pull-aways from rest, overall and by
/// group: over 2 rotations of each recording, twice what `estimate` tallies
/// for the two drives unrotated. Without the pull-away, or with a model that
/// has no classical statistics inside, there is no tally.
#[test]
fn eval_sums_the_pull_away_tallies_of_its_runs() {
    // `estimate`'s tally of each recording: counted, then the four reasons dropped.
    let mut expect = [0u64; 5];
    for f in ["kitti_2011_09_26_drive_0029.mcap", "kitti_2011_10_03_drive_0047.mcap"] {
        let out = String::from_utf8(mountnet(&["estimate", root().join("recordings").join(f).to_str().unwrap()]).stdout).unwrap();
        let line = out.lines().find_map(|l| l.strip_prefix("evidence:   pull-aways from rest: ")).unwrap_or_else(|| panic!("{out}"));
        let numbers: Vec<u64> = line.split(|c: char| !c.is_ascii_digit()).filter_map(|w| w.parse().ok()).collect();
        expect[0] += numbers[0];
        if numbers.len() == 6 {
            for (e, n) in expect[1..].iter_mut().zip(&numbers[2..]) {
                *e += n;
            }
        }
    }
    assert!(expect[0] > 0, "no pull-away counted in the recordings");
    let d = tmpdir("eval-pull");
    let data = root().join("recordings");
    let eval2 = |extra: &[&str]| {
        let mut args = vec!["eval", "--data", data.to_str().unwrap(), "--rotations", "2", "--seed", "7", "--no-plots", "--out", d.to_str().unwrap()];
        args.extend_from_slice(extra);
        mountnet(&args)
    };
    let out = eval2(&[]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let r = eval_json(&d);
    let t = &r["overall"]["pull_aways"];
    let got: Vec<u64> = ["counted", "cut_short", "creeps", "slowed", "shook"].iter().map(|k| t[k].as_u64().unwrap()).collect();
    assert_eq!(got, expect.iter().map(|n| 2 * n).collect::<Vec<_>>(), "{t}");
    assert_eq!(r["by_group"]["recordings"]["pull_aways"], *t);
    let table = String::from_utf8_lossy(&out.stdout);
    let seen = got.iter().sum::<u64>();
    assert!(table.contains(&format!(", over the 4 runs above (counted of seen: recordings {} of {seen})\n", got[0])), "{table}");
    // Off, and with the paper's model: no tally.
    for extra in [["--param", "classical.pull_away_s=0"], ["--model", "paper"]] {
        let out = eval2(&extra);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert!(!String::from_utf8_lossy(&out.stdout).contains("pull-aways"), "{extra:?}");
        assert!(eval_json(&d)["overall"]["pull_aways"].is_null(), "{extra:?}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// `eval` also times the constant runs from driving off, by the reference
/// speed: a drive that idles 8 s before it drives has its errors at 5 s and
/// on counted from the end of the idle, and a drive without a reference
/// speed is left out of that table and counted.
#[test]
fn eval_times_the_constant_runs_from_driving_off() {
    let d = tmpdir("eval-drive-off");
    let data = d.join("data");
    std::fs::create_dir_all(&data).unwrap();
    // The fixture drives from its first sample; 8 s of idle go before it,
    // at its mean specific force, with no rotation and no speed.
    let fixture = std::fs::read_to_string(root().join("tests/fixtures/kitti_0009_cut.csv")).unwrap();
    let mut lines = fixture.lines();
    let header = lines.next().unwrap();
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let mean = |c: usize| rows.iter().map(|r| r[c]).sum::<f64>() / rows.len() as f64;
    let mut csv = format!("{header}\n");
    for i in 0..800 {
        let t = rows[0][0] - 8.0 + i as f64 * 0.01;
        csv += &format!("{t:.4},{},{},{},0,0,0,0\n", mean(1), mean(2), mean(3));
    }
    for r in &rows {
        csv += &(r.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(",") + "\n");
    }
    let idle_csv = d.join("idle.csv");
    std::fs::write(&idle_csv, csv).unwrap();
    for (name, extra) in [("idle", vec![]), ("nospeed", vec!["--speed-col", ""])] {
        let src = if name == "idle" { idle_csv.clone() } else { root().join("tests/fixtures/kitti_0009_cut.csv") };
        let mcap = data.join(format!("{name}.mcap"));
        let mut args = vec!["import", src.to_str().unwrap(), "--out", mcap.to_str().unwrap(), "--mount-yaw-deg", "0"];
        args.extend(extra);
        let import = mountnet(&args);
        assert!(import.status.success(), "{}", String::from_utf8_lossy(&import.stderr));
    }
    std::fs::remove_file(&idle_csv).unwrap();
    let out_dir = d.join("out");
    let out = mountnet(&["eval", "--data", data.to_str().unwrap(), "--rotations", "3", "--seed", "7", "--no-plots", "--traces", "--out", out_dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("the runs above timed from driving off (the first sample at 0.3 m/s reference speed; 3 of 6 runs; 2 drives evaluated, 1 of them stood 8.0–8.0 s before driving off):\n  all "), "{table}");
    let r = eval_json(&out_dir);
    let off = &r["from_drive_off"];
    assert_eq!((off["runs"].as_u64(), off["of"].as_u64()), (Some(3), Some(6)));
    assert!(table.contains("\n  left out nospeed: no reference speed\n"), "{table}");
    assert!((off["standing_start_s"][0].as_f64().unwrap() - 8.0).abs() < 0.015, "{}", off["standing_start_s"]);
    // The error 10 s after driving off is the idle drive's error at 18 s in
    // its traces, over the runs with an estimate by then (all three; none
    // has one 5 s after driving off, and none during the idle).
    let traces: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out_dir.join("traces.json")).unwrap()).unwrap();
    let at = |steps: &serde_json::Value, t: f64| -> Option<f64> {
        let step = steps.as_array().unwrap().iter().take_while(|s| s["t_s"].as_f64().unwrap() <= t + 1e-9).last()?;
        let (yaw, truth) = (step["yaw_deg"].as_f64()?, step["truth_deg"].as_f64().unwrap());
        Some(((yaw - truth + 540.0).rem_euclid(360.0) - 180.0).abs())
    };
    let idle_runs: Vec<&serde_json::Value> = traces["runs"].as_array().unwrap().iter().filter(|r| r["drive"] == "idle").collect();
    assert_eq!(idle_runs.len(), 3);
    let drive_off = off["standing_start_s"][0].as_f64().unwrap();
    let errs: Vec<f64> = idle_runs.iter().filter_map(|r| at(&r["steps"], drive_off + 10.0)).collect();
    assert_eq!(errs.len(), 3, "{errs:?}");
    let at10 = &off["overall"]["at"][1];
    assert_eq!((at10["n"].as_u64(), at10["of"].as_u64()), (Some(3), Some(3)), "{at10}");
    let mean = errs.iter().sum::<f64>() / 3.0;
    assert!((at10["mean"].as_f64().unwrap() - mean).abs() < 1e-6, "{at10} against {mean}");
    // The error-vs-time curve from driving off (drawn in error_vs_time.png) agrees.
    let curve = off["error_curve"].as_array().unwrap();
    let point = curve.iter().find(|p| p["t_s"].as_f64() == Some(10.0)).unwrap();
    assert_eq!((&point["n"], &point["mean"]), (&at10["n"], &at10["mean"]));
    // Timed from the drive's start, the idle drive has no estimate at 10 s.
    assert!(idle_runs.iter().all(|r| at(&r["steps"], 10.0).is_none()));
    std::fs::remove_dir_all(&d).ok();
}

/// `eval --restart-mid-drive cold|warm`: the runs start at half of each
/// drive, warm from the state the first half saved; a drive whose first half
/// leaves no state is skipped in both, the change runs are not made, and the
/// flag does not combine with the change options.
#[test]
fn eval_restart_mid_drive_compares_cold_and_warm_levelling() {
    let (d, d2) = (tmpdir("eval-cold"), tmpdir("eval-warm"));
    let (cold, warm) = (eval_recordings(&d, &["--restart-mid-drive", "cold"]), eval_recordings(&d2, &["--restart-mid-drive", "warm"]));
    assert!(cold.status.success() && warm.status.success(), "{}", String::from_utf8_lossy(&warm.stderr));
    let table = String::from_utf8_lossy(&warm.stdout);
    assert!(table.contains("restarted at half of each drive, levelling Warm") && table.contains("the levelling of 1 of 1 run started from the saved level state (0 rejected it, 0 started cold)"), "{table}");
    assert!(!table.contains("mid-drive change ("), "change runs were made: {table}");
    let (rc, rw) = (eval_json(&d), eval_json(&d2));
    assert_eq!(rc["restart_mid_drive"][0], "cold");
    assert_eq!(rc["restart_mid_drive"][1]["cold"].as_u64(), Some(1));
    assert_eq!(rw["restart_mid_drive"][1]["used"].as_u64(), Some(1));
    assert_eq!((rc["drives"].as_u64(), rw["drives"].as_u64()), (Some(1), Some(1)));
    assert!(rw["skipped"][0].as_str().unwrap().contains("kitti_2011_09_26_drive_0029.mcap: its first half is too short to leave a level state"), "{}", rw["skipped"]);
    assert_eq!(rw["change"]["runs"].as_u64(), Some(0));
    assert_ne!(rc["overall"], rw["overall"], "the warm start changed nothing");
    let out = eval_recordings(&d, &["--restart-mid-drive", "warm", "--change-turn-s", "1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--restart-mid-drive makes no mid-drive change runs") && !err.contains("panicked"), "{err}");
    // The diagnostic start from the drive's own mean specific force changes
    // the estimates, and it does not combine with a restart.
    let (d3, d4) = (tmpdir("eval-mean0"), tmpdir("eval-mean"));
    let (plain, mean) = (eval_recordings(&d3, &[]), eval_recordings(&d4, &["--level-from-drive-mean"]));
    assert!(plain.status.success() && mean.status.success());
    assert!(String::from_utf8_lossy(&mean.stdout).contains("settled on each drive's own mean specific force (--level-from-drive-mean, a diagnostic): 2 of 2 runs"), "{}", String::from_utf8_lossy(&mean.stdout));
    assert_ne!(eval_json(&d3)["overall"], eval_json(&d4)["overall"], "--level-from-drive-mean changed nothing");
    let out = eval_recordings(&d, &["--restart-mid-drive", "warm", "--level-from-drive-mean"]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("give one"));
    std::fs::remove_dir_all(&d3).ok();
    std::fs::remove_dir_all(&d4).ok();
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(&d2).ok();
}

/// `estimate --level-state FILE` starts the levelling from a saved state and
/// says so; a missing or corrupt file is a one-line error.
#[test]
fn estimate_level_state_warm_starts_and_refuses_bad_files() {
    let dir = tmpdir("level-state");
    let drive = root().join("recordings/kitti_2011_10_03_drive_0047.mcap");
    let state = dir.join("level.json");
    std::fs::write(&state, r#"{"format": "mountnet-level-state", "version": 1, "up": [0.0, 0.0, 1.0], "g_m_s2": 9.81, "levelled_s": 60.0}"#).unwrap();
    let out = mountnet(&["estimate", drive.to_str().unwrap(), "--level-state", state.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("level:      levelling warm-started from the saved state"), "{text}");
    let cold = mountnet(&["estimate", drive.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&cold.stdout).contains("level:      levelling started cold"));
    let missing = dir.join("none.json");
    let out = mountnet(&["estimate", drive.to_str().unwrap(), "--level-state", missing.to_str().unwrap()]);
    assert_clean_error(&out, &["none.json", "no such level-state file"]);
    std::fs::write(&state, "{").unwrap();
    let out = mountnet(&["estimate", drive.to_str().unwrap(), "--level-state", state.to_str().unwrap()]);
    assert_clean_error(&out, &["level.json", "not a level-state file"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// Inputs found by the MCAP fuzzer: a 29- or 35-byte file whose string length
/// field says 3 GiB. Run under a 1 GiB address-space limit, as on a small edge
/// box: the reader must refuse them with a one-line error, not try to allocate.
#[test]
fn fuzzer_found_mcap_length_bombs_are_refused_under_a_memory_limit() {
    for f in ["oom-channel-topic-len-29B.mcap", "oom-metadata-string-len-35B.mcap"] {
        let p = root().join("tests/fixtures/fuzz").join(f);
        let bin = env!("CARGO_BIN_EXE_mountnet");
        let out = Command::new("sh").arg("-c").arg(format!("ulimit -v 1000000; exec '{bin}' estimate '{}'", p.display())).output().unwrap();
        assert_clean_error(&out, &[f]);
    }
}

#[test]
fn every_command_and_every_node_has_help() {
    // The commands as `mountnet --help` lists them.
    let out = mountnet(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    let commands: Vec<&str> = text.split("Commands:").nth(1).expect("a Commands: section").lines().filter_map(|l| l.split_whitespace().next()).filter(|c| *c != "help").take_while(|c| *c != "Options:").collect();
    for want in ["estimate", "eval", "train", "run", "watch", "dashboard", "reset", "status"] {
        assert!(commands.contains(&want), "{want} is not in mountnet --help: {commands:?}");
    }
    for c in &commands {
        let out = mountnet(&[c, "--help"]);
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success() && help.contains(&format!("Usage: mountnet {c}")), "mountnet {c} --help:\n{help}");
    }
    // Each node binary next to it.
    let dir = PathBuf::from(env!("CARGO_BIN_EXE_mountnet")).parent().unwrap().to_path_buf();
    for n in ["acquire", "preprocess", "infer", "smooth", "record", "bridge"] {
        let out = Command::new(dir.join(format!("mountnet-{n}"))).arg("--help").output().unwrap_or_else(|e| panic!("mountnet-{n}: {e} (cargo build --workspace first)"));
        let help = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success() && help.contains(&format!("Usage: mountnet-{n}")), "mountnet-{n} --help:\n{help}");
    }
}
