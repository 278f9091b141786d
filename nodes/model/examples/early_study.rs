//! From-scratch accuracy on synthetic drives: how far off the classical
//! estimator's raw output is after 5–60 s of driving, started at several
//! points of each drive, with parts of the vehicle and sensor model turned off.
//!
//! `cargo run --release -p mountnet-model --example early_study [DRIVES]`
//!
//! Each drive (seeds 0..DRIVES, default 20; 300 s, mounting 0) is cut at
//! 0, 60, 120 and 180 s and each piece runs through the pipeline's
//! preprocessing and inference stages with [`mountnet_core::estimator::Classical`] from scratch
//! (re-mount detection off). Printed per model variant: the mean |raw error|
//! at 5, 10, 15, 20, 30 and 60 s of moving windows, and the share of
//! outputs more than 10° off among those with a confidence above 0.5.
//! `EARLY_ONLY=TEXT` runs only the variants whose name contains TEXT.

mod study;

use mountnet_core::estimator::ClassicalConfig;
use mountnet_core::level::LevelConfig;
use mountnet_core::message::ImuSample;
use mountnet_model::synth::{synth_drive, SynthConfig};

/// Seconds of moving windows at which the error is read.
const AT_S: [f64; 6] = [5.0, 10.0, 15.0, 20.0, 30.0, 60.0];

/// One piece through the stages: |error| (degrees, None without an
/// estimate) at each of [`AT_S`], and (confident outputs, of them > 10° off).
fn run(samples: &[ImuSample], cfg: ClassicalConfig, level: LevelConfig) -> ([Option<f64>; 6], (usize, usize)) {
    let (mut moving_s, mut at, mut confident) = (0.0, [None; 6], (0, 0));
    let mut next = 0;
    study::for_each_raw(samples, cfg, level, |r| {
        moving_s += if r.is_moving() { 0.5 } else { 0.0 };
        let err = r.is_valid().then(|| (r.yaw_rad as f64).to_degrees().abs());
        if let Some(e) = err.filter(|_| r.confidence > 0.5) {
            confident.0 += 1;
            confident.1 += (e > 10.0) as usize;
        }
        while next < AT_S.len() && moving_s >= AT_S[next] {
            at[next] = err;
            next += 1;
        }
    });
    (at, confident)
}

fn main() {
    let drives = study::drives_arg("early_study", 20);
    let d = SynthConfig::default();
    let clean = SynthConfig {
        acc_noise: 0.0, gyro_noise: 0.0, acc_bias: 0.0, gyro_bias: 0.0, acc_bias_walk: 0.0, gyro_bias_walk: 0.0,
        scale_error: 0.0, residual_tilt_deg: 0.0, acc_lsb: 0.0, gyro_lsb: 0.0, ..d.clone()
    };
    let lv = LevelConfig::default();
    let none = SynthConfig { roll_gain_deg: 0.0, pitch_gain_deg: 0.0, road_vib: 0.0, engine_vib: 0.0, grade_max: 0.0, speed_jitter: 0.0, ..clean.clone() };
    let only = std::env::var("EARLY_ONLY").ok();
    let gyro_bias_only = SynthConfig { gyro_bias: d.gyro_bias, gyro_bias_walk: d.gyro_bias_walk, ..clean.clone() };
    let mut rows: Vec<(String, SynthConfig, [f32; 3], LevelConfig)> = Vec::new();
    for (name, sc) in [("default model", &d), ("only the gyro bias", &gyro_bias_only), ("no sensor errors", &clean), ("no sensor errors, no dynamics extras", &none)] {
        rows.push((name.to_string(), sc.clone(), [0.0; 3], lv));
    }
    rows.push(("no sensor errors, +0.01 rad/s about x".into(), clean.clone(), [0.01, 0.0, 0.0], lv));
    rows.retain(|r| only.as_ref().is_none_or(|o| r.0.contains(o.as_str())));
    let cfg = ClassicalConfig { change_memory_s: 0.0, change_restart_s: 0.0, box_turn_deg: 0.0, ..ClassicalConfig::default() };
    println!("{drives} synthetic drives of 300 s cut at 0/60/120/180 s, mounting 0; mean |raw error| (runs with an estimate) at s of moving windows");
    print!("{:40}", "model variant");
    for a in AT_S {
        print!(" {:>12}", format!("{a} s"));
    }
    println!(" {:>16}", "conf>0.5 & >10°");
    for (name, sc, bias, level) in rows {
        let mut sums = [(0.0, 0usize); 6];
        let mut all: [Vec<f64>; 6] = Default::default();
        let (mut conf, mut bad, mut pieces) = (0, 0, 0);
        for seed in 0..drives {
            let mut drive = synth_drive(&sc, seed);
            for smp in &mut drive.samples {
                for (g, b) in smp.gyro.iter_mut().zip(bias) {
                    *g += b;
                }
            }
            let rate = sc.rate_hz as usize;
            for start_s in [0usize, 60, 120, 180] {
                let (at, c) = run(&drive.samples[(start_s * rate).min(drive.samples.len())..], cfg, level);
                pieces += 1;
                for ((s, e), v) in sums.iter_mut().zip(at).zip(all.iter_mut()) {
                    if let Some(e) = e {
                        v.push(e);
                        s.0 += e;
                        s.1 += 1;
                    }
                }
                conf += c.0;
                bad += c.1;
            }
        }
        print!("{name:40}");
        for (s, n) in sums {
            print!(" {:>12}", if n > 0 { format!("{:.1}° ({n})", s / n as f64) } else { "-".into() });
        }
        println!(" {:>10.1} % of {conf} ({pieces} pieces)", 100.0 * bad as f64 / conf.max(1) as f64);
        print!("{:40}", "  median / >30° / >90°");
        for v in &mut all {
            v.sort_by(f64::total_cmp);
            let med = if v.is_empty() { f64::NAN } else { v[v.len() / 2] };
            print!(" {:>12}", format!("{med:.1} {}/{}", v.iter().filter(|&&e| e > 30.0).count(), v.iter().filter(|&&e| e > 90.0).count()));
        }
        println!();
    }
}
