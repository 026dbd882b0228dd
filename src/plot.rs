//! SVG plots of a run: the mean ± SD band (with Monte Carlo when present),
//! the rail profile with its joints, and the shoe force laws.

use crate::model::Model;
use crate::model::rail::joint_heights;
use crate::report::Report;
use plotters::prelude::*;

#[derive(Debug, thiserror::Error)]
#[error("cannot draw {what}: {message}")]
pub struct PlotError {
    pub what: &'static str,
    pub message: String,
}

fn err<E: std::fmt::Display>(what: &'static str) -> impl Fn(E) -> PlotError {
    move |e| PlotError {
        what,
        message: e.to_string(),
    }
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    });
    if !lo.is_finite() || !hi.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

const SIZE: (u32, u32) = (1000, 520);

/// Mean ± SD of the observation acceleration against time.
pub fn band(report: &Report) -> Result<String, PlotError> {
    let what = "the mean ± SD plot";
    let r = &report.response;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err(what))?;
        let upper: Vec<f64> = r.mean.iter().zip(&r.sd).map(|(m, s)| m + s).collect();
        let lower: Vec<f64> = r.mean.iter().zip(&r.sd).map(|(m, s)| m - s).collect();
        let (y0, y1) = range(upper.iter().chain(&lower).copied());
        let t_end = *r.t.last().unwrap_or(&1.0);
        let mut chart = ChartBuilder::on(&root)
            .caption("Car-floor acceleration: mean ± SD", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_end, y0..y1)
            .map_err(err(what))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc("acceleration (m/s²)")
            .draw()
            .map_err(err(what))?;
        let band: Vec<(f64, f64)> =
            r.t.iter()
                .zip(&upper)
                .map(|(&t, &u)| (t, u))
                .chain(r.t.iter().zip(&lower).rev().map(|(&t, &l)| (t, l)))
                .collect();
        chart
            .draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.2).filled())))
            .map_err(err(what))?
            .label("mean ± SD (PCE)")
            .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], BLUE.mix(0.2).filled()));
        chart
            .draw_series(LineSeries::new(
                r.t.iter().copied().zip(r.mean.iter().copied()),
                &BLUE,
            ))
            .map_err(err(what))?
            .label("mean (PCE)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE));
        if let Some(mc) = &report.montecarlo {
            let red = RED.mix(0.8);
            chart
                .draw_series(LineSeries::new(
                    r.t.iter().copied().zip(mc.mean.iter().copied()),
                    red.stroke_width(1),
                ))
                .map_err(err(what))?
                .label(format!("mean (Monte Carlo, {} samples)", mc.samples))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], red));
            for sign in [1.0, -1.0] {
                let edge =
                    r.t.iter()
                        .enumerate()
                        .map(|(i, &t)| (t, mc.mean[i] + sign * mc.sd[i]));
                let s = chart
                    .draw_series(LineSeries::new(edge, RED.mix(0.5)))
                    .map_err(err(what))?;
                if sign > 0.0 {
                    s.label("mean ± SD (Monte Carlo)")
                        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED.mix(0.5)));
                }
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err(what))?;
        root.present().map_err(err(what))?;
    }
    Ok(svg)
}

/// Rail deviation against height, joints marked.
pub fn rail(model: &Model) -> Result<String, PlotError> {
    let what = "the rail profile plot";
    let p = &model.rail;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err(what))?;
        let (lo, hi) = p.range();
        let (d0, d1) = range(p.deviation_mm.iter().copied());
        let mut chart = ChartBuilder::on(&root)
            .caption("Rail profile", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(lo..hi, d0..d1)
            .map_err(err(what))?;
        chart
            .configure_mesh()
            .x_desc("height (m)")
            .y_desc("deviation (mm)")
            .draw()
            .map_err(err(what))?;
        if p.pulse_mm.is_some() {
            for y in joint_heights(&model.scenario.rail, lo, hi) {
                chart
                    .draw_series(LineSeries::new([(y, d0), (y, d1)], BLACK.mix(0.25)))
                    .map_err(err(what))?;
            }
        }
        chart
            .draw_series(LineSeries::new(
                p.position_m
                    .iter()
                    .copied()
                    .zip(p.deviation_mm.iter().copied()),
                &BLUE,
            ))
            .map_err(err(what))?
            .label("deviation")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE));
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err(what))?;
        root.present().map_err(err(what))?;
    }
    Ok(svg)
}

/// Shoe force against deviation: the Hertz law and its linear fit.
pub fn shoe(model: &Model) -> Result<String, PlotError> {
    let what = "the shoe force plot";
    let law = &model.law;
    let z_max = 1.25 * law.z_fit * 1e3; // mm
    let zs: Vec<f64> = (0..=400)
        .map(|i| -z_max + 2.0 * z_max * i as f64 / 400.0)
        .collect();
    let nonlinear: Vec<(f64, f64)> = zs.iter().map(|&z| (z, law.hertz.force(z * 1e-3))).collect();
    let linear: Vec<(f64, f64)> = zs.iter().map(|&z| (z, law.k_lin * z * 1e-3)).collect();
    let (f0, f1) = range(nonlinear.iter().chain(&linear).map(|p| p.1));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (720, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(err(what))?;
        let mut chart = ChartBuilder::on(&root)
            .caption("Guide-shoe force law", ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(-z_max..z_max, f0..f1)
            .map_err(err(what))?;
        chart
            .configure_mesh()
            .x_desc("deviation z (mm)")
            .y_desc("force F (N)")
            .draw()
            .map_err(err(what))?;
        chart
            .draw_series(LineSeries::new(nonlinear, &BLUE))
            .map_err(err(what))?
            .label("Hertz rubber + spring (Eq. 8)")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE));
        chart
            .draw_series(LineSeries::new(linear, &RED))
            .map_err(err(what))?
            .label(format!("linear fit, k_lin = {:.0} N/m", law.k_lin))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], RED));
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err(what))?;
        root.present().map_err(err(what))?;
    }
    Ok(svg)
}

/// All plots of a run, as (file name, SVG text).
pub fn all(model: &Model, report: &Report) -> Result<Vec<(&'static str, String)>, PlotError> {
    Ok(vec![
        ("acceleration-band.svg", band(report)?),
        ("rail-profile.svg", rail(model)?),
        ("shoe-force.svg", shoe(model)?),
    ])
}

/// Several runs' histories on one chart (campaign comparisons).
pub fn compare(
    title: &str,
    y_label: &str,
    series: &[(String, Vec<f64>, Vec<f64>)],
) -> Result<String, PlotError> {
    let what = "a comparison plot";
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(err(what))?;
        let t_end = series
            .iter()
            .filter_map(|s| s.1.last().copied())
            .fold(0.0, f64::max)
            .max(1e-9);
        let (y0, y1) = range(series.iter().flat_map(|s| s.2.iter().copied()));
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..t_end, y0..y1)
            .map_err(err(what))?;
        chart
            .configure_mesh()
            .x_desc("time (s)")
            .y_desc(y_label)
            .draw()
            .map_err(err(what))?;
        for (i, (name, t, v)) in series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(
                    t.iter().copied().zip(v.iter().copied()),
                    color,
                ))
                .map_err(err(what))?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err(what))?;
        root.present().map_err(err(what))?;
    }
    Ok(svg)
}
