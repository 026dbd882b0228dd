//! SVG plots of a run: the acceleration band (mean ± SD, P5–P95, Monte
//! Carlo when present, the moments the shoes pass joints), its spectrum,
//! the ride histogram, the Sobol indices, the rail profile with its joints,
//! the shoe force laws, and the campaign comparisons. Every chart is drawn
//! in the one frame of `frame.rs`; the ride figures' plots are in `ride.rs`,
//! a measured ride's rated axis in `measured.rs`, a campaign's sweeps in
//! `sweep.rs`.

use crate::model::Model;
use crate::model::rail::joint_heights;
use crate::report::Report;
use plotters::prelude::*;

pub mod calibration;
mod frame;
pub mod measured;
mod ride;
pub mod sweep;

use frame::{Chart, SIZE, chart, err, line_key, range};
pub use frame::{PlotError, distinct};
pub use ride::{measured_vs_predicted, ride_histogram, sobol};

/// Times (s) at which a shoe passes a joint of a generated rail: the upper
/// shoe's and the lower shoe's.
pub(crate) fn joint_passages(model: &Model) -> [Vec<f64>; 2] {
    let e = &model.excitation;
    if model.rail.pulse_mm.is_none() {
        return [Vec::new(), Vec::new()];
    }
    let rail = &model.scenario.rail;
    let passages = |y: &[f64]| -> Vec<f64> {
        let (lo, hi) = (y[0], *y.last().unwrap_or(&y[0]));
        joint_heights(rail, lo, hi)
            .into_iter()
            .filter_map(|j| {
                let k = y.iter().position(|&h| h >= j)?;
                Some(e.t[k])
            })
            .collect()
    };
    [passages(&e.y_upper), passages(&e.y_lower)]
}

/// The car's height as a second scale along the top of a time plot: at
/// round heights, the time the centroid passes them (any speed profile).
fn height_scale(model: &Model) -> Vec<(f64, f64)> {
    let t = &model.excitation.t;
    let height: Vec<f64> = t.iter().map(|&x| model.motion.at(x).position).collect();
    let (lo, hi) = (height[0], *height.last().unwrap_or(&height[0]));
    let span = (hi - lo).max(1e-9);
    // about six labels: steps of 1, 2 or 5 × 10^k m
    let raw = span / 6.0;
    let k = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * k)
        .find(|&st| st >= raw)
        .unwrap_or(10.0 * k);
    let mut out = Vec::new();
    let mut h = (lo / step).ceil() * step;
    while h <= hi {
        if let Some(i) = height.iter().position(|&y| y >= h) {
            out.push((t[i], h));
        }
        h += step;
    }
    out
}

/// What a run's plots say it is: speed, shoe law, rail.
fn run_label(model: &Model) -> String {
    let s = &model.scenario;
    format!(
        "{} m/s, {} shoe, {}",
        crate::text::num(s.motion.speed),
        crate::config::value_name(&s.shoe.model),
        if model.rail.pulse_mm.is_some() {
            format!("generated rail ×{}", crate::text::num(s.rail.scale))
        } else {
            "surveyed rail".to_string()
        }
    )
}

/// Mean ± SD of the observation acceleration against time, the P5–P95
/// band, the Monte Carlo check when present, and the moments the shoes
/// pass a joint.
pub fn band(model: &Model, report: &Report) -> Result<String, PlotError> {
    let what = "the mean ± SD plot";
    let r = &report.response;
    let upper: Vec<f64> = r.mean.iter().zip(&r.sd).map(|(m, s)| m + s).collect();
    let lower: Vec<f64> = r.mean.iter().zip(&r.sd).map(|(m, s)| m - s).collect();
    let (y0, y1) = range(
        upper
            .iter()
            .chain(&lower)
            .chain(&r.p5)
            .chain(&r.p95)
            .copied(),
    );
    // headroom above the data for the legend
    let y1 = y1 + 0.4 * (y1 - y0);
    let t_end = *r.t.last().unwrap_or(&1.0);
    let title = format!("Car-floor acceleration ({})", run_label(model));
    let [upper_joints, lower_joints] = joint_passages(model);
    let axes = ("time (s)", "acceleration (m/s²)");
    let series = |v: &[f64]| {
        r.t.iter()
            .copied()
            .zip(v.iter().copied())
            .collect::<Vec<_>>()
    };
    chart(
        what,
        SIZE,
        &title,
        axes,
        0.0..t_end,
        y0..y1,
        SeriesLabelPosition::UpperRight,
        |chart| {
            joint_lines(chart, what, &upper_joints, &lower_joints, (y0, y1))?;
            height_labels(chart, what, model, y0 + 0.015 * (y1 - y0), t_end)?;
            sd_band(chart, what, &r.t, &upper, &lower)?;
            let green = RGBColor(0, 140, 60);
            for (i, edge) in [&r.p5, &r.p95].into_iter().enumerate() {
                let drawn = chart
                    .draw_series(DashedLineSeries::new(
                        series(edge),
                        6,
                        4,
                        green.stroke_width(1),
                    ))
                    .map_err(err(what))?;
                if i == 0 {
                    drawn
                        .label(format!("P5 and P95 ({} samples)", report.ride.band_samples))
                        .legend(line_key(green.to_rgba()));
                }
            }
            chart
                .draw_series(LineSeries::new(series(&r.mean), BLUE.stroke_width(2)))
                .map_err(err(what))?
                .label("mean (PCE)")
                .legend(line_key(BLUE.to_rgba()));
            if let Some(mc) = &report.montecarlo {
                montecarlo_lines(chart, what, mc, &r.t)?;
            }
            Ok(())
        },
    )
}

/// The car's height along the bottom of a time plot: where it is when.
fn height_labels(
    chart: &mut Chart<'_, '_>,
    what: &'static str,
    model: &Model,
    label_y: f64,
    t_end: f64,
) -> Result<(), PlotError> {
    use plotters::style::text_anchor::{HPos, Pos, VPos};
    let style = ("sans-serif", 13)
        .into_font()
        .color(&BLACK.mix(0.7))
        .pos(Pos::new(HPos::Center, VPos::Bottom));
    let marks: Vec<(f64, f64)> = height_scale(model)
        .into_iter()
        .filter(|(t, _)| *t > 0.04 * t_end && *t < 0.96 * t_end)
        .collect();
    chart
        .draw_series(marks.iter().enumerate().map(|(i, &(t, h))| {
            let label = if i == 0 {
                format!("car at {} m", crate::text::num(h))
            } else {
                format!("{} m", crate::text::num(h))
            };
            Text::new(label, (t, label_y), style.clone())
        }))
        .map_err(err(what))?;
    Ok(())
}

/// The shaded mean ± SD band of the expansion.
fn sd_band(
    chart: &mut Chart<'_, '_>,
    what: &'static str,
    t: &[f64],
    upper: &[f64],
    lower: &[f64],
) -> Result<(), PlotError> {
    let band: Vec<(f64, f64)> = t
        .iter()
        .zip(upper)
        .map(|(&t, &u)| (t, u))
        .chain(t.iter().zip(lower).rev().map(|(&t, &l)| (t, l)))
        .collect();
    chart
        .draw_series(std::iter::once(Polygon::new(band, BLUE.mix(0.2).filled())))
        .map_err(err(what))?
        .label("mean ± SD (PCE)")
        .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], BLUE.mix(0.2).filled()));
    Ok(())
}

/// Monte Carlo's mean (dashed, so the expansion's mean under it stays
/// visible) and its mean ± SD.
fn montecarlo_lines(
    chart: &mut Chart<'_, '_>,
    what: &'static str,
    mc: &crate::report::MonteCarloSection,
    t: &[f64],
) -> Result<(), PlotError> {
    let series = |v: &[f64]| t.iter().copied().zip(v.iter().copied()).collect::<Vec<_>>();
    chart
        .draw_series(DashedLineSeries::new(
            series(&mc.mean),
            5,
            5,
            RED.mix(0.9).stroke_width(1),
        ))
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
    Ok(())
}

/// Vertical lines where the upper (solid) and lower (dashed) shoe passes
/// a joint, with legend entries.
fn joint_lines(
    chart: &mut Chart<'_, '_>,
    what: &'static str,
    upper: &[f64],
    lower: &[f64],
    (y0, y1): (f64, f64),
) -> Result<(), PlotError> {
    let color = RGBColor(150, 60, 0).mix(0.55);
    for (i, &t) in upper.iter().enumerate() {
        let drawn = chart
            .draw_series(LineSeries::new([(t, y0), (t, y1)], color.stroke_width(1)))
            .map_err(err(what))?;
        if i == 0 {
            drawn.label("upper shoe at a joint").legend(line_key(color));
        }
    }
    for (i, &t) in lower.iter().enumerate() {
        let drawn = chart
            .draw_series(DashedLineSeries::new(
                [(t, y0), (t, y1)],
                4,
                4,
                color.stroke_width(1),
            ))
            .map_err(err(what))?;
        if i == 0 {
            drawn
                .label("lower shoe at a joint (dashed)")
                .legend(line_key(color));
        }
    }
    Ok(())
}

/// Amplitude spectrum of the mean acceleration (a DFT up to 20 Hz on the
/// run's frequency grid 1/T), the car's natural frequencies marked.
pub fn spectrum(model: &Model, report: &Report) -> Result<String, PlotError> {
    let what = "the spectrum plot";
    let r = &report.response;
    let dt = model.scenario.solver.dt;
    let top_hz = 20.0f64.min(0.5 / dt);
    let points = crate::signal::amplitude_spectrum(&r.mean, dt, top_hz);
    let peak = points.iter().map(|p| p.1).fold(0.0, f64::max).max(1e-12);
    chart(
        what,
        SIZE,
        &format!(
            "Amplitude spectrum of the mean acceleration ({})",
            run_label(model)
        ),
        ("frequency (Hz)", "amplitude (m/s²)"),
        0.0..top_hz,
        0.0..peak * 1.35,
        SeriesLabelPosition::UpperRight,
        |chart| {
            chart
                .draw_series(LineSeries::new(points.clone(), BLUE.stroke_width(2)))
                .map_err(err(what))?
                .label("mean acceleration")
                .legend(line_key(BLUE.to_rgba()));
            for (i, f) in report.natural_frequencies_hz.iter().enumerate() {
                let color = [RED, RGBColor(0, 140, 60)][i];
                chart
                    .draw_series(DashedLineSeries::new(
                        [(*f, 0.0), (*f, peak * 1.35)],
                        6,
                        4,
                        color.stroke_width(2),
                    ))
                    .map_err(err(what))?
                    .label(format!("natural frequency {} {:.3} Hz", i + 1, f))
                    .legend(line_key(color.to_rgba()));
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
    let d1 = d1 + 0.3 * (d1 - d0);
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
                let color = RGBColor(150, 60, 0).mix(0.6);
                for (i, y) in joint_heights(&model.scenario.rail, lo, hi)
                    .into_iter()
                    .enumerate()
                {
                    let drawn = chart
                        .draw_series(DashedLineSeries::new(
                            [(y, d0), (y, d1)],
                            6,
                            4,
                            color.stroke_width(2),
                        ))
                        .map_err(err(what))?;
                    if i == 0 {
                        drawn.label("joints").legend(line_key(color));
                    }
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
    let mut plots = vec![
        ("acceleration-band.svg", band(model, report)?),
        ("acceleration-spectrum.svg", spectrum(model, report)?),
        ("ride-histogram.svg", ride_histogram(report)?),
        ("sobol-indices.svg", sobol(report)?),
        ("rail-profile.svg", rail(model)?),
        ("shoe-force.svg", shoe(model)?),
    ];
    if report.measured.is_some() {
        plots.push(("measured-vs-predicted.svg", measured_vs_predicted(report)?));
    }
    Ok(plots)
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
    // the legend right of the data (the time axis ends at the run's end;
    // the space after it holds one legend row per run)
    let longest = series
        .iter()
        .map(|s| s.0.chars().count())
        .max()
        .unwrap_or(0) as f64;
    let x1 = t_end * (1.0 + (0.012 * longest + 0.08).min(1.2));
    let height = (520 + 18 * series.len().saturating_sub(20)) as u32;
    chart(
        what,
        (1200, height),
        title,
        ("time (s)", y_label),
        0.0..x1,
        y0..y1,
        SeriesLabelPosition::UpperRight,
        |chart| {
            for (i, (name, t, v)) in series.iter().enumerate() {
                let (color, dashed) = distinct(i);
                let points = t.iter().copied().zip(v.iter().copied());
                let drawn = if dashed {
                    chart.draw_series(DashedLineSeries::new(points, 6, 3, color.stroke_width(1)))
                } else {
                    chart.draw_series(LineSeries::new(points, color.stroke_width(1)))
                }
                .map_err(err(what))?;
                drawn.label(name.clone()).legend(line_key(color));
            }
            Ok(())
        },
    )
}
