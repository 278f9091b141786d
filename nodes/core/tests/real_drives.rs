//! Integration tests of the whole stage chain on the bundled real KITTI drives
//! (`recordings/*.mcap`, 100 Hz, known mounting yaw 0, x forward, y left, z up).
//!
//! Every expectation is derived from physics and from the yaw convention of
//! `../shared/data/README.md`, never copied from an earlier output:
//!
//! - A sensor mounted differently is simulated by applying one rotation `R` to
//!   every accelerometer and gyroscope vector (`v_new = R · v_old`; the new
//!   sensor axes are the columns of `Rᵀ` in old coordinates).
//! - The levelled frame is z' = up, x' = horizontal projection of the sensor x
//!   axis, y' = z' × x'. Under `R` the physical up is unchanged, and x' turns
//!   about up to the azimuth α of the new sensor x axis (`Rᵀ e_x`) measured in
//!   the old levelled frame, so every horizontal azimuth (the mounting ψ
//!   among them) changes by −α. For a rotation about the sensor x axis α = 0
//!   exactly.
//! - A sensor that physically turns by φ(t) about its own x axis reads
//!   `a_new = Rx(−φ) a_old` and `ω_new = Rx(−φ) ω_old + φ̇ e_x`.

use std::path::PathBuf;

use nalgebra::{Rotation3, Unit, Vector3};

use mountnet_core::convention::rotate_samples;
use mountnet_core::mcap_io::read_drive_mcap;
use mountnet_core::message::{ImuSample, LevelSample, YawEstimate};
use mountnet_core::pipeline::{Pipeline, PipelineConfig};
use mountnet_core::preprocess::{PreprocessStats, Preprocessor};

const CLEAN: &str = "kitti_2011_10_03_drive_0047.mcap";
const GLITCHY: &str = "kitti_2011_09_26_drive_0029.mcap";

/// Settling time of the leveller at the start of a drive before levelled outputs are compared, seconds.
const SETTLE_S: f64 = 10.0;

// ---------------------------------------------------------------- helpers --

fn load(name: &str) -> Vec<ImuSample> {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../recordings/")).join(name);
    let d = read_drive_mcap(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    assert!(d.samples.len() > 1000, "{name}: only {} samples", d.samples.len());
    d.samples
}

fn vec3(v: [f32; 3]) -> Vector3<f64> {
    Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

fn arr3(v: Vector3<f64>) -> [f32; 3] {
    [v.x as f32, v.y as f32, v.z as f32]
}

/// Mount the sensor differently: `v_new = r · v_old` for every acc and gyro vector.
fn rotate_frame(samples: &[ImuSample], r: &Rotation3<f64>) -> Vec<ImuSample> {
    samples
        .iter()
        .map(|s| ImuSample { acc: arr3(r * vec3(s.acc)), gyro: arr3(r * vec3(s.gyro)), ..*s })
        .collect()
}

fn rot(axis: Vector3<f64>, deg: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Unit::new_normalize(axis), deg.to_radians())
}

fn wrap_deg(a: f64) -> f64 {
    let x = a.rem_euclid(360.0);
    if x > 180.0 { x - 360.0 } else { x }
}

/// Signed smallest difference a − b in degrees.
fn diff_deg(a: f64, b: f64) -> f64 {
    wrap_deg(a - b)
}

fn run(samples: &[ImuSample]) -> (Vec<YawEstimate>, PreprocessStats) {
    let mut p = Pipeline::new(&PipelineConfig::default()).expect("default pipeline");
    let est = p.run(samples);
    (est, *p.stats())
}

/// The last finite smoothed yaw of a run, degrees.
fn final_yaw_deg(est: &[YawEstimate]) -> Option<f64> {
    est.iter().rev().find(|e| e.yaw_rad.is_finite()).map(|e| (e.yaw_rad as f64).to_degrees())
}

fn final_yaw(samples: &[ImuSample], what: &str) -> f64 {
    final_yaw_deg(&run(samples).0).unwrap_or_else(|| panic!("{what}: no estimate"))
}

fn level(samples: &[ImuSample]) -> Vec<LevelSample> {
    let mut p = Preprocessor::new(PipelineConfig::default().preprocess);
    let mut out = Vec::new();
    for s in samples {
        p.push(s, &mut out);
    }
    out
}

/// Mean specific force of the drive (the convention's up, unnormalised).
fn mean_acc(samples: &[ImuSample]) -> Vector3<f64> {
    let finite: Vec<_> = samples.iter().map(|s| vec3(s.acc)).filter(|v| v.iter().all(|x| x.is_finite())).collect();
    finite.iter().sum::<Vector3<f64>>() / finite.len() as f64
}

/// The convention's levelled axes, written from its text (not the library's code).
fn level_frame(up: &Vector3<f64>) -> [Vector3<f64>; 3] {
    let z = up.normalize();
    let x = (Vector3::x() - z * z.x).normalize();
    [x, z.cross(&x), z]
}

/// Azimuth of `v` (sensor coordinates) in the levelled frame of `up`, degrees, CCW about up.
fn azimuth_deg(v: &Vector3<f64>, up: &Vector3<f64>) -> f64 {
    let [x, y, _] = level_frame(up);
    v.dot(&y).atan2(v.dot(&x)).to_degrees()
}

/// The unit up vector in sensor coordinates for level.rs's roll and pitch
/// (roll = atan2(u_y, u_z), pitch = atan2(−u_x, √(u_y² + u_z²))).
fn up_from_roll_pitch(roll: f64, pitch: f64) -> Vector3<f64> {
    Vector3::new(-pitch.sin(), pitch.cos() * roll.sin(), pitch.cos() * roll.cos())
}

fn roll_pitch_of(u: &Vector3<f64>) -> (f64, f64) {
    (u.y.atan2(u.z), (-u.x).atan2((u.y * u.y + u.z * u.z).sqrt()))
}

fn t_s(l: &LevelSample, t0: u64) -> f64 {
    (l.t_ns - t0) as f64 * 1e-9
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    assert!(n > 0, "mean of nothing");
    s / n as f64
}

/// Worst mismatch between the levelled output of a re-mounted drive and the
/// expectation from the as-is drive: the horizontal parts turned by −α(t),
/// α(t) = azimuth of the new sensor x axis in the as-is levelled frame at t;
/// vertical parts and roll/pitch (from R·up) unchanged.
struct LevelMismatch {
    acc: f64,
    gyro: f64,
    roll_deg: f64,
    pitch_deg: f64,
    alpha_min_deg: f64,
    alpha_max_deg: f64,
}

fn level_mismatch(base: &[LevelSample], moved: &[LevelSample], r: &Rotation3<f64>, settle_s: f64) -> LevelMismatch {
    assert_eq!(base.len(), moved.len(), "same number of output ticks");
    let t0 = base[0].t_ns;
    let new_x_old = r.inverse() * Vector3::x();
    let mut m = LevelMismatch { acc: 0.0, gyro: 0.0, roll_deg: 0.0, pitch_deg: 0.0, alpha_min_deg: f64::MAX, alpha_max_deg: f64::MIN };
    for (b, n) in base.iter().zip(moved) {
        assert_eq!(b.t_ns, n.t_ns);
        if t_s(b, t0) < settle_s {
            continue;
        }
        let up_old = up_from_roll_pitch(b.roll as f64, b.pitch as f64);
        let alpha = azimuth_deg(&new_x_old, &up_old);
        m.alpha_min_deg = m.alpha_min_deg.min(alpha);
        m.alpha_max_deg = m.alpha_max_deg.max(alpha);
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), -alpha.to_radians());
        let ea = turn * vec3(b.acc);
        let eg = turn * vec3(b.gyro);
        m.acc = m.acc.max((ea - vec3(n.acc)).amax());
        m.gyro = m.gyro.max((eg - vec3(n.gyro)).amax());
        let (er, ep) = roll_pitch_of(&(r * up_old));
        m.roll_deg = m.roll_deg.max(diff_deg((n.roll as f64).to_degrees(), er.to_degrees()).abs());
        m.pitch_deg = m.pitch_deg.max(diff_deg((n.pitch as f64).to_degrees(), ep.to_degrees()).abs());
    }
    m
}

fn vertical_mean_after(l: &[LevelSample], from_s: f64, to_s: f64) -> f64 {
    let t0 = l[0].t_ns;
    mean(l.iter().filter(|x| (from_s..to_s).contains(&t_s(x, t0))).map(|x| x.acc[2] as f64))
}

/// What the preprocessor's input guard should count, from its documented rules:
/// a non-finite sample is dropped; otherwise a sample is dropped when
/// t_ns <= the last accepted t_ns; a gap is dt > max_gap_s between accepted samples.
#[derive(Debug, Default, PartialEq)]
struct GuardCount {
    nonfinite: u64,
    time: u64,
    gaps: u64,
    accepted: u64,
}

fn count_guard(samples: &[ImuSample], max_gap_s: f64) -> GuardCount {
    let mut c = GuardCount::default();
    let mut last: Option<u64> = None;
    for s in samples {
        if !s.acc.iter().chain(&s.gyro).all(|v| v.is_finite()) {
            c.nonfinite += 1;
            continue;
        }
        if let Some(l) = last {
            if s.t_ns <= l {
                c.time += 1;
                continue;
            }
            if (s.t_ns - l) as f64 * 1e-9 > max_gap_s {
                c.gaps += 1;
            }
        }
        last = Some(s.t_ns);
        c.accepted += 1;
    }
    c
}

// ------------------------------------------------------------ 1. levelling --

/// The as-is drive: the levelled vertical channel (gravity removed) averages
/// to zero, and the estimate exists and is near the known mounting 0.
#[test]
fn as_is_vertical_channel_has_zero_mean_and_estimate_exists() {
    let s = load(CLEAN);
    let l = level(&s);
    let end = t_s(l.last().unwrap(), l[0].t_ns);
    let m = vertical_mean_after(&l, SETTLE_S, end + 1.0);
    let yaw = final_yaw(&s, "as is");
    eprintln!("as is: vertical mean after {SETTLE_S} s = {m:+.4} m/s², final yaw = {yaw:+.3}°");
    assert!(m.abs() < 0.05, "vertical mean {m}");
    // Known mounting 0; a loose bound only, this is not an accuracy benchmark.
    assert!(yaw.abs() < 5.0, "final yaw {yaw}° far from the known 0");
}

/// Mountings whose sensor x axis keeps its horizontal projection: the levelled
/// frame is physically the same, so levelled samples and the yaw must match.
///
/// For a rotation about the sensor x axis (z down, roll) this is exact. For a
/// pitch about y it holds only as far as the car's up is the sensor's z: the
/// new x axis (cos θ, 0, sin θ) projects onto the horizontal at azimuth
/// α ≈ roll_of_up · tan θ (KITTI's unit sits at about −1° roll, so α ≈ 0.4° for
/// θ = 20°), so the expected yaw change is computed from the convention, not
/// assumed to be 0, and the plain comparison only has to be close.
#[test]
fn remounts_that_keep_x_give_the_same_levelled_frame_and_yaw() {
    let s = load(CLEAN);
    let base_l = level(&s);
    let base_yaw = final_yaw(&s, "z up");
    let up_old = mean_acc(&s);
    let cases: [(&str, Rotation3<f64>); 4] = [
        ("z down (180° about x)", rot(Vector3::x(), 180.0)),
        ("roll 20° (about x)", rot(Vector3::x(), 20.0)),
        ("roll -35° (about x)", rot(Vector3::x(), -35.0)),
        ("pitch 20° (about y)", rot(Vector3::y(), 20.0)),
    ];
    for (name, r) in cases {
        let moved = rotate_frame(&s, &r);
        let l = level(&moved);
        // From the first sample: the leveller initialises on the first reading and
        // is rotation-equivariant, so no settling is needed for the α-corrected match.
        let m = level_mismatch(&base_l, &l, &r, 0.0);
        // The plain comparison (no α correction) after settling: "the same frame".
        let t0 = base_l[0].t_ns;
        let plain = |f: fn(&LevelSample) -> [f32; 3]| {
            base_l
                .iter()
                .zip(&l)
                .filter(|(b, _)| t_s(b, t0) >= SETTLE_S)
                .map(|(b, n)| (vec3(f(b)) - vec3(f(n))).amax())
                .fold(0.0, f64::max)
        };
        let (plain_acc, plain_gyro) = (plain(|x| x.acc), plain(|x| x.gyro));
        let vert = vertical_mean_after(&l, SETTLE_S, 1e9);
        let delta = azimuth_deg(&(r * Vector3::x()), &(r * up_old));
        let yaw = final_yaw(&moved, name);
        let moved_by = diff_deg(yaw, base_yaw);
        eprintln!(
            "{name}: α(t) ∈ [{:+.3}, {:+.3}]°; α-corrected max |Δacc| {:.1e} m/s², |Δgyro| {:.1e} rad/s, roll/pitch err \
             {:.4}/{:.4}°; plain max |Δacc| {plain_acc:.4} m/s², |Δgyro| {plain_gyro:.5} rad/s; vertical mean {vert:+.4}; \
             yaw {yaw:+.3}° vs {base_yaw:+.3}°: moved {moved_by:+.3}° (convention: {delta:+.3}°)",
            m.alpha_min_deg, m.alpha_max_deg, m.acc, m.gyro, m.roll_deg, m.pitch_deg
        );
        assert!(m.acc < 0.01, "{name}: levelled acc differs by {}", m.acc);
        assert!(m.gyro < 1e-3, "{name}: levelled gyro differs by {}", m.gyro);
        assert!(m.roll_deg < 0.1 && m.pitch_deg < 0.1, "{name}: roll/pitch off by {}/{}", m.roll_deg, m.pitch_deg);
        // |α| ≲ 1.5° times |a_h| ≲ 4 m/s² ≈ 0.1 m/s²; |ω_h| is far smaller.
        assert!(plain_acc < 0.1, "{name}: levelled acc differs by {plain_acc} m/s²");
        assert!(plain_gyro < 0.01, "{name}: levelled gyro differs by {plain_gyro} rad/s");
        assert!(vert.abs() < 0.05, "{name}: vertical mean {vert}");
        assert!(moved_by.abs() < 0.5, "{name}: yaw {yaw}° vs {base_yaw}°");
        assert!(diff_deg(moved_by, delta).abs() < 0.3, "{name}: moved {moved_by}°, convention says {delta}°");
    }
}

/// Reported roll and pitch against the applied tilt, with signs derived from
/// level.rs: roll = atan2(u_y, u_z), pitch = atan2(−u_x, ·). Applying
/// `Rx(θ)` to the readings rotates up from ≈ z to (0, −sin θ, cos θ): roll = −θ.
/// Applying `Ry(θ)`: up ≈ (sin θ, 0, cos θ): pitch = −θ. (Applying `Ry(+θ)`
/// to the readings means the sensor nose turned *up* by θ; level.rs's pitch,
/// a right-hand angle about y = left, is then −θ: nose-up is negative pitch.)
#[test]
fn reported_roll_and_pitch_follow_the_applied_tilt() {
    let s = load(CLEAN);
    let base = level(&s);
    let t0 = base[0].t_ns;
    let settled = |l: &[LevelSample]| -> (f64, f64) {
        let pick = l.iter().filter(|x| t_s(x, t0) >= SETTLE_S);
        // Circular mean for roll (z down sits at ±180°).
        let (sn, cs) = pick.clone().fold((0.0, 0.0), |(a, b), x| (a + (x.roll as f64).sin(), b + (x.roll as f64).cos()));
        (sn.atan2(cs).to_degrees(), mean(pick.map(|x| (x.pitch as f64).to_degrees())))
    };
    let (r0, p0) = settled(&base);
    eprintln!("as is: mean roll {r0:+.3}°, pitch {p0:+.3}°");
    assert!(r0.abs() < 3.0 && p0.abs() < 3.0, "KITTI's unit is mounted level");
    for (name, r, want_roll, want_pitch) in [
        ("z down", rot(Vector3::x(), 180.0), 180.0, 0.0),
        ("Rx(+20°)", rot(Vector3::x(), 20.0), -20.0, 0.0),
        ("Rx(-20°)", rot(Vector3::x(), -20.0), 20.0, 0.0),
        ("Ry(+20°)", rot(Vector3::y(), 20.0), 0.0, -20.0),
        ("Ry(-20°)", rot(Vector3::y(), -20.0), 0.0, 20.0),
    ] {
        let (roll, pitch) = settled(&level(&rotate_frame(&s, &r)));
        eprintln!("{name}: roll {roll:+.3}° (want ≈{want_roll:+}), pitch {pitch:+.3}° (want ≈{want_pitch:+})");
        // The drive's own small tilt adds to the applied one; 3° covers it.
        assert!(diff_deg(roll, want_roll).abs() < 3.0, "{name}: roll {roll}°, want ≈{want_roll}°");
        assert!(diff_deg(pitch, want_pitch).abs() < 3.0, "{name}: pitch {pitch}°, want ≈{want_pitch}°");
        // Tighter: for a rotation about x, roll shifts by exactly −θ and pitch stays.
        if name.starts_with("Rx") || name == "z down" {
            assert!(diff_deg(roll, r0 + want_roll).abs() < 0.1, "{name}: roll {roll}° vs {r0}° {want_roll:+}°");
            assert!((pitch - p0).abs() < 0.1, "{name}: pitch {pitch}° vs {p0}°");
        }
    }
}

/// A tilt about a generic axis moves x' in azimuth; the estimate must move by
/// the azimuth of the forward axis `R·e_x` in the new levelled frame
/// (its azimuth in the old one is 0 by construction of x').
#[test]
fn generic_tilt_moves_the_estimate_by_the_convention_azimuth() {
    let s = load(CLEAN);
    let base_yaw = final_yaw(&s, "as is");
    let base_l = level(&s);
    let up_old = mean_acc(&s);
    let cases: [(&str, Rotation3<f64>); 3] = [
        ("roll 20° then pitch 10°", rot(Vector3::y(), 10.0) * rot(Vector3::x(), 20.0)),
        ("roll 25°, pitch -15°, then 35° about z", rot(Vector3::z(), 35.0) * rot(Vector3::y(), -15.0) * rot(Vector3::x(), 25.0)),
        ("70° about (0.3, -0.5, 0.8)", rot(Vector3::new(0.3, -0.5, 0.8), 70.0)),
    ];
    for (name, r) in cases {
        let moved = rotate_frame(&s, &r);
        // Expected change: azimuth of the old forward axis e_x, now R·e_x, in the new levelled frame.
        let delta = azimuth_deg(&(r * Vector3::x()), &(r * up_old));
        // The same thing seen from the old frame: −(azimuth of the new sensor x axis).
        let delta2 = -azimuth_deg(&(r.inverse() * Vector3::x()), &up_old);
        assert!(diff_deg(delta, delta2).abs() < 1e-9, "{name}: {delta} vs {delta2}");
        let m = level_mismatch(&base_l, &level(&moved), &r, SETTLE_S);
        let yaw = final_yaw(&moved, name);
        let moved_by = diff_deg(yaw, base_yaw);
        eprintln!(
            "{name}: expected Δψ {delta:+.3}° (α(t) ∈ [{:+.3}, {:+.3}]°), moved {moved_by:+.3}°, error {:+.3}°; \
             levelled max |Δacc| {:.2e}, |Δgyro| {:.2e}",
            m.alpha_min_deg, m.alpha_max_deg, diff_deg(moved_by, delta), m.acc, m.gyro
        );
        assert!(m.acc < 0.01 && m.gyro < 1e-3, "{name}: levelled output not the expected rotation");
        assert!(diff_deg(moved_by, delta).abs() < 1.0, "{name}: moved {moved_by}°, expected {delta}°");
    }
}

// ------------------------------------------------------ 2. sign convention --

#[test]
fn rotating_about_up_moves_the_estimate_by_plus_delta() {
    let s = load(CLEAN);
    let base = final_yaw(&s, "as is");
    for delta in [30.0, -75.0, 150.0] {
        let mut r = s.clone();
        assert!(rotate_samples(&mut r, delta));
        let yaw = final_yaw(&r, "rotated");
        let moved = diff_deg(yaw, base);
        eprintln!("rotate {delta:+}°: {base:+.3}° -> {yaw:+.3}°, moved {moved:+.3}°");
        assert!(diff_deg(moved, delta).abs() < 1.0, "rotating by {delta}° moved the estimate by {moved}°");
    }
}

// --------------------------------------------------- 3. re-mount mid-drive --

/// The sensor turns 15° about its own x axis over 5 s in the middle of the drive.
/// Physically turning by φ(t) about x: a_new = Rx(−φ)·a, ω_new = Rx(−φ)·ω + φ̇·e_x.
fn roll_ramp(samples: &[ImuSample], t_start_s: f64, dur_s: f64, total_deg: f64, gyro_consistent: bool) -> Vec<ImuSample> {
    let t0 = samples[0].t_ns;
    let rate = total_deg.to_radians() / dur_s;
    samples
        .iter()
        .map(|s| {
            let t = (s.t_ns.saturating_sub(t0)) as f64 * 1e-9;
            let u = ((t - t_start_s) / dur_s).clamp(0.0, 1.0);
            let phi = total_deg.to_radians() * u;
            let phi_dot = if u > 0.0 && u < 1.0 { rate } else { 0.0 };
            let r = Rotation3::from_axis_angle(&Vector3::x_axis(), -phi);
            let mut g = r * vec3(s.gyro);
            if gyro_consistent {
                g += Vector3::x() * phi_dot;
            }
            ImuSample { acc: arr3(r * vec3(s.acc)), gyro: arr3(g), ..*s }
        })
        .collect()
}

#[test]
fn slow_roll_remount_is_followed_by_the_leveller() {
    let s = load(CLEAN);
    let base = level(&s);
    let t0 = base[0].t_ns;
    let end = t_s(base.last().unwrap(), t0);
    let (dur, total) = (5.0, 15.0);
    let start = end / 2.0 - dur / 2.0;
    let ramp_end = start + dur;
    let base_yaw = final_yaw(&s, "as is");

    let report = |gyro_consistent: bool| {
        let moved = roll_ramp(&s, start, dur, total, gyro_consistent);
        let l = level(&moved);
        assert_eq!(l.len(), base.len());
        // Roll should be the as-is roll plus φ(t) (a rotation about x leaves pitch alone).
        let mut worst_after = 0.0f64;
        let mut worst_during = 0.0f64;
        for (b, n) in base.iter().zip(&l) {
            let t = t_s(b, t0);
            let phi = total * ((t - start) / dur).clamp(0.0, 1.0);
            let err = diff_deg((n.roll as f64).to_degrees(), (b.roll as f64).to_degrees() + phi).abs();
            if t >= ramp_end + 10.0 {
                worst_after = worst_after.max(err);
            } else if t >= start {
                worst_during = worst_during.max(err);
            }
        }
        let vert = vertical_mean_after(&l, ramp_end + 10.0, ramp_end + 20.0);
        let vert_base = vertical_mean_after(&base, ramp_end + 10.0, ramp_end + 20.0);
        let vert_first = vertical_mean_after(&l, ramp_end, ramp_end + 10.0);
        let yaw = final_yaw(&moved, "ramp");
        eprintln!(
            "roll ramp {total}° over {dur} s at {start:.1} s (gyro {}): roll error ≤ {worst_during:.3}° during/just after, \
             ≤ {worst_after:.3}° from +10 s; vertical mean {vert_first:+.4} in the first 10 s, {vert:+.4} \
             (as is {vert_base:+.4}) in the next 10 s; yaw {yaw:+.3}° vs {base_yaw:+.3}°",
            if gyro_consistent { "consistent" } else { "NOT told" }
        );
        (worst_after, vert, diff_deg(yaw, base_yaw))
    };

    let (roll_err, vert, dyaw) = report(true);
    assert!(roll_err < 2.0, "roll is {roll_err}° off the tilt 10 s after the ramp");
    assert!(vert.abs() < 0.05, "vertical channel mean {vert} m/s² 10–20 s after the ramp");
    // A roll about x keeps x': the mounting yaw is unchanged.
    assert!(dyaw.abs() < 1.0, "yaw moved by {dyaw}° after a pure roll re-mount");

    // Control: the same tilt with the gyro not seeing it (inconsistent data) must
    // be visibly worse, or the checks above would not be able to fail.
    // The leveller's accelerometer correction has a time constant of tens of
    // seconds by design (it must not follow the car's accelerations), so it
    // cannot remove 15° within 10 s on its own.
    let (roll_err_bad, _, _) = report(false);
    assert!(roll_err_bad > 2.0, "the roll check does not discriminate: {roll_err_bad}° without the gyro");
}

// ------------------------------------------------------------- 4. glitches --

#[test]
fn glitchy_drive_counts_match_an_independent_count() {
    let s = load(GLITCHY);
    let cfg = PipelineConfig::default();
    let want = count_guard(&s, cfg.preprocess.max_gap_s);
    let (est, st) = run(&s);
    eprintln!("{GLITCHY}: independent {want:?}; stats {st:?}; final yaw {:?}", final_yaw_deg(&est));
    // recordings/README.md: 4 backwards timestamps and one 1.6 s gap. Each backwards
    // step also drops the samples after it until time passes the last accepted one.
    let backwards = s.windows(2).filter(|w| w[1].t_ns <= w[0].t_ns).count();
    let longest = s.windows(2).map(|w| w[1].t_ns.saturating_sub(w[0].t_ns)).max().unwrap();
    eprintln!("{GLITCHY}: {backwards} backwards steps, longest dt {:.3} s", longest as f64 * 1e-9);
    assert_eq!(backwards, 4);
    assert!((longest as f64 * 1e-9 - 1.6).abs() < 0.05);
    assert!(want.time > 0 && want.gaps == 1);
    assert_eq!(st.max_gap_ns, longest);
    assert_eq!(st.received, s.len() as u64);
    assert_eq!(st.dropped_nonfinite, want.nonfinite);
    assert_eq!(st.dropped_time, want.time);
    assert_eq!(st.gaps, want.gaps);
    assert_eq!(st.accepted, want.accepted);
}

/// Corrupt `n` well-spread samples with NaN/±Inf in different channels.
fn inject_nonfinite(s: &mut [ImuSample], n: usize) -> Vec<usize> {
    let bad = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
    let idx: Vec<usize> = (0..n).map(|k| (k * 7919 + 1234) % (s.len() - 2000) + 1000).collect();
    for (k, &i) in idx.iter().enumerate() {
        let v = bad[k % 3];
        match k % 6 {
            c @ 0..=2 => s[i].acc[c] = v,
            c => s[i].gyro[c - 3] = v,
        }
    }
    idx
}

#[test]
fn injected_nonfinite_samples_are_dropped_and_counted() {
    for (name, n) in [(CLEAN, 25usize), (GLITCHY, 11)] {
        let clean = load(name);
        let mut s = clean.clone();
        let idx = inject_nonfinite(&mut s, n);
        let mut uniq = idx.clone();
        uniq.sort();
        uniq.dedup();
        assert_eq!(uniq.len(), n, "distinct samples");
        let want = count_guard(&s, PipelineConfig::default().preprocess.max_gap_s);
        let base_nonfinite = count_guard(&clean, 0.2).nonfinite;
        let (est, st) = run(&s);
        let yaw = final_yaw_deg(&est);
        let yaw_clean = final_yaw(&clean, name);
        eprintln!("{name}: {n} injected: stats {st:?}; yaw {yaw:?} vs clean {yaw_clean:+.3}°");
        assert_eq!(st.dropped_nonfinite, base_nonfinite + n as u64);
        assert_eq!(st.dropped_nonfinite, want.nonfinite);
        assert_eq!(st.dropped_time, want.time);
        assert_eq!(st.gaps, want.gaps);
        let yaw = yaw.unwrap_or_else(|| panic!("{name}: no estimate with {n} bad samples"));
        assert!(yaw.is_finite());
        assert!(diff_deg(yaw, yaw_clean).abs() < 1.0, "{name}: {yaw}° vs clean {yaw_clean}°");
        assert!(est.iter().all(|e| e.yaw_rad.is_nan() || e.yaw_rad.is_finite()));
    }
}

// ---------------------------------------------------------- 5. input rates --

#[test]
fn decimated_input_gives_nearly_the_same_estimate() {
    let s = load(CLEAN);
    let base = final_yaw(&s, "100 Hz");
    let mut diffs = Vec::new();
    for (factor, tol) in [(2usize, 2.0), (10, 5.0)] {
        let d: Vec<ImuSample> = s.iter().step_by(factor).copied().collect();
        let (est, st) = run(&d);
        let yaw = final_yaw_deg(&est).unwrap_or_else(|| panic!("{} Hz: no estimate", 100 / factor));
        let dd = diff_deg(yaw, base);
        eprintln!("{} Hz: yaw {yaw:+.3}° vs 100 Hz {base:+.3}° (Δ {dd:+.3}°), rate changes {}", 100 / factor, st.rate_changes);
        diffs.push((factor, dd, tol));
    }
    for (factor, dd, tol) in diffs {
        assert!(dd.abs() < tol, "{} Hz: {dd}° from the 100 Hz estimate", 100 / factor);
    }
}

// ------------------------------------------------ re-mount across a gap --

/// The sensor is re-mounted (15° roll) while logging pauses for 6 s. The gyro
/// cannot see a turn made during the pause, so after a gap longer than
/// `LevelConfig::restart_gap_s` (5 s) the leveller restarts its fast start-up
/// gain. Expected from physics: the levelled frame after the gap follows the
/// new tilt, and a roll re-mount leaves the yaw unchanged.
#[test]
fn remount_across_a_gap_is_followed() {
    const REMOUNT_SETTLE_S: f64 = 20.0;
    let s = load(CLEAN);
    let base = level(&s);
    let t0 = s[0].t_ns;
    let mid = s.len() / 2;
    let r = Rotation3::from_axis_angle(&Vector3::x_axis(), -15f64.to_radians()); // sensor rolls by +15°
    let mut g: Vec<ImuSample> = s[..mid].to_vec();
    g.extend(s[mid + 600..].iter().map(|x| ImuSample { acc: arr3(r * vec3(x.acc)), gyro: arr3(r * vec3(x.gyro)), ..*x }));
    let (est, st) = run(&g);
    assert_eq!(st.gaps, 1);
    let l = level(&g);
    let t_gap = (s[mid + 600].t_ns - t0) as f64 * 1e-9;
    let mut worst = 0.0f64;
    for n in l.iter().filter(|x| t_s(x, t0) >= t_gap + REMOUNT_SETTLE_S) {
        let b = base.iter().find(|b| b.t_ns == n.t_ns).unwrap();
        worst = worst.max(diff_deg((n.roll as f64).to_degrees(), (b.roll as f64).to_degrees() + 15.0).abs());
    }
    let vert = vertical_mean_after(&l, t_gap + REMOUNT_SETTLE_S, t_gap + REMOUNT_SETTLE_S + 10.0);
    let yaw = final_yaw_deg(&est).unwrap();
    let base_yaw = final_yaw(&s, "as is");
    eprintln!("re-mount across a gap: roll error ≤ {worst:.2}° from +10 s, vertical mean {vert:+.3}, yaw {yaw:+.2}° vs {base_yaw:+.2}°");
    // Tolerances: after an unseen re-mount only the accelerometer mean can find
    // the new tilt, and the mean horizontal acceleration of the ~35 s of city
    // driving left is ~0.5 m/s² (≈3°). Without the restart the roll stays 12°
    // off and the yaw moves by 30°, so these bounds still tell the two apart.
    assert!(worst < 4.0, "roll {worst}° off the new tilt 20 s after the gap");
    assert!(vert.abs() < 0.05, "vertical mean {vert} 10–20 s after the gap");
    assert!(diff_deg(yaw, base_yaw).abs() < 10.0, "a roll re-mount moved the yaw to {yaw}° from {base_yaw}°");
}

/// KITTI 2011_10_03_drive_0027 (471 s of city driving) from `../shared/data`,
/// or none (with a note) in a checkout without the project's drives beside it.
fn city_drive_0027() -> Option<mountnet_core::drive::Drive> {
    shared_drive("kitti/2011_10_03_drive_0027_extract.csv")
}

/// A drive of `../shared/data` by its path there, or none (with a note) in a
/// checkout without the project's drives beside it.
fn shared_drive(rel: &str) -> Option<mountnet_core::drive::Drive> {
    use mountnet_core::csv_reader::CsvOptions;
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data").join(rel);
    if !path.is_file() {
        // The project's drives live beside the clone (../shared/data), as in
        // `mcap_roundtrip.rs`; a checkout without them cannot run these tests.
        eprintln!("note: {} not found, skipped", path.display());
        return None;
    }
    Some(mountnet_core::mcap_io::read_drive(&path, &CsvOptions::default()).unwrap_or_else(|e| panic!("{e}")))
}

/// KITTI 0027 turned about up by +70° at 230 s (no gap, no tilt change), and
/// a runner that gives, for a pipeline configuration, the final error from
/// the new mounting and how long after the change the estimate got within 8°
/// of it and stayed, degrees and seconds.
fn remount_0027() -> Option<impl Fn(&PipelineConfig) -> (f64, f64)> {
    use mountnet_core::convention::rotate_samples_with_change;
    let s = city_drive_0027()?.samples;
    let t_change = s[0].t_ns + 230_000_000_000;
    let mut g = s.clone();
    assert!(rotate_samples_with_change(&mut g, 0.0, 70.0, t_change));
    // Truth after the change: the as-is estimate (mounting 0 plus its own
    // error) turned by the +70° re-mount, per the convention.
    let truth = final_yaw(&s, "as is") + 70.0;
    Some(move |cfg: &PipelineConfig| {
        let est = Pipeline::new(cfg).expect("pipeline").run(&g);
        let err = diff_deg(final_yaw_deg(&est).expect("an estimate"), truth).abs();
        let off = |e: &YawEstimate| !(e.yaw_rad.is_finite() && diff_deg((e.yaw_rad as f64).to_degrees(), truth).abs() < 8.0);
        let last_off = est.iter().rposition(off).expect("wrong before the change");
        (err, (est[last_off].t_ns.saturating_sub(t_change)) as f64 * 1e-9)
    })
}

/// A box turned about up mid-drive (no gap, no tilt change) on a long real
/// drive of `../shared/data` (KITTI 2011_10_03_drive_0027, 471 s, city
/// driving): the classical estimator declares the re-mount, the smoother
/// restarts, and the estimate ends at the new mounting. With re-mount
/// detection off, 230 s of the old mounting hold it far away.
#[test]
fn remount_about_up_mid_drive_is_detected_and_followed() {
    let Some(follow) = remount_0027() else { return };
    let (err, back_s) = follow(&PipelineConfig::default());
    let mut off = PipelineConfig::default();
    off.classical.change_deg = 180.0;
    let (err_off, back_off_s) = follow(&off);
    eprintln!("re-mount about up at 230 s: final error {err:.2}°, within 8° from {back_s:.1} s after; without detection {err_off:.2}° from {back_off_s:.1} s");
    assert!(err < 8.0, "final error {err:.1}° from the new mounting");
    // Without detection only forgetting (120 s memory) lets the old mounting go.
    assert!(back_s < 60.0, "took {back_s:.1} s to get within 8° of the new mounting");
    assert!(back_off_s > back_s + 30.0, "without re-mount detection it took {back_off_s:.1} s, with it {back_s:.1} s");
}

/// The faster re-mount detectors (off by default; see docs/estimator-notes.md, "Faster
/// re-mount detection"): on the same re-mount, statistics restarted every
/// 5 s alone (the short-term detector off) declare it, and the estimate is
/// back within 8° sooner than with the default detector; with the 5 s
/// short-term detector as well, sooner still or as soon.
#[test]
fn restarted_statistics_detect_the_remount_sooner() {
    let Some(follow) = remount_0027() else { return };
    let (_, back_default) = follow(&PipelineConfig::default());
    let mut restarts = PipelineConfig::default();
    (restarts.classical.change_memory_s, restarts.classical.change_restart_s) = (0.0, 5.0);
    let (err_restarts, back_restarts) = follow(&restarts);
    let mut fast = restarts.clone();
    (fast.classical.change_memory_s, fast.classical.change_steps) = (5.0, 3);
    let (err_fast, back_fast) = follow(&fast);
    eprintln!("back within 8° after the re-mount: default {back_default:.1} s, restarts alone {back_restarts:.1} s, fast preset {back_fast:.1} s");
    assert!(err_restarts < 8.0 && err_fast < 8.0, "final errors {err_restarts:.1}°, {err_fast:.1}°");
    // A set restarted at most 5 s after the change holds only the new
    // mounting; it speaks after 5 s of samples (`kinematic_min_s`) and must
    // disagree for 6 steps (3 s): back within about 13 s, plus 2 s of margin.
    // The default detector's 20 s memory still holds the old mounting then
    // (17.9 s here at stop 15).
    assert!(back_restarts <= 15.0 && back_restarts + 2.0 < back_default, "restarts alone {back_restarts:.1} s, default {back_default:.1} s");
    assert!(back_fast <= back_restarts + 0.5, "fast preset {back_fast:.1} s, restarts alone {back_restarts:.1} s");
}

/// `mountnet eval --reset-at-change`: a change run that resets the alignment
/// at the change (the user's reset command after re-mounting) forgets the old
/// mounting at once. On the same drive and re-mount as above, the smoothed
/// estimate says nothing right after the reset, its first estimate is about
/// the new mounting, and it is back within 8° of the new mounting sooner
/// than re-mount detection gets it there.
#[test]
fn a_reset_at_the_change_forgets_the_old_mounting_at_once() {
    use mountnet_core::eval::{run_drive, summarise_change, time_to_stay_under, Change};
    let Some(drive) = city_drive_0027() else { return };
    let run_with = |cfg: &PipelineConfig, reset: bool| {
        let change = Change { at_s: 230.0, second_deg: 70.0, reset, turn_s: 0.0 };
        run_drive(&drive, "kitti", 0.0, 0.0, Some(change), None, cfg, &mountnet_core::pipeline::make_estimator).unwrap_or_else(|e| panic!("{e}"))
    };
    let run = |reset: bool| run_with(&PipelineConfig::default(), reset);
    let (detected, reset) = (run(false), run(true));
    // After the reset the window holds only samples from the reset on (the
    // old mounting's are forgotten with the alignment), so the first
    // estimate comes once 5 s of them fill a window, and it is about the new
    // mounting: the old one is 70° away.
    let first = reset.steps.iter().find(|s| s.t_s >= 230.0 && s.yaw_deg.is_some()).copied().expect("an estimate after the reset");
    eprintln!("first estimate after the reset: {:.1} s, {:?}° off", first.t_s - 230.0, first.err());
    assert!(first.t_s - 230.0 >= 4.5, "first estimate {:.1} s after the reset: before a window of new samples", first.t_s - 230.0);
    assert!(first.err().is_some_and(|e| e < 20.0), "first estimate after the reset {:?}° off: the old mounting's samples reached it", first.err());
    let after = |r: &mountnet_core::eval::Run| r.steps.iter().filter(|s| s.t_s >= 230.0).copied().collect::<Vec<_>>();
    let (after_detected, after_reset) = (after(&detected), after(&reset));
    // Before the change the two runs are the same.
    let before = |r: &mountnet_core::eval::Run| r.steps.iter().filter(|s| s.t_s < 229.0).map(|s| s.yaw_deg).collect::<Vec<_>>();
    assert_eq!(before(&detected), before(&reset));
    // Right after the reset there is no estimate; detection still shows the old mounting.
    assert_eq!(after_reset[0].yaw_deg, None, "{:?}", after_reset[0]);
    assert!(after_detected[0].err().is_some_and(|e| e > 30.0), "{:?}", after_detected[0]);
    let back = |steps: &[mountnet_core::eval::TraceStep]| time_to_stay_under(steps, 8.0).map(|t| t - 230.0);
    let (b_reset, b_detected) = (back(&after_reset).expect("the reset run converges"), back(&after_detected).expect("detection converges"));
    eprintln!("back under 8° after the change: reset {b_reset:.1} s, detection {b_detected:.1} s");
    assert!(b_reset + 5.0 < b_detected, "reset {b_reset:.1} s, detection {b_detected:.1} s");
    let s = summarise_change(&[&reset]);
    assert_eq!(s.runs, 1);
    assert_eq!(s.within_10s, if b_reset <= 10.0 { 1.0 } else { 0.0 });
}

/// `mountnet eval --change-turn-s`: a box turned by hand in 1 s while it
/// logs, on the same drive and re-mount as above (+70° at 230 s), but now
/// the gyro sees the turn ([`mountnet_core::box_turn`]). The classical
/// estimator turns its statistics with the box, and the smoothed estimate
/// is within 8° of the new mounting as soon as the turn has ended, and
/// stays there. With box-turn detection off (`classical.box_turn_deg = 0`),
/// the statistics' detector takes tens of seconds.
#[test]
fn a_box_turn_the_gyro_sees_is_followed_at_once() {
    use mountnet_core::eval::{run_drive, time_to_stay_under, Change, Run};
    let Some(drive) = city_drive_0027() else { return };
    let change = Change { at_s: 230.0, second_deg: 70.0, reset: false, turn_s: 1.0 };
    let run = |cfg: &PipelineConfig| run_drive(&drive, "kitti", 0.0, 0.0, Some(change), None, cfg, &mountnet_core::pipeline::make_estimator).unwrap_or_else(|e| panic!("{e}"));
    let back = |r: &Run| {
        let after: Vec<_> = r.steps.iter().filter(|s| s.t_s >= 230.0).copied().collect();
        time_to_stay_under(&after, 8.0).map(|t| t - 230.0)
    };
    let seen = run(&PipelineConfig::default());
    let mut off = PipelineConfig::default();
    off.classical.box_turn_deg = 0.0;
    let unseen = run(&off);
    let (b_seen, b_off) = (back(&seen).expect("the box turn is followed"), back(&unseen));
    eprintln!("back under 8° after a 1 s box turn: {b_seen:.1} s; with box-turn detection off {b_off:?} s");
    // The turn takes 1 s and ends 0.5 s later (`box_turn::QUIET_S`); the
    // next step's output (every 0.5 s) is the turned estimate.
    assert!(b_seen <= 2.5, "back under 8° after {b_seen:.1} s");
    assert!(b_off.is_none_or(|b| b > 10.0), "with box-turn detection off back after {b_off:?} s");
    // Before the turn it changes nothing.
    let before = |r: &Run| r.steps.iter().filter(|s| s.t_s < 229.5).map(|s| s.yaw_deg).collect::<Vec<_>>();
    assert_eq!(before(&seen), before(&unseen));
}

/// `classical.gap_restart_s` with `mountnet eval --change-gap-s`: 10 s of the
/// same drive are not logged (225–235 s) and the box is turned by +70° while
/// nothing is logged, so the gyro cannot see it. The fresh statistics started
/// after the gap replace the old ones, and the estimate is back within 8° of
/// the new mounting well before the statistics' detector gets it there with
/// the gap restart off. The same gap without a re-mount changes nothing: the
/// fresh statistics agree, and every output equals the run without them.
#[test]
fn a_remount_hidden_in_a_gap_is_found_by_fresh_statistics() {
    use mountnet_core::eval::{run_drive, time_to_stay_under, Change, Run};
    let Some(drive) = city_drive_0027() else { return };
    let gapped = drive.without(225.0, 10.0);
    assert!(gapped.samples.len() + 900 < drive.samples.len(), "the gap removes 10 s of 100 Hz samples");
    let run = |gap_restart_s: f64, change: Option<Change>| {
        let mut cfg = PipelineConfig::default();
        cfg.classical.gap_restart_s = gap_restart_s;
        run_drive(&gapped, "kitti", 0.0, 0.0, change, None, &cfg, &mountnet_core::pipeline::make_estimator).unwrap_or_else(|e| panic!("{e}"))
    };
    let change = Change { at_s: 235.0, second_deg: 70.0, reset: false, turn_s: 0.0 };
    let back = |r: &Run| {
        let after: Vec<_> = r.steps.iter().filter(|s| s.t_s >= 235.0).copied().collect();
        time_to_stay_under(&after, 8.0).map(|t| t - 235.0)
    };
    let (on, off) = (run(PipelineConfig::default().classical.gap_restart_s, Some(change)), run(0.0, Some(change)));
    let (b_on, b_off) = (back(&on).expect("the gap restart finds the re-mount"), back(&off));
    eprintln!("back under 8° after a re-mount hidden in a 10 s gap: {b_on:.1} s after the data resumed; without the gap restart {b_off:?} s");
    // The first window after the gap needs 5 s of samples and the fit 5 s
    // more (`kinematic_min_s`); the old statistics' 20 s short-term memory
    // takes far longer to let the old mounting go.
    assert!(b_on <= 20.0, "back under 8° after {b_on:.1} s");
    assert!(b_off.is_none_or(|b| b > b_on + 10.0), "without the gap restart back after {b_off:?} s, with it {b_on:.1} s");
    // A gap with no re-mount: the fresh statistics never disagree.
    let yaws = |r: &Run| r.steps.iter().map(|s| s.yaw_deg).collect::<Vec<_>>();
    assert_eq!(yaws(&run(5.0, None)), yaws(&run(0.0, None)));
    // Gaps shorter than the setting (this drive's own, at most 1.9 s) start nothing.
    let whole = |gap_restart_s: f64| {
        let mut cfg = PipelineConfig::default();
        cfg.classical.gap_restart_s = gap_restart_s;
        yaws(&run_drive(&drive, "kitti", 0.0, 0.0, Some(Change { at_s: 230.0, ..change }), None, &cfg, &mountnet_core::pipeline::make_estimator).unwrap_or_else(|e| panic!("{e}")))
    };
    assert_eq!(whole(5.0), whole(0.0));
    // A 30 s gap (the data resumes at 255 s, the box turned in it): once
    // the fresh set has replaced the old statistics it is not switched
    // back. Until stop 23 the short-term statistics, which still held the
    // old mounting's samples, disagreed with the new estimate within
    // seconds and restored the old mounting.
    // (A box mounted at −82.5° and turned to +13.5°, as in one of the
    // eval's train runs that showed it.)
    let gapped30 = drive.without(225.0, 30.0);
    let run30 = run_drive(&gapped30, "kitti", 0.0, -82.5, Some(Change { at_s: 255.0, second_deg: 13.5, ..change }), None, &PipelineConfig::default(), &mountnet_core::pipeline::make_estimator).unwrap_or_else(|e| panic!("{e}"));
    let after: Vec<_> = run30.steps.iter().filter(|s| s.t_s >= 255.0).copied().collect();
    let back30 = time_to_stay_under(&after, 8.0).map(|t| t - 255.0);
    let worst = after.iter().filter(|s| s.t_s >= 265.0).filter_map(|s| s.err()).fold(0.0, f64::max);
    eprintln!("after a 30 s gap: back under 8° after {back30:?} s, worst error from 10 s on {worst:.1}°");
    assert!(back30.is_some_and(|b| b <= 10.0) && worst < 8.0, "after a 30 s gap back under 8° after {back30:?} s, worst from 10 s on {worst:.1}°");
}

/// A constant yaw-rate bias (an uncalibrated MEMS gyro's) added to real
/// drives: over the second half of the drive the estimate stays near the
/// unbiased drive's (mean difference) with the learner, and without it the
/// bias pulls it away. (The first half holds what the estimators learned
/// before the bias was known.) On a drive with stops (NEU 123Rahulkumar456, a validation drive
/// of 432 s from `../shared/data`) the learner finds the bias while the car
/// stands (`motion.yaw_bias_memory_s`); on the recording
/// `kitti_2011_10_03_drive_0047`, which never stops, from the most common
/// yaw rate (`motion.yaw_bias_mode_s`).
#[test]
fn a_yaw_rate_bias_is_learned_while_standing_and_removed() {
    const BIAS: f32 = 0.05;
    let Some(neu) = shared_drive("neu/123Rahulkumar456_2022-10-25_drive.csv") else { return };
    for (name, s) in [("123Rahulkumar456", neu.samples), (CLEAN, load(CLEAN))] {
        let unbiased = run(&s).0;
        let biased: Vec<ImuSample> = s.iter().map(|x| ImuSample { gyro: [x.gyro[0], x.gyro[1], x.gyro[2] + BIAS], ..*x }).collect();
        // The inference stage's yaw-rate learner, and the leveller's
        // still learner (which takes off the bias's horizontal part).
        let run_with = |learn: bool, level_still: bool| {
            let mut cfg = PipelineConfig::default();
            if !learn {
                (cfg.motion.yaw_bias_memory_s, cfg.motion.yaw_bias_mode_s) = (0.0, 0.0);
            }
            if !level_still {
                cfg.preprocess.level.still_bias_memory_s = 0.0;
            }
            let mut p = Pipeline::new(&cfg).expect("pipeline");
            let est = p.run(&biased);
            assert_eq!(est.len(), unbiased.len());
            let d: Vec<f64> = est.iter().zip(&unbiased).skip(est.len() / 2).filter(|(a, b)| a.yaw_rad.is_finite() && b.yaw_rad.is_finite()).map(|(a, b)| diff_deg((a.yaw_rad as f64).to_degrees(), (b.yaw_rad as f64).to_degrees()).abs()).collect();
            (d.iter().sum::<f64>() / d.len().max(1) as f64, p.yaw_rate_bias())
        };
        // The yaw-rate learner alone, as the defaults were before the
        // leveller's still learner, and then the defaults.
        let ((err_off, _), (err_on, bias)) = (run_with(false, false), run_with(true, false));
        let (err_default, bias_default) = run_with(true, true);
        eprintln!(
            "{name}: bias {BIAS} rad/s, mean difference from the unbiased run {err_off:.2}° without the learner, {err_on:.2}° with it (learned {:.4} rad/s from {} still windows), {err_default:.2}° with the defaults (learned {:.4} rad/s)",
            bias.rad_s, bias.still_windows, bias_default.rad_s
        );
        // Stops on the NEU drive, none on the recording.
        assert_eq!(bias.still_windows == 0, name == CLEAN, "{name}: {bias:?}");
        // The levelled frame's vertical is the sensor's ±z for a flat box.
        for b in [bias, bias_default] {
            assert!((b.rad_s.abs() - BIAS as f64).abs() < 0.005, "{name}: learned {b:?}");
        }
        assert!(err_on < 5.0 && err_off > err_on + 5.0, "{name}: {err_on:.1}° from the unbiased run with the learner, {err_off:.1}° without");
        assert!(err_default < 5.0, "{name}: {err_default:.1}° from the unbiased run with the defaults");
    }
}
