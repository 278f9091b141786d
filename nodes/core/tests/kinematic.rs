//! The classical estimator's kinematic least-squares fit
//! (`ClassicalMethod::Kinematic`, fused with the turn statistics in the
//! default `Both`): a_long = ṡ and a_lat = s·ω_z, with the speed s the
//! integral of a_long.
//!
//! The drive below speeds up through gentle curves and brakes into them,
//! the situation in which the turn statistic Σ a_h·ω_z is biased (a_long·ω_z
//! lies along the forward axis). The kinematic fit must find the mounting
//! and its sign there; the turn statistics alone must not (else the test
//! would not exercise the bias).

use mountnet_core::convention::angle_diff_deg;
use mountnet_core::estimator::{ClassicalConfig, ClassicalMethod};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "support/run_classical.rs"]
mod run_classical;
use run_classical::run;

/// Levelled 20 Hz samples of a 60 s drive with the sensor turned by
/// `psi_deg`: S-curves with yaw rate 0.08·sin(ωt) + 0.03·sin(3.1ωt + 1)
/// rad/s (ω = 2π/12 s), and a driver who speeds up in the left bends and
/// brakes in the right ones, a_long = 0.8·sin(ωt) + 0.5·sin(2.3ωt) m/s²
/// (speed 8.5–12 m/s), with white noise on every channel. The turn
/// statistic's bias is about 40° here. (With a_long exactly proportional to
/// the yaw rate no IMU method can tell the mounting: the data are those of
/// another mounting at constant speed.)
fn accelerating_curves(psi_deg: f64, seed: u64) -> Vec<[f32; 6]> {
    accelerating_curves_for(psi_deg, seed, 1200)
}

/// [`accelerating_curves`] for `samples` samples (20 Hz).
fn accelerating_curves_for(psi_deg: f64, seed: u64, samples: usize) -> Vec<[f32; 6]> {
    let (sp, cp) = psi_deg.to_radians().sin_cos();
    let (fwd, left) = ([cp, sp], [-sp, cp]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise = |s: f64| s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt();
    let w = 2.0 * std::f64::consts::PI / 12.0;
    (0..samples)
        .map(|i| {
            let t = i as f64 * 0.05;
            let accel = 0.8 * (w * t).sin() + 0.5 * (2.3 * w * t).sin();
            let yaw_rate = 0.08 * (w * t).sin() + 0.03 * (3.1 * w * t + 1.0).sin();
            let speed = 8.5 + 0.8 / w * (1.0 - (w * t).cos()) + 0.5 / (2.3 * w) * (1.0 - (2.3 * w * t).cos());
            let lat = speed * yaw_rate;
            [(accel * fwd[0] + lat * left[0] + noise(0.1)) as f32, (accel * fwd[1] + lat * left[1] + noise(0.1)) as f32, noise(0.2) as f32, noise(0.005) as f32, noise(0.005) as f32, (yaw_rate + noise(0.003)) as f32]
        })
        .collect()
}

#[test]
fn kinematic_fit_finds_the_mounting_where_acceleration_in_curves_biases_the_turn_statistic() {
    let cfg = |method| ClassicalConfig { method, ..ClassicalConfig::default() };
    for (i, psi) in [-150.0, -60.0, 0.0, 45.0, 120.0, 180.0].into_iter().enumerate() {
        let drive = accelerating_curves(psi, i as u64);
        for method in [ClassicalMethod::Kinematic, ClassicalMethod::Both] {
            let est = run(cfg(method), &drive).unwrap_or_else(|| panic!("{method:?}, ψ = {psi}°: no estimate"));
            assert!(angle_diff_deg(est, psi).abs() < 3.0, "{method:?}, ψ = {psi}°: estimated {est:.1}°");
        }
        let turns = run(cfg(ClassicalMethod::Turns), &drive);
        assert!(turns.is_none_or(|t| angle_diff_deg(t, psi).abs() > 10.0), "ψ = {psi}°: the turn statistics alone got {turns:?}: the drive does not exercise their bias");
    }
}

#[test]
fn kinematic_fit_gives_no_sign_without_turns() {
    // Straight, speeding up and braking: the axis is plain, the sign is not
    // (a_lat = s·ω_z is zero), so no estimate.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let drive: Vec<[f32; 6]> = (0..800)
        .map(|i| {
            let accel = if (i / 100) % 2 == 0 { 0.8 } else { -0.8 };
            let n = |rng: &mut ChaCha8Rng, s: f64| (s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt()) as f32;
            [accel as f32 + n(&mut rng, 0.1), n(&mut rng, 0.1), n(&mut rng, 0.2), n(&mut rng, 0.005), n(&mut rng, 0.005), n(&mut rng, 0.003)]
        })
        .collect();
    let cfg = ClassicalConfig { method: ClassicalMethod::Kinematic, ..ClassicalConfig::default() };
    assert_eq!(run(cfg, &drive), None);
}

/// Levelled 20 Hz samples of a car standing with its engine idling, the
/// sensor turned by `psi_deg`: the body shakes at 5 Hz with a lateral force
/// of 0.6 m/s² and a yaw rate of 0.06 rad/s in anti-phase (what a speed of
/// −10 m/s would give in a turn: the data of the opposite mounting), plus
/// white noise. The shaking passes the motion detector (as on the NEU drive
/// shrirag10, whose idle shows 0.06 rad/s and 0.6 m/s² RMS).
fn idling(psi_deg: f64, seed: u64, samples: usize) -> Vec<[f32; 6]> {
    shaking(psi_deg, seed, samples, Shake { hz: 5.0, phase: 0.3, lat: 0.6, yaw: 0.06, lat_noise: 0.1, yaw_noise: 0.003 })
}

/// A standing car's shake: a sine of `hz` with a lateral force of `lat`
/// m/s² and a yaw rate of `yaw` rad/s in anti-phase, and the white noise of
/// each (σ).
struct Shake {
    hz: f64,
    phase: f64,
    lat: f64,
    yaw: f64,
    lat_noise: f64,
    yaw_noise: f64,
}

/// Levelled 20 Hz samples of a standing car that shakes, the sensor turned
/// by `psi_deg`.
fn shaking(psi_deg: f64, seed: u64, samples: usize, k: Shake) -> Vec<[f32; 6]> {
    let (sp, cp) = psi_deg.to_radians().sin_cos();
    let left = [-sp, cp];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise = |s: f64| s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt();
    (0..samples)
        .map(|i| {
            let shake = (2.0 * std::f64::consts::PI * k.hz * i as f64 * 0.05 + k.phase).sin();
            let lat = -k.lat * shake;
            [(lat * left[0] + noise(k.lat_noise)) as f32, (lat * left[1] + noise(k.lat_noise)) as f32, noise(0.2) as f32, noise(0.005) as f32, noise(0.005) as f32, (k.yaw * shake + noise(k.yaw_noise)) as f32]
        })
        .collect()
}

#[test]
fn the_lowpass_keeps_an_idling_engine_from_turning_the_estimate_round() {
    for (i, psi) in [-100.0, 30.0, 160.0].into_iter().enumerate() {
        let mut drive = accelerating_curves_for(psi, 10 + i as u64, 2400);
        drive.extend(idling(psi, 20 + i as u64, 1800));
        let with = |lowpass_s| run(ClassicalConfig { lowpass_s, ..ClassicalConfig::default() }, &drive);
        let filtered = with(0.5).unwrap_or_else(|| panic!("ψ = {psi}°: no estimate with the low-pass"));
        assert!(angle_diff_deg(filtered, psi).abs() < 5.0, "ψ = {psi}°: {filtered:.1}° after the idle with the low-pass");
        let raw = with(0.0);
        assert!(raw.is_none_or(|r| angle_diff_deg(r, psi).abs() > 30.0), "ψ = {psi}°: {raw:?} without the low-pass: the idle does not exercise it");
    }
}

/// Levelled 20 Hz samples of an idle whose shake survives the low-pass, the
/// sensor turned by `psi_deg`: a slow 0.6 Hz rocking with a lateral force of
/// 0.03 m/s² and a yaw rate of 0.003 rad/s in anti-phase (what −10 m/s would
/// give: the data of the opposite mounting), plus white noise. After the
/// 0.5 s average its yaw rate varies by about 0.002 rad/s, below the
/// default `kinematic_min_yaw_std_rad_s` (0.003); the NEU test drive's first
/// 12 s, standing, show 0.0032 rad/s and made the kinematic fit read a
/// speed of 9–10 m/s.
fn slow_idling(psi_deg: f64, seed: u64, samples: usize) -> Vec<[f32; 6]> {
    shaking(psi_deg, seed, samples, Shake { hz: 0.6, phase: 0.0, lat: 0.03, yaw: 0.003, lat_noise: 0.02, yaw_noise: 0.001 })
}

#[test]
fn a_yaw_rate_below_the_noise_floor_gives_the_kinematic_fit_no_speed() {
    for (i, psi) in [-100.0, 30.0, 160.0].into_iter().enumerate() {
        let idle = slow_idling(psi, 30 + i as u64, 600);
        let with = |floor| run(ClassicalConfig { kinematic_min_yaw_std_rad_s: floor, ..ClassicalConfig::default() }, &idle);
        assert_eq!(with(ClassicalConfig::default().kinematic_min_yaw_std_rad_s), None, "ψ = {psi}°: the idle gave an estimate");
        let off = with(0.0).unwrap_or_else(|| panic!("ψ = {psi}°: no estimate without the floor: the idle does not exercise it"));
        assert!(angle_diff_deg(off, psi).abs() > 90.0, "ψ = {psi}°: {off:.1}° without the floor: the idle should read as the opposite mounting");
        // Driving after the idle, the estimate comes.
        let mut drive = idle.clone();
        drive.extend(accelerating_curves_for(psi, 40 + i as u64, 1200));
        let est = run(ClassicalConfig::default(), &drive).unwrap_or_else(|| panic!("ψ = {psi}°: no estimate after the drive"));
        assert!(angle_diff_deg(est, psi).abs() < 5.0, "ψ = {psi}°: {est:.1}° after the idle and the drive");
    }
}

/// White sensor noise on every channel (20 Hz, levelled), nothing else.
fn noise_only(seed: u64, samples: usize) -> Vec<[f32; 6]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut n = |s: f64| (s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt()) as f32;
    (0..samples).map(|_| [n(0.05), n(0.05), n(0.3), n(0.005), n(0.005), n(0.002)]).collect()
}

#[test]
fn sensor_noise_alone_gives_no_estimate() {
    // The low-pass correlates the noise, so a weak turn statistic from noise
    // alone could pass its σ test; the turning gates (`min_turning_s`, and
    // `turns_alone_min_turning_s` without a kinematic estimate) keep it out.
    // Without them some of these runs give an estimate.
    let gated = (0..40).filter(|&seed| run(ClassicalConfig::default(), &noise_only(seed, 2400)).is_some()).count();
    assert_eq!(gated, 0, "{gated} of 40 noise-only drives gave an estimate");
    let ungated = (0..40).filter(|&seed| run(ClassicalConfig { min_turning_s: 0.0, turns_alone_min_turning_s: 0.0, ..ClassicalConfig::default() }, &noise_only(seed, 2400)).is_some()).count();
    assert!(ungated > 0, "without the turning gate no noise-only drive gave an estimate: the test does not exercise the gate");
}

/// A straight drive, speeding up and braking, with the biases of a real
/// sensor: the levelled lateral force is off by `lat_bias` m/s² (a residual
/// tilt) and the yaw rate by `yaw_bias` rad/s, plus white noise.
fn straight_with_biases(psi_deg: f64, lat_bias: f64, yaw_bias: f64, seed: u64) -> Vec<[f32; 6]> {
    let (sp, cp) = psi_deg.to_radians().sin_cos();
    let (fwd, left) = ([cp, sp], [-sp, cp]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise = |s: f64| s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt();
    (0..2400)
        .map(|i| {
            let accel = 0.6 * (2.0 * std::f64::consts::PI * i as f64 * 0.05 / 15.0).sin();
            let ax = accel * fwd[0] + lat_bias * left[0] + noise(0.05);
            let ay = accel * fwd[1] + lat_bias * left[1] + noise(0.05);
            [ax as f32, ay as f32, noise(0.2) as f32, noise(0.004) as f32, noise(0.004) as f32, (yaw_bias + noise(0.002)) as f32]
        })
        .collect()
}

#[test]
fn the_bias_term_keeps_sensor_biases_from_fitting_as_a_speed() {
    // a_lat = c and ω_z = ω₀ fit a_lat = s·ω_z with s = c/ω₀ (here 0.15/0.004
    // ≈ 37 m/s) and a confident sign; with each segment's own lateral bias the
    // constant is absorbed and there is no sign to give.
    // The levelling-error term (`kinematic_tilt_ridge_s`) absorbs a constant
    // lateral force too; it is off here so that the bias term alone is tested.
    let kin = |bias| ClassicalConfig { method: ClassicalMethod::Kinematic, kinematic_bias: bias, kinematic_tilt_ridge_s: 0.0, ..ClassicalConfig::default() };
    let mut without = 0;
    for (i, psi) in [-120.0, 0.0, 75.0].into_iter().enumerate() {
        for (lat_bias, yaw_bias) in [(0.15, 0.004), (-0.15, 0.004)] {
            let drive = straight_with_biases(psi, lat_bias, yaw_bias, 30 + i as u64);
            assert_eq!(run(kin(true), &drive), None, "ψ = {psi}°, biases {lat_bias} m/s², {yaw_bias} rad/s: a sign from biases alone");
            without += run(kin(false), &drive).is_some() as usize;
        }
    }
    assert!(without >= 4, "without the bias term only {without} of 6 drives gave a sign: the test does not exercise it");
}

/// The first seconds of a drive out of a car park: one long right-hand
/// turn at a steady yaw rate of −0.22 rad/s while braking at 0.15 m/s²
/// (speed 3 → 1.2 m/s), after a levelling that started in the turn and so
/// took its mean lateral force for tilt (it is subtracted), plus white noise.
/// As on the NEU drive MakiseYuki (a training drive).
fn braking_in_one_turn(psi_deg: f64, seed: u64, samples: usize) -> Vec<[f32; 6]> {
    let (sp, cp) = psi_deg.to_radians().sin_cos();
    let (fwd, left) = ([cp, sp], [-sp, cp]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise = |s: f64| s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt();
    let (w, a) = (-0.22, -0.15);
    let speed = |t: f64| 3.0 + a * t;
    let mean_lat = (0..samples).map(|i| speed(i as f64 * 0.05) * w).sum::<f64>() / samples as f64;
    (0..samples)
        .map(|i| {
            let lat = speed(i as f64 * 0.05) * w - mean_lat;
            [(a * fwd[0] + lat * left[0] + noise(0.1)) as f32, (a * fwd[1] + lat * left[1] + noise(0.1)) as f32, noise(0.2) as f32, noise(0.005) as f32, noise(0.005) as f32, (w + noise(0.003)) as f32]
        })
        .collect()
}

#[test]
fn braking_through_a_first_one_sided_turn_gives_no_estimate_from_the_turns_alone() {
    // The forward force times the yaw rate lies along the forward axis, so
    // the turn statistic points forward and reads it as left: 90° off. The
    // kinematic fit has no speed information at a constant yaw rate, so it
    // gives none; `both` must wait (`turns_alone_min_turning_s`) rather than
    // publish the turn statistic's answer.
    for (i, psi) in [-135.0, -20.0, 70.0, 175.0].into_iter().enumerate() {
        let drive = braking_in_one_turn(psi, 40 + i as u64, 240);
        let both = |turns_alone_min_turning_s| run(ClassicalConfig { turns_alone_min_turning_s, ..ClassicalConfig::default() }, &drive);
        let waited = both(ClassicalConfig::default().turns_alone_min_turning_s);
        assert!(waited.is_none_or(|e| angle_diff_deg(e, psi).abs() < 10.0), "ψ = {psi}°: {waited:?} after 12 s braking in one turn");
        let alone = both(0.0);
        assert!(alone.is_some_and(|e| angle_diff_deg(e, psi).abs() > 45.0), "ψ = {psi}°: the turn statistics alone gave {alone:?}: the drive does not exercise their bias");
    }
}

/// A leveller that started while the car accelerated or turned leaves a
/// horizontal force g·tilt in the levelled samples that is constant in the
/// ground's frame: in the box's it turns by −yaw as the car turns. Added to
/// the first 10 s of the accelerating curves above (1.2 m/s², about 7° of
/// tilt, what a start in a bend leaves), it pulls the plain fit 4–10° off.
/// With the levelling error fitted per segment
/// (`kinematic_tilt_ridge_s`) and a weak ridge it is eliminated; the
/// shipped ridge (0.15 s, chosen on the real drives with stop 22's turn axis
/// in the levelling; at stop 21, without it, 0.5 s, where a weaker one let a
/// car pulling away from a stop fit as a tilt) keeps only part of the gain
/// here, and must not be worse than no term at all.
#[test]
fn the_kinematic_fit_eliminates_a_levelling_error_fixed_in_the_ground_frame() {
    let with_leak = |psi: f64, seed: u64, dir_deg: f64| {
        let mut drive = accelerating_curves_for(psi, seed, 200);
        let mut yaw = dir_deg.to_radians();
        for s in &mut drive {
            yaw += s[5] as f64 * 0.05;
            // The force, fixed in the ground's frame, as seen in the box's.
            let (sy, cy) = yaw.sin_cos();
            s[0] += (1.2 * cy) as f32;
            s[1] -= (1.2 * sy) as f32;
        }
        drive
    };
    let kin = |ridge_s| ClassicalConfig { method: ClassicalMethod::Kinematic, kinematic_tilt_ridge_s: ridge_s, ..ClassicalConfig::default() };
    let shipped = ClassicalConfig::default().kinematic_tilt_ridge_s;
    assert_eq!(shipped, 0.15);
    let (mut worst_weak, mut worst_off) = (0f64, 0f64);
    for (i, (psi, dir)) in [(-150.0, 0.0), (-60.0, 90.0), (0.0, 200.0), (45.0, 300.0), (120.0, 45.0), (180.0, 135.0)].into_iter().enumerate() {
        let drive = with_leak(psi, i as u64, dir);
        let err = |ridge_s| run(kin(ridge_s), &drive).map_or(180.0, |e| angle_diff_deg(e, psi).abs());
        let (weak, on, off) = (err(1e-5), err(shipped), err(0.0));
        eprintln!("ψ = {psi}°, force towards {dir}°: error {weak:.2}° with a weak ridge, {on:.2}° with the shipped one, {off:.2}° without the term");
        assert!(on <= off + 0.05, "ψ = {psi}°: the shipped ridge {on:.2}° against {off:.2}° without the term");
        worst_weak = worst_weak.max(weak);
        worst_off = worst_off.max(off);
    }
    assert!(worst_weak < 3.0, "with the levelling error fitted, worst error {worst_weak:.2}°");
    assert!(worst_off > 6.0, "without it the worst error is only {worst_off:.2}°: the test does not exercise the term");
}
