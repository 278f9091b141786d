//! The WitMotion BWT61CL protocol on a real drive.
//!
//! Every sample of the bundled KITTI drive 2011_10_03_drive_0047 (100 Hz) is
//! encoded as the device would send it (accelerometer, gyroscope and angle
//! frames), the byte stream is damaged in known ways, parsed back, paired into
//! samples, and run through the whole pipeline:
//!
//! - garbage runs (seeded xorshift, no new dependencies) every 40–60 frames;
//! - frames with one flipped payload bit (a bit flip always breaks the
//!   byte-sum checksum), spread over the drive, 4 of each type;
//! - valid frames of a type the parser does not decode (0x54, magnetic field).
//!
//! For the counters to be predictable from the injection alone, the garbage
//! of the exact-count test holds no 0x55 and the damaged frames hold no 0x55
//! after their header: a 0x55 there would start a false candidate whose fate
//! depends on the bytes after it. (The unit tests cover 0x55-rich garbage
//! against an offline reference scan; `witmotion_garbage_with_false_headers` below runs
//! it on this drive.)
//!
//! Expected, from the injection: frames_ok = 3·N − damaged, bad_checksum =
//! damaged, unknown_type = injected 0x54 frames, garbage_bytes = injected
//! garbage + 11·damaged; a damaged accelerometer or gyroscope frame loses its
//! sample (the other frame of the pair is unpaired), a damaged angle frame
//! loses nothing; every value comes back within half a count.

use std::path::PathBuf;

use mountnet_core::mcap_io::read_drive_mcap;
use mountnet_core::message::{ImuSample, YawEstimate};
use mountnet_core::pipeline::{Pipeline, PipelineConfig};
use mountnet_core::witmotion::{
    checksum, encode_frame, encode_sample, Frame, FrameParser, JitterConfig, JitterFilter, PairerConfig, ParserStats,
    SamplePairer, TempScale, ACC_LSB_M_S2, FRAME_LEN, GYRO_LSB_RAD_S, HEADER,
};

const DRIVE: &str = "kitti_2011_10_03_drive_0047.mcap";
const TEMP_C: f32 = 31.4;

// ------------------------------------------------- allocation counting --

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

// ------------------------------------------------------------- helpers --

/// Deterministic xorshift64 generator.
struct Xorshift(u64);

impl Xorshift {
    fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.0 = x;
        x
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn load() -> Vec<ImuSample> {
    let path = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../recordings/")).join(DRIVE);
    let d = read_drive_mcap(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    assert!(d.samples.len() > 5000, "{DRIVE}: only {} samples", d.samples.len());
    d.samples
}

/// A damaged byte stream and what was done to it.
struct Stream {
    bytes: Vec<u8>,
    /// Host arrival time of each byte: the arrival time of its cycle.
    times: Vec<u64>,
    garbage_bytes: u64,
    /// 0x55 bytes among the garbage.
    garbage_headers: u64,
    unknown_frames: u64,
    /// (sample index, frame index 0 = accel, 1 = gyro, 2 = angle) of each damaged frame.
    damaged: Vec<(usize, usize)>,
}

impl Stream {
    fn push(&mut self, bytes: &[u8], t: u64) {
        self.bytes.extend_from_slice(bytes);
        self.times.extend(std::iter::repeat(t).take(bytes.len()));
    }
}

/// Choose the frames to damage: 4 of each type, spread over the drive, each
/// with one payload bit flipped and no 0x55 after the header.
fn plan_damage(samples: &[ImuSample], rng: &mut Xorshift) -> Vec<(usize, usize, [u8; FRAME_LEN])> {
    let n = samples.len();
    let mut plan = Vec::new();
    for i in 0..12 {
        let kind = i % 3;
        let mut k = n * (i + 1) / 13;
        loop {
            let mut f = encode_sample(&samples[k], TEMP_C)[kind];
            let byte = 2 + rng.below(8) as usize;
            f[byte] ^= 1u8 << rng.below(8);
            if !f[1..].contains(&HEADER) {
                assert_ne!(checksum(&f[..10]), f[10], "a bit flip always breaks the checksum");
                plan.push((k, kind, f));
                break;
            }
            k += 1;
        }
    }
    plan
}

/// Encode the drive as WitMotion frames, with damage. `latency(k)` is the
/// transfer delay of cycle k; `garbage_byte` draws one garbage byte.
fn build_stream(
    samples: &[ImuSample],
    seed: u64,
    mut latency: impl FnMut(usize) -> u64,
    garbage_byte: impl Fn(&mut Xorshift) -> u8,
) -> Stream {
    let mut rng = Xorshift(seed);
    let plan = plan_damage(samples, &mut rng);
    let mut st = Stream {
        bytes: Vec::new(),
        times: Vec::new(),
        garbage_bytes: 0,
        garbage_headers: 0,
        unknown_frames: 0,
        damaged: Vec::new(),
    };
    let mut frames = 0u64;
    let mut next_garbage = 40 + rng.below(21);
    for (k, s) in samples.iter().enumerate() {
        let t = s.t_ns + latency(k);
        for (j, f) in encode_sample(s, TEMP_C).iter().enumerate() {
            match plan.iter().find(|(pk, pj, _)| *pk == k && *pj == j) {
                Some((_, _, bad)) => {
                    st.push(bad, t);
                    st.damaged.push((k, j));
                }
                None => st.push(f, t),
            }
            frames += 1;
            if frames == next_garbage {
                let len = 1 + rng.below(24);
                let run: Vec<u8> = (0..len).map(|_| garbage_byte(&mut rng)).collect();
                st.push(&run, t);
                st.garbage_bytes += len;
                st.garbage_headers += run.iter().filter(|&&b| b == HEADER).count() as u64;
                next_garbage += 40 + rng.below(21);
            }
        }
        // Six valid frames of a type the parser skips, one at a random place in the cycle.
        if k % (samples.len() / 6) == samples.len() / 12 {
            let vals = [rng.next() as i16, rng.next() as i16, rng.next() as i16, rng.next() as i16];
            st.push(&encode_frame(0x54, vals), t);
            st.unknown_frames += 1;
        }
    }
    assert_eq!(st.damaged.len(), 12);
    st
}

fn no_header_garbage(rng: &mut Xorshift) -> u8 {
    let b = rng.next() as u8;
    if b == HEADER {
        !b
    } else {
        b
    }
}

/// Parse and pair the whole stream; checks every frame's temperature.
fn decode(st: &Stream) -> (Vec<ImuSample>, FrameParser, SamplePairer) {
    let mut parser = FrameParser::new();
    let mut pairer = SamplePairer::new(PairerConfig::default());
    let mut out = Vec::with_capacity(st.bytes.len() / 33 + 1);
    for (&b, &t) in st.bytes.iter().zip(&st.times) {
        if let Some(f) = parser.push(b) {
            let dt = (f.temp_c() - TEMP_C).abs() as f64;
            assert!(dt <= TempScale::Mpu6050.lsb_c() / 2.0 + 1e-5, "temperature {} vs {TEMP_C}", f.temp_c());
            if let Some(s) = pairer.push(&f, t) {
                out.push(s);
            }
        }
    }
    (out, parser, pairer)
}

fn final_yaw_deg(samples: &[ImuSample]) -> f64 {
    let est: Vec<YawEstimate> = Pipeline::new(&PipelineConfig::default()).unwrap().run(samples);
    let last = est.iter().rev().find(|e| e.yaw_rad.is_finite()).expect("no estimate");
    (last.yaw_rad as f64).to_degrees()
}

fn angle_diff_deg(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(360.0);
    d.min(360.0 - d)
}

// --------------------------------------------------------------- tests --

#[test]
fn witmotion_real_drive_survives_garbage_and_corrupted_frames() {
    let orig = load();
    let n = orig.len();
    // Nothing in the drive reaches full scale, so half a count is the whole error.
    for s in &orig {
        assert!(s.acc.iter().all(|a| (*a as f64).abs() < 16.0 * 9.80665 * 0.99));
        assert!(s.gyro.iter().all(|w| (*w as f64).abs() < 2000f64.to_radians() * 0.99));
    }
    let st = build_stream(&orig, 0x5EED_0047, |_| 0, no_header_garbage);
    let (got, parser, pairer) = decode(&st);

    // Parser counters: exactly what was injected.
    let damaged = st.damaged.len() as u64;
    let expected = ParserStats {
        bytes: st.bytes.len() as u64,
        frames_ok: 3 * n as u64 - damaged,
        bad_checksum: damaged,
        unknown_type: st.unknown_frames,
        garbage_bytes: st.garbage_bytes + 11 * damaged,
    };
    assert_eq!(*parser.stats(), expected);
    assert_eq!(parser.pending(), 0);
    assert!(st.garbage_bytes > 500, "garbage injected: {}", st.garbage_bytes);

    // Pairer: a damaged accelerometer or gyroscope frame loses its sample.
    let lost: Vec<usize> = st.damaged.iter().filter(|(_, j)| *j < 2).map(|(k, _)| *k).collect();
    let damaged_angles = st.damaged.iter().filter(|(_, j)| *j == 2).count() as u64;
    assert_eq!(lost.len(), 8);
    let ps = pairer.stats();
    assert_eq!(ps.samples, (n - lost.len()) as u64);
    assert_eq!(ps.unpaired, lost.len() as u64);
    assert_eq!(ps.cycles, n as u64);
    assert_eq!(ps.angle_frames, n as u64 - damaged_angles);
    assert_eq!(got.len(), n - lost.len());

    // seq is the cycle number, i.e. the index in the drive; lost cycles are gaps.
    let want: Vec<u64> = (0..n).filter(|k| !lost.contains(k)).map(|k| k as u64).collect();
    let seqs: Vec<u64> = got.iter().map(|s| s.seq).collect();
    assert_eq!(seqs, want);

    // Values within half a count, times exact.
    let (mut max_acc, mut max_gyro) = (0f64, 0f64);
    for s in &got {
        let o = &orig[s.seq as usize];
        assert_eq!(s.t_ns, o.t_ns);
        for i in 0..3 {
            max_acc = max_acc.max((s.acc[i] as f64 - o.acc[i] as f64).abs());
            max_gyro = max_gyro.max((s.gyro[i] as f64 - o.gyro[i] as f64).abs());
        }
    }
    eprintln!(
        "{n} samples, {} bytes, {} garbage bytes injected, 12 damaged frames, {} unknown frames; \
         max error acc {:.3} LSB, gyro {:.3} LSB",
        st.bytes.len(),
        st.garbage_bytes,
        st.unknown_frames,
        max_acc / ACC_LSB_M_S2,
        max_gyro / GYRO_LSB_RAD_S
    );
    assert!(max_acc <= ACC_LSB_M_S2 / 2.0 + 1e-5, "acc error {max_acc} m/s²");
    assert!(max_gyro <= GYRO_LSB_RAD_S / 2.0 + 1e-7, "gyro error {max_gyro} rad/s");
    assert!(max_acc > 0.4 * ACC_LSB_M_S2 && max_gyro > 0.4 * GYRO_LSB_RAD_S, "the data were quantised");

    // The pipeline: quantisation and the lost samples do not move the estimate.
    let yaw_orig = final_yaw_deg(&orig);
    let yaw_got = final_yaw_deg(&got);
    eprintln!("final yaw: original {yaw_orig:.3}°, through WitMotion frames {yaw_got:.3}°");
    assert!(angle_diff_deg(yaw_orig, yaw_got) < 1.0, "{yaw_orig} vs {yaw_got}");
    // The preprocessor sees the lost cycles as missing sequence numbers.
    let mut p = Pipeline::new(&PipelineConfig::default()).unwrap();
    p.run(&got);
    assert_eq!(p.stats().seq_missing, lost.len() as u64);
}

#[test]
fn witmotion_jittery_host_timestamps_are_smoothed() {
    let orig = load();
    let n = orig.len();
    // USB/scheduler latency of each cycle: 1..4 ms, uniform; mean 2.5 ms.
    let mut lat_rng = Xorshift(0xBADC_0FFE);
    let lat: Vec<u64> = (0..n).map(|_| 1_000_000 + (3_000_000.0 * lat_rng.unit()) as u64).collect();
    let st = build_stream(&orig, 0x5EED_0048, |k| lat[k], no_header_garbage);
    let (got, _, _) = decode(&st);
    assert_eq!(got.len(), n - 8);

    let mut jf = JitterFilter::new(JitterConfig::for_rate_hz(100.0));
    let smoothed: Vec<ImuSample> = got.iter().map(|s| ImuSample { t_ns: jf.push(s.t_ns, s.seq), ..*s }).collect();
    assert!(smoothed.windows(2).all(|w| w[1].t_ns > w[0].t_ns), "timestamps strictly increase");
    assert_eq!(jf.resets(), 0, "no gap in this drive");

    // Error against the drive's own time plus the mean latency, after settling.
    let mean_lat = 2.5e6;
    let rms_of = |times: &[ImuSample]| {
        let e: Vec<f64> =
            times.iter().skip(300).map(|s| s.t_ns as f64 - orig[s.seq as usize].t_ns as f64 - mean_lat).collect();
        (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt()
    };
    let rms_raw = rms_of(&got);
    let rms_smooth = rms_of(&smoothed);
    eprintln!(
        "timestamp error: raw arrivals {:.3} ms rms, smoothed {:.3} ms rms; period {:.1} µs",
        rms_raw * 1e-6,
        rms_smooth * 1e-6,
        jf.period_ns() * 1e-3
    );
    // The drive's own timestamps carry ~0.3 ms of jitter, which the filter smooths too.
    assert!(rms_smooth < 0.6 * rms_raw, "smoothed {rms_smooth} ns vs raw {rms_raw} ns");
    assert!((jf.period_ns() - 10e6).abs() < 0.002 * 10e6, "period {}", jf.period_ns());

    let yaw_orig = final_yaw_deg(&orig);
    let yaw_smooth = final_yaw_deg(&smoothed);
    eprintln!("final yaw: original {yaw_orig:.3}°, jittered + smoothed {yaw_smooth:.3}°");
    assert!(angle_diff_deg(yaw_orig, yaw_smooth) < 1.0, "{yaw_orig} vs {yaw_smooth}");
}

#[test]
fn witmotion_garbage_with_false_headers() {
    // Garbage rich in 0x55 (one byte in eight, plus chance), so it holds false headers: the
    // counts now depend on the bytes after each one, but every byte is still
    // accounted for and every recovered sample is a true one.
    let orig = load();
    let n = orig.len();
    let st = build_stream(&orig, 0x5EED_0049, |_| 0, |rng| if rng.below(8) == 0 { HEADER } else { rng.next() as u8 });
    let (got, parser, pairer) = decode(&st);
    let ps = parser.stats();
    assert_eq!(11 * (ps.frames_ok + ps.unknown_type) + ps.garbage_bytes + parser.pending() as u64, ps.bytes);
    assert!(st.garbage_headers > 500, "false headers injected: {}", st.garbage_headers);
    assert!(ps.bad_checksum > 12, "the false headers failed their checksums");
    // Samples are matched by time (t_ns is the cycle's arrival, the drive's time).
    let mut matched = 0;
    for s in &got {
        let k = orig.partition_point(|o| o.t_ns < s.t_ns);
        assert!(k < n && orig[k].t_ns == s.t_ns, "sample at an unknown time {}", s.t_ns);
        let o = &orig[k];
        let ok = (0..3).all(|i| {
            (s.acc[i] as f64 - o.acc[i] as f64).abs() <= ACC_LSB_M_S2 / 2.0 + 1e-5
                && (s.gyro[i] as f64 - o.gyro[i] as f64).abs() <= GYRO_LSB_RAD_S / 2.0 + 1e-7
        });
        assert!(ok, "sample {k} decoded wrong: {s:?} vs {o:?}");
        matched += 1;
    }
    eprintln!(
        "false-header garbage ({} 0x55 bytes): {} of {} samples back, {:?}, pairer {:?}",
        st.garbage_headers,
        got.len(),
        n - 8,
        ps,
        pairer.stats()
    );
    assert!(matched as f64 >= 0.995 * (n - 8) as f64, "{matched} of {}", n - 8);
}

#[test]
fn witmotion_decoding_allocates_nothing() {
    let orig = load();
    let st = build_stream(&orig, 0x5EED_004A, |_| 0, no_header_garbage);
    let mut parser = FrameParser::new();
    let mut pairer = SamplePairer::new(PairerConfig::default());
    let mut jf = JitterFilter::new(JitterConfig::for_rate_hz(100.0));
    let mut out: Vec<ImuSample> = Vec::with_capacity(orig.len());
    let mut last_angle: Option<Frame> = None;

    let ((), allocs, reallocs, _) = counting_alloc::count(|| {
        for (&b, &t) in st.bytes.iter().zip(&st.times) {
            if let Some(f) = parser.push(b) {
                if matches!(f, Frame::Angle { .. }) {
                    last_angle = Some(f);
                }
                if let Some(mut s) = pairer.push(&f, t) {
                    s.t_ns = jf.push(s.t_ns, s.seq);
                    out.push(s);
                }
            }
        }
    });
    // Reallocations count as allocations here.
    let allocs = allocs + reallocs;
    assert_eq!(out.len(), orig.len() - 8);
    assert!(last_angle.is_some());
    assert_eq!(allocs, 0, "parse + pair + jitter filter allocated");
}
