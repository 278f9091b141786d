//! Source `replay`: a recorded drive (MCAP or CSV) with the recording's own
//! clock (the injected clock: replays are deterministic), paced at `speed` ×
//! real time, or as fast as the pipeline takes it with `speed = 0`
//! (publishers block on full buffers, so nothing is dropped).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;
use mountnet_core::csv_reader::CsvOptions;
use mountnet_core::mcap_io::{read_drive, read_topic, IMU_LEVEL_TOPIC, YAW_RAW_TOPIC};
use mountnet_core::message::{LevelSample, RawYaw};
use mountnet_core::message::{ImuSample, IMU_FLAG_REPLAY};
use mountnet_runtime::bus::{open_node, BusPublisher, IMU_LEVEL, IMU_RAW, YAW_RAW};

/// Replay `file` on `mountnet/imu/raw` after `wait_subscribers` subscribers connected.
/// With `resume_at_ns`, samples before that time are skipped (a restart after a crash
/// continues where the pipeline was, instead of replaying the drive again).
pub fn run(file: &Path, speed: f64, stage: &str, wait_subscribers: usize, resume_at_ns: Option<u64>) -> Result<()> {
    match stage {
        "imu/level" => return replay_stage::<LevelSample>(file, IMU_LEVEL_TOPIC, IMU_LEVEL, speed, wait_subscribers),
        "yaw/raw" => return replay_stage::<RawYaw>(file, YAW_RAW_TOPIC, YAW_RAW, speed, wait_subscribers),
        _ => {}
    }
    // A missing or corrupt file stays so: no restart can fix it.
    let drive = read_drive(file, &CsvOptions::default()).map_err(mountnet_runtime::node::permanent)?;
    let skip = resume_at_ns.map(|t| drive.samples.iter().position(|s| s.t_ns >= t).unwrap_or(drive.samples.len())).unwrap_or(0);
    let node = open_node("acquire")?;
    let publ = BusPublisher::<ImuSample>::new(&node, IMU_RAW)?;
    publ.wait_for_subscribers(&node, wait_subscribers, Duration::from_secs(20))?;
    eprintln!("acquire: replaying {} ({} samples, {:.1} s) at {}", file.display(), drive.samples.len(), drive.duration_s(), if speed == 0.0 { "full speed".to_string() } else { format!("{speed}× real time") });
    if skip > 0 {
        eprintln!("acquire: resuming at sample {skip} (t = {:.2} s)", drive.samples[skip.min(drive.samples.len() - 1)].t_ns as f64 * 1e-9);
    }
    let start = Instant::now();
    let pacer = Pacer::new(drive.samples.get(skip).map(|s| s.t_ns).unwrap_or(0), speed);
    for (i, s) in drive.samples.iter().enumerate().skip(skip) {
        if !pacer.wait_for(&node, i, s.t_ns) {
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

/// Replay a recorded stage's messages (from a `mountnet-record` file) on its
/// bus topic, in place of the nodes upstream of it, paced by their own clock.
fn replay_stage<T>(file: &Path, mcap_topic: &str, bus_topic: &str, speed: f64, wait_subscribers: usize) -> Result<()>
where
    T: serde::de::DeserializeOwned + mountnet_runtime::bus::ZeroCopySend + Copy + std::fmt::Debug + mountnet_runtime::node::Stamped + 'static,
{
    let msgs: Vec<T> = read_topic(file, mcap_topic).map_err(mountnet_runtime::node::permanent)?;
    let node = open_node("acquire")?;
    let publ = BusPublisher::<T>::new(&node, bus_topic)?;
    publ.wait_for_subscribers(&node, wait_subscribers, Duration::from_secs(20))?;
    eprintln!("acquire: replaying {} messages of {mcap_topic} from {} on {bus_topic}", msgs.len(), file.display());
    let start = Instant::now();
    let pacer = Pacer::new(msgs.first().map(|m| m.t_ns()).unwrap_or(0), speed);
    for (i, m) in msgs.iter().enumerate() {
        if !pacer.wait_for(&node, i, m.t_ns()) {
            eprintln!("acquire: interrupted after {i} messages");
            return Ok(());
        }
        publ.send(m)?;
    }
    eprintln!("acquire: replay finished: {} messages in {:.2} s", msgs.len(), start.elapsed().as_secs_f64());
    Ok(())
}

/// Paces a replay by the recording's own clock: message times relative to
/// `t0` are played at `speed` × real time, or as fast as the pipeline takes
/// them with `speed = 0` (then only a termination check every 1024 messages).
struct Pacer {
    start: Instant,
    t0: u64,
    speed: f64,
}

impl Pacer {
    fn new(t0: u64, speed: f64) -> Self {
        Pacer { start: Instant::now(), t0, speed }
    }

    /// Wait until the `i`-th message, stamped `t_ns`, is due; false on termination.
    fn wait_for(&self, node: &mountnet_runtime::bus::Node, i: usize, t_ns: u64) -> bool {
        if self.speed > 0.0 {
            let due = Duration::from_secs_f64(t_ns.saturating_sub(self.t0) as f64 * 1e-9 / self.speed);
            let now = self.start.elapsed();
            return due <= now || node.wait(due - now).is_ok();
        }
        i % 1024 != 0 || node.wait(Duration::ZERO).is_ok()
    }
}
