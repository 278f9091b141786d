//! The project's MCAP drive format, readable by Foxglove and any MCAP tool.
//!
//! A drive is one topic, [`IMU_RAW_TOPIC`], with one JSON message per sample
//! (schema [`IMU_RAW_SCHEMA`], encoding `jsonschema`) in zstd-compressed
//! chunks, plus a metadata record named [`DRIVE_METADATA`] holding the
//! [`DriveMeta`] fields as strings. Messages stay in recorded order: log time
//! and publish time are the sample's `t_ns`, which may repeat or go backwards.
//!
//! [`JsonMcapWriter`] is the generic part, for recording any stage's output.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read, Seek, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use mcap::records::{op, MessageHeader, Metadata, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Compression, McapError, WriteOptions};
use serde::{Deserialize, Serialize};

use crate::csv_reader::{read_csv, CsvOptions};
use crate::drive::{Drive, DriveMeta};
use crate::error::InputError;
use crate::message::ImuSample;

/// Topic of the raw IMU samples.
pub const IMU_RAW_TOPIC: &str = "/imu/raw";
/// Schema name of [`ImuRawJson`] messages.
pub const IMU_RAW_SCHEMA_NAME: &str = "mountnet.ImuRaw";
/// Name of the metadata record holding the [`DriveMeta`] fields.
pub const DRIVE_METADATA: &str = "drive";

/// JSON Schema (draft 2020-12) of [`ImuRawJson`], with units, for Foxglove.
pub const IMU_RAW_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "mountnet.ImuRaw",
  "description": "One raw IMU sample in the sensor frame, as acquired.",
  "type": "object",
  "properties": {
    "t_ns": { "type": "integer", "minimum": 0, "description": "Sample time on the pipeline clock, ns (as recorded: may repeat or go backwards)" },
    "seq": { "type": "integer", "minimum": 0, "description": "Sequence number from the source; gaps mean drops" },
    "acc": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3, "description": "Specific force x, y, z, m/s^2, gravity included" },
    "gyro": { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3, "description": "Angular rate x, y, z, rad/s, right-handed" },
    "flags": { "type": "integer", "minimum": 0, "description": "Bit flags (1 = replayed)" },
    "speed_m_s": { "type": ["number", "null"], "description": "Reference ground speed, m/s (GNSS; null when unknown)" }
  },
  "required": ["t_ns", "seq", "acc", "gyro", "flags"]
}"#;

/// One message on [`IMU_RAW_TOPIC`]: an [`ImuSample`] plus the reference speed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImuRawJson {
    /// Sample time, ns.
    pub t_ns: u64,
    /// Sequence number.
    pub seq: u64,
    /// Specific force, m/s².
    pub acc: [f32; 3],
    /// Angular rate, rad/s.
    pub gyro: [f32; 3],
    /// Bit flags.
    pub flags: u32,
    /// Reference speed, m/s; `None` (JSON null) when unknown.
    #[serde(default)]
    pub speed_m_s: Option<f32>,
}

impl ImuRawJson {
    /// Build from a sample and its speed (non-finite speed becomes `None`).
    pub fn new(s: &ImuSample, speed: f32) -> Self {
        ImuRawJson {
            t_ns: s.t_ns,
            seq: s.seq,
            acc: s.acc,
            gyro: s.gyro,
            flags: s.flags,
            speed_m_s: speed.is_finite().then_some(speed),
        }
    }
    /// Split into the sample and its speed (NaN when unknown).
    pub fn split(&self) -> (ImuSample, f32) {
        let s = ImuSample { t_ns: self.t_ns, seq: self.seq, acc: self.acc, gyro: self.gyro, flags: self.flags };
        (s, self.speed_m_s.unwrap_or(f32::NAN))
    }
}

/// An error while writing MCAP.
#[derive(Debug, thiserror::Error)]
pub enum McapWriteError {
    /// From the mcap crate or the underlying writer.
    #[error("MCAP: {0}")]
    Mcap(#[from] McapError),
    /// A message could not be encoded as JSON.
    #[error("JSON encoding: {0}")]
    Json(#[from] serde_json::Error),
    /// I/O outside the mcap writer (flush, rename).
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// Writes JSON messages to an MCAP file in zstd-compressed chunks.
///
/// Note that serde_json writes non-finite floats as `null`.
pub struct JsonMcapWriter<W: Write + Seek> {
    inner: mcap::Writer<W>,
    buf: Vec<u8>,
}

impl<W: Write + Seek> JsonMcapWriter<W> {
    /// Start an MCAP stream on `w`.
    pub fn new(w: W) -> Result<Self, McapWriteError> {
        let opts = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            .compression_threads(0)
            .library(format!("mountnet/{} ({})", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER));
        Ok(JsonMcapWriter { inner: opts.create(w)?, buf: Vec::with_capacity(256) })
    }

    /// Add a JSON topic with a JSON Schema; returns the channel id for [`Self::write`].
    pub fn add_topic(&mut self, topic: &str, schema_name: &str, schema_json: &str) -> Result<u16, McapWriteError> {
        let schema = self.inner.add_schema(schema_name, "jsonschema", schema_json.as_bytes())?;
        Ok(self.inner.add_channel(schema, topic, "json", &BTreeMap::new())?)
    }

    /// Write one message; log and publish time are `t_ns`, the MCAP sequence is `seq` wrapped to u32.
    pub fn write<T: Serialize>(&mut self, channel: u16, t_ns: u64, seq: u64, msg: &T) -> Result<(), McapWriteError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg)?;
        let header = MessageHeader { channel_id: channel, sequence: seq as u32, log_time: t_ns, publish_time: t_ns };
        Ok(self.inner.write_to_known_channel(&header, &self.buf)?)
    }

    /// Write a metadata record (ends the current chunk).
    pub fn write_metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<(), McapWriteError> {
        Ok(self.inner.write_metadata(&Metadata { name: name.to_string(), metadata })?)
    }

    /// End the current chunk and flush, so a reader sees everything written so far.
    pub fn flush(&mut self) -> Result<(), McapWriteError> {
        Ok(self.inner.flush()?)
    }

    /// Write the summary and footer; returns the underlying writer.
    pub fn finish(mut self) -> Result<W, McapWriteError> {
        self.inner.finish()?;
        Ok(self.inner.into_inner())
    }
}

fn opt_to_string(v: Option<f64>) -> String {
    v.map(|x| x.to_string()).unwrap_or_default()
}

/// The [`DRIVE_METADATA`] record of a drive: every [`DriveMeta`] field as a string,
/// plus `mountnet_version`.
pub fn drive_meta_to_map(meta: &DriveMeta) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    let mut put = |k: &str, v: String| {
        m.insert(k.to_string(), v);
    };
    put("name", meta.name.clone());
    put("source", meta.source.clone());
    put("license", meta.license.clone());
    put("attribution", meta.attribution.clone());
    put("rate_hz", meta.rate_hz.to_string());
    put("frame", meta.frame.clone());
    put("mount_yaw_deg", opt_to_string(meta.mount_yaw_deg));
    put("mount_known", meta.mount_known.to_string());
    put("ref_mount_yaw_deg", opt_to_string(meta.ref_mount_yaw_deg));
    put("mountnet_version", env!("CARGO_PKG_VERSION").to_string());
    m
}

/// Parse a [`DRIVE_METADATA`] record; missing keys are left at their defaults.
pub fn drive_meta_from_map(m: &BTreeMap<String, String>) -> Result<DriveMeta, String> {
    let text = |k: &str| m.get(k).cloned().unwrap_or_default();
    let num = |k: &str| -> Result<Option<f64>, String> {
        match m.get(k).map(|v| v.trim()) {
            None | Some("") => Ok(None),
            Some(v) => v.parse::<f64>().map(Some).map_err(|_| format!("metadata '{k}': '{v}' is not a number")),
        }
    };
    let mount_known = match m.get("mount_known").map(|v| v.trim()) {
        None | Some("") | Some("false") => false,
        Some("true") => true,
        Some(v) => return Err(format!("metadata 'mount_known': '{v}' is not true or false")),
    };
    Ok(DriveMeta {
        name: text("name"),
        source: text("source"),
        license: text("license"),
        attribution: text("attribution"),
        rate_hz: num("rate_hz")?.unwrap_or(0.0),
        frame: text("frame"),
        mount_yaw_deg: num("mount_yaw_deg")?,
        mount_known,
        ref_mount_yaw_deg: num("ref_mount_yaw_deg")?,
    })
}

/// `path` with `.tmp` appended to its file name.
fn tmp_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Write `drive` as MCAP to `path` (through `path.tmp`, renamed when complete).
///
/// Samples with a non-finite acc or gyro value cannot be written as JSON: they
/// are skipped, and their count is returned. A non-finite speed becomes null.
pub fn write_drive_mcap(drive: &Drive, path: &Path) -> Result<usize, InputError> {
    let tmp = tmp_path(path);
    let result = write_drive_to(drive, &tmp).and_then(|skipped| {
        std::fs::rename(&tmp, path)?;
        Ok(skipped)
    });
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        InputError::file(path, format!("cannot write MCAP: {e}"))
    })
}

fn write_drive_to(drive: &Drive, tmp: &Path) -> Result<usize, McapWriteError> {
    let mut w = JsonMcapWriter::new(BufWriter::new(File::create(tmp)?))?;
    // Metadata first, so that a file cut short still carries it.
    w.write_metadata(DRIVE_METADATA, drive_meta_to_map(&drive.meta))?;
    let ch = w.add_topic(IMU_RAW_TOPIC, IMU_RAW_SCHEMA_NAME, IMU_RAW_SCHEMA)?;
    let mut skipped = 0;
    for (i, s) in drive.samples.iter().enumerate() {
        if !s.acc.iter().chain(s.gyro.iter()).all(|v| v.is_finite()) {
            skipped += 1;
            continue;
        }
        let speed = drive.speed.get(i).copied().unwrap_or(f32::NAN);
        w.write(ch, s.t_ns, s.seq, &ImuRawJson::new(s, speed))?;
    }
    let file = w.finish()?.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    Ok(skipped)
}

/// A drive read from MCAP, and what was wrong with the file's end, if anything.
#[derive(Debug)]
pub struct McapDrive {
    /// The messages that could be read, and the metadata.
    pub drive: Drive,
    /// Set when the file is cut short (e.g. the writer was killed): the
    /// messages before the cut are in `drive`.
    pub truncated: Option<InputError>,
}

/// Read a drive from MCAP: every [`IMU_RAW_TOPIC`] message in file order, and
/// the metadata from the [`DRIVE_METADATA`] record (the name falls back to the
/// file stem). A file cut short yields the messages before the cut, with a
/// warning on stderr; see [`read_drive_mcap_report`] to handle that yourself.
pub fn read_drive_mcap(path: &Path) -> Result<Drive, InputError> {
    let r = read_drive_mcap_report(path)?;
    if let Some(e) = &r.truncated {
        eprintln!("warning: {e}; using the {} messages before the cut", r.drive.samples.len());
    }
    Ok(r.drive)
}

/// Like [`read_drive_mcap`], but reports a truncated file instead of printing.
pub fn read_drive_mcap_report(path: &Path) -> Result<McapDrive, InputError> {
    let file = File::open(path).map_err(|e| InputError::file(path, format!("cannot open: {e}")))?;
    let len = file.metadata().map(|m| m.len()).unwrap_or(u64::MAX);
    let mut src = BufReader::with_capacity(1 << 16, file);
    // The mcap crate is meant to return errors on bad input; this is a belt
    // against any arithmetic or slicing panic left in it.
    match catch_unwind(AssertUnwindSafe(|| read_mcap(path, len, &mut src))) {
        Ok(r) => r,
        Err(_) => Err(InputError::file(path, "corrupt MCAP file (the reader failed)")),
    }
}

/// Why reading stopped early.
enum Stop {
    Mcap(McapError),
    Input(InputError),
}

impl From<McapError> for Stop {
    fn from(e: McapError) -> Self {
        Stop::Mcap(e)
    }
}

#[derive(Default)]
struct ReadState {
    records: u64,
    channels: HashMap<u16, String>,
    imu_channels: Vec<u16>,
    meta: Option<BTreeMap<String, String>>,
    drive: Drive,
}

fn read_mcap<R: Read>(path: &Path, len: u64, src: &mut R) -> Result<McapDrive, InputError> {
    let mut st = ReadState::default();
    let limit = usize::try_from(len).unwrap_or(usize::MAX);
    let stop = read_records(path, limit, src, &mut st).err();
    let mut truncated = None;
    match stop {
        None => {}
        Some(Stop::Input(e)) => return Err(e),
        Some(Stop::Mcap(e)) if st.records == 0 => {
            return Err(InputError::file(path, format!("not an MCAP file: {e}")));
        }
        Some(Stop::Mcap(e)) if is_cut(&e) && !st.drive.samples.is_empty() => {
            truncated = Some(InputError::file(path, format!("MCAP file is cut short or its end is damaged ({e})")));
        }
        Some(Stop::Mcap(e)) if is_cut(&e) => {
            return Err(InputError::file(path, format!("MCAP file is cut short before any {IMU_RAW_TOPIC} message ({e})")));
        }
        Some(Stop::Mcap(e)) => return Err(InputError::file(path, format!("corrupt MCAP file: {e}"))),
    }
    if st.imu_channels.is_empty() {
        let mut topics: Vec<&str> = st.channels.values().map(|s| s.as_str()).collect();
        topics.sort_unstable();
        let have = if topics.is_empty() { "none".to_string() } else { topics.join(", ") };
        return Err(InputError::file(path, format!("no {IMU_RAW_TOPIC} channel (topics: {have})")));
    }
    if st.drive.samples.is_empty() {
        return Err(InputError::file(path, format!("no messages on {IMU_RAW_TOPIC}")));
    }
    let mut meta = match &st.meta {
        Some(m) => drive_meta_from_map(m)
            .map_err(|e| InputError::file(path, format!("'{DRIVE_METADATA}' metadata record: {e}")))?,
        None => DriveMeta::default(),
    };
    if meta.name.is_empty() {
        meta.name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    }
    st.drive.meta = meta;
    Ok(McapDrive { drive: st.drive, truncated })
}

/// Whether `e` is what a file cut short gives: it ends inside a record, or a
/// record claims more bytes than the file holds.
fn is_cut(e: &McapError) -> bool {
    matches!(e, McapError::UnexpectedEof | McapError::RecordTooLarge { .. } | McapError::ChunkTooLarge(_))
}

fn read_records<R: Read>(path: &Path, limit: usize, src: &mut R, st: &mut ReadState) -> Result<(), Stop> {
    let opts = LinearReaderOptions::default()
        .with_record_length_limit(limit)
        .with_validate_chunk_crcs(true)
        .with_validate_data_section_crc(true)
        .with_validate_summary_section_crc(true);
    let mut reader = LinearReader::new_with_options(opts);
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event? {
            LinearReadEvent::ReadRequest(need) => {
                let n = loop {
                    match src.read(reader.insert(need)) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return Err(Stop::Input(InputError::file(path, format!("read error: {e}")))),
                    }
                };
                reader.notify_read(n);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        st.records += 1;
        // Parse only the records we use; the rest (indexes, attachments…) are skipped.
        if !matches!(opcode, op::CHANNEL | op::MESSAGE | op::METADATA) {
            continue;
        }
        match mcap::parse_record(opcode, data)? {
            Record::Channel(ch) => {
                if ch.topic == IMU_RAW_TOPIC && !st.imu_channels.contains(&ch.id) {
                    if ch.message_encoding != "json" {
                        let msg = format!("channel {IMU_RAW_TOPIC} has message encoding '{}', expected 'json'", ch.message_encoding);
                        return Err(Stop::Input(InputError::file(path, msg)));
                    }
                    st.imu_channels.push(ch.id);
                }
                st.channels.insert(ch.id, ch.topic);
            }
            Record::Message { header, data } => {
                if !st.channels.contains_key(&header.channel_id) {
                    return Err(McapError::UnknownChannel(header.sequence, header.channel_id).into());
                }
                if st.imu_channels.contains(&header.channel_id) {
                    let i = st.drive.samples.len() as u64;
                    let m: ImuRawJson = serde_json::from_slice(&data).map_err(|e| {
                        let msg = format!("{IMU_RAW_TOPIC} message {i} is not valid {IMU_RAW_SCHEMA_NAME} JSON: {e}");
                        Stop::Input(InputError::line(path, i, msg))
                    })?;
                    let (s, v) = m.split();
                    st.drive.samples.push(s);
                    st.drive.speed.push(v);
                }
            }
            Record::Metadata(m) if m.name == DRIVE_METADATA && st.meta.is_none() => st.meta = Some(m.metadata),
            _ => {}
        }
    }
    Ok(())
}

/// Read a drive from MCAP (`.mcap`) or CSV (anything else). For CSV the
/// metadata comes from the data set's `manifest.json`, when the file is listed.
pub fn read_drive(path: &Path, csv: &CsvOptions) -> Result<Drive, InputError> {
    let is_mcap = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    if is_mcap {
        return read_drive_mcap(path);
    }
    let mut drive = read_csv(path, csv)?;
    if let Some(m) = crate::manifest::Manifest::find_for(path) {
        if let Some(e) = m.entry(path) {
            e.apply(&mut drive.meta);
        }
    }
    Ok(drive)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp_dir(tag: &str) -> PathBuf {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos();
        let d = std::env::temp_dir().join(format!("mountnet-mcap-{tag}-{}-{nanos}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn synthetic() -> Drive {
        let meta = DriveMeta {
            name: "synthetic".into(),
            source: "unit test".into(),
            license: "CC0".into(),
            attribution: "nobody".into(),
            rate_hz: 100.0,
            frame: "x forward, y left, z up".into(),
            mount_yaw_deg: Some(-12.5),
            mount_known: true,
            ref_mount_yaw_deg: None,
        };
        let mut d = Drive { meta, ..Drive::default() };
        let ts = [0u64, 10_000_000, 10_000_000, 5_000_000, 30_000_000, u64::MAX];
        for (i, &t) in ts.iter().enumerate() {
            let k = i as f32;
            d.samples.push(ImuSample {
                t_ns: t,
                seq: if i == 5 { u64::MAX } else { i as u64 },
                acc: [0.1 * k, -0.0, 9.80665 + 1e-7 * k],
                gyro: [1e-30, f32::MAX, -f32::MIN_POSITIVE],
                flags: i as u32,
            });
            d.speed.push(if i % 2 == 0 { f32::NAN } else { 3.3 * k });
        }
        d
    }

    #[test]
    fn mcap_round_trip_synthetic() {
        let dir = tmp_dir("rt");
        let p = dir.join("syn.mcap");
        let mut d = synthetic();
        d.samples.push(ImuSample { acc: [f32::NAN, 0.0, 0.0], ..d.samples[0] });
        d.speed.push(1.0);
        d.samples.push(ImuSample { gyro: [0.0, f32::INFINITY, 0.0], ..d.samples[0] });
        d.speed.push(1.0);
        assert_eq!(write_drive_mcap(&d, &p).unwrap(), 2);
        assert!(!tmp_path(&p).exists());
        let r = read_drive_mcap_report(&p).unwrap();
        assert!(r.truncated.is_none());
        let back = r.drive;
        assert_eq!(back.samples, d.samples[..6]);
        for (a, b) in back.samples.iter().zip(&d.samples) {
            assert_eq!(a.acc[1].to_bits(), b.acc[1].to_bits(), "-0.0 keeps its sign");
        }
        assert_eq!(back.speed.len(), 6);
        for (a, b) in back.speed.iter().zip(&d.speed) {
            assert!(a == b || (a.is_nan() && b.is_nan()), "{a} vs {b}");
        }
        assert_eq!(back.meta, d.meta);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mcap_metadata_round_trip_and_name_fallback() {
        let mut m = synthetic().meta;
        m.mount_yaw_deg = None;
        m.mount_known = false;
        m.ref_mount_yaw_deg = Some(93.25);
        m.rate_hz = 40.000001;
        let map = drive_meta_to_map(&m);
        assert_eq!(map["mount_yaw_deg"], "");
        assert_eq!(map["mount_known"], "false");
        assert_eq!(map["mountnet_version"], env!("CARGO_PKG_VERSION"));
        assert_eq!(drive_meta_from_map(&map).unwrap(), m);
        let mut bad = map.clone();
        bad.insert("rate_hz".into(), "fast".into());
        assert!(drive_meta_from_map(&bad).unwrap_err().contains("rate_hz"));

        let dir = tmp_dir("meta");
        let p = dir.join("stem_name.mcap");
        let mut d = synthetic();
        d.meta.name.clear();
        write_drive_mcap(&d, &p).unwrap();
        assert_eq!(read_drive_mcap(&p).unwrap().meta.name, "stem_name");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mcap_generic_writer_and_wrong_topic() {
        let mut w = JsonMcapWriter::new(std::io::Cursor::new(Vec::new())).unwrap();
        let ch = w.add_topic("/other", "x", r#"{"type":"object"}"#).unwrap();
        w.write(ch, 5, 1, &serde_json::json!({"a": 1})).unwrap();
        let bytes = w.finish().unwrap().into_inner();
        let dir = tmp_dir("topic");
        let p = dir.join("other.mcap");
        std::fs::write(&p, bytes).unwrap();
        let e = read_drive_mcap(&p).unwrap_err().to_string();
        assert!(e.contains("no /imu/raw channel (topics: /other)") && e.contains("other.mcap"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mcap_bad_json_names_the_message() {
        let mut w = JsonMcapWriter::new(std::io::Cursor::new(Vec::new())).unwrap();
        let ch = w.add_topic(IMU_RAW_TOPIC, IMU_RAW_SCHEMA_NAME, IMU_RAW_SCHEMA).unwrap();
        let good = ImuRawJson::new(&ImuSample::default(), 1.0);
        w.write(ch, 0, 0, &good).unwrap();
        w.write(ch, 1, 1, &serde_json::json!({"t_ns": 1, "acc": [1, 2]})).unwrap();
        let bytes = w.finish().unwrap().into_inner();
        let dir = tmp_dir("json");
        let p = dir.join("bad.mcap");
        std::fs::write(&p, bytes).unwrap();
        let e = read_drive_mcap(&p).unwrap_err();
        assert_eq!(e.line, Some(1));
        assert!(e.to_string().contains("/imu/raw message 1 is not valid"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn mcap_missing_file_names_the_path() {
        let p = std::env::temp_dir().join("mountnet-definitely-missing-1234.mcap");
        let e = read_drive_mcap(&p).unwrap_err().to_string();
        assert!(e.contains("mountnet-definitely-missing-1234.mcap") && e.contains("cannot open"), "{e}");
    }

    #[test]
    fn mcap_garbage_and_truncation_are_errors_not_panics() {
        let dir = tmp_dir("bad");
        let good = dir.join("good.mcap");
        let mut d = synthetic();
        // Enough samples for a chunk of some size.
        for i in 0..2000u64 {
            d.samples.push(ImuSample { t_ns: i * 10_000_000, seq: i, acc: [i as f32, 1.0, 9.8], ..Default::default() });
            d.speed.push(i as f32);
        }
        write_drive_mcap(&d, &good).unwrap();
        let bytes = std::fs::read(&good).unwrap();
        let p = dir.join("x.mcap");

        for garbage in [&b""[..], b"hello", &[0u8; 100], mcap::MAGIC, &bytes[..8 + 9]] {
            std::fs::write(&p, garbage).unwrap();
            let e = read_drive_mcap(&p).unwrap_err().to_string();
            assert!(e.starts_with(&p.display().to_string()), "{e}");
        }
        // Flipped bytes anywhere must not panic.
        for i in (0..bytes.len()).step_by(61) {
            let mut b = bytes.clone();
            b[i] ^= 0x5a;
            std::fs::write(&p, &b).unwrap();
            let _ = read_drive_mcap_report(&p);
        }
        // Cut anywhere: an error, or a prefix of the samples flagged as truncated.
        let mut prefixes = 0;
        for cut in (0..bytes.len()).step_by(97) {
            std::fs::write(&p, &bytes[..cut]).unwrap();
            match read_drive_mcap_report(&p) {
                Ok(r) => {
                    assert!(r.truncated.is_some(), "cut at {cut} not flagged");
                    let n = r.drive.samples.len();
                    assert_eq!(r.drive.samples, d.samples[..n]);
                    assert_eq!(r.drive.meta, d.meta);
                    prefixes += 1;
                }
                Err(e) => assert!(e.to_string().contains("x.mcap"), "{e}"),
            }
        }
        assert!(prefixes > 0, "no truncated file gave its readable messages");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
