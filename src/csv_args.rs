//! Command-line options shared by every command that reads drives.

use clap::Args;
use mountnet_core::csv_reader::{AccUnit, CsvOptions, GyroUnit, TimeUnit};

/// How to read CSV logs that are not in the common format.
#[derive(Args, Debug, Clone)]
pub struct CsvArgs {
    /// Time column name.
    #[arg(long, default_value = "t_s", help_heading = "CSV input")]
    pub time_col: String,
    /// Accelerometer x,y,z column names.
    #[arg(long, value_delimiter = ',', default_value = "acc_x_m_s2,acc_y_m_s2,acc_z_m_s2", help_heading = "CSV input")]
    pub acc_cols: Vec<String>,
    /// Gyroscope x,y,z column names.
    #[arg(long, value_delimiter = ',', default_value = "gyro_x_rad_s,gyro_y_rad_s,gyro_z_rad_s", help_heading = "CSV input")]
    pub gyro_cols: Vec<String>,
    /// Reference speed column (m/s; optional, never used by the estimators).
    #[arg(long, default_value = "speed_m_s", help_heading = "CSV input")]
    pub speed_col: String,
    /// Time unit: s, ms, us or ns.
    #[arg(long, default_value = "s", value_parser = parse::<TimeUnit>, help_heading = "CSV input")]
    pub time_unit: TimeUnit,
    /// Accelerometer unit: m/s2 or g.
    #[arg(long, default_value = "m/s2", value_parser = parse::<AccUnit>, help_heading = "CSV input")]
    pub acc_unit: AccUnit,
    /// Gyroscope unit: rad/s or deg/s.
    #[arg(long, default_value = "rad/s", value_parser = parse::<GyroUnit>, help_heading = "CSV input")]
    pub gyro_unit: GyroUnit,
    /// Field delimiter (one character).
    #[arg(long, default_value = ",", help_heading = "CSV input")]
    pub delimiter: char,
}

fn parse<T: std::str::FromStr<Err = String>>(s: &str) -> Result<T, String> {
    s.parse()
}

impl CsvArgs {
    /// The reader options.
    pub fn options(&self) -> anyhow::Result<CsvOptions> {
        anyhow::ensure!(self.delimiter.is_ascii(), "--delimiter must be one ASCII character");
        let three = |v: &[String], what: &str| -> anyhow::Result<[String; 3]> {
            match v {
                [a, b, c] => Ok([a.clone(), b.clone(), c.clone()]),
                _ => anyhow::bail!("--{what} needs exactly three column names, got {}", v.len()),
            }
        };
        Ok(CsvOptions {
            time_col: self.time_col.clone(),
            acc_cols: three(&self.acc_cols, "acc-cols")?,
            gyro_cols: three(&self.gyro_cols, "gyro-cols")?,
            speed_col: (!self.speed_col.is_empty()).then(|| self.speed_col.clone()),
            time_unit: self.time_unit,
            acc_unit: self.acc_unit,
            gyro_unit: self.gyro_unit,
            delimiter: self.delimiter as u8,
        })
    }
}
