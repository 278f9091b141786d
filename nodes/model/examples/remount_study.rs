//! False re-mounts on synthetic drives: how often the classical estimator's
//! re-mount detectors fire on drives whose mounting never changes.
//!
//! `cargo run --release -p mountnet-model --example remount_study [DRIVES]`
//!
//! Each drive comes from the vehicle-dynamics and MEMS sensor model of
//! [`mountnet_model::synth`] (default settings, seeds 0..DRIVES, default 30;
//! 300 s each, mounting yaw 0, a turn-on gyro bias of up to 0.01 rad/s with a
//! random walk, a residual tilt of up to 3°, scale errors), preprocessed as
//! the pipeline does and stepped through [`Classical`] window by window. For
//! each detector setting it prints the drives with a declared re-mount, the
//! declarations in all, and the mean |final raw estimate| (the true mounting
//! is 0). The settings are the README's ("Faster re-mount detection").

use mountnet_core::estimator::{Classical, ClassicalConfig, Estimator};
use mountnet_core::pipeline::PipelineConfig;
use mountnet_core::window::{Window, STEP_LEN, WINDOW_LEN};
use mountnet_model::dataset::track_from_samples;
use mountnet_model::synth::{synth_drive, SynthConfig};

fn main() {
    let drives: u64 = match std::env::args().nth(1).map(|a| a.parse()) {
        None => 30,
        Some(Ok(n)) if n > 0 => n,
        Some(_) => {
            eprintln!("remount_study: the argument is the number of synthetic drives (a positive integer)");
            std::process::exit(2);
        }
    };
    let default = ClassicalConfig::default();
    let fast = ClassicalConfig { change_memory_s: 5.0, change_steps: 3, change_restart_s: 5.0, ..default };
    let settings = [
        ("default (short-term 20 s, 12 steps)", default),
        ("fast preset (short-term 5 s, 3 steps, restarts every 5 s)", fast),
        ("restarts every 5 s alone", ClassicalConfig { change_memory_s: 0.0, ..fast }),
        ("short-term 5 s, 3 steps alone", ClassicalConfig { change_restart_s: 0.0, ..fast }),
        ("default, no yaw-rate noise floor", ClassicalConfig { kinematic_min_yaw_std_rad_s: 0.0, ..default }),
        ("fast preset, no yaw-rate noise floor", ClassicalConfig { kinematic_min_yaw_std_rad_s: 0.0, ..fast }),
        ("no re-mount detection", ClassicalConfig { change_memory_s: 0.0, change_restart_s: 0.0, ..default }),
    ];
    let pc = PipelineConfig::default();
    let tracks: Vec<_> = (0..drives).map(|seed| track_from_samples("synth", 0.0, 1.0, &synth_drive(&SynthConfig::default(), seed).samples, pc.preprocess, &pc.motion)).collect();
    println!("{drives} synthetic drives of 300 s, mounting 0");
    println!("{:58} {:>16} {:>13} {:>13}", "detector", "drives with one", "declarations", "mean |final|");
    for (name, cfg) in settings {
        let (mut with, mut total, mut err) = (0, 0, 0.0);
        for t in &tracks {
            let mut est = Classical::new(cfg);
            let (mut declared, mut last) = (0, None);
            for seg in 0..t.segments.len() {
                for start in (0..t.segments[seg].len().saturating_sub(WINDOW_LEN)).step_by(STEP_LEN) {
                    let w = Window { data: t.window(seg, start), new_samples: if start == 0 { WINDOW_LEN } else { STEP_LEN }, segment: seg as u32, ..Window::default() };
                    let e = est.update(&w, pc.motion.moving(&w));
                    declared += e.remount as usize;
                    last = e.yaw_rad.or(last);
                }
            }
            with += (declared > 0) as usize;
            total += declared;
            err += last.map_or(180.0, |y| y.to_degrees().abs());
        }
        println!("{name:58} {with:>10} of {:<3} {total:>13} {:>12.2}°", tracks.len(), err / tracks.len() as f64);
    }
}
