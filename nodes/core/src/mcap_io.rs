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
        crate::durable::sync_folder_of(path)?;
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
        Some(Stop::Mcap(e)) => return Err(InputError::file(path, format!("corrupt MCAP file: {e} (if a recording was cut short, `mountnet recover` repairs it)"))),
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
    let opts = checked_reader_options(limit).with_validate_data_section_crc(true).with_validate_summary_section_crc(true);
    let mut records = 0;
    let result = read_mcap_records(src, opts, &mut records, |opcode, data| drive_record(path, st, opcode, data));
    st.records = records;
    result.map_err(|stop| match stop {
        RecordStop::Mcap(e) => Stop::Mcap(e),
        RecordStop::Read(e) => Stop::Input(InputError::file(path, format!("read error: {e}"))),
        RecordStop::Handler(s) => s,
    })
}

/// Check that every length prefix inside a Header, Schema, Channel or
/// Metadata record fits in the record, before the mcap crate parses it: the
/// crate reserves a string's declared length up front, so a few corrupt
/// bytes could otherwise ask for gigabytes (found by fuzzing).
fn record_lengths_fit(op: u8, body: &[u8]) -> bool {
    struct Cur<'a>(&'a [u8]);
    impl Cur<'_> {
        fn skip(&mut self, n: usize) -> Option<()> {
            self.0 = self.0.get(n..)?;
            Some(())
        }
        fn u32(&mut self) -> Option<usize> {
            let v = u32::from_le_bytes(self.0.get(..4)?.try_into().ok()?) as usize;
            self.skip(4)?;
            Some(v)
        }
        fn string(&mut self) -> Option<()> {
            let n = self.u32()?;
            self.skip(n)
        }
        fn map(&mut self) -> Option<()> {
            let n = self.u32()?;
            let mut inner = Cur(self.0.get(..n)?);
            while !inner.0.is_empty() {
                inner.string()?;
                inner.string()?;
            }
            self.skip(n)
        }
    }
    let mut c = Cur(body);
    let ok = match op {
        // Header: profile, library.
        0x01 => c.string().and_then(|_| c.string()),
        // Schema: id u16, name, encoding, data (u32 length).
        0x03 => c.skip(2).and_then(|_| c.string()).and_then(|_| c.string()).and_then(|_| c.string()),
        // Channel: id u16, schema id u16, topic, message encoding, metadata map.
        0x04 => c.skip(4).and_then(|_| c.string()).and_then(|_| c.string()).and_then(|_| c.map()),
        // Metadata: name, map.
        0x0C => c.string().and_then(|_| c.map()),
        _ => Some(()),
    };
    ok.is_some()
}

/// [`mcap::parse_record`] behind [`record_lengths_fit`].
fn parse_record_checked(opcode: u8, body: &[u8]) -> Result<Record<'_>, McapError> {
    if !record_lengths_fit(opcode, body) {
        return Err(McapError::Io(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("record 0x{opcode:02x} has a length field larger than the record (corrupt file)"),
        )));
    }
    mcap::parse_record(opcode, body)
}

/// One record of a drive file: channels, `/imu/raw` messages and the drive metadata are used.
fn drive_record(path: &Path, st: &mut ReadState, opcode: u8, data: &[u8]) -> Result<(), Stop> {
    // Parse only the records we use; the rest (indexes, attachments…) are skipped.
    if !matches!(opcode, op::CHANNEL | op::MESSAGE | op::METADATA) {
        return Ok(());
    }
    match parse_record_checked(opcode, data)? {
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
    Ok(())
}

/// Why [`read_mcap_records`] stopped before the end of its input.
#[derive(Debug)]
pub enum RecordStop<E> {
    /// The MCAP data is damaged or cut short here.
    Mcap(McapError),
    /// Reading the input failed.
    Read(std::io::Error),
    /// The record handler returned an error.
    Handler(E),
}

/// Reader options for untrusted input of `limit` bytes: chunk CRCs are checked and no
/// record may claim more than `limit` bytes (so a damaged length field cannot make the
/// reader allocate more than the input holds).
pub fn checked_reader_options(limit: usize) -> LinearReaderOptions {
    LinearReaderOptions::default().with_record_length_limit(limit).with_validate_chunk_crcs(true)
}

/// Hand every record of an MCAP stream to `f` as (opcode, body), in file order, with the
/// records inside chunks unpacked (chunks are decompressed as a stream, so the records of a
/// chunk cut short are handed over up to the cut). `records` counts the records handed over,
/// also when reading stops early, so a caller can tell "not MCAP at all" from "cut short".
///
/// Reading stops at the first damaged or missing byte, or the first handler error;
/// everything before it has been handed over. Parse a record with [`mcap::parse_record`].
/// Used by the drive reader and by [`recover_mcap`].
pub fn read_mcap_records<R: Read, E>(
    src: &mut R,
    options: LinearReaderOptions,
    records: &mut u64,
    mut f: impl FnMut(u8, &[u8]) -> Result<(), E>,
) -> Result<(), RecordStop<E>> {
    let mut reader = LinearReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(RecordStop::Mcap)? {
            LinearReadEvent::ReadRequest(need) => {
                let n = loop {
                    match src.read(reader.insert(need)) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return Err(RecordStop::Read(e)),
                    }
                };
                reader.notify_read(n);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        *records += 1;
        f(opcode, data).map_err(RecordStop::Handler)?;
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

// ---------------------------------------------------------------------------
// Recordings of the edge pipeline (`mountnet-record`): one JSON topic per edge.
// ---------------------------------------------------------------------------

/// Topic of the levelled 20 Hz samples in a recording.
pub const IMU_LEVEL_TOPIC: &str = "/imu/level";
/// Topic of the raw estimator output in a recording.
pub const YAW_RAW_TOPIC: &str = "/yaw/raw";
/// Topic of the smoothed estimate in a recording.
pub const YAW_ESTIMATE_TOPIC: &str = "/yaw/estimate";
/// Topic of the node health reports in a recording.
pub const HEALTH_TOPIC: &str = "/health";

/// Schema name of `/imu/level` messages.
pub const IMU_LEVEL_SCHEMA_NAME: &str = "mountnet.LevelSample";
/// Schema name of `/yaw/raw` messages.
pub const YAW_RAW_SCHEMA_NAME: &str = "mountnet.RawYaw";
/// Schema name of `/yaw/estimate` messages.
pub const YAW_ESTIMATE_SCHEMA_NAME: &str = "mountnet.YawEstimate";
/// Schema name of `/health` messages.
pub const HEALTH_SCHEMA_NAME: &str = "mountnet.Health";

/// JSON Schema of a [`crate::message::LevelSample`] in a recording. Non-finite floats are `null`.
pub const IMU_LEVEL_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "mountnet.LevelSample",
  "description": "One preprocessed 20 Hz sample in the levelled frame (x' = sensor x projected, z' = up), gravity removed. Non-finite values are null.",
  "type": "object",
  "properties": {
    "t_ns": { "type": "integer", "minimum": 0, "description": "Time of the output tick on the pipeline clock, ns (a multiple of 50 ms)" },
    "seq": { "type": "integer", "minimum": 0, "description": "Output sequence number" },
    "acc": { "type": "array", "items": { "type": ["number", "null"] }, "minItems": 3, "maxItems": 3, "description": "Levelled specific force minus g, x' y' z', m/s^2" },
    "gyro": { "type": "array", "items": { "type": ["number", "null"] }, "minItems": 3, "maxItems": 3, "description": "Levelled angular rate x' y' z', rad/s; gyro[2] is the yaw rate about up" },
    "roll": { "type": ["number", "null"], "description": "Roll of the sensor relative to level, rad" },
    "pitch": { "type": ["number", "null"], "description": "Pitch of the sensor relative to level, rad" },
    "segment": { "type": "integer", "minimum": 0, "description": "Continuous-data segment id; it increases after every gap" }
  },
  "required": ["t_ns", "seq", "acc", "gyro", "roll", "pitch", "segment"]
}"#;

/// JSON Schema of a [`crate::message::RawYaw`] in a recording. Non-finite floats are `null`.
pub const YAW_RAW_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "mountnet.RawYaw",
  "description": "The estimator output for one 0.5 s step. Non-finite values are null.",
  "type": "object",
  "properties": {
    "t_ns": { "type": "integer", "minimum": 0, "description": "Time of the newest sample of the window, ns" },
    "seq": { "type": "integer", "minimum": 0, "description": "Step sequence number" },
    "yaw_rad": { "type": ["number", "null"], "description": "Yaw mounting angle, rad in (-pi, pi]; null when there is none" },
    "vector": { "type": "array", "items": { "type": ["number", "null"] }, "minItems": 2, "maxItems": 2, "description": "Evidence vector (cos, sin) scaled by its weight" },
    "axis": { "type": "array", "items": { "type": ["number", "null"] }, "minItems": 2, "maxItems": 2, "description": "Axis evidence on the doubled angle (cos 2ψ, sin 2ψ) scaled by its weight" },
    "confidence": { "type": ["number", "null"], "description": "Confidence in [0, 1]" },
    "roll": { "type": ["number", "null"], "description": "Roll from levelling at the window's end, rad" },
    "pitch": { "type": ["number", "null"], "description": "Pitch from levelling at the window's end, rad" },
    "flags": { "type": "integer", "minimum": 0, "description": "Bit flags: 1 = valid, 2 = moving, 4 = full window, 8 = re-mount declared (the smoother restarted), 16 = the confidence is about an accumulated estimate (published as it is)" },
    "yaw_rate_bias": { "type": ["number", "null"], "description": "Yaw-rate bias taken off the window's vertical rate before the estimator saw it, rad/s (0 until one is learned; absent before stop 16)" }
  },
  "required": ["t_ns", "seq", "yaw_rad", "vector", "confidence", "roll", "pitch", "flags"]
}"#;

/// JSON Schema of a [`crate::message::YawEstimate`] in a recording, with derived
/// `yaw_deg`, `raw_yaw_deg` and `state_name` for plotting. Non-finite floats are `null`.
pub const YAW_ESTIMATE_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "mountnet.YawEstimate",
  "description": "The smoothed mounting estimate, every 0.5 s. Non-finite values are null.",
  "type": "object",
  "properties": {
    "t_ns": { "type": "integer", "minimum": 0, "description": "Time of the step on the pipeline clock, ns" },
    "seq": { "type": "integer", "minimum": 0, "description": "Step sequence number" },
    "yaw_rad": { "type": ["number", "null"], "description": "Smoothed yaw mounting angle, rad in (-pi, pi]; null when there is none" },
    "raw_yaw_rad": { "type": ["number", "null"], "description": "Raw estimator output of this step, rad; null when there is none" },
    "roll": { "type": ["number", "null"], "description": "Roll from levelling, rad" },
    "pitch": { "type": ["number", "null"], "description": "Pitch from levelling, rad" },
    "quat": { "type": "array", "items": { "type": ["number", "null"] }, "minItems": 4, "maxItems": 4, "description": "Mounting rotation sensor -> vehicle (x fwd, y left, z up) as w, x, y, z" },
    "confidence": { "type": ["number", "null"], "description": "Confidence in [0, 1]" },
    "state": { "type": "integer", "minimum": 0, "maximum": 2, "description": "0 = warming_up, 1 = tracking, 2 = stationary" },
    "n": { "type": "integer", "minimum": 0, "description": "Updates that went into the smoother so far" },
    "yaw_deg": { "type": ["number", "null"], "description": "yaw_rad in degrees, (-180, 180]; null when there is none" },
    "raw_yaw_deg": { "type": ["number", "null"], "description": "raw_yaw_rad in degrees, (-180, 180]; null when there is none" },
    "state_name": { "type": "string", "enum": ["warming_up", "tracking", "stationary"], "description": "The state by name" }
  },
  "required": ["t_ns", "seq", "yaw_rad", "raw_yaw_rad", "roll", "pitch", "quat", "confidence", "state", "n", "yaw_deg", "raw_yaw_deg", "state_name"]
}"#;

/// JSON Schema of a [`crate::message::Health`] report in a recording.
pub const HEALTH_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "mountnet.Health",
  "description": "Per-node health, about once a second per node. Non-finite values are null.",
  "type": "object",
  "properties": {
    "t_ns": { "type": "integer", "minimum": 0, "description": "Pipeline time of the newest input the node handled, ns (0 before any)" },
    "seq": { "type": "integer", "minimum": 0, "description": "Report number of this node" },
    "node": { "type": "string", "description": "Node name" },
    "received": { "type": "integer", "minimum": 0, "description": "Inputs received" },
    "published": { "type": "integer", "minimum": 0, "description": "Outputs published" },
    "dropped": { "type": "integer", "minimum": 0, "description": "Inputs dropped (invalid values, timestamps going backwards)" },
    "missing": { "type": "integer", "minimum": 0, "description": "Inputs that never arrived" },
    "rate_hz": { "type": ["number", "null"], "description": "Input rate over the last report interval, Hz" }
  },
  "required": ["t_ns", "seq", "node", "received", "published", "dropped", "missing", "rate_hz"]
}"#;

/// What [`recover_mcap`] read and wrote.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct McapRecovery {
    /// Size of the input, bytes.
    pub input_bytes: u64,
    /// The input had a footer (its writer finished it).
    pub had_footer: bool,
    /// Schemas, channels, metadata records and attachments written.
    pub schemas: u64,
    /// See `schemas`.
    pub channels: u64,
    /// See `schemas`.
    pub metadata: u64,
    /// See `schemas`.
    pub attachments: u64,
    /// Messages written, by topic.
    pub messages: BTreeMap<String, u64>,
    /// Messages dropped because their channel record was not readable.
    pub orphan_messages: u64,
    /// Complete records that failed to decode (bad CRC, bad compression) and were skipped.
    pub damaged_records: u64,
    /// Their size, bytes.
    pub damaged_bytes: u64,
    /// The first such error.
    pub first_damage: Option<String>,
    /// Offset where the incomplete record at the end of the input starts (`input_bytes`
    /// when the input ends on a record boundary).
    pub tail_offset: u64,
    /// Bytes of that incomplete record (0 when there is none).
    pub tail_bytes: u64,
    /// What the incomplete record is, when there is one.
    pub tail_kind: Option<String>,
    /// Messages salvaged from it (the records that decode before the cut; not CRC-checked).
    pub tail_messages: u64,
    /// Size of the written file, bytes.
    pub output_bytes: u64,
}

impl McapRecovery {
    /// All messages written.
    pub fn total_messages(&self) -> u64 {
        self.messages.values().sum()
    }
}

/// Where recovered records go: the writer (created at the input's header record), and the
/// ids and counts seen.
struct Recovering<W: Write + Seek> {
    writer: Option<mcap::Writer<W>>,
    sink: Option<W>,
    schemas: std::collections::HashSet<u16>,
    channels: HashMap<u16, String>,
    data_end: bool,
    report: McapRecovery,
}

fn recovery_write_options(profile: &str) -> WriteOptions {
    WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_threads(0)
        .profile(profile)
        .library(format!("mountnet/{} recover ({})", env!("CARGO_PKG_VERSION"), mcap::LIBRARY_IDENTIFIER))
}

impl<W: Write + Seek> Recovering<W> {
    fn writer(&mut self, profile: &str) -> Result<&mut mcap::Writer<W>, McapError> {
        if self.writer.is_none() {
            let sink = self.sink.take().expect("the output is only taken once");
            self.writer = Some(recovery_write_options(profile).create(sink)?);
        }
        Ok(self.writer.as_mut().expect("just created"))
    }

    /// Write one record read from the input; returns whether it was a message.
    fn apply(&mut self, opcode: u8, body: &[u8]) -> Result<bool, McapError> {
        if self.data_end {
            return Ok(false);
        }
        // A record the crate cannot parse was already counted as damage by the caller's
        // CRC check; here an unparsable record is simply skipped.
        let Ok(record) = parse_record_checked(opcode, body) else { return Ok(false) };
        match record {
            Record::Header(h) => {
                self.writer(&h.profile)?;
            }
            Record::Schema { header, data } => {
                let w = self.writer("")?;
                // A repeated id with other content conflicts: keep the first.
                if header.id != 0 && w.add_schema_with_id(header.id, &header.name, &header.encoding, &data).is_ok() && self.schemas.insert(header.id) {
                    self.report.schemas += 1;
                }
            }
            Record::Channel(ch) => {
                let schema = if self.schemas.contains(&ch.schema_id) { ch.schema_id } else { 0 };
                let known = self.channels.contains_key(&ch.id);
                let w = self.writer("")?;
                if !known && w.add_channel_with_id(ch.id, schema, &ch.topic, &ch.message_encoding, &ch.metadata).is_ok() {
                    self.report.channels += 1;
                    self.channels.insert(ch.id, ch.topic);
                }
            }
            Record::Message { header, data } => {
                let Some(topic) = self.channels.get(&header.channel_id) else {
                    self.report.orphan_messages += 1;
                    return Ok(false);
                };
                *self.report.messages.entry(topic.clone()).or_default() += 1;
                self.writer("")?.write_to_known_channel(&header, &data)?;
                return Ok(true);
            }
            Record::Metadata(m) => {
                self.writer("")?.write_metadata(&m)?;
                self.report.metadata += 1;
            }
            Record::Attachment { header, data, .. } => {
                let w = self.writer("")?;
                w.start_attachment(data.len() as u64, header)?;
                w.put_attachment_bytes(&data)?;
                w.finish_attachment()?;
                self.report.attachments += 1;
            }
            // The summary section is rebuilt by the writer.
            Record::DataEnd(_) => self.data_end = true,
            _ => {}
        }
        Ok(false)
    }
}

/// Offsets inside a chunk record (from its opcode byte) of the header fields.
const CHUNK_UNCOMPRESSED_CRC_AT: usize = 9 + 24;
const CHUNK_COMPRESSION_LEN_AT: usize = 9 + 28;

/// Turn the record of a chunk whose writer died before finishing it (length fields still
/// the writer's placeholder `!0`) into a chunk that ends where the bytes end, so the
/// reader decodes as much of it as there is. Returns false when even its header is cut.
fn close_open_chunk(rec: &mut [u8]) -> bool {
    if rec.len() < CHUNK_COMPRESSION_LEN_AT + 4 {
        return false;
    }
    let cl = u32::from_le_bytes(rec[CHUNK_COMPRESSION_LEN_AT..CHUNK_COMPRESSION_LEN_AT + 4].try_into().unwrap()) as usize;
    let Some(size_at) = (CHUNK_COMPRESSION_LEN_AT + 4).checked_add(cl) else { return false };
    if rec.len() < size_at + 8 {
        return false;
    }
    let body_len = (rec.len() - 9) as u64;
    let compressed = (rec.len() - size_at - 8) as u64;
    rec[1..9].copy_from_slice(&body_len.to_le_bytes());
    // No CRC to check against: the writer computes it at the end.
    rec[CHUNK_UNCOMPRESSED_CRC_AT..CHUNK_UNCOMPRESSED_CRC_AT + 4].copy_from_slice(&0u32.to_le_bytes());
    rec[size_at..size_at + 8].copy_from_slice(&compressed.to_le_bytes());
    true
}

/// The longest record `rec` (a top-level record from its opcode byte) may contain: its own
/// length, or for a chunk its uncompressed size, but never more than 64 times its
/// compressed bytes (at least 16 MiB): the reader reserves a record's declared length
/// before decoding it, so a damaged length must not ask for gigabytes. A chunk that
/// really compresses better than 64:1 with records over 16 MiB is reported as damaged.
fn record_limit(rec: &[u8]) -> usize {
    let own = rec.len() as u64;
    let mut limit = own;
    if rec.first() == Some(&op::CHUNK) && rec.len() >= 9 + 24 {
        let uncompressed = u64::from_le_bytes(rec[9 + 16..9 + 24].try_into().unwrap());
        limit = own.max(uncompressed.min(own.saturating_mul(64).max(16 << 20)));
    }
    usize::try_from(limit).unwrap_or(usize::MAX)
}

/// Records as (opcode, body).
type RawRecords = Vec<(u8, Vec<u8>)>;

/// Decode one top-level record (`rec` starts at its opcode) into its records; `Err` holds
/// what was decoded before the error, and the error.
fn decode_top_record(rec: &[u8], check_crc: bool) -> Result<RawRecords, (RawRecords, String)> {
    let opts = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_record_length_limit(record_limit(rec))
        .with_validate_chunk_crcs(check_crc);
    let mut out = Vec::new();
    let mut n = 0;
    let mut src = rec;
    // Belt against a panic in the mcap crate on damaged input, as for drives.
    let r = catch_unwind(AssertUnwindSafe(|| {
        read_mcap_records(&mut src, opts, &mut n, |op, body| -> Result<(), std::convert::Infallible> {
            out.push((op, body.to_vec()));
            Ok(())
        })
    }));
    match r {
        Ok(Ok(())) => Ok(out),
        Ok(Err(RecordStop::Mcap(e))) => Err((out, e.to_string())),
        Ok(Err(RecordStop::Read(e))) => Err((out, e.to_string())),
        Ok(Err(RecordStop::Handler(never))) => match never {},
        Err(_) => Err((Vec::new(), "the MCAP reader failed on this record".into())),
    }
}

/// Read a possibly damaged or truncated MCAP file (no footer, cut inside a chunk, a chunk
/// its writer never finished) and write every readable record to `output` as a valid,
/// finished MCAP file: schemas and channels with their ids, metadata, attachments and
/// messages in file order; indexes and the summary are rebuilt.
///
/// The input is walked record by record along its top-level framing. A complete record
/// must decode and pass its CRC, or it is skipped as damaged (and counted) and the walk
/// goes on with the next one. The incomplete record at the end, if any, is decoded as far
/// as its bytes go: a chunk cut short yields the records before the cut, and a chunk whose
/// writer was killed (placeholder lengths) is closed at the end of the bytes first. Those
/// records cannot be CRC-checked. The output is written to `output.tmp` and renamed when
/// complete. Errors name the file.
pub fn recover_mcap(input: &Path, output: &Path) -> Result<McapRecovery, InputError> {
    let same = match (input.canonicalize(), output.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Err(InputError::file(output, "the output would overwrite the input; choose another --out"));
    }
    let file = File::open(input).map_err(|e| InputError::file(input, format!("cannot open: {e}")))?;
    let len = file.metadata().map_err(|e| InputError::file(input, format!("cannot read: {e}")))?.len();
    let mut src = BufReader::with_capacity(1 << 16, file);
    let mut magic = [0u8; 8];
    let mut got = 0;
    while got < 8 {
        match src.read(&mut magic[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(InputError::file(input, format!("read error: {e}"))),
        }
    }
    if got < 8 || magic != *mcap::MAGIC {
        return Err(InputError::file(input, "not an MCAP file (no MCAP magic at the start)"));
    }
    let tmp = tmp_path(output);
    let out = File::create(&tmp).map_err(|e| InputError::file(output, format!("cannot create {}: {e}", tmp.display())))?;
    let mut st = Recovering {
        writer: None,
        sink: Some(BufWriter::new(out)),
        schemas: Default::default(),
        channels: HashMap::new(),
        data_end: false,
        report: McapRecovery { input_bytes: len, tail_offset: len, ..McapRecovery::default() },
    };
    let result = recover_into(input, &mut src, len, &mut st).and_then(|()| {
        let mut w = match st.writer.take() {
            Some(w) => w,
            None => recovery_write_options("").create(st.sink.take().expect("unused output")).map_err(|e| InputError::file(output, format!("cannot write MCAP: {e}")))?,
        };
        w.finish().map_err(|e| InputError::file(output, format!("cannot write MCAP: {e}")))?;
        let f = w.into_inner().into_inner().map_err(|e| InputError::file(output, format!("cannot write: {}", e.error())))?;
        f.sync_all().map_err(|e| InputError::file(output, format!("cannot write: {e}")))?;
        st.report.output_bytes = f.metadata().map(|m| m.len()).unwrap_or(0);
        std::fs::rename(&tmp, output).map_err(|e| InputError::file(output, format!("cannot rename {} to it: {e}", tmp.display())))?;
        crate::durable::sync_folder_of(output).map_err(|e| InputError::file(output, format!("cannot flush its folder: {e}")))
    });
    if let Err(e) = result {
        drop(st);
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    Ok(st.report)
}

fn recover_into<R: Read + Seek, W: Write + Seek>(input: &Path, src: &mut R, len: u64, st: &mut Recovering<W>) -> Result<(), InputError> {
    let read_err = |e: std::io::Error| InputError::file(input, format!("read error: {e}"));
    let write_err = |e: McapError| InputError::file(input, format!("cannot write the recovered MCAP: {e}"));
    let mut off = 8u64;
    let mut buf = Vec::new();
    while off < len {
        let left = len - off;
        let mut head = [0u8; 9];
        if left >= 9 {
            src.seek(std::io::SeekFrom::Start(off)).map_err(read_err)?;
            src.read_exact(&mut head).map_err(read_err)?;
        }
        let opcode = head[0];
        let body = u64::from_le_bytes(head[1..9].try_into().unwrap());
        let open_chunk = left >= 9 && opcode == op::CHUNK && body == u64::MAX;
        if left < 9 || open_chunk || body > left - 9 {
            // The incomplete record at the end.
            st.report.tail_offset = off;
            st.report.tail_bytes = left;
            st.report.tail_kind = Some(if left < 9 {
                "a record cut inside its opcode and length".to_string()
            } else if open_chunk {
                "a chunk its writer never finished".to_string()
            } else {
                format!("a {} record cut short ({} of its {} bytes)", op_name(opcode), left, body.saturating_add(9))
            });
            buf.clear();
            src.seek(std::io::SeekFrom::Start(off)).map_err(read_err)?;
            src.take(left).read_to_end(&mut buf).map_err(read_err)?;
            if open_chunk && !close_open_chunk(&mut buf) {
                break;
            }
            if left >= 9 && !st.data_end {
                let recs = match decode_top_record(&buf, false) {
                    Ok(r) => r,
                    Err((r, _)) => r,
                };
                for (op, body) in recs {
                    if st.apply(op, &body).map_err(write_err)? {
                        st.report.tail_messages += 1;
                    }
                }
            }
            break;
        }
        let total = 9 + body;
        if opcode == op::FOOTER {
            st.report.had_footer = true;
            break;
        }
        // Past the data section only the summary follows: the writer rebuilds it.
        if !st.data_end {
            buf.clear();
            buf.extend_from_slice(&head);
            src.take(body).read_to_end(&mut buf).map_err(read_err)?;
            match decode_top_record(&buf, true) {
                Ok(recs) => {
                    for (op, body) in recs {
                        st.apply(op, &body).map_err(write_err)?;
                    }
                }
                Err((_, e)) => {
                    st.report.damaged_records += 1;
                    st.report.damaged_bytes += total;
                    if st.report.first_damage.is_none() {
                        st.report.first_damage = Some(format!("{} record at byte {off}: {e}", op_name(opcode)));
                    }
                }
            }
        }
        off += total;
    }
    Ok(())
}

fn op_name(opcode: u8) -> String {
    match opcode {
        op::HEADER => "header".into(),
        op::FOOTER => "footer".into(),
        op::SCHEMA => "schema".into(),
        op::CHANNEL => "channel".into(),
        op::MESSAGE => "message".into(),
        op::CHUNK => "chunk".into(),
        op::MESSAGE_INDEX => "message index".into(),
        op::CHUNK_INDEX => "chunk index".into(),
        op::ATTACHMENT => "attachment".into(),
        op::ATTACHMENT_INDEX => "attachment index".into(),
        op::STATISTICS => "statistics".into(),
        op::METADATA => "metadata".into(),
        op::METADATA_INDEX => "metadata index".into(),
        op::SUMMARY_OFFSET => "summary offset".into(),
        op::DATA_END => "data end".into(),
        other => format!("unknown (opcode 0x{other:02x})"),
    }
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

    /// A drive-like file of `n` samples in chunks of `per_chunk` (the samples from
    /// `open_from` on stay in one chunk that is never ended unless `finish`), written with `compression`
    /// straight to the file (no buffer), so `std::mem::forget` on the writer leaves exactly
    /// what a killed writer leaves.
    fn chunked_file(p: &Path, n: u64, per_chunk: u64, open_from: u64, compression: Option<Compression>, finish: bool) -> Vec<ImuSample> {
        let opts = WriteOptions::new().compression(compression).compression_threads(0).chunk_size(None);
        let mut w = opts.create(File::create(p).unwrap()).unwrap();
        w.write_metadata(&Metadata { name: DRIVE_METADATA.into(), metadata: drive_meta_to_map(&synthetic().meta) }).unwrap();
        let schema = w.add_schema(IMU_RAW_SCHEMA_NAME, "jsonschema", IMU_RAW_SCHEMA.as_bytes()).unwrap();
        let ch = w.add_channel(schema, IMU_RAW_TOPIC, "json", &BTreeMap::new()).unwrap();
        let mut samples = Vec::new();
        for i in 0..n {
            let s = ImuSample { t_ns: i * 10_000_000, seq: i, acc: [i as f32 * 0.001, 1.0, 9.8], gyro: [0.0, 0.01, -(i as f32) * 1e-4], flags: 1 };
            let data = serde_json::to_vec(&ImuRawJson::new(&s, f32::NAN)).unwrap();
            w.write_to_known_channel(&MessageHeader { channel_id: ch, sequence: i as u32, log_time: s.t_ns, publish_time: s.t_ns }, &data).unwrap();
            samples.push(s);
            if (i + 1) % per_chunk == 0 && i < open_from {
                w.flush().unwrap();
            }
        }
        if finish {
            w.finish().unwrap();
        } else {
            std::mem::forget(w);
        }
        samples
    }

    fn recovered_samples(out: &Path) -> Vec<ImuSample> {
        let r = read_drive_mcap_report(out).unwrap();
        assert!(r.truncated.is_none(), "the recovered file is finished");
        r.drive.samples
    }

    #[test]
    fn recover_a_file_cut_anywhere_gives_a_finished_prefix() {
        let dir = tmp_dir("rec-cut");
        let good = dir.join("good.mcap");
        let samples = chunked_file(&good, 1200, 100, u64::MAX, Some(Compression::Zstd), true);
        let bytes = std::fs::read(&good).unwrap();
        let p = dir.join("cut.mcap");
        let out = dir.join("out.mcap");
        let whole = recover_mcap(&good, &out).unwrap();
        assert!(whole.had_footer && whole.tail_kind.is_none() && whole.damaged_records == 0, "{whole:?}");
        assert_eq!(whole.messages[IMU_RAW_TOPIC], 1200);
        assert_eq!(recovered_samples(&out), samples);
        let mut last = 0;
        for cut in (8..bytes.len()).step_by(211).chain([bytes.len() - 1]) {
            std::fs::write(&p, &bytes[..cut]).unwrap();
            let r = recover_mcap(&p, &out).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
            let n = r.messages.get(IMU_RAW_TOPIC).copied().unwrap_or(0);
            assert!(n >= last, "cut at {cut}: {n} < {last}");
            last = n;
            assert_eq!(r.damaged_records, 0, "cut at {cut}: {r:?}");
            assert_eq!(r.tail_offset + r.tail_bytes, cut as u64);
            if n > 0 {
                assert_eq!(recovered_samples(&out), samples[..n as usize], "cut at {cut}");
            }
        }
        assert_eq!(last, 1200, "a file cut inside its summary keeps every message");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn recover_salvages_a_chunk_its_writer_never_finished() {
        let dir = tmp_dir("rec-open");
        for compression in [None, Some(Compression::Zstd)] {
            let p = dir.join("killed.mcap");
            let out = dir.join("out.mcap");
            // 3 finished chunks of 100, then an open one of 2000 (~250 kB: zstd has written
            // its first blocks by then).
            let samples = chunked_file(&p, 2300, 100, 300, compression, false);
            let r = recover_mcap(&p, &out).unwrap();
            assert!(!r.had_footer);
            assert_eq!(r.tail_kind.as_deref(), Some("a chunk its writer never finished"), "{r:?}");
            let n = r.messages[IMU_RAW_TOPIC];
            assert_eq!(n, 300 + r.tail_messages);
            eprintln!("{compression:?}: {} of the open chunk's 2000 messages salvaged", r.tail_messages);
            assert!(r.tail_messages > 1000, "{compression:?}: only {} of the open chunk's 2000 messages salvaged", r.tail_messages);
            assert_eq!(recovered_samples(&out), samples[..n as usize]);
            assert_eq!(r.metadata, 1);
            assert_eq!(read_drive_mcap(&out).unwrap().meta, synthetic().meta);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn recover_skips_a_damaged_chunk_and_keeps_the_rest() {
        let dir = tmp_dir("rec-bad");
        let p = dir.join("f.mcap");
        let samples = chunked_file(&p, 500, 100, u64::MAX, Some(Compression::Zstd), true);
        let mut bytes = std::fs::read(&p).unwrap();
        // Flip a byte inside the compressed data of the third chunk.
        let mut chunks = Vec::new();
        let mut off = 8;
        while off + 9 <= bytes.len() {
            let len = u64::from_le_bytes(bytes[off + 1..off + 9].try_into().unwrap()) as usize;
            if bytes[off] == op::CHUNK {
                chunks.push(off);
            }
            if bytes[off] == op::DATA_END {
                break;
            }
            off += 9 + len;
        }
        assert_eq!(chunks.len(), 5);
        bytes[chunks[2] + 9 + 80] ^= 0x55;
        std::fs::write(&p, &bytes).unwrap();
        let out = dir.join("out.mcap");
        let r = recover_mcap(&p, &out).unwrap();
        assert_eq!(r.damaged_records, 1, "{r:?}");
        assert!(r.first_damage.as_deref().unwrap().starts_with("chunk record at byte"), "{r:?}");
        assert_eq!(r.messages[IMU_RAW_TOPIC], 400, "{r:?}");
        let got = recovered_samples(&out);
        assert!(got.iter().all(|s| samples.contains(s)));
        // Output never overwrites input; errors name the file.
        let e = recover_mcap(&p, &p).unwrap_err().to_string();
        assert!(e.contains("f.mcap") && e.contains("overwrite"), "{e}");
        std::fs::write(&p, b"not mcap").unwrap();
        let e = recover_mcap(&p, &out).unwrap_err().to_string();
        assert!(e.starts_with(&p.display().to_string()) && e.contains("not an MCAP file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }


    #[test]
    fn recover_survives_flipped_bytes_anywhere() {
        let dir = tmp_dir("rec-flip");
        let p = dir.join("f.mcap");
        chunked_file(&p, 400, 50, 300, Some(Compression::Zstd), false);
        let bytes = std::fs::read(&p).unwrap();
        let q = dir.join("flipped.mcap");
        let out = dir.join("out.mcap");
        for i in (0..bytes.len()).step_by(37) {
            let mut b = bytes.clone();
            b[i] ^= 0xa5;
            std::fs::write(&q, &b).unwrap();
            match recover_mcap(&q, &out) {
                // Whatever was recovered is a valid, finished file.
                Ok(r) => {
                    let o = std::fs::read(&out).unwrap();
                    let opts = checked_reader_options(o.len()).with_validate_data_section_crc(true).with_validate_summary_section_crc(true);
                    let mut n = 0;
                    let read = read_mcap_records(&mut &o[..], opts, &mut n, |_, _| Ok::<(), ()>(()));
                    assert!(read.is_ok(), "flip at {i}: the output does not read back: {read:?} ({r:?})");
                }
                Err(e) => assert!(e.to_string().contains("flipped.mcap"), "{e}"),
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

}

/// Every message on `topic` of a recording, decoded from JSON into `T`, in file
/// order (e.g. `/imu/level` into [`crate::message::LevelSample`], to replay a
/// pipeline from that stage). Errors name the file and the message.
pub fn read_topic<T: serde::de::DeserializeOwned>(path: &Path, topic: &str) -> Result<Vec<T>, InputError> {
    let file = File::open(path).map_err(|e| InputError::file(path, format!("cannot open: {e}")))?;
    let len = file.metadata().map(|m| m.len() as usize).unwrap_or(usize::MAX);
    let mut src = BufReader::new(file);
    let mut channels: HashMap<u16, bool> = HashMap::new();
    let mut out = Vec::new();
    let mut records = 0u64;
    let result = read_mcap_records(&mut src, checked_reader_options(len.max(1 << 20)), &mut records, |opcode, data| -> Result<(), InputError> {
        if !matches!(opcode, op::CHANNEL | op::MESSAGE) {
            return Ok(());
        }
        match parse_record_checked(opcode, data).map_err(|e| InputError::file(path, format!("corrupt MCAP file: {e}")))? {
            Record::Channel(ch) => {
                channels.insert(ch.id, ch.topic == topic);
            }
            Record::Message { header, data } if channels.get(&header.channel_id) == Some(&true) => {
                let m = serde_json::from_slice(&data).map_err(|e| InputError::line(path, out.len() as u64 + 1, format!("{topic} message {} is not valid: {e}", out.len() + 1)))?;
                out.push(m);
            }
            _ => {}
        }
        Ok(())
    });
    match result {
        Ok(()) => {}
        Err(RecordStop::Handler(e)) => return Err(e),
        Err(RecordStop::Mcap(e)) if out.is_empty() => return Err(InputError::file(path, format!("corrupt MCAP file: {e}"))),
        Err(RecordStop::Read(e)) => return Err(InputError::file(path, format!("read error: {e}"))),
        Err(RecordStop::Mcap(_)) => {} // cut short after some messages: use what is there
    }
    if !channels.values().any(|&v| v) {
        return Err(InputError::file(path, format!("no {topic} channel in this recording")));
    }
    Ok(out)
}
