//! Motion-detector study: for every full window of the given drives, the
//! window's motion statistics, the standard deviation of its yaw rate after
//! the classical estimator's 0.5 s moving average (what
//! `classical.kinematic_min_yaw_std_rad_s` compares; a window is as long as
//! a kinematic segment), the road's vibration (the vertical specific force's
//! standard deviation, and it and the horizontal force's less their 0.5 s
//! moving average: docs/estimator-notes.md, "The road's vibration"), their slow part
//! (the 2 s average's horizontal deviation and the 1 s average's yaw-rate
//! RMS: docs/estimator-notes.md, "Tries at the idle answer"), and the
//! GNSS reference speed over it.
//!
//! `cargo run --release -p mountnet-core --example motion_study -- DRIVE.csv… > motion.csv`
//!
//! The reference speed is only read here, to label windows; the estimators
//! never see it.

use std::io::Write;

use mountnet_core::csv_reader::{read_csv, CsvOptions};
use mountnet_core::preprocess::{PreprocessConfig, Preprocessor};
use mountnet_core::window::{moving_average, Motion, Step, Windower, WINDOW_LEN};

fn main() {
    let mut stdout = std::io::stdout().lock();
    // A closed pipe (`| head`) ends the study quietly.
    if writeln!(stdout, "drive,t_s,gyro_rms,acc_h_std,lp_gyro_rms,lp_acc_h_std,lp_yaw_std,az_std,hp_az_std,hp_acc_h_std,lf_acc_h_std,lf_yaw_rms,speed_min,speed_max").is_err() {
        return;
    }
    for path in std::env::args().skip(1) {
        let drive = match read_csv(std::path::Path::new(&path), &CsvOptions::default()) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        let name = std::path::Path::new(&path).file_stem().map(|s| s.to_string_lossy().to_string()).unwrap_or_else(|| path.clone());
        let mut pre = Preprocessor::new(PreprocessConfig::default());
        let mut win = Windower::new();
        let mut out = Vec::new();
        let mut averaged = [[0.0f32; 6]; WINDOW_LEN];
        let t0 = drive.samples.first().map(|s| s.t_ns).unwrap_or(0);
        // Speed by time (the samples are mostly in order; sort a copy).
        let mut sp: Vec<(u64, f32)> = drive.samples.iter().zip(&drive.speed).map(|(s, v)| (s.t_ns, *v)).collect();
        sp.sort_by_key(|p| p.0);
        for s in &drive.samples {
            out.clear();
            pre.push(s, &mut out);
            for l in &out {
                if win.push(l) != Some(Step::Full) {
                    continue;
                }
                let w = win.window();
                let m = Motion::of(w);
                let lp = Motion::of_lowpassed(w, 10);
                let yaw_std = std_dev(moving_average(&w.data, 10, 9, &mut averaged).iter().map(|s| s[5] as f64));
                // Vibration: each sample less the 0.5 s average that ends at it.
                let az_std = std_dev(w.data.iter().map(|s| s[2] as f64));
                let hp = |c: usize| std_dev(w.data[9..].iter().zip(averaged[9..].iter()).map(move |(s, a)| (s[c] - a[c]) as f64));
                let (hp_az, hp_ah) = (hp(2), (hp(0).powi(2) + hp(1).powi(2)).sqrt());
                // The slow part: the 2 s average's horizontal deviation and the 1 s
                // average's yaw-rate RMS (the 0.5 s average is done with).
                let lf_ah = Motion::of_lowpassed(w, 40).acc_h_std;
                let lf_yaw = {
                    let a = moving_average(&w.data, 20, 19, &mut averaged);
                    (a.iter().map(|s| (s[5] as f64).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
                };
                let (t1, t0w) = (w.t_ns, w.t_ns.saturating_sub(5_000_000_000));
                let lo = sp.partition_point(|p| p.0 < t0w);
                let hi = sp.partition_point(|p| p.0 <= t1);
                let (mut mn, mut mx) = (f32::INFINITY, f32::NEG_INFINITY);
                for p in &sp[lo..hi] {
                    if p.1.is_finite() {
                        mn = mn.min(p.1);
                        mx = mx.max(p.1);
                    }
                }
                let t = (w.t_ns - t0) as f64 * 1e-9;
                if writeln!(stdout, "{name},{t:.2},{:.5},{:.5},{:.5},{:.5},{yaw_std:.5},{az_std:.5},{hp_az:.5},{hp_ah:.5},{lf_ah:.5},{lf_yaw:.5},{mn},{mx}", m.gyro_rms, m.acc_h_std, lp.gyro_rms, lp.acc_h_std).is_err() {
                    return;
                }
            }
        }
    }
}

/// Standard deviation of the values.
fn std_dev(v: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = v.clone().count().max(1) as f64;
    let mean = v.clone().sum::<f64>() / n;
    (v.map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}
