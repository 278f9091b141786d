//! A re-mount the gyro saw: the box turned in its holder while it was logging.
//!
//! Someone who re-mounts a running box turns it by hand, fast: tens of
//! degrees in a second or two. The gyro measures that turn about up exactly,
//! and the mounting changes by minus that angle (the box turns one way, the
//! vehicle's forward axis the other way in the box's frame). A car turns about
//! up too, but a car that turns by Δψ at speed v feels the centripetal force
//! v·ω for it, and no car turns tighter than a radius of about 5 m, so
//! v ≥ 5 m × ω: over the turn the horizontal specific force integrates to a
//! velocity change of at least 5 m × ∫ω² dt. A hand turns the box at about
//! 1 rad/s, which a car could only do with a force of 5 m/s² or more; a box
//! turned by hand in a car that goes straight (or stands) feels nothing of
//! the sort.
//!
//! [`BoxTurn`] finds fast rotations about up in the levelled samples (the
//! rate above [`SPIN_RAD_S`], ending after [`QUIET_S`] below it) and reports
//! each with its angle and the velocity change felt during it
//! ([`Spin::is_box_turn`] compares the two). For a box turn the classical
//! estimator ([`crate::estimator::Classical`]) turns its statistics with the
//! box: the estimate is right again at once, without relearning.

use crate::preprocess::OUTPUT_RATE_HZ;

/// A rotation about up faster than this starts a candidate turn, rad/s.
pub const SPIN_RAD_S: f64 = 0.2;
/// ... and it ends after this long below it, seconds.
pub const QUIET_S: f64 = 0.5;

/// A fast rotation about up that has ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spin {
    /// The angle turned, radians, counter-clockwise about up.
    pub angle: f64,
    /// The horizontal velocity change felt during it (∫ a_h dt), m/s.
    pub dv: [f64; 2],
    /// How long the rate stayed above [`SPIN_RAD_S`], seconds.
    pub duration_s: f64,
    /// ∫ ω² dt over it, rad²/s: a car turning through it at its tightest
    /// radius r would feel a velocity change of r times this.
    pub rate2: f64,
}

/// The detector's state: samples are pushed one at a time.
#[derive(Clone, Copy, Debug, Default)]
pub struct BoxTurn {
    /// Inside a candidate turn.
    spinning: bool,
    angle: f64,
    rate2: f64,
    dv: [f64; 2],
    /// Seconds above the rate, and seconds below it since.
    fast_s: f64,
    quiet_s: f64,
}

impl BoxTurn {
    /// Whether a candidate turn is under way (it started and has not ended).
    pub fn spinning(&self) -> bool {
        self.spinning
    }

    /// One levelled sample: horizontal specific force (m/s²) and the rate
    /// about up (rad/s). Returns the rotation when one ends. A rotation that
    /// lasts longer than `max_s` is a car's turn and is not reported.
    pub fn push(&mut self, ax: f64, ay: f64, wz: f64, max_s: f64) -> Option<Spin> {
        const DT: f64 = 1.0 / OUTPUT_RATE_HZ;
        let fast = wz.abs() > SPIN_RAD_S;
        if !self.spinning {
            if !fast {
                return None;
            }
            *self = BoxTurn { spinning: true, ..BoxTurn::default() };
        }
        self.angle += wz * DT;
        self.rate2 += wz * wz * DT;
        self.dv[0] += ax * DT;
        self.dv[1] += ay * DT;
        if fast {
            self.fast_s += DT + self.quiet_s;
            self.quiet_s = 0.0;
        } else {
            self.quiet_s += DT;
        }
        if self.quiet_s < QUIET_S {
            return None;
        }
        self.spinning = false;
        (self.fast_s <= max_s).then(|| Spin { angle: self.angle, dv: self.dv, duration_s: self.fast_s, rate2: self.rate2 })
    }
}

/// The tightest turn of a passenger car, radius at the sensor, metres (a
/// turning circle of 10–12 m between kerbs): a car that turns at ω goes at
/// least this × ω, and feels at least this × ω² of centripetal force.
pub const CAR_MIN_RADIUS_M: f64 = 5.0;

/// A box turn's whole horizontal velocity change is less than this share
/// of a car's least ([`Spin::is_box_turn`]): on the train drives the box
/// turns the gyro saw felt at most 0.86 of it (while the car sped up), car
/// turns of over 15° in under 2 s at least 0.64, and the sharp car turns
/// that a wrong lateral axis let through 4.6.
pub const CAR_MAX_TOTAL_RATIO: f64 = 1.0;

impl Spin {
    /// Whether this is the box turning in its holder rather than the car
    /// turning: at least `min_deg`, and the velocity change felt is less
    /// than `force_ratio` of the least a car would feel for the same turn,
    /// at its tightest radius ([`CAR_MIN_RADIUS_M`] × ∫ ω² dt). Hand turns
    /// are fast (about 1 rad/s), which no car can do without a force of
    /// several m/s².
    ///
    /// With `lateral`, the vehicle's lateral axis as known before the turn
    /// (unit, in the levelled frame), only the velocity change along it
    /// counts: a car's turn feels its centripetal force there, and a box
    /// turned while the car brakes or speeds up feels the forward force,
    /// which the turn swings only partly onto that axis.
    ///
    /// The whole velocity change must stay below what the car would feel
    /// ([`CAR_MAX_TOTAL_RATIO`]) even then: a lateral axis that is wrong (the
    /// box was re-mounted unseen before, and the estimate is still the old
    /// one) must not turn a car's sharp turn into a box turn.
    pub fn is_box_turn(&self, min_deg: f64, force_ratio: f64, lateral: Option<[f64; 2]>) -> bool {
        let car = CAR_MIN_RADIUS_M * self.rate2;
        let total = self.dv[0].hypot(self.dv[1]);
        let dv = match lateral {
            Some([x, y]) => (self.dv[0] * x + self.dv[1] * y).abs(),
            None => total,
        };
        self.angle.abs() >= min_deg.to_radians() && dv < force_ratio * car && total < CAR_MAX_TOTAL_RATIO * car
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Push `rate(t)` and a horizontal force for `secs`; the spins reported.
    fn run(secs: f64, rate: impl Fn(f64) -> f64, force: impl Fn(f64) -> [f64; 2], max_s: f64) -> Vec<Spin> {
        let mut b = BoxTurn::default();
        let n = (secs * OUTPUT_RATE_HZ) as usize;
        (0..n).filter_map(|i| {
            let t = i as f64 / OUTPUT_RATE_HZ;
            let [ax, ay] = force(t);
            b.push(ax, ay, rate(t), max_s)
        }).collect()
    }

    #[test]
    fn a_hand_turn_is_reported_with_its_angle_and_no_force() {
        // 40° in 1 s (a half sine of rate), then nothing.
        let d = 40f64.to_radians();
        let rate = |t: f64| if (2.0..3.0).contains(&t) { d * std::f64::consts::FRAC_PI_2 * (std::f64::consts::PI * (t - 2.0)).sin() } else { 0.0 };
        let spins = run(6.0, rate, |_| [0.0, 0.0], 2.0);
        assert_eq!(spins.len(), 1, "{spins:?}");
        assert!((spins[0].angle - d).abs() < 0.05 * d, "angle {}", spins[0].angle.to_degrees());
        assert!(spins[0].is_box_turn(15.0, 0.3, None));
        // Not if it is smaller than asked for.
        assert!(!spins[0].is_box_turn(45.0, 0.3, None));
    }

    #[test]
    fn a_car_turn_feels_its_centripetal_force() {
        // A 1.5 s turn at full lock and a crawl: 0.4 rad/s at 2 m/s (r = 5 m), lateral 0.8 m/s².
        let rate = |t: f64| if (1.0..2.5).contains(&t) { 0.4 } else { 0.0 };
        let spins = run(5.0, rate, |t| [0.0, 2.0 * rate(t)], 2.0);
        assert_eq!(spins.len(), 1);
        assert!((spins[0].angle - 0.6).abs() < 0.03, "{:?}", spins[0]);
        assert!(!spins[0].is_box_turn(15.0, 0.3, None), "{:?}", spins[0]);
        // Along a wrong lateral axis (the box was re-mounted unseen before)
        // it would feel nothing, but its whole force is still a car's.
        assert!(!spins[0].is_box_turn(15.0, 0.3, Some([1.0, 0.0])), "{:?}", spins[0]);
        // Without the force it would have been one.
        assert!(run(5.0, rate, |_| [0.0, 0.0], 2.0)[0].is_box_turn(15.0, 0.3, None));
    }

    #[test]
    fn a_long_turn_is_the_car_and_small_or_slow_turns_are_nothing() {
        // 90° at 0.3 rad/s takes 5 s: longer than max_s.
        assert!(run(10.0, |t| if t < 5.2 { 0.3 } else { 0.0 }, |_| [0.0, 0.0], 2.0).is_empty());
        // 10° quickly: reported, but below min_deg.
        let s = run(3.0, |t| if t < 0.5 { 10f64.to_radians() / 0.5 } else { 0.0 }, |_| [0.0, 0.0], 2.0);
        assert!(!s[0].is_box_turn(15.0, 0.3, None));
        // A lane change's 0.1 rad/s never starts one.
        assert!(run(10.0, |_| 0.1, |_| [0.0, 0.0], 2.0).is_empty());
    }
}
