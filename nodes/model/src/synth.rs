//! Synthetic drives for pretraining: a kinematic vehicle model (speed profile,
//! corners, curves, lane changes, roundabouts, grades, suspension roll/pitch,
//! road and engine vibration) seen through a MEMS IMU model (white noise,
//! turn-on bias, bias random walk, scale error, residual tilt, 16-bit LSB).
//!
//! Frames: vehicle x forward, y left, z up. Roll is about x, pitch about y
//! (positive = nose down), yaw about z (positive = left turn). The sensor is
//! mounted with yaw 0 and a small random roll/pitch tilt.

use mountnet_core::drive::{Drive, DriveMeta};
use mountnet_core::message::ImuSample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

const G: f64 = 9.80665;
/// Upper bound on the number of samples one call to [`synth_drive`] generates.
pub const MAX_SAMPLES: usize = 10_000_000;

/// Parameters of the synthetic drive generator.
///
/// Any value is accepted: [`SynthConfig::sanitized`] clamps each field into its
/// supported range (non-finite values fall back to the default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SynthConfig {
    /// Drive length, s.
    pub duration_s: f64,
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// Highest cruise speed (highway drives), m/s.
    pub max_speed: f64,
    /// Highest cruise speed of urban drives, m/s.
    pub urban_speed: f64,
    /// Probability that a drive is a highway drive rather than an urban one.
    pub highway_prob: f64,
    /// Strongest driver acceleration, m/s².
    pub max_accel: f64,
    /// Strongest driver braking, m/s² (positive).
    pub max_decel: f64,
    /// Lateral acceleration limit, m/s²; turns are taken slower to respect it.
    pub max_lat_acc: f64,
    /// Relative weight of 90° corners among manoeuvres (urban; a sixth on highways).
    pub turn_prob: f64,
    /// Relative weight of stops among manoeuvres (urban; a sixth on highways).
    pub stop_prob: f64,
    /// Mean stop length, s (exponential, clamped to 2–120 s).
    pub stop_mean_s: f64,
    /// Cruise speed fluctuation, m/s rms.
    pub speed_jitter: f64,
    /// Largest road grade (rise over run); the grade process has std `grade_max / 2`.
    pub grade_max: f64,
    /// Correlation length of the grade along the road, m.
    pub grade_corr_m: f64,
    /// Body roll per m/s² of lateral acceleration, degrees (outward in turns).
    pub roll_gain_deg: f64,
    /// Body pitch per m/s² of longitudinal acceleration, degrees (nose down when braking).
    pub pitch_gain_deg: f64,
    /// Time constant of each of the two suspension lag stages, s.
    pub body_tau_s: f64,
    /// Vertical road vibration at 30 m/s, m/s² rms (5–20 Hz band, linear in speed).
    pub road_vib: f64,
    /// Engine vibration amplitude on z, m/s² (also idling at stops).
    pub engine_vib: f64,
    /// Accelerometer white noise, m/s² rms per sample.
    pub acc_noise: f64,
    /// Gyroscope white noise, rad/s rms per sample.
    pub gyro_noise: f64,
    /// Accelerometer turn-on bias bound, m/s² (uniform per axis).
    pub acc_bias: f64,
    /// Gyroscope turn-on bias bound, rad/s (uniform per axis).
    pub gyro_bias: f64,
    /// Accelerometer bias random walk, m/s² per √s.
    pub acc_bias_walk: f64,
    /// Gyroscope bias random walk, rad/s per √s.
    pub gyro_bias_walk: f64,
    /// Per-axis scale-factor error bound (0.01 = ±1 %).
    pub scale_error: f64,
    /// Largest residual mounting tilt (roll/pitch combined), degrees; mount yaw stays 0.
    pub residual_tilt_deg: f64,
    /// Accelerometer LSB, m/s² (0 disables quantisation; default 16-bit ±8 g).
    pub acc_lsb: f64,
    /// Gyroscope LSB, rad/s (0 disables quantisation; default 16-bit ±500 °/s).
    pub gyro_lsb: f64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        Self {
            duration_s: 300.0, rate_hz: 100.0, max_speed: 30.0, urban_speed: 15.0,
            highway_prob: 0.3, max_accel: 2.5, max_decel: 4.0, max_lat_acc: 4.0,
            turn_prob: 0.3, stop_prob: 0.3, stop_mean_s: 12.0, speed_jitter: 0.4,
            grade_max: 0.05, grade_corr_m: 400.0, roll_gain_deg: 1.0, pitch_gain_deg: 0.6,
            body_tau_s: 0.3, road_vib: 0.5, engine_vib: 0.05, acc_noise: 0.03,
            gyro_noise: 0.003, acc_bias: 0.1, gyro_bias: 0.01, acc_bias_walk: 5e-4,
            gyro_bias_walk: 5e-5, scale_error: 0.01, residual_tilt_deg: 3.0,
            acc_lsb: 16.0 * G / 65536.0, gyro_lsb: (1000.0f64 / 65536.0).to_radians(),
        }
    }
}

impl SynthConfig {
    /// A copy with every field finite and inside its supported range.
    pub fn sanitized(&self) -> Self {
        let (d, mut c) = (Self::default(), self.clone());
        macro_rules! fix { ($($f:ident $lo:literal $hi:expr),* $(,)?) => { $(
            c.$f = if c.$f.is_finite() { c.$f.clamp($lo, $hi) } else { d.$f };
        )* } }
        fix!(duration_s 0.0 1e6, rate_hz 1.0 2000.0, max_speed 3.0 70.0, highway_prob 0.0 1.0);
        fix!(urban_speed 3.0 c.max_speed, max_accel 0.1 10.0, max_decel 0.1 15.0, max_lat_acc 1.0 12.0);
        fix!(turn_prob 0.0 10.0, stop_prob 0.0 10.0, stop_mean_s 0.0 600.0, speed_jitter 0.0 5.0);
        fix!(grade_max 0.0 0.3, grade_corr_m 10.0 1e5, roll_gain_deg 0.0 10.0, pitch_gain_deg 0.0 10.0);
        fix!(body_tau_s 0.01 10.0, road_vib 0.0 20.0, engine_vib 0.0 10.0, acc_noise 0.0 10.0);
        fix!(gyro_noise 0.0 1.0, acc_bias 0.0 10.0, gyro_bias 0.0 1.0, acc_bias_walk 0.0 1.0);
        fix!(gyro_bias_walk 0.0 0.1, scale_error 0.0 0.5, residual_tilt_deg 0.0 45.0);
        fix!(acc_lsb 0.0 1.0, gyro_lsb 0.0 0.1);
        c
    }
}

/// Generate one drive with mounting yaw 0 (sensor x forward, y left, z up,
/// before residual tilt), deterministic in `seed`. The route and the sensor
/// noise use separate random streams, so noise settings do not change the route.
pub fn synth_drive(cfg: &SynthConfig, seed: u64) -> Drive {
    let c = cfg.sanitized();
    let n = ((c.duration_s * c.rate_hz).round() as usize).min(MAX_SAMPLES);
    let mut sim = Sim::new(c.clone(), seed);
    let (mut samples, mut speed) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        let (acc, gyro, v) = sim.step();
        let t_ns = (i as f64 * 1e9 / c.rate_hz).round() as u64;
        samples.push(ImuSample { t_ns, seq: i as u64, acc, gyro, flags: 0 });
        speed.push(v);
    }
    let meta = DriveMeta {
        name: format!("synth-{seed}"), source: "mountnet synthetic vehicle model".into(),
        license: "MIT OR Apache-2.0".into(), attribution: String::new(), rate_hz: c.rate_hz,
        frame: "x forward, y left, z up".into(), mount_yaw_deg: Some(0.0), mount_known: true, ref_mount_yaw_deg: None,
    };
    Drive { meta, samples, speed }
}

/// Express `v` in a frame rotated by pitch (about y) then roll (about x): Rx(roll)ᵀ·Ry(pitch)ᵀ·v.
fn to_body(v: [f64; 3], roll: f64, pitch: f64) -> [f64; 3] {
    let (sp, cp, sr, cr) = (pitch.sin(), pitch.cos(), roll.sin(), roll.cos());
    let (x, z) = (cp * v[0] - sp * v[2], sp * v[0] + cp * v[2]);
    [x, cr * v[1] + sr * z, -sr * v[1] + cr * z]
}

/// Seeded random source with the few draws the model needs.
struct Rnd(ChaCha8Rng);

impl Rnd {
    fn new(seed: u64, stream: u64) -> Self {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        r.set_stream(stream);
        Self(r)
    }
    fn u(&mut self, a: f64, b: f64) -> f64 { a + (b - a) * self.0.gen::<f64>() }
    fn n(&mut self) -> f64 { self.0.sample(StandardNormal) }
    fn sign(&mut self) -> f64 { if self.0.gen::<bool>() { 1.0 } else { -1.0 } }
}

/// Unit-variance band-pass noise: an AR(2) resonator driven by white noise.
#[derive(Clone, Copy)]
struct Reson { a1: f64, a2: f64, gain: f64, y1: f64, y2: f64 }

impl Reson {
    fn new(f0: f64, bw: f64, rate: f64) -> Self {
        let w0 = 2.0 * PI * f0.min(0.4 * rate) / rate;
        let r = (1.0 - PI * bw / rate).clamp(0.05, 0.95);
        let (a1, a2) = (2.0 * r * w0.cos(), -r * r);
        let var = (1.0 - a2) / ((1.0 + a2) * ((1.0 - a2).powi(2) - a1 * a1));
        Self { a1, a2, gain: 1.0 / var.sqrt(), y1: 0.0, y2: 0.0 }
    }
    fn step(&mut self, x: f64) -> f64 {
        let y = self.a1 * self.y1 + self.a2 * self.y2 + x;
        (self.y2, self.y1) = (self.y1, y);
        y * self.gain
    }
}

/// One piece of the route plan.
#[derive(Clone, Copy, Debug)]
enum Leg {
    /// Stand still for this many seconds (after coming to rest).
    Stop(f64),
    /// Change speed to this value (0 = brake to a stop); done when reached.
    Speed(f64),
    /// Hold this speed (with jitter) for `.1` seconds.
    Cruise(f64, f64),
    /// Curvature `k·sin²(πu)` (or `k·sin(2πu)` if `wave`) over `len` metres at speed `v`.
    Curve { v: f64, k: f64, len: f64, wave: bool },
}

/// The driver: plans manoeuvres as short sequences of legs.
struct Planner { legs: [Leg; 5], n: usize, i: usize, t0: f64, s0: f64, v_cruise: f64, highway: bool, acc: f64, brk: f64 }

impl Planner {
    fn new(c: &SynthConfig, r: &mut Rnd) -> Self {
        let highway = r.u(0.0, 1.0) < c.highway_prob;
        let mut p = Self { legs: [Leg::Stop(0.0); 5], n: 0, i: 0, t0: 0.0, s0: 0.0, v_cruise: 0.0, highway, acc: 1.0, brk: 1.0 };
        p.v_cruise = p.draw_cruise(c, r);
        p.style(c, r);
        p.push(Leg::Stop(r.u(3.0, 10.0))); // parked at the start
        p.corner(c, r, 10.0); // pull out of the parking place
        p
    }
    fn push(&mut self, l: Leg) {
        if self.n < self.legs.len() { self.legs[self.n] = l; self.n += 1; }
    }
    fn draw_cruise(&self, c: &SynthConfig, r: &mut Rnd) -> f64 {
        if self.highway { c.max_speed * r.u(0.75, 1.0) } else { c.urban_speed * r.u(0.6, 1.0) }
    }
    fn style(&mut self, c: &SynthConfig, r: &mut Rnd) {
        self.acc = c.max_accel * r.u(0.5, 1.0);
        self.brk = c.max_decel * r.u(0.4, 1.0);
    }
    /// Replace the leg buffer with the next randomly chosen manoeuvre.
    fn plan(&mut self, c: &SynthConfig, r: &mut Rnd) {
        (self.n, self.i) = (0, 0);
        self.style(c, r);
        let h = if self.highway { 1.0 / 6.0 } else { 1.0 };
        let w = [c.stop_prob * h, c.turn_prob * h, 0.08 * h, 0.15, if self.highway { 0.3 } else { 0.05 }, 0.25];
        let (mut x, mut k) = (r.u(0.0, w.iter().sum()), 0);
        while k < 5 && x >= w[k] { x -= w[k]; k += 1; }
        match k {
            0 => {
                self.push(Leg::Speed(0.0));
                self.push(Leg::Stop((-c.stop_mean_s * (1.0 - r.u(0.0, 1.0)).ln()).clamp(2.0, 120.0)));
            }
            1 => { let rad = r.u(8.0, 25.0); self.corner(c, r, rad) }
            2 => self.roundabout(c, r),
            3 => self.curve(c, r),
            4 => self.lane_change(r),
            _ => {
                if r.u(0.0, 1.0) < 0.5 { self.v_cruise = self.draw_cruise(c, r); }
                self.push(Leg::Cruise(self.v_cruise, r.u(5.0, 30.0)));
            }
        }
    }
    /// Slow down, turn about 90° left or right on radius `rad`, drive off.
    fn corner(&mut self, c: &SynthConfig, r: &mut Rnd, rad: f64) {
        let v = (0.7 * c.max_lat_acc * rad).sqrt().min(self.v_cruise).max(2.0);
        let dpsi = r.u(80.0, 100.0).to_radians();
        self.push(Leg::Speed(v));
        self.push(Leg::Curve { v, k: r.sign() / rad, len: 2.0 * dpsi * rad, wave: false });
        self.push(Leg::Cruise(self.v_cruise, r.u(3.0, 10.0)));
    }
    /// Right-hand-traffic roundabout: deflect right, circle left, exit right.
    fn roundabout(&mut self, c: &SynthConfig, r: &mut Rnd) {
        let rad = r.u(12.0, 25.0);
        let v = (0.6 * c.max_lat_acc * rad).sqrt().min(9.0).min(self.v_cruise).max(2.0);
        let (dev, circ) = (30f64.to_radians(), r.u(120.0, 330.0).to_radians());
        self.push(Leg::Speed(v));
        self.push(Leg::Curve { v, k: -1.0 / rad, len: 2.0 * dev * rad, wave: false });
        self.push(Leg::Curve { v, k: 1.0 / rad, len: 2.0 * circ * rad, wave: false });
        self.push(Leg::Curve { v, k: -1.0 / rad, len: 2.0 * dev * rad, wave: false });
        self.push(Leg::Cruise(self.v_cruise, r.u(3.0, 8.0)));
    }
    /// A road curve of 15–120° at cruise speed, lateral acceleration 0.5–0.6·limit.
    fn curve(&mut self, c: &SynthConfig, r: &mut Rnd) {
        let k = (r.u(0.5, 0.6 * c.max_lat_acc) / self.v_cruise.powi(2)).min(1.0 / 15.0);
        let v = self.v_cruise.min((0.9 * c.max_lat_acc / k).sqrt());
        let dpsi = r.u(15.0, 120.0).to_radians();
        self.push(Leg::Speed(v));
        self.push(Leg::Curve { v, k: r.sign() * k, len: 2.0 * dpsi / k, wave: false });
    }
    /// A 3.5 m lane change over 3–6 s (S-shaped curvature), only above 8 m/s.
    fn lane_change(&mut self, r: &mut Rnd) {
        let v = self.v_cruise;
        if v < 8.0 { return self.push(Leg::Cruise(v, r.u(5.0, 15.0))); }
        let len = v * r.u(3.0, 6.0);
        self.push(Leg::Speed(v));
        self.push(Leg::Curve { v, k: r.sign() * 2.0 * PI * 3.5 / (len * len), len, wave: true });
    }
    fn done(&self, l: Leg, t: f64, s: f64, v: f64) -> bool {
        let (dt, ds) = (t - self.t0, s - self.s0);
        match l {
            Leg::Stop(d) => v <= 0.0 && dt >= d,
            Leg::Speed(x) if x <= 0.0 => v <= 0.0,
            Leg::Speed(x) => (v - x).abs() < 0.3 || dt > 60.0,
            Leg::Cruise(_, d) => dt >= d,
            Leg::Curve { len, .. } => ds >= len || dt > 300.0,
        }
    }
    /// The active leg at time `t`, distance `s`, speed `v`, advancing the plan.
    fn leg(&mut self, c: &SynthConfig, r: &mut Rnd, t: f64, s: f64, v: f64) -> Leg {
        for _ in 0..4 {
            if self.i >= self.n { self.plan(c, r); }
            let l = self.legs[self.i];
            if !self.done(l, t, s, v) { return l; }
            (self.i, self.t0, self.s0) = (self.i + 1, t, s);
        }
        self.legs[self.i.min(self.n - 1)]
    }
    /// Target speed, path curvature and whether cruise jitter applies.
    fn target(&self, l: Leg, s: f64) -> (f64, f64, bool) {
        match l {
            Leg::Stop(_) => (0.0, 0.0, false),
            Leg::Speed(x) => (x, 0.0, false),
            Leg::Cruise(x, _) => (x, 0.0, true),
            Leg::Curve { v, k, len, wave } => {
                let u = ((s - self.s0) / len.max(1e-3)).clamp(0.0, 1.0);
                (v, k * if wave { (2.0 * PI * u).sin() } else { (PI * u).sin().powi(2) }, false)
            }
        }
    }
}

/// The MEMS sensor: residual tilt, scale error, bias + walk, noise, quantisation.
struct Imu { scale: [f64; 6], bias: [f64; 6], walk: [f64; 6], sd: [f64; 6], tilt: [f64; 2], lsb: [f64; 2] }

impl Imu {
    fn new(c: &SynthConfig, r: &mut Rnd) -> Self {
        let (mag, az) = (r.u(0.0, c.residual_tilt_deg).to_radians(), r.u(0.0, 2.0 * PI));
        let mut m = Self { scale: [0.0; 6], bias: [0.0; 6], walk: [0.0; 6], sd: [0.0; 6], tilt: [mag * az.cos(), mag * az.sin()], lsb: [c.acc_lsb, c.gyro_lsb] };
        for j in 0..6 {
            let acc = j < 3;
            m.scale[j] = r.u(-c.scale_error, c.scale_error);
            let b = if acc { c.acc_bias } else { c.gyro_bias };
            m.bias[j] = r.u(-b, b);
            m.walk[j] = if acc { c.acc_bias_walk } else { c.gyro_bias_walk };
            m.sd[j] = if acc { c.acc_noise } else { c.gyro_noise };
        }
        m
    }
    fn measure(&mut self, f: [f64; 3], w: [f64; 3], r: &mut Rnd, sqdt: f64) -> ([f32; 3], [f32; 3]) {
        let (fs, ws) = (to_body(f, self.tilt[0], self.tilt[1]), to_body(w, self.tilt[0], self.tilt[1]));
        let mut out = [0f32; 6];
        for (j, o) in out.iter_mut().enumerate() {
            let x = if j < 3 { fs[j] } else { ws[j - 3] };
            self.bias[j] += self.walk[j] * sqdt * r.n();
            let y = x * (1.0 + self.scale[j]) + self.bias[j] + self.sd[j] * r.n();
            let lsb = self.lsb[j / 3];
            *o = if lsb > 0.0 { ((y / lsb).round().clamp(-32768.0, 32767.0) * lsb) as f32 } else { y as f32 };
        }
        ([out[0], out[1], out[2]], [out[3], out[4], out[5]])
    }
}

/// Vehicle state and per-drive parameters.
struct Sim {
    c: SynthConfig, dt: f64, plan: Planner, route: Rnd, noise: Rnd, imu: Imu,
    t: f64, v: f64, a: f64, s: f64, jit: f64, wander: f64, gt: f64, grade: f64, pitch_road: f64,
    roll: [f64; 2], pitch: [f64; 2], alpha: f64, roll_k: f64, pitch_k: f64, rough: f64, phase: f64, vib: [Reson; 6],
}

impl Sim {
    fn new(c: SynthConfig, seed: u64) -> Self {
        let (mut route, mut noise) = (Rnd::new(seed, 0), Rnd::new(seed, 1));
        let dt = 1.0 / c.rate_hz;
        let plan = Planner::new(&c, &mut route);
        let grade = (0.5 * c.grade_max * route.n()).clamp(-c.grade_max, c.grade_max);
        let (roll_k, pitch_k) = (c.roll_gain_deg.to_radians() * route.u(0.7, 1.3), c.pitch_gain_deg.to_radians() * route.u(0.7, 1.3));
        let imu = Imu::new(&c, &mut noise);
        let (rough, phase) = (noise.u(0.5, 1.5), noise.u(0.0, 2.0 * PI));
        let vib = [Reson::new(12.0, 15.0, c.rate_hz); 6];
        let alpha = 1.0 - (-dt / c.body_tau_s).exp();
        Self { dt, plan, route, noise, imu, t: 0.0, v: 0.0, a: 0.0, s: 0.0, jit: 0.0, wander: 0.0, gt: grade, grade,
            pitch_road: -grade.atan(), roll: [0.0; 2], pitch: [0.0; 2], alpha, roll_k, pitch_k, rough, phase, vib, c }
    }
    /// Advance one sample: (acc, gyro, true speed).
    fn step(&mut self) -> ([f32; 3], [f32; 3], f32) {
        let leg = self.plan.leg(&self.c, &mut self.route, self.t, self.s, self.v);
        let (vt, k, cruise) = self.plan.target(leg, self.s);
        self.ou_step();
        let (s_old, v_old) = (self.s, self.v);
        let a_lon = self.longitudinal(vt + if cruise { self.jit } else { 0.0 }, k);
        let yaw_rate = self.v * (k + self.wander / self.v.max(5.0).powi(2));
        let (th_road, th_road_rate) = self.grade_step(self.s - s_old);
        let body = self.body(self.v * yaw_rate, a_lon);
        let (f, w) = self.kinematics(a_lon, 0.5 * (v_old + self.v), yaw_rate, th_road, th_road_rate, body);
        let (acc, gyro) = self.imu.measure(f, w, &mut self.noise, self.dt.sqrt());
        self.t += self.dt;
        (acc, gyro, self.v as f32)
    }
    /// Cruise speed jitter (τ 4 s) and lateral wander (0.1 m/s² rms, τ 5 s).
    fn ou_step(&mut self) {
        let (e4, e5) = ((-self.dt / 4.0).exp(), (-self.dt / 5.0).exp());
        self.jit = self.jit * e4 + self.c.speed_jitter * (1.0 - e4 * e4).sqrt() * self.route.n();
        self.wander = self.wander * e5 + 0.1 * (1.0 - e5 * e5).sqrt() * self.route.n();
    }
    /// Jerk-limited driver acceleration toward `vt`; returns the realised dv/dt.
    fn longitudinal(&mut self, vt: f64, k: f64) -> f64 {
        let (v, dt, p) = (self.v, self.dt, &self.plan);
        let mut ad = if vt <= 0.0 {
            if v <= 0.0 { 0.0 } else { -(0.8 * v).clamp(0.6, p.brk.max(0.6)) }
        } else {
            (0.7 * (vt - v)).clamp(-p.brk, p.acc)
        };
        if v * v * k.abs() > self.c.max_lat_acc { ad = ad.min(-p.brk); }
        self.a += (ad - self.a).clamp(-6.0 * dt, 3.0 * dt); // braking onset sharper
        let vn = (v + self.a * dt).max(0.0);
        self.s += 0.5 * (v + vn) * dt;
        self.v = vn;
        (vn - v) / dt
    }
    /// Road grade along distance: OU target, 50 m smoothing. Returns (pitch, pitch rate).
    fn grade_step(&mut self, ds: f64) -> (f64, f64) {
        let (gm, e) = (self.c.grade_max, (-ds / self.c.grade_corr_m).exp());
        self.gt = (self.gt * e + 0.5 * gm * (1.0 - e * e).sqrt() * self.route.n()).clamp(-gm, gm);
        self.grade += (self.gt - self.grade) * (1.0 - (-ds / 50.0).exp());
        let old = std::mem::replace(&mut self.pitch_road, -self.grade.atan());
        (self.pitch_road, (self.pitch_road - old) / self.dt)
    }
    /// Suspension roll/pitch, two first-order lags each. Returns [roll, roll rate, pitch, pitch rate].
    fn body(&mut self, a_lat: f64, a_lon: f64) -> [f64; 4] {
        let (al, old) = (self.alpha, (self.roll[1], self.pitch[1]));
        self.roll[0] += (self.roll_k * a_lat - self.roll[0]) * al;
        self.roll[1] += (self.roll[0] - self.roll[1]) * al;
        self.pitch[0] += (-self.pitch_k * a_lon - self.pitch[0]) * al;
        self.pitch[1] += (self.pitch[0] - self.pitch[1]) * al;
        [self.roll[1], (self.roll[1] - old.0) / self.dt, self.pitch[1], (self.pitch[1] - old.1) / self.dt]
    }
    /// Road (5–20 Hz, ∝ speed) and engine vibration: (acc, angular rate).
    fn vibration(&mut self) -> ([f64; 3], [f64; 3]) {
        const ROAD: [f64; 6] = [0.3, 0.3, 1.0, 0.04, 0.04, 0.015];
        const ENGINE: [f64; 6] = [0.4, 0.2, 1.0, 0.01, 0.01, 0.003];
        let road = self.c.road_vib * self.rough * self.v / 30.0;
        let fe = (13.0 + 0.6 * self.v).min(0.45 * self.c.rate_hz);
        self.phase = (self.phase + 2.0 * PI * fe * self.dt) % (2.0 * PI);
        let e = self.c.engine_vib * self.phase.sin();
        let mut o = [0.0; 6];
        for j in 0..6 { o[j] = road * ROAD[j] * self.vib[j].step(self.noise.n()) + e * ENGINE[j]; }
        ([o[0], o[1], o[2]], [o[3], o[4], o[5]])
    }
    /// Specific force and angular rate in the vehicle body frame.
    fn kinematics(&mut self, a_lon: f64, v: f64, yaw_rate: f64, th_road: f64, th_road_rate: f64, b: [f64; 4]) -> ([f64; 3], [f64; 3]) {
        let [phi, phi_rate, thb, thb_rate] = b;
        let (va, vw) = self.vibration();
        let a_road = [a_lon + va[0], v * yaw_rate + va[1], va[2] - v * th_road_rate];
        let th = th_road + thb;
        let (kin, grav) = (to_body(a_road, phi, thb), to_body([0.0, 0.0, G], phi, th));
        let f = [kin[0] + grav[0], kin[1] + grav[1], kin[2] + grav[2]];
        let (sp, cp, st, ct, thr) = (phi.sin(), phi.cos(), th.sin(), th.cos(), th_road_rate + thb_rate);
        let w = [phi_rate - yaw_rate * st + vw[0], thr * cp + yaw_rate * sp * ct + vw[1], -thr * sp + yaw_rate * cp * ct + vw[2]];
        (f, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn corr(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len().min(b.len()) as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for (x, y) in a.iter().zip(b) { sab += (x - ma) * (y - mb); saa += (x - ma).powi(2); sbb += (y - mb).powi(2); }
        sab / (saa * sbb).sqrt()
    }
    /// Centred moving average over `w` samples (removes the 5–20 Hz vibration).
    fn smooth(x: &[f64], w: usize) -> Vec<f64> {
        (0..x.len()).map(|i| { let (a, b) = (i.saturating_sub(w / 2), (i + w / 2 + 1).min(x.len())); x[a..b].iter().sum::<f64>() / (b - a) as f64 }).collect()
    }
    fn col(d: &Drive, f: impl Fn(&ImuSample) -> f32) -> Vec<f64> { d.samples.iter().map(|s| f(s) as f64).collect() }
    /// Indices that have been stationary for at least `n` samples.
    fn at_rest(d: &Drive, n: usize) -> Vec<usize> {
        let mut run = 0;
        (0..d.speed.len()).filter(|&i| { run = if d.speed[i] == 0.0 { run + 1 } else { 0 }; run > n }).collect()
    }
    fn cfgs() -> Vec<(SynthConfig, u64)> {
        let urban = SynthConfig { highway_prob: 0.0, ..Default::default() };
        let highway = SynthConfig { highway_prob: 1.0, ..Default::default() };
        let mut v: Vec<_> = (1..=4).map(|s| (SynthConfig::default(), s)).collect();
        v.extend([(urban.clone(), 11), (urban, 12), (highway.clone(), 21), (highway, 22)]);
        v
    }

    #[test]
    fn deterministic_per_seed() {
        let c = SynthConfig { duration_s: 60.0, ..Default::default() };
        let (a, b, d) = (synth_drive(&c, 7), synth_drive(&c, 7), synth_drive(&c, 8));
        assert_eq!(a.samples.len(), 6000);
        assert_eq!(a.samples, b.samples);
        assert_eq!(a.speed, b.speed);
        assert_ne!(a.samples, d.samples);
        assert_eq!((a.meta.name.as_str(), a.meta.mount_yaw_deg, a.meta.mount_known), ("synth-7", Some(0.0), true));
    }

    #[test]
    fn at_rest_reads_gravity_and_no_rotation() {
        for (c, seed) in cfgs() {
            let d = synth_drive(&c, seed);
            let idx = at_rest(&d, 100);
            assert!(idx.len() > 100, "seed {seed}: too little rest");
            let (mut sa, mut sg) = (0.0, 0.0);
            for &i in &idx {
                let s = &d.samples[i];
                let a = s.acc.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
                let g = s.gyro.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
                assert!((a - 9.81).abs() < 0.5 && g < 0.08, "seed {seed} sample {i}: |acc| {a}, |gyro| {g}");
                (sa, sg) = (sa + a, sg + g);
            }
            let n = idx.len() as f64;
            assert!((sa / n - 9.81).abs() < 0.3 && sg / n < 0.03, "seed {seed}: mean |acc| {}, |gyro| {}", sa / n, sg / n);
        }
    }

    /// Largest heading change within 40 s, degrees, from gyro z minus its at-rest mean.
    fn max_turn_deg(d: &Drive, rate: f64) -> f64 {
        let rest = at_rest(d, 100);
        let bias = rest.iter().map(|&i| d.samples[i].gyro[2] as f64).sum::<f64>() / rest.len().max(1) as f64;
        let mut psi = vec![0.0];
        for s in &d.samples { psi.push(psi[psi.len() - 1] + (s.gyro[2] as f64 - bias) / rate); }
        let w = (40.0 * rate) as usize;
        (0..psi.len() - w).map(|i| (psi[i + w] - psi[i]).abs()).fold(0.0, f64::max).to_degrees()
    }

    #[test]
    fn physics_is_consistent() {
        for (c, seed) in cfgs() {
            let d = synth_drive(&c, seed);
            let v: Vec<f64> = d.speed.iter().map(|x| *x as f64).collect();
            // a_lat = v·ω_z with y left: measured acc_y follows speed × gyro_z.
            let vw: Vec<f64> = d.samples.iter().zip(&v).map(|(s, v)| v * s.gyro[2] as f64).collect();
            let r_lat = corr(&col(&d, |s| s.acc[1]), &vw);
            assert!(r_lat > 0.8, "seed {seed}: corr(acc_y, v*gyro_z) = {r_lat}");
            // acc_x follows dv/dt (plus grade); 0.5 s average removes the vibration band.
            let dv: Vec<f64> = (0..v.len()).map(|i| (v[(i + 1).min(v.len() - 1)] - v[i.saturating_sub(1)]) * c.rate_hz / 2.0).collect();
            let r_lon = corr(&smooth(&col(&d, |s| s.acc[0]), 50), &dv);
            assert!(r_lon > 0.7, "seed {seed}: corr(acc_x, dv/dt) = {r_lon}");
            // Mean specific force near +z: residual tilt plus grade, bias and net acceleration.
            let m: Vec<f64> = (0..3).map(|k| col(&d, |s| s.acc[k]).iter().sum::<f64>() / v.len() as f64).collect();
            let ang = (m[2] / (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt()).acos().to_degrees();
            assert!(ang < c.residual_tilt_deg + 2.5, "seed {seed}: mean force {ang}° from +z");
            // Speed never negative, it drives, stops for 2 s and turns by more than 60°.
            assert!(v.iter().all(|v| *v >= 0.0) && v.iter().any(|v| *v > 5.0), "seed {seed}: speed range");
            assert!(!at_rest(&d, 200).is_empty(), "seed {seed}: no stop of 2 s");
            let turn = max_turn_deg(&d, c.rate_hz);
            assert!(turn > 60.0, "seed {seed}: largest 40 s heading change {turn}°");
            eprintln!("seed {seed}: r_lat {r_lat:.3} r_lon {r_lon:.3} tilt {ang:.2}° turn {turn:.0}° vmax {:.1}", v.iter().fold(0.0f64, |a, b| a.max(*b)));
        }
    }

    #[test]
    fn urban_drive_stops_after_moving() {
        let d = synth_drive(&SynthConfig { highway_prob: 0.0, ..Default::default() }, 5);
        let first_move = d.speed.iter().position(|v| *v > 3.0).expect("drives");
        assert!(at_rest(&d, 200).iter().any(|&i| i > first_move), "no stop after moving off");
    }

    #[test]
    fn any_config_is_safe() {
        let mut v = serde_json::to_value(SynthConfig::default()).unwrap();
        for x in [0.0, -1e300, 1e300] {
            v.as_object_mut().unwrap().values_mut().for_each(|f| *f = serde_json::json!(x));
            let c = SynthConfig { duration_s: 3.0, ..serde_json::from_value(v.clone()).unwrap() };
            let d = synth_drive(&c, 1);
            assert!(d.samples.iter().all(|s| s.acc.iter().chain(&s.gyro).all(|a| a.is_finite())), "x = {x}");
        }
        let nan = SynthConfig { duration_s: 2.0, rate_hz: f64::NAN, max_speed: f64::NAN, max_lat_acc: f64::INFINITY, body_tau_s: f64::NAN, ..Default::default() };
        assert_eq!(synth_drive(&nan, 3).samples.len(), 200);
        assert!(synth_drive(&SynthConfig { duration_s: f64::NEG_INFINITY, ..Default::default() }, 3).samples.len() == 30000);
        assert!(synth_drive(&SynthConfig { duration_s: -5.0, ..Default::default() }, 3).samples.is_empty());
    }

    #[test]
    #[ignore = "timing; run with --release --ignored --nocapture"]
    fn generation_time() {
        let t = std::time::Instant::now();
        let d = synth_drive(&SynthConfig::default(), 1);
        println!("300 s drive, {} samples: {:?}", d.samples.len(), t.elapsed());
    }
}
