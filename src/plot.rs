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

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// One SVG chart: frame, axes and legend around what `draw` puts in it.
#[allow(clippy::too_many_arguments)] // the chart's frame, spelled out once
fn chart(
    what: &'static str,
    size: (u32, u32),
    title: &str,
    axes: (&str, &str),
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    legend: SeriesLabelPosition,
    draw: impl FnOnce(&mut Chart<'_, '_>) -> Result<(), PlotError>,
) -> Result<String, PlotError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(err(what))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(x, y)
            .map_err(err(what))?;
        chart
            .configure_mesh()
            .x_desc(axes.0)
            .y_desc(axes.1)
            .draw()
            .map_err(err(what))?;
        draw(&mut chart)?;
        chart
            .configure_series_labels()
            .position(legend)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err(what))?;
        root.present().map_err(err(what))?;
    }
    Ok(svg)
}

/// A legend entry drawn as a short line.
fn line_key(color: RGBAColor) -> impl Fn((i32, i32)) -> PathElement<(i32, i32)> {
    move |(x, y)| PathElement::new([(x, y), (x + 20, y)], color)
}

/// Mean ± SD of the observation acceleration against time.
pub fn band(report: &Report) -> Result<String, PlotError> {
    let what = "the mean ± SD plot";
    let r = &report.response;
    let upper: Vec<f64> = r.mean.iter().zip(&r.sd).map(|(m, s)| m + s).collect();
    let lower: Vec<f64> = r.mean.iter().zip(&r.sd).map(|(m, s)| m - s).collect();
    let (y0, y1) = range(upper.iter().chain(&lower).copied());
    let t_end = *r.t.last().unwrap_or(&1.0);
    let title = "Car-floor acceleration: mean ± SD";
    let axes = ("time (s)", "acceleration (m/s²)");
    chart(
        what,
        SIZE,
        title,
        axes,
        0.0..t_end,
        y0..y1,
        SeriesLabelPosition::UpperRight,
        |chart| {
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
                .legend(|(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 20, y + 5)], BLUE.mix(0.2).filled())
                });
            let series = |v: &[f64]| {
                r.t.iter()
                    .copied()
                    .zip(v.iter().copied())
                    .collect::<Vec<_>>()
            };
            chart
                .draw_series(LineSeries::new(series(&r.mean), &BLUE))
                .map_err(err(what))?
                .label("mean (PCE)")
                .legend(line_key(BLUE.to_rgba()));
            if let Some(mc) = &report.montecarlo {
                chart
                    .draw_series(LineSeries::new(series(&mc.mean), RED.mix(0.8)))
                    .map_err(err(what))?
                    .label(format!("mean (Monte Carlo, {} samples)", mc.samples))
                    .legend(line_key(RED.mix(0.8)));
                for sign in [1.0, -1.0] {
                    let edge: Vec<f64> = mc
                        .mean
                        .iter()
                        .zip(&mc.sd)
                        .map(|(m, s)| m + sign * s)
                        .collect();
                    let drawn = chart
                        .draw_series(LineSeries::new(series(&edge), RED.mix(0.5)))
                        .map_err(err(what))?;
                    if sign > 0.0 {
                        drawn
                            .label("mean ± SD (Monte Carlo)")
                            .legend(line_key(RED.mix(0.5)));
                    }
                }
            }
            Ok(())
        },
    )
}

/// Rail deviation against height, joints marked.
pub fn rail(model: &Model) -> Result<String, PlotError> {
    let what = "the rail profile plot";
    let p = &model.rail;
    let (lo, hi) = p.range();
    let (d0, d1) = range(p.deviation_mm.iter().copied());
    let axes = ("height (m)", "deviation (mm)");
    chart(
        what,
        SIZE,
        "Rail profile",
        axes,
        lo..hi,
        d0..d1,
        SeriesLabelPosition::UpperRight,
        |chart| {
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
                .legend(line_key(BLUE.to_rgba()));
            Ok(())
        },
    )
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
    let axes = ("deviation z (mm)", "force F (N)");
    chart(
        what,
        (720, 560),
        "Guide-shoe force law",
        axes,
        -z_max..z_max,
        f0..f1,
        SeriesLabelPosition::UpperLeft,
        |chart| {
            chart
                .draw_series(LineSeries::new(nonlinear, &BLUE))
                .map_err(err(what))?
                .label("Hertz rubber + spring (Eq. 8)")
                .legend(line_key(BLUE.to_rgba()));
            chart
                .draw_series(LineSeries::new(linear, &RED))
                .map_err(err(what))?
                .label(format!("linear fit, k_lin = {:.0} N/m", law.k_lin))
                .legend(line_key(RED.to_rgba()));
            Ok(())
        },
    )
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
    let t_end = series
        .iter()
        .filter_map(|s| s.1.last().copied())
        .fold(0.0, f64::max)
        .max(1e-9);
    let (y0, y1) = range(series.iter().flat_map(|s| s.2.iter().copied()));
    chart(
        what,
        SIZE,
        title,
        ("time (s)", y_label),
        0.0..t_end,
        y0..y1,
        SeriesLabelPosition::UpperRight,
        |chart| {
            for (i, (name, t, v)) in series.iter().enumerate() {
                let color = Palette99::pick(i).to_rgba();
                chart
                    .draw_series(LineSeries::new(
                        t.iter().copied().zip(v.iter().copied()),
                        color,
                    ))
                    .map_err(err(what))?
                    .label(name.clone())
                    .legend(line_key(color));
            }
            Ok(())
        },
    )
}
