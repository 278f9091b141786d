//! Roll/pitch levelling with gravity (the convention's step 1), sample by sample.
//!
//! The up direction is tracked in the sensor frame by a gyro-propagated
//! complementary filter with bias estimation (Mahony form): the gyroscope
//! follows real changes of tilt (a re-mount, a grade), and the accelerometer
//! pulls the estimate towards the mean specific force with a long time
//! constant, so that the car's own accelerations are not followed. During the
//! first `tau_s` seconds the gain falls as 1/(t + 1 s), which makes the
//! estimate the running mean of the specific force direction.

use nalgebra::Vector3;

/// Parameters of the leveller.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LevelConfig {
    /// Steady-state time constant of the accelerometer correction, seconds.
    pub tau_s: f64,
    /// Largest gyro bias the filter may estimate, rad/s.
    pub max_bias_rad_s: f64,
    /// After a gap longer than this the levelling restarts (a re-mount may
    /// have happened unseen), seconds: the first sample after the gap keeps
    /// the up direction from before it, or starts cold
    /// ([`Leveler::restart`]).
    pub restart_gap_s: f64,
    /// After such a gap, the up direction from before it is kept, if the
    /// first sample after the gap is within [`LevelConfig::warm_start_max_deg`]
    /// of it, with the weight of this many seconds of averaging (or of what
    /// it had averaged, if less); 0 = every gap restart is cold. Default 10
    /// (see docs/estimator-notes.md, "The level across a gap").
    pub restart_weight_s: f64,
    /// Memory of the horizontal gyro-bias estimate, seconds (0 = off): a car
    /// cannot keep rotating about a horizontal axis (its roll and pitch are
    /// bounded), so the mean of the angular rate perpendicular to up is the
    /// gyro's bias there. Without it only the slow integral term learns that
    /// bias, and a MEMS turn-on bias of 0.01 rad/s tilts the levelled frame
    /// by degrees for minutes (see docs/estimator-notes.md, "A horizontal gyro bias").
    pub bias_memory_s: f64,
    /// Memory of the horizontal gyro-bias estimate learned while the unit
    /// stands still, seconds of standing (0 = off; default 5): at rest the
    /// gyro reads its bias. Still means the angular rate and the specific
    /// force have varied by less than [`STILL_GYRO_STD_RAD_S`] and
    /// [`STILL_ACC_STD_M_S2`] (1 s exponential statistics) for
    /// [`STILL_MIN_S`]; an idling engine's shake is not still. "Horizontal"
    /// is perpendicular to the specific force measured at rest (1 s mean),
    /// which is the true up whatever the filter's tilt. The vertical part is
    /// left to the yaw-rate bias learner of the inference stage, so that the
    /// two learners never take the same bias off twice (see
    /// docs/estimator-notes.md, "Learning the horizontal gyro bias at rest").
    pub still_bias_memory_s: f64,
    /// Weight of a saved [`LevelState`] at start-up, seconds of levelling it
    /// counts for (0 = never warm-start). The filter starts from the saved up
    /// direction as if it had already averaged this long, instead of from the
    /// first sample, so a car that sets off accelerating or turning does not
    /// tilt the levelled frame towards its own acceleration (see the README,
    /// "The level state kept across restarts").
    pub warm_start_s: f64,
    /// A saved up direction further than this from the first sample's
    /// specific force is not used (the unit was re-mounted or tilted while it
    /// was off), degrees.
    pub warm_start_max_deg: f64,
    /// Weight of the turn axis in the up estimate: seconds of accelerometer
    /// averaging that one second of turning at 1 rad/s counts for (the
    /// weight of a sample goes as its yaw rate squared; 0 = off). A car turns
    /// about its up axis, so while it turns the angular rate's direction
    /// measures up, and the car's own acceleration, which pulls the mean
    /// specific force off up for the first minute of a drive that starts
    /// moving, does not disturb it. A horizontal gyro bias tilts a left turn's
    /// axis one way and a right turn's the other (see docs/estimator-notes.md,
    /// "The turn axis in the levelling").
    pub turn_axis_weight_s: f64,
}

/// [`LevelConfig::still_bias_memory_s`]: the most the angular rate may vary
/// (standard deviation over about 1 s, all axes) for the unit to be still, rad/s.
pub const STILL_GYRO_STD_RAD_S: f64 = 0.01;
/// ... and the specific force, m/s².
pub const STILL_ACC_STD_M_S2: f64 = 0.05;
/// ... for at least this long, seconds.
pub const STILL_MIN_S: f64 = 2.0;

/// Exponential statistics (about 1 s) of the raw angular rate and specific
/// force, for [`LevelConfig::still_bias_memory_s`].
#[derive(Clone, Copy, Debug, Default)]
struct Stillness {
    mean_w: Vector3<f64>,
    var_w: f64,
    mean_a: Vector3<f64>,
    var_a: f64,
    /// Seconds the unit has been still.
    still_s: f64,
}

impl Stillness {
    /// Update with one sample; the seconds the unit has been still.
    fn update(&mut self, w: &Vector3<f64>, a: &Vector3<f64>, dt: f64) -> f64 {
        let k = dt.min(1.0);
        self.mean_w += (w - self.mean_w) * k;
        self.mean_a += (a - self.mean_a) * k;
        self.var_w += ((w - self.mean_w).norm_squared() - self.var_w) * k;
        self.var_a += ((a - self.mean_a).norm_squared() - self.var_a) * k;
        let still = self.var_w < STILL_GYRO_STD_RAD_S.powi(2) && self.var_a < STILL_ACC_STD_M_S2.powi(2);
        self.still_s = if still { self.still_s + dt } else { 0.0 };
        self.still_s
    }
}

impl LevelConfig {
    /// Check the values: a one-line error naming the key (`preprocess.level.…`).
    pub fn check(&self) -> Result<(), String> {
        if !(self.tau_s.is_finite() && self.tau_s > 0.0) {
            return Err(format!("preprocess.level.tau_s = {}: must be a number above 0", self.tau_s));
        }
        for (key, v) in [("max_bias_rad_s", self.max_bias_rad_s), ("restart_gap_s", self.restart_gap_s), ("restart_weight_s", self.restart_weight_s), ("bias_memory_s", self.bias_memory_s), ("still_bias_memory_s", self.still_bias_memory_s), ("warm_start_s", self.warm_start_s), ("turn_axis_weight_s", self.turn_axis_weight_s)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("preprocess.level.{key} = {v}: must be a number, 0 or more"));
            }
        }
        if !(self.warm_start_max_deg.is_finite() && (0.0..=90.0).contains(&self.warm_start_max_deg)) {
            return Err(format!("preprocess.level.warm_start_max_deg = {}: must be from 0 to 90 degrees", self.warm_start_max_deg));
        }
        Ok(())
    }
}

impl Default for LevelConfig {
    fn default() -> Self {
        LevelConfig { tau_s: 60.0, max_bias_rad_s: 0.05, restart_gap_s: 5.0, restart_weight_s: 10.0, bias_memory_s: 0.0, still_bias_memory_s: 5.0, warm_start_s: 3.0, warm_start_max_deg: 15.0, turn_axis_weight_s: 10.0 }
    }
}

/// What the levelling learned that outlives a power cycle: the up direction
/// in the sensor frame and the magnitude of g. A box bolted in a car keeps
/// its up direction from one drive to the next (up to the slope it was
/// parked on, which is the same when it wakes up). The gyro bias is not kept:
/// a MEMS gyro's turn-on bias changes at every power-up.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LevelState {
    /// Unit up direction in the sensor frame.
    pub up: [f64; 3],
    /// Mean specific force along up, m/s².
    pub g_m_s2: f64,
    /// Seconds the levelling had run when this was saved.
    pub levelled_s: f64,
}

/// The `format` tag of a level-state file.
pub const LEVEL_STATE_FORMAT: &str = "mountnet-level-state";
/// The version of the level-state file this build reads and writes.
pub const LEVEL_STATE_VERSION: u32 = 1;

/// A level-state file as written: a tag, a version and the state.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct LevelStateFile {
    format: String,
    version: u32,
    #[serde(flatten)]
    state: LevelState,
}

impl LevelState {
    /// What is wrong with this state, if anything.
    pub fn check(&self) -> Result<(), String> {
        let up = Vector3::from(self.up);
        if !up.iter().all(|v| v.is_finite()) || (up.norm() - 1.0).abs() > 1e-3 {
            return Err(format!("up = {:?}: must be a unit vector", self.up));
        }
        if !(self.g_m_s2.is_finite() && (5.0..=15.0).contains(&self.g_m_s2)) {
            return Err(format!("g_m_s2 = {}: must be from 5 to 15 m/s²", self.g_m_s2));
        }
        if !(self.levelled_s.is_finite() && self.levelled_s >= 0.0) {
            return Err(format!("levelled_s = {}: must be a number, 0 or more", self.levelled_s));
        }
        Ok(())
    }

    /// Read a level-state file: `None` if there is none yet (the first
    /// start), an error naming the file and what is wrong with it otherwise.
    pub fn load(path: &std::path::Path) -> Result<Option<LevelState>, String> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: {e}", path.display())),
        };
        let file: LevelStateFile = serde_json::from_str(&text).map_err(|e| format!("{}: not a level-state file: {e}", path.display()))?;
        if file.format != LEVEL_STATE_FORMAT {
            return Err(format!("{}: format \"{}\" is not \"{LEVEL_STATE_FORMAT}\"", path.display(), file.format));
        }
        if file.version != LEVEL_STATE_VERSION {
            return Err(format!("{}: version {} (this build reads version {LEVEL_STATE_VERSION})", path.display(), file.version));
        }
        file.state.check().map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(Some(file.state))
    }

    /// Write the state to `path`, atomically: a temporary file next to it,
    /// flushed to disk, then renamed over it, so that a power cut leaves the
    /// old state or the new one, never half of one.
    pub fn save(&self, path: &std::path::Path) -> Result<(), String> {
        use std::io::Write;
        let file = LevelStateFile { format: LEVEL_STATE_FORMAT.into(), version: LEVEL_STATE_VERSION, state: *self };
        let text = serde_json::to_string_pretty(&file).map_err(|e| e.to_string())? + "\n";
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = std::path::PathBuf::from(tmp);
        let write = || -> std::io::Result<()> {
            if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
                std::fs::create_dir_all(dir)?;
            }
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            std::fs::rename(&tmp, path)?;
            // The rename itself is durable once the folder is flushed.
            crate::durable::sync_folder_of(path)
        };
        write().map_err(|e| format!("{}: cannot save the level state: {e}", path.display()))
    }
}

/// How the levelling started, for logs and summaries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WarmStart {
    /// From the first sample (no saved state, or warm starts are off).
    Cold,
    /// A saved state waits for the first sample.
    Pending(LevelState),
    /// From the saved state.
    Used {
        /// Angle between the saved up direction and the first sample, degrees.
        off_deg: f64,
    },
    /// The saved state was further from the first sample than
    /// [`LevelConfig::warm_start_max_deg`]: not used.
    Rejected {
        /// Angle between the saved up direction and the first sample, degrees.
        off_deg: f64,
    },
}

impl std::fmt::Display for WarmStart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            WarmStart::Cold => write!(f, "levelling started cold (from the first sample)"),
            WarmStart::Pending(_) => write!(f, "levelling waits for its first sample (a saved state is ready)"),
            WarmStart::Used { off_deg } => write!(f, "levelling warm-started from the saved state ({off_deg:.1}° from the first sample)"),
            WarmStart::Rejected { off_deg } => write!(f, "saved level state not used: the first sample is {off_deg:.1}° from it (re-mounted or tilted while off?); levelling started cold"),
        }
    }
}

/// One levelled sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Levelled {
    /// Specific force in the levelled frame minus g (x', y', up), m/s².
    pub acc: [f64; 3],
    /// Angular rate in the levelled frame (bias removed), rad/s.
    pub gyro: [f64; 3],
    /// Roll, radians.
    pub roll: f64,
    /// Pitch, radians.
    pub pitch: f64,
}

/// The levelling filter state.
#[derive(Clone, Debug)]
pub struct Leveler {
    cfg: LevelConfig,
    up: Vector3<f64>,
    bias: Vector3<f64>,
    g_mag: f64,
    elapsed: f64,
    /// Seconds of accelerometer averaging the turns count for
    /// ([`LevelConfig::turn_axis_weight_s`]), forgotten with `tau_s`.
    turn_s: f64,
    initialised: bool,
    stillness: Stillness,
    warm: WarmStart,
    /// After a gap ([`Leveler::restart`]): the up direction, g and weight
    /// (seconds) from before it, which the first sample after the gap
    /// accepts or rejects like a saved state.
    resume: Option<(Vector3<f64>, f64, f64)>,
    /// Gap restarts that kept the old up direction, and that started cold.
    restarts: [u32; 2],
}

/// Seconds of levelling before [`Leveler::state`] has a state worth saving:
/// the running mean of the specific force is off by about the car's change
/// of speed over that time, divided by g (10 m/s in 30 s: 2°), against the
/// 5–15° of a first sample taken while the car accelerates or turns.
pub const LEVEL_STATE_MIN_S: f64 = 30.0;

impl Leveler {
    /// A leveller that initialises on its first sample.
    pub fn new(cfg: LevelConfig) -> Self {
        Leveler { cfg, up: Vector3::z(), bias: Vector3::zeros(), g_mag: 9.80665, elapsed: 0.0, turn_s: 0.0, initialised: false, stillness: Stillness::default(), warm: WarmStart::Cold, resume: None, restarts: [0; 2] }
    }

    /// The current up direction (unit) in the sensor frame.
    pub fn up(&self) -> Vector3<f64> {
        self.up
    }

    /// The current estimate of the gyro bias, rad/s.
    pub fn gyro_bias(&self) -> Vector3<f64> {
        self.bias
    }

    /// The levelled frame's axes (x', y', z') in sensor coordinates.
    pub fn axes(&self) -> [Vector3<f64>; 3] {
        level_axes(&self.up)
    }

    /// Start from a saved state instead of the first sample (if
    /// [`LevelConfig::warm_start_s`] is above 0 and nothing has been levelled
    /// yet). The first sample decides: within
    /// [`LevelConfig::warm_start_max_deg`] of the saved up direction, the
    /// filter starts there, as if it had averaged `warm_start_s` seconds.
    pub fn warm_start(&mut self, state: LevelState) {
        if self.cfg.warm_start_s > 0.0 && !self.initialised && state.check().is_ok() {
            self.warm = WarmStart::Pending(state);
        }
    }

    /// How the levelling started.
    pub fn warm_start_outcome(&self) -> WarmStart {
        self.warm
    }

    /// Seconds of levelling since the start (or the last restart), counting
    /// a warm start's [`LevelConfig::warm_start_s`].
    pub fn levelled_s(&self) -> f64 {
        self.elapsed
    }

    /// The state worth saving for the next start: the filter's up direction
    /// and g, once it has levelled for [`LEVEL_STATE_MIN_S`] (a warm start's
    /// weight counts). The up direction is the current one, grade included:
    /// a node that restarts after a crash is where it was a moment ago, and a
    /// car that wakes up is on the spot where it was parked.
    pub fn state(&self) -> Option<LevelState> {
        (self.initialised && self.elapsed >= LEVEL_STATE_MIN_S).then(|| LevelState { up: self.up.into(), g_m_s2: self.g_mag, levelled_s: self.elapsed })
    }

    /// Restart after a long gap, when the unit may have been re-mounted
    /// while nothing was logged (the gyro cannot have seen it). The first
    /// sample after the gap decides, as for a saved state at start-up: if
    /// its specific force is within [`LevelConfig::warm_start_max_deg`] of
    /// the current up direction, the filter keeps that direction with the
    /// weight of [`LevelConfig::restart_weight_s`] seconds of averaging (or
    /// of what it had averaged, if less), so that it can still follow a new
    /// tilt within tens of seconds; otherwise (tilted further, or the weight 0) it
    /// starts cold from that sample. A box that was not re-tilted thus
    /// does not take the running mean of a moving car's specific force for
    /// up, which leans towards its acceleration for tens of seconds (see the
    /// docs/estimator-notes.md, "The level across a gap").
    pub fn restart(&mut self) {
        self.turn_s = 0.0;
        if self.initialised && self.cfg.restart_weight_s > 0.0 {
            self.resume = Some((self.up, self.g_mag, self.elapsed.min(self.cfg.restart_weight_s)));
        }
        self.elapsed = 0.0;
        self.initialised = false;
    }

    /// Gap restarts so far ([`Leveler::restart`]): how many kept the up
    /// direction from before the gap, and how many started cold.
    pub fn gap_restarts(&self) -> (u32, u32) {
        (self.restarts[0], self.restarts[1])
    }

    /// The gap restarts in words, for logs (none if there was none):
    /// `levelling restarted after 2 gaps over 5 s: 1 kept the up direction
    /// from before the gap, 1 started cold (the first sample was over 15°
    /// from the old up: re-mounted or tilted?)`.
    pub fn describe_gap_restarts(&self) -> Option<String> {
        let [kept, cold] = self.restarts;
        let n = kept + cold;
        (n > 0).then(|| {
            let cold = if cold > 0 { format!(", {cold} started cold (the first sample was over {}° from the old up: re-mounted or tilted?)", self.cfg.warm_start_max_deg) } else { String::new() };
            format!("levelling restarted after {} over {} s: {kept} kept the up direction from before the gap{cold}", crate::text::count(n.into(), "gap"), self.cfg.restart_gap_s)
        })
    }

    /// At the first sample (`self.up` is its direction): start from `up`
    /// instead, with `g_mag` and the weight of `weight_s` seconds of
    /// averaging, if it lies within [`LevelConfig::warm_start_max_deg`] of
    /// the sample (a saved state at start-up, or the up direction from
    /// before a gap). The angle between them, degrees, and whether `up` was
    /// taken.
    fn adopt(&mut self, up: Vector3<f64>, g_mag: f64, weight_s: f64) -> (f64, bool) {
        let off_deg = up.angle(&self.up).to_degrees();
        let taken = off_deg <= self.cfg.warm_start_max_deg;
        if taken {
            (self.up, self.g_mag, self.elapsed) = (up, g_mag, weight_s);
        }
        (off_deg, taken)
    }

    /// Update with one sample taken `dt` seconds after the previous one
    /// (`dt` = 0 after a gap: no propagation) and return it levelled.
    #[inline]
    pub fn update(&mut self, acc: [f64; 3], gyro: [f64; 3], dt: f64) -> Levelled {
        let a = Vector3::from(acc);
        let w = Vector3::from(gyro);
        let an = a.norm();
        if !self.initialised {
            if an > 1e-6 {
                self.up = a / an;
                self.g_mag = an;
                self.initialised = true;
                if let WarmStart::Pending(saved) = self.warm {
                    let (off_deg, used) = self.adopt(Vector3::from(saved.up), saved.g_m_s2, self.cfg.warm_start_s);
                    self.warm = if used { WarmStart::Used { off_deg } } else { WarmStart::Rejected { off_deg } };
                }
                if let Some((up, g_mag, weight_s)) = self.resume.take() {
                    let (_, kept) = self.adopt(up, g_mag, weight_s);
                    self.restarts[usize::from(!kept)] += 1;
                }
                self.stillness = Stillness { mean_w: w, mean_a: a, ..Stillness::default() };
            }
        } else if dt > 0.0 && an > 1e-6 {
            let m = a / an;
            // The accelerometer's weight so far (seconds, at most `tau_s`)
            // plus the turns' (forgotten with the same time constant).
            let d = (self.elapsed + 1.0).min(self.cfg.tau_s) + self.turn_s;
            let kp = 1.0 / d;
            let ki = 1.0 / (4.0 * self.cfg.tau_s * self.cfg.tau_s);
            let e = m.cross(&self.up);
            let wb = w - self.bias;
            let mut w_eff = wb + e * kp;
            if self.cfg.turn_axis_weight_s > 0.0 {
                // The turn axis, on up's side, pulls up with the weight of
                // its yaw rate squared against the accelerometer's 1 per second.
                let yaw_rate = wb.dot(&self.up);
                let weight = self.cfg.turn_axis_weight_s * yaw_rate * yaw_rate;
                if let Some(axis) = (wb * yaw_rate.signum()).try_normalize(1e-9) {
                    w_eff += axis.cross(&self.up) * (weight / (d + weight * dt));
                }
                self.turn_s += weight * dt - self.turn_s * (dt / self.cfg.tau_s).min(1.0);
            }
            let up = self.up + self.up.cross(&w_eff) * dt;
            self.up = up.normalize();
            self.bias -= e * (ki * dt);
            if self.cfg.still_bias_memory_s > 0.0 {
                let still_s = self.stillness.update(&w, &a, dt);
                if still_s >= STILL_MIN_S {
                    // At rest the gyro reads its bias: exponential forgetting
                    // with a memory growing from 1 s to `still_bias_memory_s`
                    // over the stillness.
                    let r = w - self.bias;
                    let k = dt / (still_s - STILL_MIN_S + 1.0).min(self.cfg.still_bias_memory_s.max(1.0));
                    // Perpendicular to the measured up (the mean specific
                    // force at rest), not the filter's: the filter's up is
                    // tilted by the very bias being learned, and a large
                    // vertical bias projected on a tilted up would feed back.
                    let u = self.stillness.mean_a.try_normalize(1e-6).unwrap_or(self.up);
                    self.bias += (r - u * u.dot(&r)) * k.min(1.0);
                }
            }
            if self.cfg.bias_memory_s > 0.0 {
                // The running mean at first, then exponential forgetting.
                let r = w - self.bias;
                let k = dt / (self.elapsed + 1.0).min(self.cfg.bias_memory_s);
                self.bias += (r - self.up * self.up.dot(&r)) * k.min(1.0);
            }
            let bn = self.bias.norm();
            if bn > self.cfg.max_bias_rad_s {
                self.bias *= self.cfg.max_bias_rad_s / bn;
            }
            // g is the mean specific force along up (|a| would add the horizontal part).
            self.g_mag += (a.dot(&self.up) - self.g_mag) * (kp * dt).min(1.0);
            self.elapsed += dt;
        }
        let [x, y, z] = level_axes(&self.up);
        let wb = w - self.bias;
        Levelled {
            acc: [a.dot(&x), a.dot(&y), a.dot(&z) - self.g_mag],
            gyro: [wb.dot(&x), wb.dot(&y), wb.dot(&z)],
            roll: self.up.y.atan2(self.up.z),
            pitch: (-self.up.x).atan2((self.up.y * self.up.y + self.up.z * self.up.z).sqrt()),
        }
    }
}

/// The convention's levelled axes for a unit `up` in sensor coordinates:
/// x' = horizontal projection of the sensor x axis, y' = z' × x', z' = up.
/// If the sensor x axis is (nearly) vertical, x' is taken as y'' × z' with
/// y'' the projection of the sensor y axis.
pub fn level_axes(up: &Vector3<f64>) -> [Vector3<f64>; 3] {
    let ex = Vector3::x();
    let px = ex - up * up.dot(&ex);
    let x = if px.norm() > 1e-3 {
        px.normalize()
    } else {
        let ey = Vector3::y();
        (ey - up * up.dot(&ey)).normalize().cross(up)
    };
    let y = up.cross(&x);
    [x, y, *up]
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn axes_match_roll_pitch_rotation() {
        for (roll, pitch) in [(0.0, 0.0), (0.3, -0.2), (3.0, 0.1), (-2.0, 0.5)] {
            // Sensor-to-level rotation Ry(pitch)·Rx(roll).
            let r = Rotation3::from_euler_angles(roll, pitch, 0.0);
            let up = r.inverse() * Vector3::z();
            let mut lv = Leveler::new(LevelConfig::default());
            let out = lv.update([up.x * 9.8, up.y * 9.8, up.z * 9.8], [0.0; 3], 0.0);
            assert!((out.roll - roll).abs() < 1e-9, "roll {} vs {roll}", out.roll);
            assert!((out.pitch - pitch).abs() < 1e-9);
            let [x, y, z] = level_axes(&up);
            let m = r.matrix();
            for (row, v) in [x, y, z].iter().enumerate() {
                for c in 0..3 {
                    assert!((m[(row, c)] - v[c]).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn the_turn_axis_keeps_a_turning_braking_start_level() {
        // A unit tilted 4° sets off braking at 1.5 m/s² through a 0.4 rad/s
        // left turn at 8 m/s (3.2 m/s² to the left), then drives 10 s
        // straight at a steady speed. In the car's frame the braking and the
        // turn's force are constant, so the mean specific force leans 20° off
        // up for the whole turn; the angular rate points along up throughout.
        let up = Rotation3::from_euler_angles(0.0, 4f64.to_radians(), 0.0) * Vector3::z();
        let fwd = (Vector3::x() - up * up.x).normalize();
        let left = up.cross(&fwd);
        // (Perfectly steady signals would pass for standing still, and the
        // still learner would take the turn rate for a bias: it is off.)
        let run = |turn_axis_weight_s: f64| {
            let mut lv = Leveler::new(LevelConfig { turn_axis_weight_s, still_bias_memory_s: 0.0, ..LevelConfig::default() });
            let mut worst_after_turn = 0.0f64;
            for i in 0..400 {
                let (a, w) = if i < 200 { (up * 9.8 - fwd * 1.5 + left * 3.2, up * 0.4) } else { (up * 9.8, Vector3::zeros()) };
                lv.update(a.into(), w.into(), 0.05);
                if i >= 200 {
                    worst_after_turn = worst_after_turn.max(lv.up().angle(&up).to_degrees());
                }
            }
            worst_after_turn
        };
        let (off, shipped) = (run(0.0), run(LevelConfig::default().turn_axis_weight_s));
        eprintln!("worst tilt after the turn: {off:.2}° without the turn axis, {shipped:.2}° with it");
        assert!(off > 8.0, "without the turn axis the tilt is only {off:.2}°: the test does not exercise it");
        assert!(shipped < 0.5 * off, "the turn axis leaves {shipped:.2}° (against {off:.2}° without)");
        assert!(run(1000.0) < 1.0, "a turn axis that outweighs the accelerometer levels to the turn's axis");
        // A horizontal gyro bias tilts a left turn's axis one way and a right
        // turn's the other: alternating turns add no tilt of their own to the
        // one the bias leaves in the gyro propagation.
        let alternating = |turn_axis_weight_s: f64| {
            let mut lv = Leveler::new(LevelConfig { turn_axis_weight_s, still_bias_memory_s: 0.0, ..LevelConfig::default() });
            for i in 0..2400 {
                let yaw_rate = if (i / 100) % 2 == 0 { 0.4 } else { -0.4 };
                lv.update([0.0, 0.0, 9.8], [0.004, 0.0, yaw_rate], 0.05);
            }
            lv.up().angle(&Vector3::z()).to_degrees()
        };
        let (tilt_off, tilt_on) = (alternating(0.0), alternating(LevelConfig::default().turn_axis_weight_s));
        eprintln!("alternating turns, horizontal bias 0.004 rad/s: tilt {tilt_off:.3}° without the turn axis, {tilt_on:.3}° with it");
        assert!(tilt_on < tilt_off + 0.2, "alternating turns tilt the frame {tilt_on:.2}° with the turn axis, {tilt_off:.2}° without");
        assert!(LevelConfig { turn_axis_weight_s: -1.0, ..LevelConfig::default() }.check().unwrap_err().starts_with("preprocess.level.turn_axis_weight_s = -1"));
    }

    #[test]
    fn a_horizontal_gyro_bias_is_learned_with_bias_memory_s() {
        // Two minutes at rest, level, with a MEMS turn-on bias on x and a
        // yaw rate on z: the slow integral term alone leaves the levelled
        // frame tilted by degrees; the horizontal mean learns the bias.
        let run = |bias_memory_s: f64| {
            let mut lv = Leveler::new(LevelConfig { bias_memory_s, still_bias_memory_s: 0.0, ..LevelConfig::default() });
            let mut out = Levelled::default();
            for _ in 0..2400 {
                out = lv.update([0.0, 0.0, 9.8], [0.01, 0.0, 0.1], 0.05);
            }
            (lv.up().angle(&Vector3::z()).to_degrees(), lv.gyro_bias(), out)
        };
        let (tilt_off, _, _) = run(0.0);
        let (tilt_on, bias, out) = run(10.0);
        assert!(tilt_off > 5.0, "without the horizontal mean the tilt is only {tilt_off:.2}°: the test does not exercise it");
        assert!(tilt_on < 0.5, "tilt {tilt_on:.2}° with bias_memory_s = 10");
        assert!((bias.x - 0.01).abs() < 5e-4 && bias.y.abs() < 5e-4, "learned {bias:?}");
        // The vertical rate is not a bias here: it passes.
        assert!((out.gyro[2] - 0.1).abs() < 1e-3, "levelled yaw rate {}", out.gyro[2]);
    }

    #[test]
    fn a_horizontal_gyro_bias_is_learned_while_standing_still() {
        // 20 s standing with a turn-on bias on every axis, then 100 s of
        // "driving" (a yaw rate and a rocking that are not still). Default
        // settings: the horizontal bias is learned at rest, the vertical one
        // is left for the yaw-rate bias learner, and it holds while moving.
        let b = [0.01, -0.006, 0.02];
        let run = |cfg: LevelConfig| {
            let mut lv = Leveler::new(cfg);
            for _ in 0..400 {
                lv.update([0.0, 0.0, 9.8], b, 0.05);
            }
            let at_rest = lv.gyro_bias();
            for i in 0..2000 {
                let rock = (i as f64 * 0.05 * 3.0).sin();
                lv.update([0.5 * rock, 0.3 * rock, 9.8], [b[0] + 0.03 * rock, b[1], b[2] + 0.1], 0.05);
            }
            (at_rest, lv.gyro_bias(), lv.up().angle(&Vector3::z()).to_degrees())
        };
        let (at_rest, after, tilt) = run(LevelConfig::default());
        eprintln!("learned {at_rest:?} at rest, {after:?} after driving, tilt {tilt:.2}°");
        assert!((at_rest.x - b[0]).abs() < 5e-4 && (at_rest.y - b[1]).abs() < 5e-4 && at_rest.z.abs() < 1e-3, "learned {at_rest:?} at rest");
        assert!((after.x - b[0]).abs() < 1e-3 && (after.y - b[1]).abs() < 1e-3, "{after:?} after driving");
        let (_, _, tilt_off) = run(LevelConfig { still_bias_memory_s: 0.0, ..LevelConfig::default() });
        assert!(tilt < 1.0 && tilt_off > 3.0, "tilt after driving {tilt:.2}° with the still learner, {tilt_off:.2}° without");
        // An idling engine's shake (the specific force varies) is not still.
        let mut lv = Leveler::new(LevelConfig::default());
        for i in 0..400 {
            let shake = (i as f64 * 0.05 * 2.0 * std::f64::consts::PI * 7.0).sin();
            lv.update([0.3 * shake, 0.3 * shake, 9.8], b, 0.05);
        }
        assert!(lv.gyro_bias().x.abs() < 0.2 * b[0], "learned {:?} from a shaking idle", lv.gyro_bias());
    }

    #[test]
    fn a_large_vertical_bias_on_a_tilted_unit_does_not_leak_into_the_horizontal_one() {
        // A unit tilted 6° (up is not its z axis) with a large bias about z:
        // about a tenth of it is horizontal. Drives of 60 s (turning,
        // accelerating) alternate with 20 s stops. The bias learned at rest
        // must be the part perpendicular to the true up and the levelled
        // frame must stay level; projecting on the filter's own up, which
        // the bias tilts while driving, fed the vertical bias back into it.
        let up = Vector3::new(6f64.to_radians().sin(), 0.0, 6f64.to_radians().cos());
        let (east, north) = (up.cross(&Vector3::y()).normalize(), Vector3::y());
        let b = Vector3::new(0.002, -0.001, 0.05);
        let mut lv = Leveler::new(LevelConfig::default());
        let mut t = 0.0_f64;
        for _ in 0..4 {
            for _ in 0..1200 {
                t += 0.05;
                let (turn, push) = ((0.3 * t).sin(), (0.5 * t).sin());
                let a = up * 9.8 + east * (0.8 * turn) + north * (0.6 * push);
                lv.update(a.into(), (b + up * (0.1 * turn)).into(), 0.05);
            }
            for _ in 0..400 {
                lv.update((up * 9.8).into(), b.into(), 0.05);
            }
        }
        let want = b - up * up.dot(&b);
        let got = lv.gyro_bias() - up * up.dot(&lv.gyro_bias());
        let tilt = lv.up().angle(&up).to_degrees();
        eprintln!("horizontal bias {got:?} (true {want:?}), tilt {tilt:.3}°");
        assert!((got - want).norm() < 5e-4, "learned {got:?} against {want:?}");
        assert!(tilt < 0.5, "levelled frame {tilt:.2}° off");
    }

    /// Levelling error, degrees, of a unit whose true up is `up`, `secs`
    /// after the start of a drive that sets off with a steady 2 m/s²
    /// forward acceleration, cold or from `seed`.
    fn tilt_after_accelerating(up: Vector3<f64>, seed: Option<LevelState>, secs: f64) -> (f64, WarmStart) {
        let mut lv = Leveler::new(LevelConfig::default());
        if let Some(s) = seed {
            lv.warm_start(s);
        }
        accelerate(&mut lv, up, secs);
        (lv.up().angle(&up).to_degrees(), lv.warm_start_outcome())
    }

    /// `secs` at 20 Hz of a car with up `up` accelerating at 2 m/s² along
    /// the sensor's x axis (made horizontal).
    fn accelerate(lv: &mut Leveler, up: Vector3<f64>, secs: f64) {
        let fwd = (Vector3::x() - up * up.x).normalize();
        let a = up * 9.8 + fwd * 2.0;
        for _ in 0..(secs * 20.0) as usize {
            lv.update(a.into(), [0.0; 3], 0.05);
        }
    }

    #[test]
    fn a_warm_start_keeps_a_setting_off_car_from_tilting_the_frame() {
        let up = Vector3::new(0.1, -0.05, 1.0).normalize();
        let seed = LevelState { up: up.into(), g_m_s2: 9.8, levelled_s: 120.0 };
        let (cold1, how_cold) = tilt_after_accelerating(up, None, 1.0);
        let (warm1, how_warm) = tilt_after_accelerating(up, Some(seed), 1.0);
        let (cold5, _) = tilt_after_accelerating(up, None, 5.0);
        let (warm5, _) = tilt_after_accelerating(up, Some(seed), 5.0);
        eprintln!("tilt after 1 s: cold {cold1:.2}°, warm {warm1:.2}°; after 5 s: cold {cold5:.2}°, warm {warm5:.2}°");
        assert_eq!(how_cold, WarmStart::Cold);
        assert!(matches!(how_warm, WarmStart::Used { off_deg } if (off_deg - (2.0f64 / 9.8).atan().to_degrees()).abs() < 0.1), "{how_warm:?}");
        // Cold, the running mean takes the acceleration for a tilt of
        // atan(2 / 9.8) = 11.5° at once; the saved state holds it back, by
        // its weight of `warm_start_s` seconds against the seconds since.
        assert!(cold1 > 10.0, "cold start tilted only {cold1:.2}°");
        assert!(warm1 < 0.5 * cold1 && warm5 < 0.7 * cold5, "warm start: {warm1:.2}° / {warm5:.2}°");
    }

    /// Levelling error, degrees, of a unit levelled for 60 s at rest with
    /// up `before`, then, after a gap ([`Leveler::restart`]), `secs` of a
    /// car accelerating at 2 m/s² with up `after`; and the gap restarts.
    fn tilt_after_a_gap(cfg: LevelConfig, before: Vector3<f64>, after: Vector3<f64>, secs: f64) -> (f64, (u32, u32)) {
        let mut lv = Leveler::new(cfg);
        for _ in 0..1200 {
            lv.update((before * 9.8).into(), [0.0; 3], 0.05);
        }
        lv.restart();
        accelerate(&mut lv, after, secs);
        (lv.up().angle(&after).to_degrees(), lv.gap_restarts())
    }

    #[test]
    fn a_gap_keeps_the_up_direction_unless_the_box_was_tilted() {
        let up = Vector3::new(0.1, -0.05, 1.0).normalize();
        let cold_cfg = LevelConfig { restart_weight_s: 0.0, ..LevelConfig::default() };
        // Not re-tilted: the first sample after the gap (11.5° off, the
        // car's acceleration) is within 15° of the old up, which is kept
        // with 10 s of weight instead of taking the sample for up.
        let (kept1, how) = tilt_after_a_gap(LevelConfig::default(), up, up, 1.0);
        let (cold1, how_cold) = tilt_after_a_gap(cold_cfg, up, up, 1.0);
        let (kept5, _) = tilt_after_a_gap(LevelConfig::default(), up, up, 5.0);
        let (cold5, _) = tilt_after_a_gap(cold_cfg, up, up, 5.0);
        eprintln!("after a gap, tilt at 1 s: kept {kept1:.2}°, cold {cold1:.2}°; at 5 s: kept {kept5:.2}°, cold {cold5:.2}°");
        assert_eq!((how, how_cold), ((1, 0), (0, 0)));
        assert!(cold1 > 10.0, "a cold restart tilted only {cold1:.2}°: the test does not exercise it");
        assert!(kept1 < 0.5 * cold1 && kept5 < 0.7 * cold5, "kept: {kept1:.2}° / {kept5:.2}°, cold {cold1:.2}° / {cold5:.2}°");
        // Re-tilted by 30° in the gap: the old up is dropped, and the
        // restart is as cold as with a weight of 0.
        let tilted = Vector3::new(0.0, 0.5, 0.866).normalize();
        let (dropped, how) = tilt_after_a_gap(LevelConfig::default(), tilted, up, 3.0);
        let (cold, _) = tilt_after_a_gap(cold_cfg, tilted, up, 3.0);
        assert_eq!(how, (0, 1));
        assert_eq!(dropped, cold, "a dropped up direction must leave a cold start");
        // The log line names both kinds.
        let mut lv = Leveler::new(LevelConfig::default());
        assert_eq!(lv.describe_gap_restarts(), None);
        lv.update((up * 9.8).into(), [0.0; 3], 0.05);
        for dir in [up, tilted] {
            lv.restart();
            lv.update((dir * 9.8).into(), [0.0; 3], 0.05);
        }
        assert_eq!(lv.gap_restarts(), (1, 1));
        let line = lv.describe_gap_restarts().unwrap_or_default();
        assert_eq!(line, "levelling restarted after 2 gaps over 5 s: 1 kept the up direction from before the gap, 1 started cold (the first sample was over 15° from the old up: re-mounted or tilted?)");
        // A smaller re-tilt in the gap (to 8° about x, 12.6° from the old
        // up) keeps the old up, and is followed within tens of seconds: the
        // old up weighs 10 s, not the minute it had averaged (without a
        // restart the 60 s time constant would leave most of it after 30 s).
        let small = Vector3::new(0.0, 8f64.to_radians().sin(), 8f64.to_radians().cos());
        let off_after_30_s = |restart: bool| {
            let mut lv = Leveler::new(LevelConfig::default());
            for _ in 0..1200 {
                lv.update((up * 9.8).into(), [0.0; 3], 0.05);
            }
            if restart {
                lv.restart();
            }
            lv.update((small * 9.8).into(), [0.0; 3], 0.0);
            for _ in 0..600 {
                lv.update((small * 9.8).into(), [0.0; 3], 0.05);
            }
            (lv.up().angle(&small).to_degrees(), lv.gap_restarts())
        };
        let ((restarted, how), (unrestarted, _)) = (off_after_30_s(true), off_after_30_s(false));
        assert_eq!(how, (1, 0));
        // About a running mean's 10 s of the old up against 31 s of the new
        // (3.1°; the filter's bias term slows it a little).
        eprintln!("30 s after a re-tilt: {restarted:.2}° off, {unrestarted:.2}° without the restart");
        assert!(restarted < 4.5 && unrestarted > 6.5, "30 s after a re-tilt {restarted:.2}° off, {unrestarted:.2}° without the restart");
    }

    #[test]
    fn a_saved_state_far_from_the_first_sample_is_not_used() {
        // The box was tilted 30° in its holder while it was off.
        let up = Vector3::new(0.0, 0.0, 1.0);
        let seed = LevelState { up: Vector3::new(0.0, 0.5, 0.866).normalize().into(), g_m_s2: 9.8, levelled_s: 60.0 };
        let (cold, _) = tilt_after_accelerating(up, None, 3.0);
        let (warm, how) = tilt_after_accelerating(up, Some(seed), 3.0);
        // 30° of tilt, plus what the first sample's acceleration adds.
        assert!(matches!(how, WarmStart::Rejected { off_deg } if off_deg > 25.0), "{how:?}");
        assert_eq!(cold, warm, "a rejected state must leave a cold start");
        assert!(how.to_string().contains("not used"), "{how}");
        // warm_start_s = 0: the state is never used.
        let mut lv = Leveler::new(LevelConfig { warm_start_s: 0.0, ..LevelConfig::default() });
        lv.warm_start(LevelState { up: up.into(), g_m_s2: 9.8, levelled_s: 60.0 });
        lv.update([0.0, 0.0, 9.8], [0.0; 3], 0.0);
        assert_eq!(lv.warm_start_outcome(), WarmStart::Cold);
    }

    #[test]
    fn the_state_appears_after_30_s_and_round_trips_through_a_file() {
        let mut lv = Leveler::new(LevelConfig::default());
        let mut steps = 0;
        while lv.state().is_none() {
            lv.update([0.3, 0.0, 9.8], [0.0; 3], if steps == 0 { 0.0 } else { 0.05 });
            steps += 1;
            assert!(steps < 2000, "no state after 100 s");
        }
        let t = (steps - 1) as f64 * 0.05;
        assert!((t - LEVEL_STATE_MIN_S).abs() < 0.1, "a state after {t} s");
        let st = lv.state().unwrap();
        assert!((Vector3::from(st.up) - Vector3::new(0.3, 0.0, 9.8).normalize()).norm() < 1e-6);
        let dir = std::env::temp_dir().join(format!("mountnet-level-{}", std::process::id()));
        let path = dir.join("sub").join("level.json");
        assert_eq!(LevelState::load(&path), Ok(None), "a missing file is the first start");
        st.save(&path).unwrap();
        let back = LevelState::load(&path).unwrap().unwrap();
        assert!((Vector3::from(back.up) - Vector3::from(st.up)).norm() < 1e-12 && (back.g_m_s2 - st.g_m_s2).abs() < 1e-12 && back.levelled_s == st.levelled_s, "{back:?} against {st:?}");
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.contains("\"format\": \"mountnet-level-state\"") && text.contains("\"version\": 1"), "{text}");
        assert!(!dir.join("sub").join("level.json.tmp").exists(), "the temporary file was left behind");
        // Bad files: each error names the file and the problem.
        let bad = |content: &str| {
            std::fs::write(&path, content).unwrap();
            LevelState::load(&path).unwrap_err()
        };
        let e = bad("garbage");
        assert!(e.starts_with(&path.display().to_string()) && e.contains("not a level-state file"), "{e}");
        let e = bad(&text.replace("\"version\": 1", "\"version\": 2"));
        assert!(e.contains("version 2 (this build reads version 1)"), "{e}");
        let e = bad(&text.replace("mountnet-level-state", "something-else"));
        assert!(e.contains("format \"something-else\""), "{e}");
        let e = bad(r#"{"format": "mountnet-level-state", "version": 1, "up": [0.0, 0.0, 2.0], "g_m_s2": 9.8, "levelled_s": 40.0}"#);
        assert!(e.contains("up = [0.0, 0.0, 2.0]: must be a unit vector"), "{e}");
        let e = bad(r#"{"format": "mountnet-level-state", "version": 1, "up": [0.0, 0.0, 1.0], "g_m_s2": 1.0, "levelled_s": 40.0}"#);
        assert!(e.contains("g_m_s2 = 1: must be from 5 to 15"), "{e}");
        let e = LevelState::load(&dir).unwrap_err();
        assert!(e.starts_with(&dir.display().to_string()), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_partial_level_table_keeps_the_other_defaults() {
        let cfg: crate::pipeline::PipelineConfig = serde_json::from_str(r#"{"preprocess": {"level": {"bias_memory_s": 10.0}}}"#).unwrap();
        assert_eq!(cfg.preprocess.level, LevelConfig { bias_memory_s: 10.0, ..LevelConfig::default() });
    }

    #[test]
    fn check_names_the_bad_key() {
        assert_eq!(LevelConfig::default().check(), Ok(()));
        assert_eq!(LevelConfig { bias_memory_s: -1.0, ..LevelConfig::default() }.check(), Err("preprocess.level.bias_memory_s = -1: must be a number, 0 or more".into()));
        assert!(LevelConfig { still_bias_memory_s: f64::NAN, ..LevelConfig::default() }.check().unwrap_err().starts_with("preprocess.level.still_bias_memory_s = NaN"));
        assert!(LevelConfig { tau_s: 0.0, ..LevelConfig::default() }.check().unwrap_err().starts_with("preprocess.level.tau_s = 0"));
        assert!(LevelConfig { warm_start_s: -1.0, ..LevelConfig::default() }.check().unwrap_err().starts_with("preprocess.level.warm_start_s = -1"));
        assert!(LevelConfig { restart_weight_s: f64::INFINITY, ..LevelConfig::default() }.check().unwrap_err().starts_with("preprocess.level.restart_weight_s = inf"));
        assert_eq!(LevelConfig { warm_start_max_deg: 100.0, ..LevelConfig::default() }.check(), Err("preprocess.level.warm_start_max_deg = 100: must be from 0 to 90 degrees".into()));
    }

    #[test]
    fn follows_slow_tilt_with_gyro_not_accelerations() {
        let mut lv = Leveler::new(LevelConfig::default());
        let dt = 0.05;
        // Two minutes at rest: the gain is at its steady state.
        for _ in 0..2400 {
            lv.update([0.0, 0.0, 9.8], [0.0; 3], dt);
        }
        // 4 s of 2 m/s² forward acceleration: the tilt estimate barely moves.
        for _ in 0..80 {
            lv.update([2.0, 0.0, 9.8], [0.0; 3], dt);
        }
        let tilt = lv.up().angle(&Vector3::z()).to_degrees();
        assert!(tilt < 1.0, "followed the acceleration: {tilt}°");
        // A re-mount: the sensor turns 20° about x over 2 s; gyro and gravity agree.
        let steps = 40;
        let rate = 20f64.to_radians() / (steps as f64 * dt);
        for k in 1..=steps {
            let ang = rate * dt * k as f64;
            let g = Rotation3::from_axis_angle(&Vector3::x_axis(), -ang) * Vector3::new(0.0, 0.0, 9.8);
            lv.update([g.x, g.y, g.z], [rate, 0.0, 0.0], dt);
        }
        let want = Rotation3::from_axis_angle(&Vector3::x_axis(), -20f64.to_radians()) * Vector3::z();
        let err = lv.up().angle(&want).to_degrees();
        assert!(err < 1.5, "did not follow the re-mount: {err}°");
    }
}
