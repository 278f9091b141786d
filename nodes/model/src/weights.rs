//! Weights files: safetensors with a metadata header that says what the
//! file is. Loading checks the format, its version, the architecture and
//! every tensor's name and shape, and fails with a message that names the
//! file and the problem.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal, Uniform};
use serde::{Deserialize, Serialize};

use crate::arch::{Arch, EquiNet, PaperNet};
use mountnet_core::window::{STEP_LEN, WINDOW_LEN};

/// The `format` value of every weights file.
pub const FORMAT: &str = "mountnet-weights";
/// The version of the format this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// Why a weights file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        source: std::io::Error,
    },
    /// The file is not a valid weights file for this build.
    #[error("{path}: {msg}")]
    Invalid {
        /// File (or `embedded:<name>`).
        path: String,
        /// What is wrong.
        msg: String,
    },
    /// A candle error while building or running the network.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
}

/// What a weights file says about its model (stored as JSON in the
/// safetensors metadata under `model`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// Architecture.
    pub arch: Arch,
    /// Paper model: gyro input scale (1 = the paper's literal input).
    pub gyro_scale: f32,
    /// Equivariant model: evidence length per window that counts as 1
    /// (the smoother's confidence is 0.5 at an evidence sum of 1).
    pub evidence_scale: f32,
    /// Paper model: seconds of levelled samples the network sees per call
    /// (5, the paper's window, or longer as in its Fig. 10; a multiple of
    /// the 0.5 s step). The estimator keeps the history a longer window
    /// needs. Files written before this field read as 5.
    #[serde(default = "default_window_s")]
    pub window_s: f32,
    /// Free-form training summary (command, seed, data, metrics).
    #[serde(default)]
    pub training: serde_json::Value,
}

/// The paper's window, seconds (the pipeline's 5 s windows).
pub const DEFAULT_WINDOW_S: f32 = 5.0;
/// The longest network window a weights file may ask for, seconds.
pub const MAX_WINDOW_S: f32 = 60.0;

fn default_window_s() -> f32 {
    DEFAULT_WINDOW_S
}

impl ModelInfo {
    /// Metadata for a fresh model of `arch` (gyro scale 1, 5 s window).
    pub fn new(arch: Arch) -> ModelInfo {
        ModelInfo { arch, gyro_scale: 1.0, evidence_scale: 1.0, window_s: DEFAULT_WINDOW_S, training: serde_json::Value::Null }
    }

    /// Samples at 20 Hz the network sees per call ([`ModelInfo::window_s`]).
    pub fn window_len(&self) -> usize {
        (self.window_s * 20.0).round() as usize
    }

    /// Check the window: at least the pipeline's 5 s, at most
    /// [`MAX_WINDOW_S`], a whole number of 0.5 s steps, and 5 s for the
    /// equivariant model (whose evidence fuses across windows instead).
    pub fn check_window(&self) -> Result<(), String> {
        let w = self.window_s;
        let steps = w / (STEP_LEN as f32 / 20.0);
        if !w.is_finite() || !(DEFAULT_WINDOW_S..=MAX_WINDOW_S).contains(&w) || (steps - steps.round()).abs() > 1e-4 {
            return Err(format!("window_s is {w}, expected a multiple of 0.5 s from {DEFAULT_WINDOW_S} to {MAX_WINDOW_S} s"));
        }
        if self.arch == Arch::Equivariant && self.window_len() != WINDOW_LEN {
            return Err(format!("window_s is {w}, but the equivariant model runs on {DEFAULT_WINDOW_S} s windows only"));
        }
        Ok(())
    }
}

/// Initial weight of the classical term in the equivariant head.
pub const CLASSICAL_INIT: f32 = 0.1;
/// Initial weight of |ω_z| (scaled) in the axis gate.
pub const STRAIGHT_INIT: f32 = 5.0;
/// Initial weight of the vertical-curvature evidence (see
/// [`crate::arch::VERTICAL_BASIS`]); 3 was the best of 0, 0.3, 1, 3 and 10
/// on the validation drives, untrained.
pub const VERTICAL_INIT: f32 = 3.0;

/// A network and its variables, ready to train or run. A clone shares the
/// variables (candle tensors are reference-counted), so it is cheap.
#[derive(Clone)]
pub struct Model {
    /// Metadata.
    pub info: ModelInfo,
    /// The variables (trainable weights and batch-norm running statistics).
    pub varmap: VarMap,
    /// The network.
    pub net: Net,
}

/// Either network.
#[derive(Clone)]
pub enum Net {
    /// The paper's CNN.
    Paper(PaperNet),
    /// The equivariant evidence network.
    Equivariant(EquiNet),
}

fn invalid(path: &str, msg: impl Into<String>) -> ModelError {
    ModelError::Invalid { path: path.to_string(), msg: msg.into() }
}

impl Model {
    /// A fresh model with seeded Kaiming-normal weights (std √(2/fan_in)),
    /// biases uniform in ±1/√fan_in, batch norm at identity.
    pub fn new(info: ModelInfo, seed: u64) -> Result<Model, ModelError> {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let net = match info.arch {
            Arch::Paper => Net::Paper(PaperNet::new(vb)?),
            Arch::Equivariant => Net::Equivariant(EquiNet::new(vb)?),
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let data = varmap.data().lock().expect("varmap lock");
        let mut names: Vec<&String> = data.keys().collect();
        names.sort();
        for name in names {
            let var = &data[name];
            let dims = var.dims().to_vec();
            let n: usize = dims.iter().product();
            let values: Vec<f32> = if name.ends_with("running_var") || name.ends_with("bn.weight") {
                vec![1.0; n]
            } else if name.ends_with("running_mean") || name.ends_with("bn.bias") {
                vec![0.0; n]
            } else if name.ends_with(".weight") {
                let fan_in: usize = dims[1..].iter().product();
                // The equivariant head starts small, so that the first steps
                // find the consistent (classical-like) weighting instead of
                // fighting a large random evidence vector.
                let gain = if name.starts_with("head.") { 0.01 } else { 1.0 };
                let d = Normal::new(0.0, gain * (2.0 / fan_in as f64).sqrt()).expect("finite std");
                (0..n).map(|_| d.sample(&mut rng) as f32).collect()
            } else if name == "head.bias" {
                vec![0.0; n]
            } else {
                let fan_in = sibling_fan_in(&data, name).unwrap_or(1);
                let b = 1.0 / (fan_in as f64).sqrt();
                let d = Uniform::new_inclusive(-b, b);
                (0..n).map(|_| d.sample(&mut rng) as f32).collect()
            };
            let mut values = values;
            if name == "head.weight" && info.arch == Arch::Equivariant {
                // Start from the classical estimator's lateral evidence:
                // w(R90·a_h) = −k·ω_z (a_lat = v·ω_z), through the skip input.
                values[crate::arch::CLASSICAL_BASIS * dims[1] + crate::arch::EQUI_WIDTH + crate::arch::CLASSICAL_FEATURE] = -CLASSICAL_INIT;
                // The axis gate starts as the classical "driving straight"
                // selection: closed when |ω_z| is large.
                values[crate::features::BASIS * dims[1] + crate::arch::EQUI_WIDTH + crate::arch::STRAIGHT_FEATURE] = -STRAIGHT_INIT;
                // And from the vertical-curvature evidence: w(R90·ω_h) = c·a_z
                // (a_z = v·q over crests and dips), which gives the sign on
                // straight roads.
                values[crate::arch::VERTICAL_BASIS * dims[1] + crate::arch::EQUI_WIDTH + crate::arch::VERTICAL_FEATURE] = VERTICAL_INIT;
            }
            var.set(&Tensor::from_vec(values, dims, &Device::Cpu)?)?;
        }
        drop(data);
        Ok(Model { info, varmap, net })
    }

    /// Trainable parameters (batch-norm running statistics excluded).
    pub fn trainable_parameters(&self) -> usize {
        let data = self.varmap.data().lock().expect("varmap lock");
        data.iter().filter(|(k, _)| !k.contains("running_")).map(|(_, v)| v.elem_count()).sum()
    }

    /// The variables that the optimiser updates.
    pub fn trainable_vars(&self) -> Vec<candle_core::Var> {
        let data = self.varmap.data().lock().expect("varmap lock");
        let mut v: Vec<(String, candle_core::Var)> = data.iter().filter(|(k, _)| !k.contains("running_")).map(|(k, v)| (k.clone(), v.clone())).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v.into_iter().map(|(_, v)| v).collect()
    }

    /// FNV-1a hash of the weights' bytes, as 16 hex digits (the model hash
    /// that the recorder and bridge publish).
    pub fn hash(&self) -> String {
        let mut h: u64 = 0xcbf29ce484222325;
        for (_, t) in self.sorted_tensors() {
            for v in t.flatten_all().and_then(|t| t.to_vec1::<f32>()).unwrap_or_default() {
                for b in v.to_le_bytes() {
                    h ^= b as u64;
                    h = h.wrapping_mul(0x100000001b3);
                }
            }
        }
        format!("{h:016x}")
    }

    fn sorted_tensors(&self) -> Vec<(String, Tensor)> {
        let data = self.varmap.data().lock().expect("varmap lock");
        let mut v: Vec<(String, Tensor)> = data.iter().map(|(k, v)| (k.clone(), v.as_tensor().clone())).collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// Write the weights and metadata to `path` (atomically: a temporary file, then a rename).
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let p = path.display().to_string();
        let tensors = self.sorted_tensors();
        let mut bufs: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
        for (name, t) in tensors {
            let v = t.flatten_all()?.to_vec1::<f32>()?;
            bufs.push((name, t.dims().to_vec(), v.iter().flat_map(|x| x.to_le_bytes()).collect()));
        }
        let views: Vec<(String, safetensors::tensor::TensorView)> = bufs
            .iter()
            .map(|(n, s, b)| Ok((n.clone(), safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b).map_err(|e| invalid(&p, e.to_string()))?)))
            .collect::<Result<_, ModelError>>()?;
        let mut meta = HashMap::new();
        meta.insert("format".to_string(), FORMAT.to_string());
        meta.insert("format_version".to_string(), FORMAT_VERSION.to_string());
        meta.insert("model".to_string(), serde_json::to_string(&self.info).map_err(|e| invalid(&p, e.to_string()))?);
        let bytes = safetensors::serialize(views, Some(meta)).map_err(|e| invalid(&p, e.to_string()))?;
        let tmp = path.with_extension("safetensors.tmp");
        std::fs::write(&tmp, &bytes).map_err(|source| ModelError::Io { path: tmp.display().to_string(), source })?;
        std::fs::rename(&tmp, path).map_err(|source| ModelError::Io { path: p.clone(), source })
    }

    /// Read a weights file.
    pub fn load(path: &Path) -> Result<Model, ModelError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| ModelError::Io { path: p.clone(), source })?;
        Model::from_bytes(&bytes, &p)
    }

    /// Parse a weights file held in memory; `origin` names it in errors.
    pub fn from_bytes(bytes: &[u8], origin: &str) -> Result<Model, ModelError> {
        let (_, header) = safetensors::SafeTensors::read_metadata(bytes).map_err(|e| invalid(origin, format!("not a safetensors weights file ({e})")))?;
        let meta: BTreeMap<String, String> = header.metadata().clone().unwrap_or_default().into_iter().collect();
        match meta.get("format").map(String::as_str) {
            Some(FORMAT) => {}
            other => return Err(invalid(origin, format!("format is {other:?}, expected \"{FORMAT}\""))),
        }
        let version: u32 = meta.get("format_version").and_then(|v| v.parse().ok()).unwrap_or(0);
        if version != FORMAT_VERSION {
            return Err(invalid(origin, format!("format version {version}, this build reads version {FORMAT_VERSION}")));
        }
        let info: ModelInfo = serde_json::from_str(meta.get("model").map(String::as_str).unwrap_or(""))
            .map_err(|e| invalid(origin, format!("bad model metadata: {e}")))?;
        info.check_window().map_err(|e| invalid(origin, e))?;
        let model = Model::new(info, 0)?;
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| invalid(origin, e.to_string()))?;
        {
            let data = model.varmap.data().lock().expect("varmap lock");
            let mut expected: Vec<&String> = data.keys().collect();
            expected.sort();
            for name in &expected {
                let var = &data[*name];
                let t = st.tensor(name).map_err(|_| invalid(origin, format!("tensor '{name}' is missing for arch {}", model.info.arch.name())))?;
                if t.dtype() != safetensors::Dtype::F32 {
                    return Err(invalid(origin, format!("tensor '{name}' is {:?}, expected F32", t.dtype())));
                }
                if t.shape() != var.dims() {
                    return Err(invalid(origin, format!("tensor '{name}' has shape {:?}, expected {:?}", t.shape(), var.dims())));
                }
                let v: Vec<f32> = t.data().chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect();
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(invalid(origin, format!("tensor '{name}' holds NaN or Inf")));
                }
                var.set(&Tensor::from_vec(v, t.shape(), &Device::Cpu)?)?;
            }
            for (name, _) in st.tensors() {
                if !data.contains_key(&name) {
                    return Err(invalid(origin, format!("unexpected tensor '{name}' for arch {}", model.info.arch.name())));
                }
            }
        }
        Ok(model)
    }
}

/// Fan-in of a bias: the size of its layer's weight without the output dimension.
fn sibling_fan_in(data: &HashMap<String, candle_core::Var>, bias: &str) -> Option<usize> {
    let w = data.get(&bias.replace(".bias", ".weight"))?;
    Some(w.dims()[1..].iter().product())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(arch: Arch) -> ModelInfo {
        ModelInfo::new(arch)
    }

    #[test]
    fn paper_model_has_the_papers_parameter_count() {
        let m = Model::new(info(Arch::Paper), 1).unwrap();
        // 39,905 as the paper counts (scalar head) + 34 for the (cos, sin) head.
        assert_eq!(m.trainable_parameters(), 39_905 + 34);
    }

    #[test]
    fn init_is_seeded() {
        let a = Model::new(info(Arch::Equivariant), 7).unwrap().hash();
        let b = Model::new(info(Arch::Equivariant), 7).unwrap().hash();
        let c = Model::new(info(Arch::Equivariant), 8).unwrap().hash();
        assert_eq!(a, b);
        assert_ne!(a, c);
    }

    #[test]
    fn save_load_round_trip_and_clear_errors() {
        let dir = std::env::temp_dir().join(format!("mountnet-weights-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = Model::new(info(Arch::Equivariant), 3).unwrap();
        let f = dir.join("m.safetensors");
        m.save(&f).unwrap();
        let back = Model::load(&f).unwrap();
        assert_eq!(back.hash(), m.hash());
        assert_eq!(back.info, m.info);

        // Garbage.
        std::fs::write(dir.join("bad.safetensors"), b"not weights at all").unwrap();
        let e = Model::load(&dir.join("bad.safetensors")).err().unwrap().to_string();
        assert!(e.contains("bad.safetensors") && e.contains("not a safetensors"), "{e}");
        // Missing file.
        let e = Model::load(&dir.join("none.safetensors")).err().unwrap().to_string();
        assert!(e.contains("none.safetensors"), "{e}");
        // Right format, wrong architecture: the paper's tensors under an equivariant header.
        let p = Model::new(info(Arch::Paper), 3).unwrap();
        let mut wrong = Model::new(info(Arch::Paper), 3).unwrap();
        wrong.info.arch = Arch::Equivariant;
        wrong.varmap = p.varmap;
        wrong.save(&dir.join("wrong.safetensors")).unwrap();
        let e = Model::load(&dir.join("wrong.safetensors")).err().unwrap().to_string();
        assert!(e.contains("missing") || e.contains("shape") || e.contains("unexpected"), "{e}");
        // A longer window round-trips; a window that is no whole number of
        // steps, too long, or long on the equivariant model is refused.
        let mut long = Model::new(info(Arch::Paper), 3).unwrap();
        long.info.window_s = 20.0;
        long.save(&dir.join("long.safetensors")).unwrap();
        let back = Model::load(&dir.join("long.safetensors")).unwrap();
        assert_eq!((back.info.window_s, back.info.window_len()), (20.0, 400));
        for (arch, w) in [(Arch::Paper, 7.3), (Arch::Paper, 120.0), (Arch::Paper, 2.5), (Arch::Equivariant, 10.0)] {
            let mut bad = Model::new(info(arch), 3).unwrap();
            bad.info.window_s = w;
            bad.save(&dir.join("w.safetensors")).unwrap();
            let e = Model::load(&dir.join("w.safetensors")).err().unwrap().to_string();
            assert!(e.contains("w.safetensors") && e.contains(&format!("window_s is {w}")), "{e}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
