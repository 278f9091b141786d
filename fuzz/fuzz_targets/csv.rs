//! Fuzz the CSV drive reader, `read_csv_from`, with two option sets:
//!
//! - A: `CsvOptions::default()` (`t_s,acc_x_m_s2,…,speed_m_s`, s, m/s², rad/s, ',');
//! - B: the same column names, ';' delimiter, time in ms, acceleration in g,
//!   angular rate in deg/s, no speed column. B reads the input with ',' and ';'
//!   swapped, so that every seed exercises both.
//!
//! Invariants checked (beyond "no panic"):
//! - Ok: `samples.len() == speed.len() > 0`, `seq` = row index, `flags` = 0,
//!   name = the path's stem; B has no speed (all NaN);
//! - Err: the message starts with the path, and a line number, when given, is
//!   within the input (1 ≤ line ≤ lines + 1);
//! - A Ok ⇒ B Ok on the swapped input, with as many rows, times ×1e-6 and
//!   values ×g0 and ×π/180 of A's (the CSV grammar is symmetric in the delimiter);
//! - A Ok ⇒ `write_csv` then `read_csv_from` gives A's drive back (times to the
//!   ns, values bit-exact or both NaN, a non-finite speed as NaN; times near the
//!   1.8e19 ns limit excepted).
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;
use mountnet_core::csv_reader::{
    read_csv_from, write_csv, AccUnit, CsvOptions, GyroUnit, TimeUnit, G0,
};
use mountnet_core::drive::Drive;
use mountnet_core::error::InputError;

fn opts_b() -> CsvOptions {
    CsvOptions {
        speed_col: None,
        time_unit: TimeUnit::Ms,
        acc_unit: AccUnit::G,
        gyro_unit: GyroUnit::DegPerSecond,
        delimiter: b';',
        ..CsvOptions::default()
    }
}

fn check_ok(d: &Drive, path: &Path, ctx: &str) {
    assert_eq!(
        d.samples.len(),
        d.speed.len(),
        "{ctx}: samples and speed differ in length"
    );
    assert!(!d.samples.is_empty(), "{ctx}: Ok with no samples");
    for (i, s) in d.samples.iter().enumerate() {
        assert_eq!(s.seq, i as u64, "{ctx}: seq is not the row index");
        assert_eq!(s.flags, 0, "{ctx}: flags");
    }
    assert_eq!(
        d.meta.name,
        path.file_stem().unwrap().to_string_lossy(),
        "{ctx}: name"
    );
}

fn check_err(e: &InputError, path: &Path, input: &[u8], ctx: &str) {
    let msg = e.to_string();
    assert!(
        msg.starts_with(&path.display().to_string()),
        "{ctx}: error does not name the file: {msg}"
    );
    assert!(!e.message.is_empty(), "{ctx}: empty error message");
    if let Some(l) = e.line {
        let lines = input.iter().filter(|&&b| b == b'\n' || b == b'\r').count() as u64 + 1;
        assert!(
            l >= 1 && l <= lines + 1,
            "{ctx}: line {l} outside the input ({lines} lines): {msg}"
        );
    }
}

fn same_f32(a: f32, b: f32) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// `b` ≈ `a`·k, where a = (v as f32) and b = (v·k as f32) for the same parsed v.
fn scaled(a: f32, b: f32, k: f64) -> bool {
    if a.is_nan() || b.is_nan() {
        return a.is_nan() && b.is_nan();
    }
    if !a.is_finite() || !b.is_finite() {
        // v beyond the f32 range on one side only; the signs still agree.
        return a.is_sign_negative() == b.is_sign_negative() || a == 0.0 || b == 0.0;
    }
    let want = a as f64 * k;
    (b as f64 - want).abs() <= 1e-6 * want.abs() + 1e-37
}

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz/input.csv");

    // --- A: default options.
    let a = read_csv_from(path, data, &CsvOptions::default());
    match &a {
        Ok(d) => check_ok(d, path, "A"),
        Err(e) => check_err(e, path, data, "A"),
    }

    // --- B: ';', ms, g, deg/s, no speed; on the input with ',' and ';' swapped.
    let swapped: Vec<u8> = data
        .iter()
        .map(|&c| match c {
            b',' => b';',
            b';' => b',',
            c => c,
        })
        .collect();
    let b = read_csv_from(path, &swapped[..], &opts_b());
    match &b {
        Ok(d) => {
            check_ok(d, path, "B");
            assert!(
                d.speed.iter().all(|v| v.is_nan()),
                "B: speed without a speed column"
            );
        }
        Err(e) => check_err(e, path, &swapped, "B"),
    }

    let Ok(da) = &a else { return };
    let db = match &b {
        Ok(db) => db,
        Err(e) => panic!("A read the input but B failed on the swapped input: {e}"),
    };
    assert_eq!(
        da.samples.len(),
        db.samples.len(),
        "A and B row counts differ"
    );
    for (sa, sb) in da.samples.iter().zip(&db.samples) {
        // t_A = round(t·1e9), t_B = round(t·1e6).
        let want = sb.t_ns as f64 * 1e3;
        assert!(
            (sa.t_ns as f64 - want).abs() <= 500.0 + 1e-12 * want,
            "A time {} vs B time {} ms·1e6",
            sa.t_ns,
            sb.t_ns
        );
        for k in 0..3 {
            assert!(
                scaled(sa.acc[k], sb.acc[k], G0),
                "acc {k}: A {} vs B {} (g)",
                sa.acc[k],
                sb.acc[k]
            );
            assert!(
                scaled(sa.gyro[k], sb.gyro[k], std::f64::consts::PI / 180.0),
                "gyro {k}: A {} vs B {} (deg/s)",
                sa.gyro[k],
                sb.gyro[k]
            );
        }
    }

    // --- Round trip of A through write_csv. Times within 0.1 % of the reader's
    // 1.8e19 ns limit are left out: the decimal seconds written may parse back a
    // hair above it.
    if da.samples.iter().any(|s| s.t_ns as f64 > 1.798e19) {
        return;
    }
    let mut out = Vec::new();
    write_csv(da, &mut out).expect("write_csv to memory");
    let back = match read_csv_from(path, &out[..], &CsvOptions::default()) {
        Ok(d) => d,
        Err(e) => panic!(
            "write_csv output does not read back: {e}\n{}",
            String::from_utf8_lossy(&out)
        ),
    };
    assert_eq!(back.samples.len(), da.samples.len(), "round trip row count");
    for (i, (x, y)) in da.samples.iter().zip(&back.samples).enumerate() {
        // secs.nanos parsed as f64 seconds: exact to the ns below ~2^53 ns, relative beyond.
        let tol = 1.0 + x.t_ns as f64 * 4.0 * f64::EPSILON;
        assert!(
            (x.t_ns as f64 - y.t_ns as f64).abs() <= tol,
            "row {i}: time {} -> {}",
            x.t_ns,
            y.t_ns
        );
        for k in 0..3 {
            assert!(
                same_f32(x.acc[k], y.acc[k]),
                "row {i}: acc {k} {} -> {}",
                x.acc[k],
                y.acc[k]
            );
            assert!(
                same_f32(x.gyro[k], y.gyro[k]),
                "row {i}: gyro {k} {} -> {}",
                x.gyro[k],
                y.gyro[k]
            );
        }
        let (v, w) = (da.speed[i], back.speed[i]);
        assert!(
            if v.is_finite() {
                same_f32(v, w)
            } else {
                w.is_nan()
            },
            "row {i}: speed {v} -> {w}"
        );
    }
});
