//! Reader for CSV drive logs: the common format of the data set, and other
//! logs through column and unit options.
//!
//! The reader only parses. It keeps rows in file order, including repeated or
//! backwards timestamps and non-finite values: the preprocessor drops and
//! counts those, so that a replayed file and a live device are treated alike.

use std::path::Path;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::drive::{Drive, DriveMeta};
use crate::error::InputError;
use crate::message::ImuSample;

/// Standard gravity, m/s², used to convert accelerations given in g.
pub const G0: f64 = 9.80665;

/// Unit of the accelerometer columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum AccUnit {
    /// m/s².
    MetersPerSecond2,
    /// Multiples of standard gravity.
    G,
}

/// Unit of the gyroscope columns.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum GyroUnit {
    /// rad/s.
    RadPerSecond,
    /// deg/s.
    DegPerSecond,
}

/// Unit of the time column.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum TimeUnit {
    /// Seconds.
    S,
    /// Milliseconds.
    Ms,
    /// Microseconds.
    Us,
    /// Nanoseconds.
    Ns,
}

impl TimeUnit {
    fn to_ns(self) -> f64 {
        match self {
            TimeUnit::S => 1e9,
            TimeUnit::Ms => 1e6,
            TimeUnit::Us => 1e3,
            TimeUnit::Ns => 1.0,
        }
    }
}

impl FromStr for AccUnit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "m/s2" | "m/s^2" | "mps2" | "m_s2" => Ok(AccUnit::MetersPerSecond2),
            "g" => Ok(AccUnit::G),
            _ => Err(format!("unknown acceleration unit '{s}', expected 'm/s2' or 'g'")),
        }
    }
}

impl FromStr for GyroUnit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "rad/s" | "rad_s" => Ok(GyroUnit::RadPerSecond),
            "deg/s" | "deg_s" | "dps" => Ok(GyroUnit::DegPerSecond),
            _ => Err(format!("unknown angular-rate unit '{s}', expected 'rad/s' or 'deg/s'")),
        }
    }
}

impl FromStr for TimeUnit {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "s" => Ok(TimeUnit::S),
            "ms" => Ok(TimeUnit::Ms),
            "us" | "µs" => Ok(TimeUnit::Us),
            "ns" => Ok(TimeUnit::Ns),
            _ => Err(format!("unknown time unit '{s}', expected 's', 'ms', 'us' or 'ns'")),
        }
    }
}

/// How to read a CSV log: column names and units. The default is the common
/// format `t_s,acc_x_m_s2,…,gyro_z_rad_s,speed_m_s`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CsvOptions {
    /// Name of the time column.
    pub time_col: String,
    /// Names of the accelerometer x, y, z columns.
    pub acc_cols: [String; 3],
    /// Names of the gyroscope x, y, z columns.
    pub gyro_cols: [String; 3],
    /// Optional name of a reference speed column (m/s); a missing column is fine.
    pub speed_col: Option<String>,
    /// Unit of the time column.
    pub time_unit: TimeUnit,
    /// Unit of the accelerometer columns.
    pub acc_unit: AccUnit,
    /// Unit of the gyroscope columns.
    pub gyro_unit: GyroUnit,
    /// Field delimiter.
    pub delimiter: u8,
}

impl Default for CsvOptions {
    fn default() -> Self {
        let s = |x: &str| x.to_string();
        CsvOptions {
            time_col: s("t_s"),
            acc_cols: [s("acc_x_m_s2"), s("acc_y_m_s2"), s("acc_z_m_s2")],
            gyro_cols: [s("gyro_x_rad_s"), s("gyro_y_rad_s"), s("gyro_z_rad_s")],
            speed_col: Some(s("speed_m_s")),
            time_unit: TimeUnit::S,
            acc_unit: AccUnit::MetersPerSecond2,
            gyro_unit: GyroUnit::RadPerSecond,
            delimiter: b',',
        }
    }
}

fn parse_field(path: &Path, line: u64, col: &str, raw: &str) -> Result<f64, InputError> {
    let t = raw.trim();
    if t.is_empty() {
        // An empty cell is a missing value: the preprocessor drops it as non-finite.
        return Ok(f64::NAN);
    }
    t.parse::<f64>().map_err(|_| {
        InputError::line(path, line, format!("column '{col}': '{t}' is not a number"))
    })
}

/// Read a CSV drive from `path` with `opts`. Metadata other than the name is
/// left empty; see [`crate::manifest`] to fill it from a manifest.
pub fn read_csv(path: &Path, opts: &CsvOptions) -> Result<Drive, InputError> {
    let file = std::fs::File::open(path)
        .map_err(|e| InputError::file(path, format!("cannot open: {e}")))?;
    read_csv_from(path, std::io::BufReader::new(file), opts)
}

/// Read a CSV drive from any reader; `path` is only used in messages and for the name.
pub fn read_csv_from<R: std::io::Read>(
    path: &Path,
    reader: R,
    opts: &CsvOptions,
) -> Result<Drive, InputError> {
    let mut rdr = csv::ReaderBuilder::new()
        .delimiter(opts.delimiter)
        .has_headers(true)
        .flexible(false)
        .from_reader(reader);
    let headers = match rdr.headers() {
        Ok(h) => h.clone(),
        Err(e) => return Err(InputError::file(path, format!("cannot read the header: {e}"))),
    };
    if headers.is_empty() || (headers.len() == 1 && headers[0].trim().is_empty()) {
        return Err(InputError::file(path, "empty file: no header line"));
    }
    let find = |name: &str| -> Result<usize, InputError> {
        headers.iter().position(|h| h.trim() == name).ok_or_else(|| {
            // Debug-quote the names so a header with a newline stays on one line.
            let have: Vec<String> = headers.iter().map(|h| if h.chars().any(char::is_control) { format!("{h:?}") } else { h.to_string() }).collect();
            InputError::line(
                path,
                1,
                format!("unknown column '{name}'; the header has: {}", have.join(", ")),
            )
        })
    };
    let it = find(&opts.time_col)?;
    let ia = [find(&opts.acc_cols[0])?, find(&opts.acc_cols[1])?, find(&opts.acc_cols[2])?];
    let ig = [find(&opts.gyro_cols[0])?, find(&opts.gyro_cols[1])?, find(&opts.gyro_cols[2])?];
    let is = opts.speed_col.as_deref().and_then(|c| headers.iter().position(|h| h.trim() == c));

    let acc_k = match opts.acc_unit {
        AccUnit::MetersPerSecond2 => 1.0,
        AccUnit::G => G0,
    };
    let gyro_k = match opts.gyro_unit {
        GyroUnit::RadPerSecond => 1.0,
        GyroUnit::DegPerSecond => std::f64::consts::PI / 180.0,
    };
    let t_k = opts.time_unit.to_ns();

    let mut drive = Drive::default();
    drive.meta = DriveMeta {
        name: path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default(),
        ..DriveMeta::default()
    };
    let mut record = csv::StringRecord::new();
    let mut seq = 0u64;
    loop {
        let line = rdr.position().line() + 1;
        match rdr.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => {
                let l = e.position().map(|p| p.line()).unwrap_or(line);
                let msg = match e.kind() {
                    csv::ErrorKind::UnequalLengths { expected_len, len, .. } => {
                        format!("expected {expected_len} fields, found {len}")
                    }
                    _ => format!("malformed CSV: {e}"),
                };
                return Err(InputError::line(path, l, msg));
            }
        }
        let line = record.position().map(|p| p.line()).unwrap_or(line);
        let t = parse_field(path, line, &opts.time_col, &record[it])?;
        if !t.is_finite() {
            return Err(InputError::line(path, line, format!("column '{}': time is not a finite number", opts.time_col)));
        }
        let t_ns = t * t_k;
        if t_ns < 0.0 || t_ns > 1.8e19 {
            return Err(InputError::line(path, line, format!("column '{}': time {t} is negative or out of range", opts.time_col)));
        }
        let mut acc = [0f32; 3];
        let mut gyro = [0f32; 3];
        for k in 0..3 {
            acc[k] = (parse_field(path, line, &opts.acc_cols[k], &record[ia[k]])? * acc_k) as f32;
            gyro[k] = (parse_field(path, line, &opts.gyro_cols[k], &record[ig[k]])? * gyro_k) as f32;
        }
        let speed = match is {
            Some(i) => {
                let v = record[i].trim();
                v.parse::<f32>().unwrap_or(f32::NAN)
            }
            None => f32::NAN,
        };
        drive.samples.push(ImuSample { t_ns: t_ns.round() as u64, seq, acc, gyro, flags: 0 });
        drive.speed.push(speed);
        seq += 1;
    }
    if drive.samples.is_empty() {
        return Err(InputError::file(path, "no data rows after the header"));
    }
    Ok(drive)
}

/// Write a drive in the common CSV format (the inverse of [`read_csv`] with default options).
pub fn write_csv<W: std::io::Write>(drive: &Drive, out: W) -> std::io::Result<()> {
    use std::io::Write;
    let mut w = std::io::BufWriter::new(out);
    writeln!(w, "t_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s,speed_m_s")?;
    for (i, s) in drive.samples.iter().enumerate() {
        let v = drive.speed.get(i).copied().unwrap_or(f32::NAN);
        let secs = s.t_ns / 1_000_000_000;
        let frac = s.t_ns % 1_000_000_000;
        write!(w, "{secs}.{frac:09}")?;
        for a in s.acc {
            write!(w, ",{a}")?;
        }
        for g in s.gyro {
            write!(w, ",{g}")?;
        }
        if v.is_finite() {
            writeln!(w, ",{v}")?;
        } else {
            writeln!(w, ",nan")?;
        }
    }
    w.flush()
}
