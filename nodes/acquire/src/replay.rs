//! Source `replay`: a recorded drive (MCAP or CSV) with the recording's own
//! clock (the injected clock: replays are deterministic), paced at `speed` ×
//! real time, or as fast as the pipeline takes it with `speed = 0`
//! (publishers block on full buffers, so nothing is dropped).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;
use mountnet_core::csv_reader::CsvOptions;
use mountnet_core::mcap_io::read_drive;
use mountnet_core::message::{ImuSample, IMU_FLAG_REPLAY};
use mountnet_runtime::bus::{open_node, BusPublisher, IMU_RAW};

/// Replay `file` on `mountnet/imu/raw` after `wait_subscribers` subscribers connected.
pub fn run(file: &Path, speed: f64, wait_subscribers: usize) -> Result<()> {
    let drive = read_drive(file, &CsvOptions::default())?;
    let node = open_node("acquire")?;
    let publ = BusPublisher::<ImuSample>::new(&node, IMU_RAW)?;
    publ.wait_for_subscribers(&node, wait_subscribers, Duration::from_secs(20))?;
    eprintln!("acquire: replaying {} ({} samples, {:.1} s) at {}", file.display(), drive.samples.len(), drive.duration_s(), if speed == 0.0 { "full speed".to_string() } else { format!("{speed}× real time") });
    let start = Instant::now();
    let t0 = drive.samples.first().map(|s| s.t_ns).unwrap_or(0);
    for (i, s) in drive.samples.iter().enumerate() {
        if speed > 0.0 {
            let due = Duration::from_secs_f64(s.t_ns.saturating_sub(t0) as f64 * 1e-9 / speed);
            let now = start.elapsed();
            if due > now && node.wait(due - now).is_err() {
                eprintln!("acquire: interrupted after {i} samples");
                return Ok(());
            }
        } else if i % 1024 == 0 && node.wait(Duration::ZERO).is_err() {
            eprintln!("acquire: interrupted after {i} samples");
            return Ok(());
        }
        let mut m = *s;
        m.seq = i as u64;
        m.flags |= IMU_FLAG_REPLAY;
        publ.send(&m)?;
    }
    eprintln!("acquire: replay finished: {} samples in {:.2} s", drive.samples.len(), start.elapsed().as_secs_f64());
    Ok(())
}
