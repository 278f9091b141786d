//! The MCAP side of the recorder: one JSON channel per recorded edge, metadata
//! first, chunks ended on a timer so a killed recorder loses at most the last
//! interval. No iceoryx2 here, so it is tested on its own.

use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use mountnet_core::mcap_io::*;
use mountnet_core::message::{Health, ImuSample, LevelSample, RawYaw, YawEstimate};
use mountnet_runtime::bus;
use mountnet_runtime::config::RecordConfig;
use mountnet_runtime::GapCounter;

use crate::json::{HealthJson, LevelJson, RawYawJson, YawEstimateJson};

/// How often the open chunk is ended and everything written is handed to the OS.
///
/// A kill -9 loses what is in the open chunk (it is compressed in memory and
/// its header is only written when it ends): at most this interval plus one
/// wake-up of the loop (≤ [`crate::WAIT`]), so well under a second.
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(500);

/// A recordable edge of the pipeline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Edge {
    /// `mountnet/imu/raw` → `/imu/raw`.
    ImuRaw = 0,
    /// `mountnet/imu/level` → `/imu/level`.
    ImuLevel = 1,
    /// `mountnet/yaw/raw` → `/yaw/raw`.
    YawRaw = 2,
    /// `mountnet/yaw/estimate` → `/yaw/estimate`.
    YawEstimate = 3,
    /// `mountnet/health` → `/health`.
    Health = 4,
}

impl Edge {
    /// Every edge, highest message rate first.
    pub const ALL: [Edge; 5] = [Edge::ImuRaw, Edge::ImuLevel, Edge::YawRaw, Edge::YawEstimate, Edge::Health];

    /// The iceoryx2 service.
    pub fn service(self) -> &'static str {
        match self {
            Edge::ImuRaw => bus::IMU_RAW,
            Edge::ImuLevel => bus::IMU_LEVEL,
            Edge::YawRaw => bus::YAW_RAW,
            Edge::YawEstimate => bus::YAW_ESTIMATE,
            Edge::Health => bus::HEALTH,
        }
    }

    /// The MCAP topic.
    pub fn topic(self) -> &'static str {
        match self {
            Edge::ImuRaw => IMU_RAW_TOPIC,
            Edge::ImuLevel => IMU_LEVEL_TOPIC,
            Edge::YawRaw => YAW_RAW_TOPIC,
            Edge::YawEstimate => YAW_ESTIMATE_TOPIC,
            Edge::Health => HEALTH_TOPIC,
        }
    }

    fn schema(self) -> (&'static str, &'static str) {
        match self {
            Edge::ImuRaw => (IMU_RAW_SCHEMA_NAME, IMU_RAW_SCHEMA),
            Edge::ImuLevel => (IMU_LEVEL_SCHEMA_NAME, IMU_LEVEL_SCHEMA),
            Edge::YawRaw => (YAW_RAW_SCHEMA_NAME, YAW_RAW_SCHEMA),
            Edge::YawEstimate => (YAW_ESTIMATE_SCHEMA_NAME, YAW_ESTIMATE_SCHEMA),
            Edge::Health => (HEALTH_SCHEMA_NAME, HEALTH_SCHEMA),
        }
    }

    /// Whether `[record]` asks for this edge.
    pub fn enabled(self, r: &RecordConfig) -> bool {
        match self {
            Edge::ImuRaw => r.imu_raw,
            Edge::ImuLevel => r.imu_level,
            Edge::YawRaw => r.yaw_raw,
            Edge::YawEstimate => r.yaw_estimate,
            Edge::Health => r.health,
        }
    }
}

/// Writes the recorded edges to MCAP.
pub struct Recorder<W: Write + Seek> {
    w: JsonMcapWriter<W>,
    channels: [Option<u16>; 5],
    /// Messages written per edge (indexed by `Edge as usize`).
    pub counts: [u64; 5],
    /// Sequence gaps per edge (health is per node, so its numbers are not checked).
    pub gaps: [GapCounter; 5],
    /// Newest pipeline time written.
    pub t_ns: u64,
    unflushed: u64,
    last_flush: Instant,
    /// What every part starts with: the metadata records and the edges' channels.
    metadata: Vec<(String, BTreeMap<String, String>)>,
    edges: Vec<Edge>,
    /// [`Recorder::split_every`] in ns (0 = one file), and where the open part
    /// ends on the pipeline clock (set by the first message).
    split_ns: u64,
    part_end_ns: Option<u64>,
}

/// A part's JSON MCAP writer: metadata records first (so a file cut short
/// still carries them), then one channel per edge, all of it flushed.
fn start_file<W: Write + Seek>(out: W, edges: &[Edge], metadata: &[(String, BTreeMap<String, String>)]) -> Result<(JsonMcapWriter<W>, [Option<u16>; 5])> {
    let mut w = JsonMcapWriter::new(out)?;
    for (name, m) in metadata {
        w.write_metadata(name, m.clone())?;
    }
    let mut channels = [None; 5];
    for &e in edges {
        let (name, schema) = e.schema();
        channels[e as usize] = Some(w.add_topic(e.topic(), name, schema)?);
    }
    w.flush()?;
    Ok((w, channels))
}

impl<W: Write + Seek> Recorder<W> {
    /// Start the file: metadata records first (so a file cut short still carries them),
    /// then one channel per edge; all of it is flushed before the first message.
    pub fn new(out: W, edges: &[Edge], metadata: Vec<(String, BTreeMap<String, String>)>) -> Result<Self> {
        let (w, channels) = start_file(out, edges, &metadata)?;
        Ok(Recorder {
            w,
            channels,
            counts: [0; 5],
            gaps: Default::default(),
            t_ns: 0,
            unflushed: 0,
            last_flush: Instant::now(),
            metadata,
            edges: edges.to_vec(),
            split_ns: 0,
            part_end_ns: None,
        })
    }

    /// Split the recording into parts of `every` of pipeline time each (zero =
    /// one file). The first part starts at the first message; a message at or
    /// past a part's end belongs to the next part ([`Recorder::split_due`]).
    pub fn split_every(mut self, every: Duration) -> Self {
        self.split_ns = every.as_nanos() as u64;
        self
    }

    /// Whether a message at pipeline time `t_ns` belongs to a new part: call
    /// [`Recorder::start_part`] before writing it.
    pub fn split_due(&self, t_ns: u64) -> bool {
        self.part_end_ns.is_some_and(|end| t_ns >= end)
    }

    /// Finish the open part (summary and footer) and go on in `out`, which
    /// starts like the first part; returns the finished part's writer. `t_ns`
    /// is the pipeline time of the message that starts it. The message counts
    /// and sequence checks go on across parts.
    pub fn start_part(&mut self, out: W, t_ns: u64) -> Result<W> {
        let (w, channels) = start_file(out, &self.edges, &self.metadata)?;
        self.channels = channels;
        let old = std::mem::replace(&mut self.w, w);
        if let Some(end) = self.part_end_ns {
            // The first end after t_ns, on the grid that the first message set.
            let k = t_ns.saturating_sub(end) / self.split_ns + 1;
            self.part_end_ns = Some(end + k * self.split_ns);
        }
        self.unflushed = 0;
        self.last_flush = Instant::now();
        old.finish().context("finishing the recording's part")
    }

    fn put<T: serde::Serialize>(&mut self, e: Edge, t_ns: u64, seq: u64, msg: &T) -> Result<()> {
        let Some(ch) = self.channels[e as usize] else { return Ok(()) };
        if e != Edge::Health {
            let missed = self.gaps[e as usize].observe(seq);
            if missed > 0 {
                eprintln!("record: {missed} message(s) missing on {} before seq {seq}", e.service());
            }
        }
        if self.split_ns > 0 && self.part_end_ns.is_none() {
            self.part_end_ns = Some(t_ns.saturating_add(self.split_ns));
        }
        self.w.write(ch, t_ns, seq, msg).with_context(|| format!("writing a {} message", e.topic()))?;
        self.counts[e as usize] += 1;
        self.unflushed += 1;
        self.t_ns = self.t_ns.max(t_ns);
        Ok(())
    }

    /// Record a raw IMU sample (drive format, no reference speed).
    pub fn imu_raw(&mut self, m: &ImuSample) -> Result<()> {
        self.put(Edge::ImuRaw, m.t_ns, m.seq, &ImuRawJson::new(m, f32::NAN))
    }
    /// Record a levelled sample.
    pub fn imu_level(&mut self, m: &LevelSample) -> Result<()> {
        self.put(Edge::ImuLevel, m.t_ns, m.seq, &LevelJson::from(m))
    }
    /// Record a raw yaw.
    pub fn yaw_raw(&mut self, m: &RawYaw) -> Result<()> {
        self.put(Edge::YawRaw, m.t_ns, m.seq, &RawYawJson::from(m))
    }
    /// Record a smoothed estimate.
    pub fn yaw_estimate(&mut self, m: &YawEstimate) -> Result<()> {
        self.put(Edge::YawEstimate, m.t_ns, m.seq, &YawEstimateJson::from(m))
    }
    /// Record a health report.
    pub fn health(&mut self, m: &Health) -> Result<()> {
        self.put(Edge::Health, m.t_ns, m.seq, &HealthJson::from(m))
    }

    /// End the open chunk when [`FLUSH_INTERVAL`] has passed since the last time and
    /// something was written since. Returns whether it flushed.
    pub fn flush_if_due(&mut self, now: Instant) -> Result<bool> {
        if self.unflushed == 0 || now.duration_since(self.last_flush) < FLUSH_INTERVAL {
            return Ok(false);
        }
        self.w.flush().context("flushing the recording")?;
        self.unflushed = 0;
        self.last_flush = now;
        Ok(true)
    }

    /// Write the summary and footer; returns the underlying writer.
    pub fn finish(self) -> Result<W> {
        self.w.finish().context("finishing the recording")
    }

    /// All messages written.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Sequence numbers skipped on the data edges.
    pub fn missing(&self) -> u64 {
        self.gaps.iter().map(|g| g.missing).sum()
    }

    /// "/imu/raw 8737, /imu/level 1747, …" for the enabled edges.
    pub fn summary(&self) -> String {
        Edge::ALL
            .iter()
            .filter(|e| self.channels[**e as usize].is_some())
            .map(|e| format!("{} {}", e.topic(), self.counts[*e as usize]))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs::File;
    use std::io::BufWriter;

    fn tmp(tag: &str) -> std::path::PathBuf {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        std::env::temp_dir().join(format!("mountnet-record-{tag}-{}-{nanos}.mcap", std::process::id()))
    }

    fn meta() -> Vec<(String, BTreeMap<String, String>)> {
        vec![("build".into(), BTreeMap::from([("mountnet_version".to_string(), "0".to_string())]))]
    }

    fn imu(i: u64) -> ImuSample {
        ImuSample { t_ns: i * 10_000_000, seq: i, acc: [0.1, 0.2, 9.8], gyro: [0.0, 0.0, 0.01], flags: 1 }
    }

    /// Topics and message counts of a file, read the way `mountnet recover` does.
    fn recovered(p: &std::path::Path) -> McapRecovery {
        let out = p.with_extension("rec.mcap");
        let r = recover_mcap(p, &out).unwrap();
        std::fs::remove_file(&out).unwrap();
        r
    }

    #[test]
    fn a_finished_recording_is_a_drive_and_has_every_topic() {
        let p = tmp("fin");
        let mut r = Recorder::new(BufWriter::new(File::create(&p).unwrap()), &Edge::ALL, meta()).unwrap();
        for i in 0..300 {
            r.imu_raw(&imu(i)).unwrap();
            if i % 5 == 0 {
                r.imu_level(&LevelSample { t_ns: i * 10_000_000, seq: i / 5, ..Default::default() }).unwrap();
            }
        }
        r.yaw_raw(&RawYaw { yaw_rad: f32::NAN, ..Default::default() }).unwrap();
        r.yaw_estimate(&YawEstimate { yaw_rad: f32::NAN, raw_yaw_rad: f32::NAN, ..Default::default() }).unwrap();
        r.health(&Health::default()).unwrap();
        assert_eq!(r.missing(), 0);
        assert!(r.summary().starts_with("/imu/raw 300, /imu/level 60, /yaw/raw 1"), "{}", r.summary());
        r.finish().unwrap().flush().unwrap();
        // The drive reader takes the raw samples back exactly.
        let d = read_drive_mcap_report(&p).unwrap();
        assert!(d.truncated.is_none());
        assert_eq!(d.drive.samples, (0..300).map(imu).collect::<Vec<_>>());
        let rec = recovered(&p);
        assert!(rec.had_footer && rec.tail_bytes == 0 && rec.damaged_records == 0, "{rec:?}");
        assert_eq!(rec.messages["/imu/raw"], 300);
        assert_eq!(rec.messages["/health"], 1);
        assert_eq!((rec.schemas, rec.channels, rec.metadata), (5, 5, 1));
        std::fs::remove_file(&p).unwrap();
    }

    #[test]
    fn an_abandoned_recording_keeps_everything_up_to_the_last_flush() {
        let p = tmp("kill");
        let mut r = Recorder::new(BufWriter::new(File::create(&p).unwrap()), &[Edge::ImuRaw], meta()).unwrap();
        let t0 = Instant::now();
        for i in 0..1000 {
            r.imu_raw(&imu(i)).unwrap();
            // Pretend 10 ms pass per sample: a flush every 50 samples.
            let flushed = r.flush_if_due(t0 + Duration::from_millis(10 * (i + 1))).unwrap();
            assert_eq!(flushed, (i + 1) % 50 == 0, "sample {i}");
        }
        for i in 1000..1020 {
            r.imu_raw(&imu(i)).unwrap();
        }
        // What a kill -9 leaves: the bytes the process handed to the OS. Dropping the
        // writer would finish the file, so leak it instead.
        std::mem::forget(r);
        let rec = recovered(&p);
        assert!(!rec.had_footer, "{rec:?}");
        assert_eq!(rec.messages["/imu/raw"], 1000, "{rec:?}");
        assert_eq!(rec.metadata, 1);
        std::fs::remove_file(&p).unwrap();
    }

    #[test]
    fn a_split_recording_is_parts_each_finished_on_the_pipeline_clock() {
        // Samples every 0.1 s from t = 3 s to 27 s, then a gap to 45 s; parts of 10 s
        // counted from the first message: [3, 13), [13, 23), [23, 33), then 45 s is in [43, 53).
        let paths: Vec<_> = (0..4).map(|k| tmp(&format!("part{k}"))).collect();
        let open = |k: usize| BufWriter::new(File::create(&paths[k]).unwrap());
        let mut r = Recorder::new(open(0), &[Edge::ImuRaw, Edge::ImuLevel], meta()).unwrap().split_every(Duration::from_secs(10));
        let mut part = 0;
        let ts: Vec<u64> = (30..270).chain(450..460).collect();
        for &i in &ts {
            let t_ns = i * 100_000_000;
            if r.split_due(t_ns) {
                part += 1;
                r.start_part(open(part), t_ns).unwrap().flush().unwrap();
            }
            r.imu_raw(&ImuSample { t_ns, ..imu(i) }).unwrap();
            r.imu_level(&LevelSample { t_ns, seq: i, ..Default::default() }).unwrap();
        }
        // The sequence check runs on across parts: the one gap is the real one (imu and level).
        assert_eq!(r.missing(), 2 * (450 - 270));
        r.finish().unwrap().flush().unwrap();
        assert_eq!(part, 3);
        assert_eq!(sample_counts(&paths), [100, 100, 40, 10]);
        for (k, p) in paths.iter().enumerate() {
            let rec = recovered(p);
            assert!(rec.had_footer && rec.tail_bytes == 0 && rec.damaged_records == 0, "part {k}: {rec:?}");
            assert_eq!((rec.schemas, rec.channels, rec.metadata), (2, 2, 1), "part {k} starts like the first");
            assert_eq!(rec.messages["/imu/level"], rec.messages["/imu/raw"], "part {k}");
            let d = read_drive_mcap_report(p).unwrap().drive;
            let (first, last) = (d.samples[0].t_ns / 100_000_000, d.samples.last().unwrap().t_ns / 100_000_000);
            let want = [(30, 129), (130, 229), (230, 269), (450, 459)][k];
            assert_eq!((first, last), want, "part {k}");
        }
        for p in &paths {
            std::fs::remove_file(p).unwrap();
        }
    }

    fn sample_counts(paths: &[std::path::PathBuf]) -> Vec<usize> {
        paths.iter().map(|p| read_drive_mcap_report(p).unwrap().drive.samples.len()).collect()
    }
}
