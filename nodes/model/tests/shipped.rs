//! The shipped weights: they load, have the documented sizes, turn exactly
//! with the mounting, and their confidence says when a window is informative.

use mountnet_core::estimator::{Classical, ClassicalConfig, Estimator, Evidence};
use mountnet_core::pipeline::{ModelKind, PipelineConfig};
use mountnet_core::window::Window;
use mountnet_core::window::{STEP_LEN, WINDOW_LEN};
use mountnet_model::arch::Arch;
use mountnet_model::dataset::track_from_samples;
use mountnet_model::estimator::MountnetEstimator;
use mountnet_model::fast::FastEquiNet;
use mountnet_model::features::{equivariant_input, rotate_window, BASIS_ROWS, INV_CHANNELS};
use mountnet_model::synth::{synth_drive, SynthConfig};

#[test]
fn shipped_models_load_with_their_architecture() {
    let d = mountnet_model::shipped_model(ModelKind::Default).expect("default weights embedded");
    assert_eq!(d.info.arch, Arch::Equivariant);
    let p = mountnet_model::shipped_model(ModelKind::Paper).expect("paper weights embedded");
    assert_eq!(p.info.arch, Arch::Paper);
    assert_eq!(p.trainable_parameters(), 39_905 + 34);
    assert_ne!(d.hash(), p.hash());
}

fn windows_of_a_synthetic_drive() -> Vec<(Window, f32, f32)> {
    let drive = synth_drive(&SynthConfig::default(), 42);
    let cfg = PipelineConfig::default();
    let t = track_from_samples("synth", 0.0, 1.0, &drive.samples, cfg.preprocess, &cfg.motion);
    let mut out = Vec::new();
    for (seg, data) in t.segments.iter().enumerate() {
        for start in (0..data.len().saturating_sub(100)).step_by(10) {
            let mut w = Window::default();
            w.data = t.window(seg, start);
            let mean_wz = w.data.iter().map(|x| x[5].abs()).sum::<f32>() / 100.0;
            // Horizontal specific force spread: ~0 at constant speed.
            let n = 100.0;
            let (mx, my) = (w.data.iter().map(|x| x[0]).sum::<f32>() / n, w.data.iter().map(|x| x[1]).sum::<f32>() / n);
            let spread = (w.data.iter().map(|x| (x[0] - mx).powi(2) + (x[1] - my).powi(2)).sum::<f32>() / n).sqrt();
            out.push((w, mean_wz, spread));
        }
    }
    out
}

#[test]
fn default_model_turns_exactly_with_the_mounting() {
    // The network alone (no classical estimator alongside): its equivariance is exact.
    let mut est = MountnetEstimator::with_classical(mountnet_model::shipped_model(ModelKind::Default).unwrap(), ClassicalConfig::default(), 0.0);
    let mut checked = 0;
    for (w, _, _) in windows_of_a_synthetic_drive().into_iter().step_by(7) {
        let a = est.update(&w, true);
        let mut r = w.clone();
        rotate_window(&mut r.data, 0.9);
        let b = est.update(&r, true);
        let (Some(ya), Some(yb)) = (a.yaw_rad, b.yaw_rad) else { continue };
        let moved = mountnet_core::convention::wrap_pi(yb - ya);
        assert!((moved - 0.9).abs() < 2e-3, "moved {moved} for 0.9 rad");
        assert!((a.confidence - b.confidence).abs() < 1e-3);
        checked += 1;
    }
    assert!(checked > 20, "only {checked} windows had an estimate");
}

#[test]
fn confidence_is_low_driving_straight_and_when_stationary_high_in_turns() {
    // The network's window confidence. (The default estimator hands over to
    // the classical estimator, whose confidence is about its accumulated
    // estimate: see the handover test.)
    let model = mountnet_model::shipped_model(ModelKind::Default).unwrap();
    let mut est = MountnetEstimator::with_classical(model.clone(), ClassicalConfig::default(), 0.0);
    let (mut turn, mut straight) = (Vec::new(), Vec::new());
    for (w, wz, spread) in windows_of_a_synthetic_drive() {
        let e = est.update(&w, true);
        if wz > 0.12 {
            turn.push(e.confidence);
        } else if wz < 0.02 && spread < 0.4 {
            straight.push(e.confidence);
        }
    }
    assert!(turn.len() > 5 && straight.len() > 5, "turn {} straight {}", turn.len(), straight.len());
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(&turn) > 2.0 * mean(&straight), "turn {:.3} vs straight {:.3}", mean(&turn), mean(&straight));
    // Stationary: no evidence at all, from the network or the default estimator.
    for est in [&mut est, &mut MountnetEstimator::new(model)] {
        let e = est.update(&Window::default(), false);
        assert_eq!(e.confidence, 0.0);
        assert!(e.yaw_rad.is_none());
    }
}

#[test]
fn fast_forward_equals_the_candle_network() {
    let mut est = MountnetEstimator::new(mountnet_model::shipped_model(ModelKind::Default).unwrap());
    let mut n = 0;
    for (w, _, _) in windows_of_a_synthetic_drive().into_iter().step_by(13) {
        let a = est.infer(&w.data).unwrap();
        let b = est.infer_candle(&w.data).unwrap();
        let scale = b.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-4 * scale + 1e-6, "fast {a:?} vs candle {b:?}");
        }
        n += 1;
    }
    assert!(n > 20);
}

#[test]
fn fast_forward_is_the_same_with_and_without_avx2_fma() {
    let model = mountnet_model::shipped_model(ModelKind::Default).unwrap();
    let mut fast = FastEquiNet::from_model(&model).unwrap();
    let (mut inv, mut basis) = (vec![0.0f32; INV_CHANNELS * WINDOW_LEN], vec![0.0f32; BASIS_ROWS * WINDOW_LEN]);
    for (w, _, _) in windows_of_a_synthetic_drive().into_iter().step_by(17) {
        equivariant_input(&w.data, &mut inv, &mut basis);
        let (a, b) = (fast.forward(&inv, &basis), fast.forward_baseline(&inv, &basis));
        let scale = b.iter().fold(1e-3f32, |m, v| m.max(v.abs()));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() <= 1e-5 * scale + 1e-7, "dispatched {a:?} vs baseline {b:?}");
        }
    }
}

/// Streaming: on the consecutive windows of a drive the fast path reuses
/// the previous window's first two layers, and its outputs are bit for bit
/// those of a full pass (each window after an unrelated one, so that nothing
/// can be reused), on both instruction sets.
#[test]
fn streamed_windows_give_exactly_the_full_pass() {
    let model = mountnet_model::shipped_model(ModelKind::Default).unwrap();
    let (mut streamed, mut full) = (FastEquiNet::from_model(&model).unwrap(), FastEquiNet::from_model(&model).unwrap());
    let (mut inv, mut basis) = (vec![0.0f32; INV_CHANNELS * WINDOW_LEN], vec![0.0f32; BASIS_ROWS * WINDOW_LEN]);
    let unrelated = vec![0.5f32; INV_CHANNELS * WINDOW_LEN];
    let windows = windows_of_a_synthetic_drive();
    for baseline in [false, true] {
        let before = streamed.streamed();
        for (w, _, _) in &windows {
            equivariant_input(&w.data, &mut inv, &mut basis);
            let (a, b) = if baseline {
                full.forward_baseline(&unrelated, &basis);
                (streamed.forward_baseline(&inv, &basis), full.forward_baseline(&inv, &basis))
            } else {
                full.forward(&unrelated, &basis);
                (streamed.forward(&inv, &basis), full.forward(&inv, &basis))
            };
            assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "streamed {a:?} vs full {b:?}");
        }
        let reused = streamed.streamed() - before;
        // All but the first window of each segment follow their predecessor.
        assert!(reused as usize + 5 >= windows.len(), "reused {reused} of {} windows", windows.len());
    }
    assert_eq!(full.streamed(), 0);
}

#[test]
fn the_default_model_hands_over_to_the_classical_estimate() {
    let model = mountnet_model::shipped_model(ModelKind::Default).unwrap();
    let min_confidence = MountnetEstimator::new(model.clone()).handover_min_confidence();
    assert!(min_confidence > 0.0 && min_confidence < 1.0);
    let (mut before, mut weak, mut after, mut differs, mut held) = (0, 0, 0, 0, 0);
    // The synthetic drive's first segment and a bundled real drive, stepped as the pipeline does.
    let cfg = PipelineConfig::default();
    let recording = concat!(env!("CARGO_MANIFEST_DIR"), "/../../recordings/kitti_2011_09_26_drive_0029.mcap");
    let real = mountnet_core::mcap_io::read_drive_mcap(std::path::Path::new(recording)).unwrap_or_else(|e| panic!("{recording}: {e}")).samples;
    for samples in [synth_drive(&SynthConfig::default(), 42).samples, real] {
        let mut est = MountnetEstimator::new(model.clone());
        assert!(est.handover());
        let mut network = MountnetEstimator::with_classical(model.clone(), ClassicalConfig::default(), 0.0);
        let mut blended = MountnetEstimator::with_classical(model.clone(), ClassicalConfig::default(), est.classical_weight());
        let mut classical = Classical::new(ClassicalConfig::default());
        let t = track_from_samples("drive", 0.0, 1.0, &samples, cfg.preprocess, &cfg.motion);
        let mut handed_over = false;
        for start in (0..t.segments[0].len().saturating_sub(WINDOW_LEN)).step_by(STEP_LEN) {
            let w = Window { data: t.window(0, start), new_samples: if start == 0 { WINDOW_LEN } else { STEP_LEN }, ..Window::default() };
            let (e, n, b, c) = (est.update(&w, true), network.update(&w, true), blended.update(&w, true), classical.update(&w, true));
            match c.yaw_rad {
                // Handed over, and the classical estimate dropped out: nothing
                // new (the smoother holds its estimate).
                None if handed_over => {
                    assert_eq!(e, Evidence::default());
                    held += 1;
                }
                // Before the classical estimator has an estimate: the network's evidence.
                None => {
                    assert_eq!((e.yaw_rad, e.vector, e.axis, e.confidence), (n.yaw_rad, n.vector, n.axis, n.confidence));
                    assert!(!e.accumulated, "the network's window confidence is about one window");
                    before += 1;
                }
                // A classical estimate too weak for the handover: blended into
                // the network's evidence, as without the handover.
                Some(_) if !handed_over && c.confidence < min_confidence => {
                    assert_eq!((e.yaw_rad, e.vector, e.axis, e.accumulated), (b.yaw_rad, b.vector, b.axis, false));
                    weak += 1;
                }
                // After: the classical estimate alone, with its confidence,
                // which the smoother publishes as it is (also when it weakens
                // again).
                Some(psi) => {
                    handed_over = true;
                    assert_eq!(e.yaw_rad, Some(psi));
                    assert_eq!(e.axis, [0.0; 2]);
                    assert_eq!((e.confidence, e.accumulated), (c.confidence, true));
                    differs += (b.yaw_rad != Some(psi)) as usize;
                    after += 1;
                }
            }
        }
    }
    assert!(before > 0 && weak > 0 && after > 20, "{before} windows before the classical estimate, {weak} with a weak one, {after} after ({held} held)");
    assert!(differs > 0, "without the handover the output equals the classical estimate too: the test does not tell them apart");
}
