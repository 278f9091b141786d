//! False re-mounts on synthetic drives: how often the classical estimator's
//! re-mount detectors fire on drives whose mounting never changes.
//!
//! `cargo run --release -p mountnet-model --example remount_study [DRIVES]`
//!
//! Each drive comes from the vehicle-dynamics and MEMS sensor model of
//! [`mountnet_model::synth`] (default settings, seeds 0..DRIVES, default 30;
//! 300 s each, mounting yaw 0, a turn-on gyro bias of up to 0.01 rad/s with a
//! random walk, a residual tilt of up to 3°, scale errors), preprocessed as
//! the pipeline does and run through its inference stage with [`mountnet_core::estimator::Classical`]
//! (yaw-rate bias learner and motion detector included). For
//! each detector setting it prints the drives with a declared re-mount, the
//! declarations in all, and the mean |final raw estimate| (the true mounting
//! is 0). The settings are those of docs/estimator-notes.md ("Faster re-mount detection").

mod study;

use mountnet_core::estimator::ClassicalConfig;
use mountnet_core::level::LevelConfig;
use mountnet_model::synth::{synth_drive, SynthConfig};

/// One drive through the pipeline's preprocessing and inference stages with
/// `cfg` and the leveller's `level`: the re-mounts declared and
/// |final raw estimate|, degrees.
fn run(samples: &[mountnet_core::message::ImuSample], cfg: ClassicalConfig, level: LevelConfig) -> (usize, f64) {
    let (mut declared, mut last) = (0, None);
    study::for_each_raw(samples, cfg, level, |r| {
        declared += r.is_remount() as usize;
        last = r.is_valid().then_some(r.yaw_rad).or(last);
    });
    (declared, last.map_or(180.0, |y| (y as f64).to_degrees().abs()))
}

fn main() {
    let drives = study::drives_arg("remount_study", 30);
    let default = ClassicalConfig::default();
    let fast = ClassicalConfig { change_memory_s: 5.0, change_steps: 3, change_restart_s: 5.0, ..default };
    let none = ClassicalConfig { change_memory_s: 0.0, change_restart_s: 0.0, box_turn_deg: 0.0, ..default };
    let level = LevelConfig::default();
    let still_off = LevelConfig { still_bias_memory_s: 0.0, ..level };
    let mean_10 = LevelConfig { bias_memory_s: 10.0, ..level };
    let settings = [
        ("default (short-term 20 s, 12 steps)", default, level),
        ("fast preset (short-term 5 s, 3 steps, restarts every 5 s)", fast, level),
        ("restarts every 5 s alone", ClassicalConfig { change_memory_s: 0.0, ..fast }, level),
        ("short-term 5 s, 3 steps alone", ClassicalConfig { change_restart_s: 0.0, ..fast }, level),
        ("default, box-turn detection off", ClassicalConfig { box_turn_deg: 0.0, ..default }, level),
        ("box-turn detection alone", ClassicalConfig { box_turn_deg: default.box_turn_deg, ..none }, level),
        ("default, no yaw-rate noise floor", ClassicalConfig { kinematic_min_yaw_std_rad_s: 0.0, ..default }, level),
        ("no re-mount detection", none, level),
        ("default, no still gyro-bias learner", default, still_off),
        ("fast preset, no still gyro-bias learner", fast, still_off),
        ("no re-mount detection, no still gyro-bias learner", none, still_off),
        ("default, box-turn off, no still gyro-bias learner", ClassicalConfig { box_turn_deg: 0.0, ..default }, still_off),
        ("default, horizontal gyro-bias memory 10 s", default, mean_10),
        ("fast preset, horizontal gyro-bias memory 10 s", fast, mean_10),
        ("no re-mount detection, horizontal gyro-bias memory 10 s", none, mean_10),
    ];
    let drives: Vec<_> = (0..drives).map(|seed| synth_drive(&SynthConfig::default(), seed).samples).collect();
    println!("{} synthetic drives of 300 s, mounting 0", drives.len());
    println!("{:58} {:>16} {:>13} {:>13}", "detector", "drives with one", "declarations", "mean |final|");
    for (name, cfg, level) in settings {
        let runs: Vec<_> = drives.iter().map(|d| run(d, cfg, level)).collect();
        let with = runs.iter().filter(|r| r.0 > 0).count();
        let total: usize = runs.iter().map(|r| r.0).sum();
        let err = runs.iter().map(|r| r.1).sum::<f64>() / runs.len() as f64;
        println!("{name:58} {with:>10} of {:<3} {total:>13} {err:>12.2}°", runs.len());
    }
}
