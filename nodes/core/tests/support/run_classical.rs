//! Run the classical estimator over levelled 20 Hz samples, window by window
//! as the pipeline does (shared by the estimator's tests).

use mountnet_core::estimator::{Classical, ClassicalConfig, Estimator};
use mountnet_core::window::{Window, STEP_LEN, WINDOW_LEN};

/// The estimator's last estimate (degrees) after the whole drive.
pub fn run(cfg: ClassicalConfig, samples: &[[f32; 6]]) -> Option<f64> {
    let mut est = Classical::new(cfg);
    let mut w = Window::default();
    let mut last = None;
    for end in (WINDOW_LEN..=samples.len()).step_by(STEP_LEN) {
        w.data.copy_from_slice(&samples[end - WINDOW_LEN..end]);
        w.new_samples = if end == WINDOW_LEN { WINDOW_LEN } else { STEP_LEN };
        last = est.update(&w, true).yaw_rad.map(f64::to_degrees);
    }
    last
}
