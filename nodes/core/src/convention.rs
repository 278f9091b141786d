//! The yaw convention of the project (see `../shared/data/README.md`).
//!
//! 1. Level with gravity: z' is the unit vector along the mean specific force
//!    (up), x' is the horizontal projection of the sensor's x axis, y' = z' × x'.
//! 2. The yaw mounting angle ψ is the azimuth, counter-clockwise about z', of
//!    the vehicle's forward axis in that frame: ψ = atan2(f_y', f_x').
//!    ψ = 0 when the sensor's x axis points forward. Reported in (-180°, 180°].
//! 3. Rotating every reading of a drive by δ about the up axis (Rodrigues)
//!    turns a drive of mounting ψ into one of mounting ψ + δ.

use nalgebra::{Rotation3, Unit, Vector3};

use crate::message::ImuSample;

/// Wrap an angle in radians to (-π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let mut x = a % std::f64::consts::TAU;
    if x <= -std::f64::consts::PI {
        x += std::f64::consts::TAU;
    } else if x > std::f64::consts::PI {
        x -= std::f64::consts::TAU;
    }
    x
}

/// Wrap an angle in degrees to (-180, 180].
pub fn wrap_deg(a: f64) -> f64 {
    wrap_pi(a.to_radians()).to_degrees()
}

/// Signed smallest difference `a - b` of two angles in degrees, in (-180, 180].
pub fn angle_diff_deg(a: f64, b: f64) -> f64 {
    wrap_deg(a - b)
}

/// Mean specific force of the finite samples (the convention's "up", not normalised).
pub fn mean_specific_force(samples: &[ImuSample]) -> Option<Vector3<f64>> {
    let mut sum = Vector3::zeros();
    let mut n = 0usize;
    for s in samples {
        if s.acc.iter().chain(s.gyro.iter()).all(|v| v.is_finite()) {
            sum += Vector3::new(s.acc[0] as f64, s.acc[1] as f64, s.acc[2] as f64);
            n += 1;
        }
    }
    (n > 0 && sum.norm() > 0.0).then(|| sum / n as f64)
}

/// The rotation by `delta_deg` counter-clockwise about `up` (Rodrigues).
pub fn rotation_about(up: &Vector3<f64>, delta_deg: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Unit::new_normalize(*up), delta_deg.to_radians())
}

/// Rotate one sample's accelerometer and gyroscope readings by `r`.
pub fn rotate_sample(s: &mut ImuSample, r: &Rotation3<f64>) {
    let a = r * Vector3::new(s.acc[0] as f64, s.acc[1] as f64, s.acc[2] as f64);
    let g = r * Vector3::new(s.gyro[0] as f64, s.gyro[1] as f64, s.gyro[2] as f64);
    s.acc = [a.x as f32, a.y as f32, a.z as f32];
    s.gyro = [g.x as f32, g.y as f32, g.z as f32];
}

/// Apply a synthetic mounting of `delta_deg` to the samples: rotate every
/// reading about the drive's mean specific force. A drive of mounting ψ
/// becomes one of mounting ψ + δ. Returns false when there is no finite sample.
pub fn rotate_samples(samples: &mut [ImuSample], delta_deg: f64) -> bool {
    let Some(up) = mean_specific_force(samples) else { return false };
    let r = rotation_about(&up, delta_deg);
    for s in samples.iter_mut() {
        rotate_sample(s, &r);
    }
    true
}

/// Rotate the samples by `first_deg` before `t_change_ns` and by `second_deg`
/// from then on (a re-mount mid-drive), both about the drive's mean specific
/// force. The change is instant and the gyro does not see it: the hardest
/// case, as if the box had been turned while nothing was logged.
pub fn rotate_samples_with_change(
    samples: &mut [ImuSample],
    first_deg: f64,
    second_deg: f64,
    t_change_ns: u64,
) -> bool {
    rotate_samples_with_turn(samples, first_deg, second_deg, t_change_ns, 0.0)
}

/// [`rotate_samples_with_change`] with the box turned by hand over `turn_s`
/// seconds from `t_change_ns` (0 = instant and unseen): the rotation follows
/// a smooth step from `first_deg` to `second_deg` (the short way round), and
/// the gyro measures the box's turn. Rotating the readings by θ about up is
/// the box turning by −θ, so the gyro reads R(θ)·ω − θ̇·up, with θ̇ the mean
/// rate over the interval since the previous sample (as a gyro that
/// averages between samples reads it): the readings integrate to the whole
/// turn exactly, however few samples it spans.
pub fn rotate_samples_with_turn(samples: &mut [ImuSample], first_deg: f64, second_deg: f64, t_change_ns: u64, turn_s: f64) -> bool {
    let Some(up) = mean_specific_force(samples) else { return false };
    let axis = up.normalize();
    let r1 = rotation_about(&up, first_deg);
    let r2 = rotation_about(&up, second_deg);
    let delta = wrap_deg(second_deg - first_deg);
    let turn_ns = (turn_s.max(0.0) * 1e9) as u64;
    let end_ns = t_change_ns + turn_ns;
    // Smooth step: θ(t) = first + δ·(3u² − 2u³), u = (t − t_change)/T in [0, 1].
    let theta = |t_ns: u64| {
        let u = (t_ns.clamp(t_change_ns, end_ns) - t_change_ns) as f64 / turn_ns.max(1) as f64;
        first_deg + delta * u * u * (3.0 - 2.0 * u)
    };
    let mut prev_ns: Option<u64> = None;
    for s in samples.iter_mut() {
        let t = s.t_ns;
        if t < t_change_ns {
            rotate_sample(s, &r1);
        } else if t >= end_ns {
            rotate_sample(s, &r2);
        } else {
            rotate_sample(s, &rotation_about(&up, theta(t)));
        }
        // The turn's share of the interval since the previous sample.
        if let Some(p) = prev_ns.filter(|&p| turn_ns > 0 && t > p && p < end_ns && t > t_change_ns) {
            let rate = ((theta(t) - theta(p)) / ((t - p) as f64 * 1e-9)).to_radians();
            for (g, a) in s.gyro.iter_mut().zip(axis.iter()) {
                *g -= (rate * a) as f32;
            }
        }
        prev_ns = Some(t);
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_range() {
        assert_eq!(wrap_deg(180.0), 180.0);
        assert!((wrap_deg(-180.0) - 180.0).abs() < 1e-9);
        assert!((wrap_deg(190.0) + 170.0).abs() < 1e-9);
        assert!((wrap_deg(-370.0) + 10.0).abs() < 1e-9);
        assert!((angle_diff_deg(179.0, -179.0) + 2.0).abs() < 1e-9);
    }

    #[test]
    fn a_seen_turn_ends_like_the_instant_change_and_the_gyro_integrates_it() {
        // A sensor standing still, z up, x forward; 1 s turn from 10° to 70°
        // at t = 1 s, 100 Hz.
        // The forward force alternates in sign, so that the mean specific force (the axis) is z.
        let mk = || (0..300).map(|i| ImuSample { t_ns: i * 10_000_000, acc: [if i % 2 == 0 { 0.5 } else { -0.5 }, 0.0, 9.8], ..Default::default() }).collect::<Vec<_>>();
        let (mut seen, mut instant) = (mk(), mk());
        assert!(rotate_samples_with_turn(&mut seen, 10.0, 70.0, 1_000_000_000, 1.0));
        assert!(rotate_samples_with_change(&mut instant, 10.0, 70.0, 1_000_000_000));
        assert_eq!(seen[..100], instant[..100]);
        // The sample at the turn's end reads its last 10 ms; the rest are the same.
        assert_eq!(seen[200].acc, instant[200].acc);
        assert_eq!(seen[201..], instant[201..]);
        // The readings turned by +60° (the box by −60°): the gyro integrates to −60° about up.
        let turned: f64 = seen.iter().map(|s| s.gyro[2] as f64 * 0.01).sum::<f64>().to_degrees();
        assert!((turned + 60.0).abs() < 0.5, "the gyro saw {turned}°");
        // Half-way the readings are rotated by 40°.
        let a = seen[150].acc;
        let mid = (a[1] as f64).atan2(a[0] as f64).to_degrees();
        assert!((mid - 40.0).abs() < 1.0, "{mid}");
        // A fast turn over few samples (0.5 s at 10 Hz: five intervals)
        // still integrates to the whole turn.
        let mut coarse: Vec<_> = (0..30).map(|i| ImuSample { t_ns: i * 100_000_000, acc: [if i % 2 == 0 { 0.5 } else { -0.5 }, 0.0, 9.8], ..Default::default() }).collect();
        assert!(rotate_samples_with_turn(&mut coarse, 0.0, 100.0, 1_000_000_000, 0.5));
        let turned: f64 = coarse.iter().map(|s| s.gyro[2] as f64 * 0.1).sum::<f64>().to_degrees();
        assert!((turned + 100.0).abs() < 0.01, "the gyro saw {turned}° of a 100° turn");
        // The short way round: 170° to -170° is a 20° turn.
        let mut w = mk();
        assert!(rotate_samples_with_turn(&mut w, 170.0, -170.0, 1_000_000_000, 1.0));
        let turned: f64 = w.iter().map(|s| s.gyro[2] as f64 * 0.01).sum::<f64>().to_degrees();
        assert!((turned + 20.0).abs() < 0.5, "{turned}");
    }

    #[test]
    fn positive_rotation_is_counter_clockwise_about_up() {
        // A forward specific force along x, z up: after +90° it points along +y.
        let mut s = [ImuSample { acc: [1.0, 0.0, 9.8], ..Default::default() }];
        let up = Vector3::new(0.0, 0.0, 1.0);
        rotate_sample(&mut s[0], &rotation_about(&up, 90.0));
        assert!(s[0].acc[0].abs() < 1e-6 && (s[0].acc[1] - 1.0).abs() < 1e-6);
        // For a z-down sensor "up" is -z: +90° then maps x to -y (the sensor's y points right).
        let mut d = ImuSample { acc: [1.0, 0.0, -9.8], ..Default::default() };
        rotate_sample(&mut d, &rotation_about(&Vector3::new(0.0, 0.0, -1.0), 90.0));
        assert!((d.acc[1] + 1.0).abs() < 1e-6);
    }
}
