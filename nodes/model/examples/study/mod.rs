//! What the synthetic-drive studies (`remount_study`, `early_study`) share:
//! their argument and the pipeline's stages they run a drive through.

use mountnet_core::estimator::{Classical, ClassicalConfig};
use mountnet_core::level::LevelConfig;
use mountnet_core::message::{ImuSample, RawYaw};
use mountnet_core::pipeline::{InferStage, PipelineConfig, Stage};
use mountnet_core::preprocess::Preprocessor;

/// The number of synthetic drives: the first argument, or `default`. A bad
/// argument ends the example with a message naming it.
pub fn drives_arg(example: &str, default: u64) -> u64 {
    match std::env::args().nth(1).map(|a| a.parse()) {
        None => default,
        Some(Ok(n)) if n > 0 => n,
        Some(_) => {
            eprintln!("{example}: the argument is the number of synthetic drives (a positive integer)");
            std::process::exit(2);
        }
    }
}

/// Run `samples` through the pipeline's preprocessing (with the leveller's
/// `level`) and inference stages with [`Classical`] and `cfg` (yaw-rate
/// bias learner and motion detector included), calling `each` on every raw
/// output.
pub fn for_each_raw(samples: &[ImuSample], cfg: ClassicalConfig, level: LevelConfig, mut each: impl FnMut(&RawYaw)) {
    let mut pc = PipelineConfig::default();
    pc.preprocess.level = level;
    let mut pre = Preprocessor::new(pc.preprocess);
    let mut infer = InferStage::new(Box::new(Classical::new(cfg)), pc.motion);
    let (mut levelled, mut raw) = (Vec::new(), Vec::new());
    for s in samples {
        levelled.clear();
        pre.push(s, &mut levelled);
        for l in &levelled {
            raw.clear();
            infer.push(l, &mut raw);
            raw.iter().for_each(&mut each);
        }
    }
}
