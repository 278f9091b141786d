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
    let (sp, cp) = psi_deg.to_radians().sin_cos();
    let (fwd, left) = ([cp, sp], [-sp, cp]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise = |s: f64| s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt();
    let w = 2.0 * std::f64::consts::PI / 12.0;
    (0..1200)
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
