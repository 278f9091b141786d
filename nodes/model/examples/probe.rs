//! Development probe: the loss of a hand-made "classical" evidence vector
//! (Σ −ω_z·R90·a_h) on training items, to check the data and the labels.
use mountnet_core::csv_reader::CsvOptions;
use mountnet_core::mcap_io::read_drive;
use mountnet_core::pipeline::PipelineConfig;
use mountnet_model::dataset::drive_tracks;

fn main() {
    let files: Vec<String> = std::env::args().skip(1).collect();
    let pcfg = PipelineConfig::default();
    for f in files {
        let d = read_drive(std::path::Path::new(&f), &CsvOptions::default()).unwrap();
        let tracks = drive_tracks(&d, None, 1, pcfg.preprocess, &pcfg.motion);
        for t in &tracks {
            let (mut sum, mut n, mut tot) = (0.0, 0, [0.0f64; 2]);
            for (seg, start) in t.starts() {
                let w = t.window(seg, start);
                let mut y = [0.0f64; 2];
                for x in &w {
                    // −ω_z · R90 a_h = −ω_z (−a_y, a_x)
                    y[0] += (x[5] * x[1]) as f64;
                    y[1] += (-x[5] * x[0]) as f64;
                }
                tot[0] += y[0];
                tot[1] += y[1];
                let len = (y[0] * y[0] + y[1] * y[1]).sqrt();
                if len > 0.0 {
                    sum += 1.0 - (y[0] * (t.label as f64).cos() + y[1] * (t.label as f64).sin()) / len;
                    n += 1;
                }
            }
            // Skewness cue: third moment of the forward specific force (levelled x is forward at label 0).
            let (mut m1, mut m3, mut m2, mut nn) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
            let c = (t.label as f64).cos();
            let sn = (t.label as f64).sin();
            for seg in &t.segments {
                for x in seg {
                    let f = x[0] as f64 * c + x[1] as f64 * sn;
                    m1 += f;
                    m2 += f * f;
                    m3 += f * f * f;
                    nn += 1.0;
                }
            }
            let mean = m1 / nn;
            let var = m2 / nn - mean * mean;
            let skew = (m3 / nn - 3.0 * mean * var - mean.powi(3)) / var.powf(1.5);
            println!("  skew of forward force {skew:+.2}, mean {mean:+.3}");
            println!("{} label {:.1}: windows {} mean 1-cos {:.3}, total angle {:.1}°", t.name, (t.label as f64).to_degrees(), n, sum / n.max(1) as f64, tot[1].atan2(tot[0]).to_degrees());
        }
    }
}
