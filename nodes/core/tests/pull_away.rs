//! Pulling away from rest (`ClassicalConfig::pull_away_s`): after a window
//! the motion detector calls still, the car's velocity a few seconds later,
//! integrated from the levelled force in the box's frame, points forward,
//! sign included, without any turn.
//!
//! The drives below have no turn at all, so neither the turn statistic nor
//! the kinematic fit can give the axis a sign: every estimate here comes
//! from the pull-away or from nothing. Each guard is checked both ways: the
//! drive it rejects is wrong without it.

use mountnet_core::convention::angle_diff_deg;
use mountnet_core::estimator::{Classical, ClassicalConfig, Estimator, PullAways};
use mountnet_core::window::{MotionConfig, Window, STEP_LEN, WINDOW_LEN};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Run the classical estimator window by window, with the default motion
/// detector deciding what is moving, as the pipeline does; the last
/// estimate, degrees.
fn run(cfg: ClassicalConfig, samples: &[[f32; 6]]) -> Option<f64> {
    run_tally(cfg, samples).0
}

/// [`run`], and what became of the pull-aways.
fn run_tally(cfg: ClassicalConfig, samples: &[[f32; 6]]) -> (Option<f64>, PullAways) {
    run_with_motion(cfg, MotionConfig::default(), samples)
}

/// [`run_tally`] with these motion thresholds, handed to the estimator as
/// the inference stage hands them.
fn run_with_motion(cfg: ClassicalConfig, motion: MotionConfig, samples: &[[f32; 6]]) -> (Option<f64>, PullAways) {
    let mut est = Classical::new(cfg);
    est.use_motion(&motion);
    let mut w = Window::default();
    let mut last = None;
    for end in (WINDOW_LEN..=samples.len()).step_by(STEP_LEN) {
        w.data.copy_from_slice(&samples[end - WINDOW_LEN..end]);
        w.new_samples = if end == WINDOW_LEN { WINDOW_LEN } else { STEP_LEN };
        last = est.update(&w, motion.moving(&w)).yaw_rad.map(f64::to_degrees);
    }
    (last, est.pull_aways())
}

/// A straight drive in phases of (seconds, forward acceleration m/s²,
/// vertical shake m/s², sway), with the box turned by `psi_deg` and a
/// levelling residual of 0.05 m/s² along the box's y axis. White noise of
/// 0.02 m/s² and 0.002 rad/s on every sample; with `sway` the acceleration
/// sways by ±0.3 m/s² on top (a driver on a straight road), so that the
/// straight-driving axis exists.
fn straight(psi_deg: f64, phases: &[(f64, f64, f64, bool)], seed: u64) -> Vec<[f32; 6]> {
    let (sp, cp) = psi_deg.to_radians().sin_cos();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise = |s: f64| s * (rng.gen::<f64>() - 0.5) * 12f64.sqrt();
    let mut out = Vec::new();
    for &(secs, accel, shake, sway) in phases {
        for i in 0..(secs * 20.0) as usize {
            let sway = if sway { 0.3 * (i as f64 * 0.05 * 0.9).sin() } else { 0.0 };
            let a = accel + sway;
            out.push([(a * cp + noise(0.02)) as f32, (a * sp + 0.05 + noise(0.02)) as f32, noise(shake) as f32, noise(0.002) as f32, noise(0.002) as f32, noise(0.002) as f32]);
        }
    }
    out
}

/// Parked for 20 s with the engine off, then off at 1.5 m/s² for 4 s and
/// along a straight road (road shake 0.2 m/s²) for 40 s.
fn drive_off(psi_deg: f64, seed: u64) -> Vec<[f32; 6]> {
    straight(psi_deg, &[(20.0, 0.0, 0.02, false), (4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true)], seed)
}

#[test]
fn a_car_that_drives_off_from_rest_gets_its_forward_sign_without_a_turn() {
    for (i, psi) in [-150.0, -60.0, 0.0, 45.0, 120.0, 180.0].into_iter().enumerate() {
        let drive = drive_off(psi, i as u64);
        let (est, tally) = run_tally(ClassicalConfig::default(), &drive);
        let est = est.unwrap_or_else(|| panic!("ψ = {psi}°: no estimate"));
        assert!(angle_diff_deg(est, psi).abs() < 5.0, "ψ = {psi}°: estimated {est:.1}°");
        assert_eq!(tally, PullAways { counted: 1, ..PullAways::default() });
        assert_eq!(tally.to_string(), "pull-aways from rest: 1 counted");
        // Without the pull-away nothing gives the straight axis its sign.
        let off = run(ClassicalConfig { pull_away_s: 0.0, ..ClassicalConfig::default() }, &drive);
        assert_eq!(off, None, "ψ = {psi}°: an estimate without the pull-away, so the drive does not exercise it");
    }
}

#[test]
fn backing_out_of_a_parking_space_then_driving_forward_counts_nothing() {
    // Back out at −1 m/s² for 2 s, brake to a stop in 2 s, then drive off
    // forward: the speed falls under half its peak on the way, and the
    // velocity after 3 s, which points backwards, is not counted.
    for (i, psi) in [-60.0, 0.0, 120.0].into_iter().enumerate() {
        let drive = straight(psi, &[(20.0, 0.0, 0.02, false), (2.0, -1.0, 0.2, false), (2.0, 1.0, 0.2, false), (4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true)], i as u64);
        let (est, tally) = run_tally(ClassicalConfig::default(), &drive);
        assert_eq!(est, None, "ψ = {psi}°: the manoeuvre was counted");
        assert_eq!(tally, PullAways { slowed: 1, ..PullAways::default() });
    }
    // The guard is what stops it: the same drive in one go, backing out
    // for 3 s and on, would be counted, backwards (a limit, documented).
    let drive = straight(0.0, &[(20.0, 0.0, 0.02, false), (3.0, -1.0, 0.2, false), (40.0, 0.0, 0.2, true)], 9);
    let est = run(ClassicalConfig::default(), &drive).expect("a long reverse gives an estimate");
    assert!(angle_diff_deg(est, 180.0).abs() < 5.0, "backing out for good reads as the opposite mounting: {est:.1}°");
}

#[test]
fn a_cruise_the_detector_called_still_then_braking_counts_nothing() {
    // At constant speed on a smooth road the box feels no horizontal force
    // and passes the motion detector as still. Braking after it is a
    // velocity change backwards; the box shook as much "at rest" as after
    // (0.2 m/s² both), which a parked car does not.
    for (i, psi) in [-60.0, 0.0, 120.0].into_iter().enumerate() {
        let drive = straight(psi, &[(20.0, 0.0, 0.2, false), (4.0, -1.5, 0.2, false), (40.0, 0.0, 0.2, true)], i as u64);
        let (est, tally) = run_tally(ClassicalConfig::default(), &drive);
        assert_eq!(est, None, "ψ = {psi}°: the braking was counted");
        assert_eq!(tally, PullAways { shook: 1, ..PullAways::default() });
        assert_eq!(
            tally.to_string(),
            "pull-aways from rest: 0 counted, 1 not (0 cut short, 0 under the least speed, 0 slowed on the way, 1 shook at rest as much as after)"
        );
        let unguarded = ClassicalConfig { pull_away_max_shake_ratio: 1e9, ..ClassicalConfig::default() };
        let est = run(unguarded, &drive).expect("without the shake guard the braking is counted");
        assert!(angle_diff_deg(est, psi + 180.0).abs() < 5.0, "ψ = {psi}°: without the guard {est:.1}°, not the opposite mounting");
    }
}

#[test]
fn a_box_turned_while_parked_gets_its_new_mounting_when_the_car_drives_off() {
    // Parked, the box is turned by +90° in 1 s (the gyro sees it), the car
    // stands 10 s more and drives off: the mounting is now ψ − 90°.
    for (i, psi) in [-60.0, 45.0].into_iter().enumerate() {
        let mut drive = straight(psi, &[(20.0, 0.0, 0.02, false)], i as u64);
        drive.extend((0..20).map(|_| [0.0, 0.05, 0.0, 0.0, 0.0, std::f32::consts::FRAC_PI_2]));
        drive.extend(straight(psi - 90.0, &[(10.0, 0.0, 0.02, false), (4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true)], 10 + i as u64));
        let (est, tally) = run_tally(ClassicalConfig::default(), &drive);
        let est = est.unwrap_or_else(|| panic!("ψ = {psi}°: no estimate"));
        assert!(angle_diff_deg(est, psi - 90.0).abs() < 5.0, "ψ = {psi}°: estimated {est:.1}°, the new mounting is {}°", psi - 90.0);
        assert_eq!(tally.counted, 1, "{tally}");
    }
}

#[test]
fn a_slow_box_turn_while_parked_is_followed_at_once() {
    // Driven off at ψ, stopped, and the box turned by hand by +60° over
    // 4 s while the car stands: too slow for a box turn while driving
    // (`box_turn_max_s`, 2 s), but a standing car cannot turn. 5 s later,
    // still parked, the estimate must be the new mounting ψ − 60°.
    for (i, psi) in [-60.0, 45.0].into_iter().enumerate() {
        let mut drive = straight(psi, &[(20.0, 0.0, 0.02, false), (4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true), (4.0, -1.5, 0.2, false), (10.0, 0.0, 0.02, false)], i as u64);
        let rate = 60f32.to_radians() / 4.0;
        drive.extend((0..80).map(|_| [0.0, 0.05, 0.0, 0.0, 0.0, rate]));
        drive.extend(straight(psi - 60.0, &[(5.0, 0.0, 0.02, false)], 20 + i as u64));
        let est = run(ClassicalConfig::default(), &drive).unwrap_or_else(|| panic!("ψ = {psi}°: no estimate"));
        assert!(angle_diff_deg(est, psi - 60.0).abs() < 3.0, "ψ = {psi}°: estimated {est:.1}°, the new mounting is {}°", psi - 60.0);
        // Limited to 2 s as while driving, the turn is missed.
        let est = run(ClassicalConfig { box_turn_max_at_rest_s: 0.0, ..ClassicalConfig::default() }, &drive).unwrap_or_else(|| panic!("ψ = {psi}°: no estimate"));
        assert!(angle_diff_deg(est, psi).abs() < 3.0, "ψ = {psi}°: without the longer limit at rest {est:.1}°, not the old mounting");
    }
}

#[test]
fn a_car_that_turns_out_of_a_parking_space_is_no_box_turn() {
    // The same stop, then the car drives off at full lock: it speeds up at
    // 1 m/s² on the tightest radius a car has (5 m, so ω = v/5) to 2 m/s,
    // and turns on at that speed to 90° in all. Its turn starts while it
    // is hardly moving, and lasts over 2 s; it feels its centripetal force,
    // so it is the car's turn, not the box's.
    for (i, psi) in [-60.0, 45.0].into_iter().enumerate() {
        let mut drive = straight(psi, &[(20.0, 0.0, 0.02, false), (4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true), (4.0, -1.5, 0.2, false), (10.0, 0.0, 0.02, false)], i as u64);
        let (sp, cp) = (psi as f32).to_radians().sin_cos();
        let (fwd, left) = ([cp, sp], [-sp, cp]);
        let (mut v, mut turned) = (0.0f32, 0.0f32);
        while turned < std::f32::consts::FRAC_PI_2 {
            let along = if v < 2.0 { 1.0 } else { 0.0 };
            v += along * 0.05;
            let w = v / 5.0;
            turned += w * 0.05;
            let lat = v * w;
            drive.push([along * fwd[0] + lat * left[0], along * fwd[1] + lat * left[1] + 0.05, 0.0, 0.0, 0.0, w]);
        }
        drive.extend(straight(psi, &[(10.0, 0.0, 0.2, true)], 30 + i as u64));
        let est = run(ClassicalConfig::default(), &drive).unwrap_or_else(|| panic!("ψ = {psi}°: no estimate"));
        assert!(angle_diff_deg(est, psi).abs() < 5.0, "ψ = {psi}°: estimated {est:.1}° after the car's turn");
    }
}

#[test]
fn a_creep_counts_nothing() {
    // Rolling off to 0.5 m/s in 1 s and on at that speed, as in a queue.
    let drive = straight(0.0, &[(20.0, 0.0, 0.02, false), (1.0, 0.5, 0.2, false), (40.0, 0.0, 0.2, false)], 4);
    let (est, tally) = run_tally(ClassicalConfig::default(), &drive);
    assert_eq!(est, None, "a creep was counted");
    assert_eq!(tally, PullAways { creeps: 1, ..PullAways::default() });
    // The least speed is what stops it: without it the creep is counted.
    let (_, tally) = run_tally(ClassicalConfig { pull_away_min_speed_m_s: 0.0, ..ClassicalConfig::default() }, &drive);
    assert_eq!(tally, PullAways { counted: 1, ..PullAways::default() });
}

#[test]
fn a_knock_that_moves_the_levelled_force_while_parked_counts_nothing() {
    // The box is knocked: its levelled force steps by 0.4 m/s² and stays,
    // which looks like motion while the step is in the window. The car
    // stands, so nothing shakes more than before.
    let drive = straight(30.0, &[(20.0, 0.0, 0.02, false), (30.0, 0.4, 0.02, false)], 3);
    let (est, tally) = run_tally(ClassicalConfig::default(), &drive);
    assert_eq!(est, None, "a knock was counted as a pull-away");
    assert_eq!(tally, PullAways { cut_short: 1, ..PullAways::default() }, "the car stood still again before 5.5 s");
}

#[test]
fn the_pull_away_keys_are_range_checked() {
    for (cfg, key) in [
        (ClassicalConfig { pull_away_s: -1.0, ..ClassicalConfig::default() }, "classical.pull_away_s = -1"),
        (ClassicalConfig { pull_away_min_speed_m_s: f64::NAN, ..ClassicalConfig::default() }, "classical.pull_away_min_speed_m_s = NaN"),
        (ClassicalConfig { pull_away_max_shake_ratio: -0.5, ..ClassicalConfig::default() }, "classical.pull_away_max_shake_ratio = -0.5"),
        (ClassicalConfig { pull_away_sigma_deg: 0.0, ..ClassicalConfig::default() }, "classical.pull_away_sigma_deg = 0: must be a number above 0"),
        (ClassicalConfig { box_turn_max_at_rest_s: -1.0, ..ClassicalConfig::default() }, "classical.box_turn_max_at_rest_s = -1"),
        (ClassicalConfig { pull_away_still_start_s: -1.0, ..ClassicalConfig::default() }, "classical.pull_away_still_start_s = -1"),
        (ClassicalConfig { pull_away_still_start_s: 5.0, ..ClassicalConfig::default() }, "classical.pull_away_still_start_s = 5: must be from 0 (off) to 4.5 s (a window less a step)"),
    ] {
        let e = cfg.check().expect_err(key);
        assert!(e.contains(key), "{e}");
    }
}

#[test]
fn a_box_switched_on_just_before_the_car_drives_off_counts_with_a_still_start() {
    // The box starts logging 2.5 s before the car drives off: no window is
    // still, so without `pull_away_still_start_s` nothing is counted; with
    // it the first window's still start stands for the still window.
    let still_start = ClassicalConfig { pull_away_still_start_s: 2.0, ..ClassicalConfig::default() };
    assert_eq!(still_start, ClassicalConfig::default(), "the default is 2 s");
    let without = ClassicalConfig { pull_away_still_start_s: 0.0, ..ClassicalConfig::default() };
    for (i, psi) in [-150.0, 0.0, 75.0].into_iter().enumerate() {
        let drive = straight(psi, &[(2.5, 0.0, 0.02, false), (4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true)], i as u64);
        let (est, tally) = run_tally(without, &drive);
        assert_eq!((est, tally), (None, PullAways::default()), "ψ = {psi}°: counted without a still start");
        let (est, tally) = run_tally(still_start, &drive);
        let est = est.unwrap_or_else(|| panic!("ψ = {psi}°: no estimate with a still start"));
        assert!(angle_diff_deg(est, psi).abs() < 5.0, "ψ = {psi}°: estimated {est:.1}°");
        assert_eq!(tally, PullAways { counted: 1, ..PullAways::default() });
        // Under the still start's least length, nothing.
        let (est, _) = run_tally(ClassicalConfig { pull_away_still_start_s: 3.0, ..ClassicalConfig::default() }, &drive);
        assert_eq!(est, None, "ψ = {psi}°: a 2.5 s still start passed a 3 s least");
    }
    // A box switched on while the car cruises smoothly, which then brakes:
    // the start passes as still, but it shook as much as after it.
    let drive = straight(0.0, &[(2.5, 0.0, 0.2, false), (4.0, -1.5, 0.2, false), (40.0, 0.0, 0.2, true)], 7);
    let (est, tally) = run_tally(still_start, &drive);
    assert_eq!((est, tally), (None, PullAways { shook: 1, ..PullAways::default() }));
    // A box switched on while the car already drives off has no still start.
    let drive = straight(0.0, &[(4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true)], 8);
    assert_eq!(run_tally(still_start, &drive), (None, PullAways::default()));
    // "Still" is by the thresholds the stage hands over: under thresholds
    // stricter than the gyro's noise (0.0005 rad/s against about 0.003),
    // the 2.5 s start is not still, and nothing is counted.
    let drive = straight(75.0, &[(2.5, 0.0, 0.02, false), (4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true)], 2);
    let strict = MotionConfig { gyro_rms_rad_s: 0.0005, ..MotionConfig::default() };
    let run_on = |est: &mut Classical| {
        let mut w = Window::default();
        let mut last = None;
        for end in (WINDOW_LEN..=drive.len()).step_by(STEP_LEN) {
            w.data.copy_from_slice(&drive[end - WINDOW_LEN..end]);
            w.new_samples = if end == WINDOW_LEN { WINDOW_LEN } else { STEP_LEN };
            // The windows' moving flag as the default detector gives it, so
            // that only the still start's test differs.
            last = est.update(&w, MotionConfig::default().moving(&w)).yaw_rad;
        }
        (last, est.pull_aways())
    };
    let mut est = Classical::new(still_start);
    assert_eq!(run_on(&mut est).1.counted, 1, "the default thresholds count it");
    let mut est = Classical::new(still_start);
    est.use_motion(&strict);
    assert_eq!(run_on(&mut est), (None, PullAways::default()), "a still start under thresholds it fails");
    // A reset keeps the stage's thresholds.
    est.reset();
    assert_eq!(run_on(&mut est), (None, PullAways::default()), "after a reset");
    // The still start is told over the detector's moving average
    // (`motion.lowpass_s`): an idling engine shakes the box sideways at 5 Hz
    // before the car drives off, which the raw thresholds take for motion.
    let mut drive = straight(75.0, &[(2.5, 0.0, 0.02, false), (4.0, 1.5, 0.2, false), (40.0, 0.0, 0.2, true)], 3);
    for (i, s) in drive[..50].iter_mut().enumerate() {
        s[1] += (0.6 * (2.0 * std::f64::consts::PI * 5.0 * i as f64 / 20.0 + 0.3).sin()) as f32;
    }
    assert_eq!(run_tally(still_start, &drive), (None, PullAways::default()), "the raw thresholds took the shake for still");
    let (est, tally) = run_with_motion(still_start, MotionConfig { lowpass_s: 0.5, ..MotionConfig::default() }, &drive);
    assert_eq!(tally, PullAways { counted: 1, ..PullAways::default() });
    let est = est.expect("an estimate from the pull-away");
    assert!(angle_diff_deg(est, 75.0).abs() < 5.0, "estimated {est:.1}°");
}
