//! PNG plots with plotters: error vs time (the paper's Fig. 11) and
//! estimate vs truth per drive.

use std::path::Path;

use anyhow::Context;
use mountnet_core::eval::{AtTime, Run};
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

fn ensure_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

fn prepare(path: &Path) -> anyhow::Result<()> {
    ensure_font();
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).with_context(|| format!("{}: cannot create", d.display()))?;
    }
    Ok(())
}

fn plot_err(e: impl std::fmt::Display, path: &Path) -> anyhow::Error {
    anyhow::anyhow!("{}: cannot draw plot: {e}", path.display())
}

/// Mean error vs time with a ±1 std band, and with `from_drive_off` the
/// mean of the same runs timed from driving off as a second line; each from
/// the first time at which at least half the runs have an estimate.
pub fn error_curve_plot(curve: &[AtTime], from_drive_off: Option<&[AtTime]>, estimator: &str, path: &Path) -> anyhow::Result<()> {
    prepare(path)?;
    // A mean over a few early runs would stand for all of them: only the
    // times at which at least half the runs that reach them have an estimate.
    let shown = |c: &'_ [AtTime]| -> Vec<AtTime> { c.iter().filter(|a| a.n > 0 && 2 * a.n >= a.of && a.mean.is_finite()).copied().collect() };
    let (pts, off) = (shown(curve), from_drive_off.map(shown).unwrap_or_default());
    let t_max = pts.last().map(|a| a.t_s).unwrap_or(10.0).max(10.0);
    let y_max = pts.iter().map(|a| a.mean + a.std).fold(10.0, f64::max).min(120.0);
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(e, path))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{estimator}: smoothed |error| vs time (mean ± 1 std)"), ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_max, 0.0..y_max)
        .map_err(|e| plot_err(e, path))?;
    chart.configure_mesh().x_desc(if off.is_empty() { "time since start (s)" } else { "time since start, or since driving off (s)" }).y_desc("|error| (deg)").draw().map_err(|e| plot_err(e, path))?;
    let mut band: Vec<(f64, f64)> = pts.iter().map(|a| (a.t_s, a.mean + a.std)).collect();
    band.extend(pts.iter().rev().map(|a| (a.t_s, (a.mean - a.std).max(0.0))));
    chart.draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.2)))).map_err(|e| plot_err(e, path))?;
    chart
        .draw_series(LineSeries::new(pts.iter().map(|a| (a.t_s, a.mean)), BLUE.stroke_width(2)))
        .map_err(|e| plot_err(e, path))?
        .label("mean |error|")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    if !off.is_empty() {
        let orange = RGBColor(230, 120, 0);
        chart
            .draw_series(LineSeries::new(off.iter().map(|a| (a.t_s, a.mean.min(y_max))), orange.stroke_width(2)))
            .map_err(|e| plot_err(e, path))?
            .label("mean |error| timed from driving off")
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], orange));
    }
    for (thr, c) in [(4.0, GREEN), (8.0, RED)] {
        chart.draw_series(LineSeries::new(vec![(0.0, thr), (t_max, thr)], c.mix(0.6))).map_err(|e| plot_err(e, path))?
            .label(format!("{thr}°"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| plot_err(e, path))?;
    root.present().map_err(|e| plot_err(e, path))?;
    Ok(())
}

/// Raw output, smoothed estimate and truth over time for one run.
pub fn drive_plot(run: &Run, path: &Path) -> anyhow::Result<()> {
    prepare(path)?;
    let t_max = run.steps.last().map(|s| s.t_s).unwrap_or(10.0).max(10.0);
    let root = BitMapBackend::new(path, (900, 450)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(e, path))?;
    let title = match run.change {
        Some((t, second)) => format!("{}: {:+.1}° then {:+.1}° at {:.0} s", run.drive, run.rotation_deg, second, t),
        None => format!("{}: rotation {:+.1}°", run.drive, run.rotation_deg),
    };
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_max, -180.0..180.0)
        .map_err(|e| plot_err(e, path))?;
    chart.configure_mesh().x_desc("time (s)").y_desc("yaw mounting (deg)").draw().map_err(|e| plot_err(e, path))?;
    let raw: Vec<(f64, f64)> = run.steps.iter().filter_map(|s| s.raw_deg.map(|y| (s.t_s, y))).collect();
    chart.draw_series(raw.iter().map(|&p| Circle::new(p, 2, RGBColor(150, 150, 150).filled()))).map_err(|e| plot_err(e, path))?
        .label("raw")
        .legend(|(x, y)| Circle::new((x + 10, y), 3, RGBColor(150, 150, 150).filled()));
    chart
        .draw_series(LineSeries::new(run.steps.iter().map(|s| (s.t_s, s.truth_deg)), BLACK.stroke_width(2)))
        .map_err(|e| plot_err(e, path))?
        .label("truth")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    let est: Vec<(f64, f64)> = run.steps.iter().filter_map(|s| s.yaw_deg.map(|y| (s.t_s, y))).collect();
    chart.draw_series(LineSeries::new(est, BLUE.stroke_width(2))).map_err(|e| plot_err(e, path))?
        .label("smoothed")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE));
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| plot_err(e, path))?;
    root.present().map_err(|e| plot_err(e, path))?;
    Ok(())
}

/// Training and validation loss per epoch, with the validation MAE on a second axis.
pub fn training_curves_plot(epochs: &[mountnet_model::train::EpochLog], title: &str, path: &Path) -> anyhow::Result<()> {
    prepare(path)?;
    let n = epochs.len().max(2) as f64;
    let losses: Vec<f64> = epochs.iter().flat_map(|e| [e.train_loss, e.val_loss]).filter(|v| v.is_finite()).collect();
    let (lo, hi) = (losses.iter().copied().fold(f64::MAX, f64::min), losses.iter().copied().fold(f64::MIN, f64::max));
    let (lo, hi) = if losses.is_empty() { (0.0, 1.0) } else { (lo, hi) };
    let pad = ((hi - lo) * 0.1).max(1e-3);
    let (y_min, y_max) = (lo - pad, hi + pad);
    let mae_max = epochs.iter().map(|e| e.val_mae_deg).filter(|v| v.is_finite()).fold(10.0, f64::max) * 1.1;
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| plot_err(e, path))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .right_y_label_area_size(55)
        .build_cartesian_2d(1.0..n, y_min..y_max)
        .map_err(|e| plot_err(e, path))?
        .set_secondary_coord(1.0..n, 0.0..mae_max);
    chart.configure_mesh().x_desc("epoch").y_desc("loss (von Mises NLL or 1 − cos)").draw().map_err(|e| plot_err(e, path))?;
    chart.configure_secondary_axes().y_desc("validation MAE (deg)").draw().map_err(|e| plot_err(e, path))?;
    let series = [("train loss", BLUE, 0), ("validation loss", RED, 1)];
    for (label, c, k) in series {
        chart
            .draw_series(LineSeries::new(epochs.iter().map(|e| (e.epoch as f64, if k == 0 { e.train_loss } else { e.val_loss })), c.stroke_width(2)))
            .map_err(|e| plot_err(e, path))?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c));
    }
    chart
        .draw_secondary_series(LineSeries::new(epochs.iter().map(|e| (e.epoch as f64, e.val_mae_deg)), GREEN.stroke_width(2)))
        .map_err(|e| plot_err(e, path))?
        .label("validation MAE (right axis)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], GREEN));
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw().map_err(|e| plot_err(e, path))?;
    root.present().map_err(|e| plot_err(e, path))?;
    Ok(())
}
