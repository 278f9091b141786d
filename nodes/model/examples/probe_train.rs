//! Development probe: train briefly on a few drives and compare the loss in
//! train mode with validation (eval-mode batch norm) on the same tracks.
use mountnet_core::csv_reader::CsvOptions;
use mountnet_core::mcap_io::read_drive;
use mountnet_core::pipeline::PipelineConfig;
use mountnet_model::dataset::drive_tracks;
use mountnet_model::train::{train, validate, Event, TrainConfig};

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let fused: usize = args.remove(0).parse().unwrap();
    let lr: f64 = args.remove(0).parse().unwrap();
    let pcfg = PipelineConfig::default();
    let mut tracks = Vec::new();
    for f in args {
        let d = read_drive(std::path::Path::new(&f), &CsvOptions::default()).unwrap();
        tracks.extend(drive_tracks(&d, None, 1, pcfg.preprocess, &pcfg.motion));
    }
    let epochs: usize = std::env::var("EPOCHS").ok().and_then(|v| v.parse().ok()).unwrap_or(6);
    let arch = if std::env::var("ARCH").as_deref() == Ok("paper") { mountnet_model::arch::Arch::Paper } else { mountnet_model::arch::Arch::Equivariant };
    if std::env::var("HAND").is_ok() { hand(&tracks); return; }
    if std::env::var("GRAD").is_ok() { grad(&tracks); return; }
    let cfg = TrainConfig { arch, epochs, max_steps: 40, fused, lr, patience: 100, ..TrainConfig::default() };
    let dir = std::env::temp_dir().join("mountnet-probe");
    let _ = std::fs::remove_dir_all(&dir);
    let mut n = 0;
    let mut s = 0.0;
    let (m, _) = train(&cfg, &tracks, &tracks, &dir, false, None, &mut |e| match e {
        Event::Step { loss } => {
            s += loss;
            n += 1;
        }
        Event::EpochEnd(l) => {
            println!("epoch {} train {:.3} (mean of steps {:.3}) val {:.3} mae {:.1} {:.1}s", l.epoch, l.train_loss, s / n as f64, l.val_loss, l.val_mae_deg, l.seconds);
            s = 0.0;
            n = 0;
        }
        _ => {}
    })
    .unwrap();
    println!("final val {:?}", validate(&m, &tracks, &cfg).unwrap());
    let w = m.varmap.data().lock().unwrap().get("head.weight").cloned();
    if let Some(w) = w {
        let v = w.as_tensor().flatten_all().unwrap().to_vec1::<f32>().unwrap();
        for k in 0..4 {
            println!("head[{k}] skip: {:?}", &v[k * 25 + 16..k * 25 + 25].iter().map(|x| (x * 100.0).round() / 100.0).collect::<Vec<_>>());
        }
    }
}

#[allow(dead_code)]
fn hand(tracks: &[mountnet_model::dataset::Track]) {
    use candle_core::{Device, Tensor};
    let cfg = TrainConfig::default();
    let m = mountnet_model::weights::Model::new(mountnet_model::weights::ModelInfo { arch: mountnet_model::arch::Arch::Equivariant, gyro_scale: 1.0, evidence_scale: 1.0, training: serde_json::Value::Null }, 1).unwrap();
    {
        let data = m.varmap.data().lock().unwrap();
        let w = &data["head.weight"];
        let dims = w.dims().to_vec();
        let mut v = vec![0.0f32; dims.iter().product()];
        // head.weight (4, 24, 1): basis 1 (R90 a_h) from skip channel 16 + 1 (ω_z).
        v[dims[1] + 16 + 1] = -1.0;
        w.set(&Tensor::from_vec(v, dims, &Device::Cpu).unwrap()).unwrap();
        let b = &data["head.bias"];
        b.set(&b.as_tensor().zeros_like().unwrap()).unwrap();
    }
    println!("hand-made solution: {:?}", validate(&m, tracks, &cfg).unwrap());
}

#[allow(dead_code)]
fn grad(tracks: &[mountnet_model::dataset::Track]) {
    use candle_core::{Device, Tensor};
    use mountnet_model::features::*;
    use rand::{Rng, SeedableRng};
    let m = mountnet_model::weights::Model::new(mountnet_model::weights::ModelInfo { arch: mountnet_model::arch::Arch::Equivariant, gyro_scale: 1.0, evidence_scale: 1.0, training: serde_json::Value::Null }, 1).unwrap();
    let mountnet_model::weights::Net::Equivariant(net) = &m.net else { panic!() };
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let (mut xi, mut xb, mut tg) = (Vec::new(), Vec::new(), Vec::new());
    let mut inv = vec![0.0; INV_CHANNELS * 100];
    let mut basis = vec![0.0; BASIS_ROWS * 100];
    let mut hand = [0.0f64; 2];
    for (seg, st) in tracks[0].starts().into_iter().step_by(7).take(256) {
        let mut w = tracks[0].window(seg, st);
        let d: f32 = rng.gen_range(-3.14..3.14);
        rotate_window(&mut w, d);
        equivariant_input(&w, &mut inv, &mut basis);
        let mut y = [0.0f64; 2];
        for t in 0..100 {
            y[0] += (-inv[100 + t] * basis[100 + t]) as f64;
            y[1] += (-inv[100 + t] * basis[500 + t]) as f64;
        }
        hand[0] += y[0] * (d as f64).cos() + y[1] * (d as f64).sin();
        xi.extend_from_slice(&inv);
        xb.extend_from_slice(&basis);
        tg.push(d);
    }
    println!("hand-made y·u summed: {:.3} (positive = right)", hand[0]);
    let n = tg.len();
    let i = Tensor::from_vec(xi, (n, INV_CHANNELS, 100), &Device::Cpu).unwrap();
    let b = Tensor::from_vec(xb, (n, BASIS_ROWS, 100), &Device::Cpu).unwrap();
    let t = Tensor::from_vec(tg, n, &Device::Cpu).unwrap();
    let u = Tensor::stack(&[t.cos().unwrap(), t.sin().unwrap()], 1).unwrap();
    use candle_nn::Optimizer;
    let mut opt = candle_nn::AdamW::new(m.trainable_vars(), candle_nn::ParamsAdamW { lr: 3e-3, weight_decay: 0.0, ..Default::default() }).unwrap();
    for step in 0..60 {
        let y = net.forward_t(&i, &b, true).unwrap();
        let kappa = y.sqr().unwrap().sum(1).unwrap().sqrt().unwrap();
        let cos = ((&y * &u).unwrap().sum(1).unwrap() / &kappa).unwrap().mean_all().unwrap().to_scalar::<f32>().unwrap();
        let loss = (y * &u).unwrap().sum(1).unwrap().mean_all().unwrap().neg().unwrap();
        if step % 10 == 0 { println!("step {step} loss {} mean cos {cos}", loss.to_scalar::<f32>().unwrap()); }
        opt.backward_step(&loss).unwrap();
    }
    let y = net.forward_t(&i, &b, true).unwrap();
    let loss = (y * &u).unwrap().sum(1).unwrap().mean_all().unwrap().neg().unwrap();
    let g = loss.backward().unwrap();
    let data = m.varmap.data().lock().unwrap();
    let gw = g.get(data["head.weight"].as_tensor()).unwrap().flatten_all().unwrap().to_vec1::<f32>().unwrap();
    println!("grad head[1] skip: {:?}", &gw[25 + 16..25 + 25]);
}
