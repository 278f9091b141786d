//! Fuzz the WitMotion BWT61CL stream decoder: `FrameParser` → `SamplePairer`
//! (→ `JitterFilter`), as the acquire node chains them.
//!
//! Input layout: bytes 0..8 are a little-endian control word (temperature
//! scale, chunking and host-clock pattern, through a xorshift generator);
//! the rest is the serial byte stream. Inputs shorter than 8 bytes are padded.
//!
//! Invariants checked (beyond "no panic"):
//! - parser: after every chunk, `bytes = 11·(frames_ok + unknown_type) +
//!   garbage_bytes + pending`, `bytes` = bytes pushed, `pending ≤ 10`;
//! - parser: frames, counters and pending equal those of the offline reference
//!   scan (the definition in the parser's docs), however the stream is chunked;
//! - parser: every frame has finite values within full scale (±16 g, ±2000 °/s,
//!   ±180°) and a temperature in the scale's range, and re-encodes to the bytes
//!   it came from;
//! - `reset()` keeps the accounting and empties `pending`;
//! - pairer: counters add up (`acc + gyro frames = 2·samples + unpaired (+1
//!   pending)`), `seq` strictly increasing and `< cycles`, a sample pairs the
//!   latest accelerometer frame with the gyroscope frame that emitted it, its
//!   time is that accelerometer frame's and the two are no further apart than
//!   `max_frame_gap_ns`; `last_angle_deg` is the latest angle frame's;
//! - jitter filter: outputs strictly increasing (whatever the host clock does).
#![no_main]

use libfuzzer_sys::fuzz_target;
use mountnet_core::csv_reader::G0;
use mountnet_core::witmotion::{
    checksum, decode_frame, encode_frame, frame_values, Frame, FrameParser, JitterConfig,
    JitterFilter, PairerConfig, ParserStats, SamplePairer, TempScale, ACC_FULL_SCALE_G,
    ANGLE_FULL_SCALE_DEG, FRAME_LEN, GYRO_FULL_SCALE_DEG_S, HEADER, TYPE_ACCEL, TYPE_ANGLE,
    TYPE_GYRO,
};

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
}

/// The offline definition the streaming parser must match (see the parser docs):
/// at a 0x55 with a valid 11-byte frame take it whole, else skip one byte.
fn reference_scan(bytes: &[u8]) -> (Vec<[u8; FRAME_LEN]>, ParserStats, usize) {
    let mut st = ParserStats {
        bytes: bytes.len() as u64,
        ..Default::default()
    };
    let mut frames = Vec::new();
    let mut p = 0;
    let mut pending = 0;
    while p < bytes.len() {
        if bytes[p] != HEADER {
            st.garbage_bytes += 1;
            p += 1;
            continue;
        }
        if p + FRAME_LEN > bytes.len() {
            pending = bytes.len() - p;
            break;
        }
        let w: [u8; FRAME_LEN] = bytes[p..p + FRAME_LEN].try_into().unwrap();
        if checksum(&w[..10]) != w[10] {
            st.bad_checksum += 1;
            st.garbage_bytes += 1;
            p += 1;
        } else {
            if matches!(w[1], TYPE_ACCEL | TYPE_GYRO | TYPE_ANGLE) {
                st.frames_ok += 1;
                frames.push(w);
            } else {
                st.unknown_type += 1;
            }
            p += FRAME_LEN;
        }
    }
    (frames, st, pending)
}

fn accounted(p: &FrameParser) -> u64 {
    let s = p.stats();
    11 * (s.frames_ok + s.unknown_type) + s.garbage_bytes + p.pending() as u64
}

fn check_accounting(p: &FrameParser, pushed: u64, ctx: &str) {
    assert_eq!(p.stats().bytes, pushed, "{ctx}: bytes counter");
    assert_eq!(
        accounted(p),
        pushed,
        "{ctx}: bytes not accounted for: {:?} pending {}",
        p.stats(),
        p.pending()
    );
    assert!(p.pending() < FRAME_LEN, "{ctx}: pending {}", p.pending());
}

fn check_xyz(v: &[f32; 3], full_scale: f64, what: &str) {
    for &x in v {
        assert!(x.is_finite(), "{what}: {x} not finite");
        // Decoding is v·lsb with |v| ≤ 32768 counts: |x| ≤ full scale (f32 rounding allowed).
        assert!(
            (x as f64).abs() <= full_scale * (1.0 + 1e-6),
            "{what}: {x} beyond full scale {full_scale}"
        );
    }
}

fn check_frame(f: &Frame, temp: TempScale) {
    let t = f.temp_c() as f64;
    let (lo, hi) = (temp.decode(i16::MIN) as f64, temp.decode(i16::MAX) as f64);
    assert!(
        t.is_finite() && t >= lo - 1e-3 && t <= hi + 1e-3,
        "temperature {t} outside [{lo}, {hi}]"
    );
    match f {
        Frame::Accel { acc_m_s2, .. } => check_xyz(acc_m_s2, ACC_FULL_SCALE_G * G0, "acc m/s2"),
        Frame::Gyro { gyro_rad_s, .. } => {
            check_xyz(gyro_rad_s, GYRO_FULL_SCALE_DEG_S.to_radians(), "gyro rad/s")
        }
        Frame::Angle { deg, .. } => check_xyz(deg, ANGLE_FULL_SCALE_DEG, "angle deg"),
    }
}

fuzz_target!(|data: &[u8]| {
    let mut ctl = [0u8; 8];
    let n = data.len().min(8);
    ctl[..n].copy_from_slice(&data[..n]);
    let ctl = u64::from_le_bytes(ctl);
    let stream = &data[n..];
    let temp = if ctl & 1 == 0 {
        TempScale::Mpu6050
    } else {
        TempScale::Centi
    };
    let mut rng = Xorshift(ctl | (1 << 63)); // never zero

    // ---------------------------------------------------------- parser --
    let (ref_frames, ref_stats, ref_pending) = reference_scan(stream);

    // Chunked, with arrival times per chunk (as serial reads are stamped).
    let mut p = FrameParser::with_temp_scale(temp);
    let mut frames: Vec<(Frame, u64)> = Vec::new();
    let mut t_host: u64 = 1_700_000_000_000_000_000;
    let mut i = 0;
    while i < stream.len() {
        let len = match rng.below(4) {
            0 => 1,
            1 => 1 + rng.below(11) as usize,
            2 => 1 + rng.below(64) as usize,
            _ => 1 + rng.below(512) as usize,
        }
        .min(stream.len() - i);
        // 115200 baud: ~87 µs per byte; plus jitter, sometimes a stall or a clock step back.
        t_host = t_host.wrapping_add(len as u64 * 86_805 + rng.below(3_000_000));
        match rng.below(64) {
            0 => t_host += 200_000_000,
            1 => t_host -= 1_000_000_000,
            _ => {}
        }
        let stamp = t_host;
        p.push_slice(&stream[i..i + len], |f| frames.push((f, stamp)));
        i += len;
        check_accounting(&p, i as u64, "chunked");
    }
    assert_eq!(
        *p.stats(),
        ref_stats,
        "counters differ from the offline scan"
    );
    assert_eq!(
        p.pending(),
        ref_pending,
        "pending differs from the offline scan"
    );
    assert_eq!(
        frames.len(),
        ref_frames.len(),
        "frame count differs from the offline scan"
    );
    for ((f, _), raw) in frames.iter().zip(&ref_frames) {
        assert_eq!(
            Ok(*f),
            decode_frame(raw, temp),
            "frame differs from the offline scan"
        );
        check_frame(f, temp);
        // The frame re-encodes to exactly the bytes it came from.
        assert_eq!(f.kind(), raw[1]);
        assert_eq!(encode_frame(raw[1], frame_values(raw)), *raw);
    }

    // Byte by byte gives the same result (only the 11th byte of a frame returns it).
    let mut q = FrameParser::with_temp_scale(temp);
    let mut k = 0;
    for (j, &b) in stream.iter().enumerate() {
        if let Some(f) = q.push(b) {
            assert_eq!(f, frames[k].0, "byte-by-byte frame {k} differs");
            k += 1;
        }
        if j % 97 == 0 {
            check_accounting(&q, j as u64 + 1, "byte-by-byte");
        }
    }
    assert_eq!(k, frames.len());
    assert_eq!(q.stats(), p.stats());

    // reset(): the pending bytes become garbage; the accounting holds.
    let before = *p.stats();
    let pend = p.pending() as u64;
    p.reset();
    assert_eq!(p.pending(), 0);
    assert_eq!(p.stats().garbage_bytes, before.garbage_bytes + pend);
    check_accounting(&p, stream.len() as u64, "after reset");

    // ---------------------------------------------------------- pairer --
    let flags = (ctl >> 8) as u32 & 0x3;
    let cfg = PairerConfig {
        flags,
        ..Default::default()
    };
    let mut pr = SamplePairer::new(cfg);
    let mut jf = JitterFilter::new(JitterConfig::for_rate_hz(100.0));
    let mut last_jf: Option<u64> = None;
    let (mut n_acc, mut n_gyro, mut n_angle) = (0u64, 0u64, 0u64);
    let mut last_acc: Option<([f32; 3], u64)> = None;
    let mut last_angle = None;
    let mut last_seq: Option<u64> = None;
    let mut n_samples = 0u64;
    let mut prev: Option<(u8, u64)> = None;
    for (f, t) in &frames {
        let out = pr.push(f, *t);
        match f {
            Frame::Accel { acc_m_s2, .. } => {
                n_acc += 1;
                last_acc = Some((*acc_m_s2, *t));
                assert!(out.is_none(), "an accelerometer frame emitted a sample");
            }
            Frame::Gyro { gyro_rad_s, .. } => {
                n_gyro += 1;
                if let Some(s) = out {
                    let (acc, t_acc) = last_acc.expect("sample without any accelerometer frame");
                    assert_eq!(
                        s.acc, acc,
                        "sample does not carry the latest accelerometer frame"
                    );
                    assert_eq!(
                        s.gyro, *gyro_rad_s,
                        "sample does not carry this gyroscope frame"
                    );
                    assert_eq!(
                        s.t_ns, t_acc,
                        "sample time is not the accelerometer frame's"
                    );
                    assert!(
                        prev == Some((TYPE_ACCEL, t_acc))
                            && t.saturating_sub(t_acc) <= cfg.max_frame_gap_ns,
                        "paired frames that were not consecutive or too far apart"
                    );
                    assert_eq!(s.flags, flags);
                    check_xyz(&s.acc, ACC_FULL_SCALE_G * G0, "sample acc");
                    check_xyz(&s.gyro, GYRO_FULL_SCALE_DEG_S.to_radians(), "sample gyro");
                    if let Some(ls) = last_seq {
                        assert!(s.seq > ls, "seq not increasing: {} after {ls}", s.seq);
                    }
                    assert!(
                        s.seq < pr.stats().cycles,
                        "seq {} beyond cycles {}",
                        s.seq,
                        pr.stats().cycles
                    );
                    last_seq = Some(s.seq);
                    n_samples += 1;
                    // Jitter filter: strictly increasing outputs.
                    let o = jf.push(s.t_ns, s.seq);
                    if let Some(l) = last_jf {
                        assert!(o > l, "jitter filter output {o} not after {l}");
                    }
                    last_jf = Some(o);
                    // Same pairing can never be used twice.
                    last_acc = None;
                }
            }
            Frame::Angle { deg, .. } => {
                n_angle += 1;
                last_angle = Some(*deg);
                assert!(out.is_none(), "an angle frame emitted a sample");
            }
        }
        prev = Some((f.kind(), *t));
        let st = pr.stats();
        assert_eq!(st.samples, n_samples);
        assert_eq!(st.angle_frames, n_angle);
        let used = 2 * st.samples + st.unpaired;
        assert!(
            n_acc + n_gyro == used || n_acc + n_gyro == used + 1,
            "pairer counters do not add up: {n_acc} acc + {n_gyro} gyro frames vs {st:?}"
        );
        assert!(
            st.cycles >= n_acc && st.cycles <= n_acc + n_gyro + n_angle,
            "cycles {st:?}"
        );
    }
    assert_eq!(pr.last_angle_deg(), last_angle);
});
