//! `mountnet import`: CSV drive → MCAP drive.

use std::path::PathBuf;

use clap::Args;
use mountnet_core::mcap_io::{read_drive, write_drive_mcap};

use crate::csv_args::CsvArgs;

/// Convert a CSV drive into the project's MCAP drive format (one `/imu/raw`
/// channel, JSON with a JSON schema, zstd chunks, drive metadata).
#[derive(Args, Debug)]
pub struct ImportArgs {
    /// The CSV file.
    pub file: PathBuf,
    /// Output MCAP file.
    #[arg(long)]
    pub out: PathBuf,
    /// Data source to record in the metadata (default: from the data set manifest).
    #[arg(long)]
    pub source: Option<String>,
    /// Licence to record in the metadata (default: from the manifest).
    #[arg(long)]
    pub license: Option<String>,
    /// Sensor frame description (default: from the manifest).
    #[arg(long)]
    pub frame: Option<String>,
    /// Known yaw mounting in degrees (default: from the manifest).
    #[arg(long, allow_hyphen_values = true)]
    pub mount_yaw_deg: Option<f64>,
    #[command(flatten)]
    pub csv: CsvArgs,
}

/// Run the command.
pub fn run(a: ImportArgs) -> anyhow::Result<()> {
    let mut drive = read_drive(&a.file, &a.csv.options()?)?;
    if let Some(s) = a.source {
        drive.meta.source = s;
    }
    if let Some(l) = a.license {
        drive.meta.license = l;
    }
    if let Some(f) = a.frame {
        drive.meta.frame = f;
    }
    if let Some(m) = a.mount_yaw_deg {
        drive.meta.mount_yaw_deg = Some(m);
        drive.meta.mount_known = true;
    }
    if drive.meta.rate_hz == 0.0 && drive.duration_s() > 0.0 {
        drive.meta.rate_hz = ((drive.samples.len() - 1) as f64 / drive.duration_s()).round();
    }
    let skipped = write_drive_mcap(&drive, &a.out)?;
    eprintln!(
        "wrote {}: {} samples, {:.1} s{}",
        a.out.display(),
        drive.samples.len() - skipped,
        drive.duration_s(),
        if skipped > 0 { format!(", {skipped} non-finite samples left out") } else { String::new() }
    );
    Ok(())
}
