//! The classical estimator's vertical-curvature evidence (opt-in with
//! `vertical_correlation_steps > 0`): a car at constant speed on a straight road
//! over crests and dips gives no turn and no acceleration evidence, but its
//! pitch rate and vertical force (a_z = v·q) still say which way is forward.

use mountnet_core::convention::angle_diff_deg;
use mountnet_core::estimator::ClassicalConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "support/run_classical.rs"]
mod run_classical;
use run_classical::run;

/// Levelled 20 Hz samples of a straight drive at 20 m/s over a road
/// z(x) = A sin(2πx/λ), with the sensor turned by `psi_deg`, plus noise.
fn straight_hilly_drive(psi_deg: f64, seconds: f64, seed: u64) -> Vec<[f32; 6]> {
    let (v, amp, lambda) = (20.0, 1.5, 150.0);
    let k = 2.0 * std::f64::consts::PI / lambda;
    let (sp, cp) = psi_deg.to_radians().sin_cos();
    let left = [-sp, cp];
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise = |s: f64| s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt();
    (0..(seconds * 20.0) as usize)
        .map(|i| {
            let x = v * i as f64 * 0.05;
            let curv = -amp * k * k * (k * x).sin(); // z''(x)
            let q_up = v * curv; // nose-up pitch rate
            let a_z = v * v * curv; // = v · q_up
            let w_left = -q_up; // rate about the left axis (FLU)
            [
                noise(0.05) as f32,
                noise(0.05) as f32,
                (a_z + noise(0.3)) as f32,
                (w_left * left[0] + noise(0.005)) as f32,
                (w_left * left[1] + noise(0.005)) as f32,
                noise(0.002) as f32,
            ]
        })
        .collect()
}


#[test]
fn vertical_curvature_finds_forward_on_a_straight_hilly_road() {
    let on = ClassicalConfig { vertical_correlation_steps: 16.0, ..ClassicalConfig::default() };
    let off = ClassicalConfig { vertical_correlation_steps: 0.0, ..on };
    for (i, psi) in [-150.0, -60.0, 0.0, 45.0, 120.0, 180.0].into_iter().enumerate() {
        let drive = straight_hilly_drive(psi, 120.0, i as u64);
        let est = run(on, &drive).unwrap_or_else(|| panic!("no estimate at ψ = {psi}°"));
        assert!(angle_diff_deg(est, psi).abs() < 5.0, "ψ = {psi}°: estimated {est:.1}°");
        // Without it there is nothing to go on: no turns, no acceleration.
        assert_eq!(run(off, &drive), None, "ψ = {psi}°: an estimate without any evidence");
    }
}
