//! Fuzz the MCAP drive reader, `read_drive_mcap_report` / `read_drive_mcap`.
//!
//! mountnet_core has no public in-memory variant, so the input is written to a
//! file on tmpfs (/dev/shm, one per process so that `-fork`/`-jobs` work) and
//! read from there (and removed again after each input).
//!
//! Note: libfuzzer-sys's panic hook aborts on any panic, also one that the
//! reader's `catch_unwind` belt (around the mcap crate) would have turned into
//! an error; such a crash is a panic inside the reader, worth a report either way.
//!
//! Invariants checked (beyond "no panic"):
//! - Ok: `samples.len() == speed.len() > 0`; the name is never empty; a
//!   truncation note names the file; `read_drive_mcap` gives the same drive;
//! - Err: the message starts with the path;
//! - Ok ⇒ an independent pass with the mcap crate's `LinearReader` (same
//!   checks: record length limit, chunk, data and summary CRCs) over the same
//!   bytes stops where the reader stopped and counts exactly `samples.len()`
//!   messages on `/imu/raw` channels; it ends cleanly iff nothing was truncated;
//! - Ok ⇒ `write_drive_mcap` then `read_drive_mcap_report` gives the drive back
//!   (samples with a non-finite value are the ones skipped; a non-finite speed
//!   comes back NaN; metadata equal, NaN-aware).
#![no_main]

use std::collections::{HashMap, HashSet};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mountnet_core::drive::DriveMeta;
use mountnet_core::mcap_io::{
    read_drive_mcap, read_drive_mcap_report, write_drive_mcap, IMU_RAW_TOPIC,
};

fn paths() -> &'static (PathBuf, PathBuf) {
    static P: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    P.get_or_init(|| {
        let dir = if Path::new("/dev/shm").is_dir() {
            PathBuf::from("/dev/shm")
        } else {
            std::env::temp_dir()
        };
        let pid = std::process::id();
        (
            dir.join(format!("mountnet-fuzz-{pid}.mcap")),
            dir.join(format!("mountnet-fuzz-{pid}-rt.mcap")),
        )
    })
}

/// What the independent pass saw: IMU messages counted, and whether it ended cleanly.
struct Reference {
    imu_messages: usize,
    clean_end: bool,
}

/// Walk the records as the drive reader does (same reader options, the same
/// channel bookkeeping; channel, message and metadata records are parsed, so a
/// damaged one stops both passes), without decoding the JSON.
fn reference_pass(bytes: &[u8]) -> Reference {
    let opts = LinearReaderOptions::default()
        .with_record_length_limit(bytes.len())
        .with_validate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true);
    let mut reader = LinearReader::new_with_options(opts);
    let mut src = bytes;
    let mut channels: HashMap<u16, String> = HashMap::new();
    let mut imu: HashSet<u16> = HashSet::new();
    let mut imu_messages = 0;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event {
            Err(_) => {
                return Reference {
                    imu_messages,
                    clean_end: false,
                }
            }
            Ok(LinearReadEvent::ReadRequest(need)) => {
                let n = src.read(reader.insert(need)).unwrap();
                reader.notify_read(n);
                continue;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => (opcode, data),
        };
        if !matches!(opcode, op::CHANNEL | op::MESSAGE | op::METADATA) {
            continue;
        }
        match mcap::parse_record(opcode, data) {
            Err(_) => {
                return Reference {
                    imu_messages,
                    clean_end: false,
                }
            }
            Ok(Record::Channel(ch)) => {
                if ch.topic == IMU_RAW_TOPIC {
                    imu.insert(ch.id);
                }
                channels.insert(ch.id, ch.topic.clone());
            }
            Ok(Record::Message { header, .. }) => {
                if !channels.contains_key(&header.channel_id) {
                    return Reference {
                        imu_messages,
                        clean_end: false,
                    };
                }
                if imu.contains(&header.channel_id) {
                    imu_messages += 1;
                }
            }
            Ok(_) => {}
        }
    }
    Reference {
        imu_messages,
        clean_end: true,
    }
}

fn same_f64(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

fn same_opt(a: Option<f64>, b: Option<f64>) -> bool {
    match (a, b) {
        (None, None) => true,
        (Some(x), Some(y)) => same_f64(x, y),
        _ => false,
    }
}

fn same_meta(a: &DriveMeta, b: &DriveMeta) -> bool {
    a.name == b.name
        && a.source == b.source
        && a.license == b.license
        && a.attribution == b.attribution
        && same_f64(a.rate_hz, b.rate_hz)
        && a.frame == b.frame
        && same_opt(a.mount_yaw_deg, b.mount_yaw_deg)
        && a.mount_known == b.mount_known
        && same_opt(a.ref_mount_yaw_deg, b.ref_mount_yaw_deg)
}

/// Removes the tmpfs files when one input is done (not after a crash: they stay for a look).
struct Cleanup(&'static Path, &'static Path);
impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(self.0);
        let _ = std::fs::remove_file(self.1);
    }
}

fuzz_target!(|data: &[u8]| {
    let (path, rt_path) = paths();
    let _cleanup = Cleanup(path, rt_path);
    std::fs::write(path, data).expect("write the input to tmpfs");
    let shown = path.display().to_string();

    let r = match read_drive_mcap_report(path) {
        Err(e) => {
            let msg = e.to_string();
            assert!(
                msg.starts_with(&shown),
                "error does not name the file: {msg}"
            );
            return;
        }
        Ok(r) => r,
    };
    let d = &r.drive;
    assert_eq!(
        d.samples.len(),
        d.speed.len(),
        "samples and speed differ in length"
    );
    assert!(!d.samples.is_empty(), "Ok with no samples");
    assert!(!d.meta.name.is_empty(), "empty drive name");
    if let Some(t) = &r.truncated {
        assert!(
            t.to_string().starts_with(&shown),
            "truncation note does not name the file: {t}"
        );
    }

    // Independent pass over the same bytes.
    let rf = reference_pass(data);
    assert_eq!(
        rf.imu_messages,
        d.samples.len(),
        "the reader returned {} samples, the mcap crate sees {} /imu/raw messages (truncated: {:?})",
        d.samples.len(),
        rf.imu_messages,
        r.truncated
    );
    assert_eq!(
        rf.clean_end,
        r.truncated.is_none(),
        "clean end vs truncation note: {:?}",
        r.truncated
    );

    // The wrapper gives the same drive (it prints a warning when truncated; only call it when not).
    if r.truncated.is_none() {
        let d2 = read_drive_mcap(path)
            .expect("read_drive_mcap failed where read_drive_mcap_report did not");
        assert_eq!(d2.samples, d.samples);
        assert!(same_meta(&d2.meta, &d.meta));
    }

    // Round trip through the writer.
    let keep: Vec<usize> = (0..d.samples.len())
        .filter(|&i| {
            d.samples[i]
                .acc
                .iter()
                .chain(&d.samples[i].gyro)
                .all(|v| v.is_finite())
        })
        .collect();
    let skipped = write_drive_mcap(d, rt_path).expect("write_drive_mcap to tmpfs");
    assert_eq!(skipped, d.samples.len() - keep.len(), "skipped count");
    if keep.is_empty() {
        return; // nothing to read back: "no messages" is the expected error
    }
    let back = read_drive_mcap_report(rt_path)
        .unwrap_or_else(|e| panic!("written drive does not read back: {e}"));
    assert!(back.truncated.is_none(), "written drive reads as truncated");
    let b = &back.drive;
    assert_eq!(b.samples.len(), keep.len(), "round trip sample count");
    for (j, &i) in keep.iter().enumerate() {
        let (x, y) = (&d.samples[i], &b.samples[j]);
        assert_eq!(x.t_ns, y.t_ns, "sample {i}: t_ns");
        assert_eq!(x.seq, y.seq, "sample {i}: seq");
        assert_eq!(x.flags, y.flags, "sample {i}: flags");
        for k in 0..3 {
            assert_eq!(
                x.acc[k].to_bits(),
                y.acc[k].to_bits(),
                "sample {i}: acc {k} {} -> {}",
                x.acc[k],
                y.acc[k]
            );
            assert_eq!(
                x.gyro[k].to_bits(),
                y.gyro[k].to_bits(),
                "sample {i}: gyro {k} {} -> {}",
                x.gyro[k],
                y.gyro[k]
            );
        }
        let (v, w) = (d.speed[i], b.speed[j]);
        assert!(
            if v.is_finite() {
                v.to_bits() == w.to_bits()
            } else {
                w.is_nan()
            },
            "sample {i}: speed {v} -> {w}"
        );
    }
    assert!(
        same_meta(&d.meta, &b.meta),
        "metadata round trip: {:?} -> {:?}",
        d.meta,
        b.meta
    );
});
