//! The data set's `manifest.json`: source, licence, rate, frame and known mounting per file.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::drive::DriveMeta;
use crate::error::InputError;

/// One entry of `manifest.json`.
#[derive(Clone, Debug, Deserialize)]
pub struct ManifestEntry {
    /// Path relative to the manifest's folder.
    pub file: String,
    /// Where the data came from.
    #[serde(default)]
    pub source: String,
    /// Licence.
    #[serde(default)]
    pub license: String,
    /// Nominal rate, Hz.
    #[serde(default)]
    pub rate_hz: f64,
    /// Frame description.
    #[serde(default)]
    pub frame: String,
    /// Known mounting, degrees.
    #[serde(default)]
    pub mount_yaw_deg: Option<f64>,
    /// Whether the mounting is ground truth.
    #[serde(default)]
    pub mount_known: bool,
    /// Reference mounting, degrees.
    #[serde(default)]
    pub ref_mount_yaw_deg: Option<f64>,
}

/// A loaded manifest and the folder it describes.
#[derive(Clone, Debug)]
pub struct Manifest {
    /// Folder holding `manifest.json`.
    pub root: PathBuf,
    /// Entries.
    pub entries: Vec<ManifestEntry>,
}

impl Manifest {
    /// Load `dir/manifest.json`.
    pub fn load(dir: &Path) -> Result<Manifest, InputError> {
        let path = dir.join("manifest.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| InputError::file(&path, format!("cannot read: {e}")))?;
        let entries: Vec<ManifestEntry> = serde_json::from_str(&text).map_err(|e| {
            InputError::line(&path, e.line() as u64, format!("invalid manifest: {e}"))
        })?;
        Ok(Manifest { root: dir.to_path_buf(), entries })
    }

    /// Find the manifest of `file` in its folder or one of its ancestors.
    pub fn find_for(file: &Path) -> Option<Manifest> {
        let abs = std::fs::canonicalize(file).ok()?;
        let mut dir = abs.parent();
        while let Some(d) = dir {
            if d.join("manifest.json").is_file() {
                return Manifest::load(d).ok();
            }
            dir = d.parent();
        }
        None
    }

    /// The entry for `file`, if listed.
    pub fn entry(&self, file: &Path) -> Option<&ManifestEntry> {
        let abs = std::fs::canonicalize(file).ok()?;
        let root = std::fs::canonicalize(&self.root).ok()?;
        let rel = abs.strip_prefix(root).ok()?;
        self.entries.iter().find(|e| Path::new(&e.file) == rel)
    }
}

impl ManifestEntry {
    /// Fill `meta` from this entry, keeping the name.
    pub fn apply(&self, meta: &mut DriveMeta) {
        meta.source = self.source.clone();
        meta.license = self.license.clone();
        meta.rate_hz = self.rate_hz;
        meta.frame = self.frame.clone();
        meta.mount_yaw_deg = self.mount_yaw_deg;
        meta.mount_known = self.mount_known;
        meta.ref_mount_yaw_deg = self.ref_mount_yaw_deg;
        if self.source.contains("KITTI") {
            meta.attribution = crate::KITTI_ATTRIBUTION.to_string();
        }
    }
}
