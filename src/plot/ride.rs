//! The ride figures' plots: the histogram of the rated max peak-to-peak
//! (limit, P(exceed), Monte Carlo, the measured ride), the Sobol indices
//! over time, and a measured ride over the predicted band.

use super::frame::{PlotError, SIZE, chart, err, line_key, range};
use crate::report::Report;
use plotters::prelude::*;

/// Histogram of the rated max peak-to-peak (mg) with the limit and
/// P(exceed), and the Monte Carlo histogram beside it when it ran.
pub fn ride_histogram(report: &Report) -> Result<String, PlotError> {
    use crate::config::{MILLI_G, RideWeighting};
    let what = "the ride histogram";
    let ride = &report.ride;
    let h = &ride.distribution.histogram;
    let mg = |v: f64| v / MILLI_G;
    let mc = ride.montecarlo.as_ref().map(|m| &m.distribution.histogram);
    let edges = h.edges.iter().chain(mc.iter().flat_map(|m| m.edges.iter()));
    let measured = report
        .measured
        .as_ref()
        .map(|m| (mg(m.rated(ride.weighting).max_pkpk), m.rank.max_pkpk));
    let (x0, x1) = range(
        edges
            .map(|&e| mg(e))
            .chain(std::iter::once(ride.limit_mg))
            .chain(measured.map(|m| m.0)),
    );
    let bars = density_mg(h);
    let mc_bars = mc.map(density_mg);
    let top = bars
        .iter()
        .chain(mc_bars.iter().flatten())
        .map(|b| b.2)
        .fold(0.0, f64::max)
        .max(1e-12)
        * 1.25;
    let label = match ride.weighting {
        RideWeighting::Wd => "Wd-weighted max peak-to-peak (mg)",
        RideWeighting::None => "unweighted max peak-to-peak (mg)",
    };
    let e = &ride.exceedance;
    let title = format!(
        "Ride: P(max pk-pk > {} mg) = {:.2} % [{:.2}, {:.2}] %",
        crate::text::num(ride.limit_mg),
        100.0 * e.probability,
        100.0 * e.ci95[0],
        100.0 * e.ci95[1]
    );
    let markers = markers(report, measured);
    chart(
        what,
        SIZE,
        &title,
        (label, "probability density (1/mg)"),
        x0..x1,
        0.0..top,
        SeriesLabelPosition::UpperRight,
        |chart| {
            let blue = BLUE.mix(0.45);
            chart
                .draw_series(
                    bars.iter()
                        .map(|&(a, b, d)| Rectangle::new([(a, 0.0), (b, d)], blue.filled())),
                )
                .map_err(err(what))?
                .label(format!(
                    "{} samples of the expansion",
                    ride.distribution.samples
                ))
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], blue.filled()));
            if let (Some(bars), Some(m)) = (&mc_bars, &ride.montecarlo) {
                let outline: Vec<(f64, f64)> = bars
                    .iter()
                    .flat_map(|&(a, b, d)| [(a, d), (b, d)])
                    .collect();
                chart
                    .draw_series(LineSeries::new(outline, RED.stroke_width(2)))
                    .map_err(err(what))?
                    .label(format!("{} Monte Carlo samples", m.distribution.samples))
                    .legend(line_key(RED.to_rgba()));
            }
            for marker in &markers {
                marker.draw(chart, what, top)?;
            }
            Ok(())
        },
    )
}

/// The histogram's vertical lines: the limit, the figure at the mean
/// parameters and, when there is one, the measured ride (its figure in mg
/// and its rank).
fn markers(report: &Report, measured: Option<(f64, f64)>) -> Vec<Marker> {
    let ride = &report.ride;
    let at = crate::stochastic::ride::RideQuality::rated(ride.weighting, &ride.at_mean_parameters)
        / crate::config::MILLI_G;
    let mut markers = vec![
        Marker {
            x: ride.limit_mg,
            color: BLACK,
            width: 2,
            dashed: false,
            label: format!("limit {} mg", crate::text::num(ride.limit_mg)),
        },
        Marker {
            x: at,
            color: RGBColor(0, 140, 60),
            width: 2,
            dashed: true,
            label: format!("at the mean parameters, {at:.2} mg"),
        },
    ];
    if let Some((value, rank)) = measured {
        markers.push(Marker {
            x: value,
            color: RGBColor(200, 0, 160),
            width: 3,
            dashed: false,
            label: format!(
                "measured, {value:.2} mg, {}",
                crate::measured::comparison::percentile_words(rank)
            ),
        });
    }
    markers
}

/// A histogram as (left, right, density) bars in mg.
fn density_mg(h: &crate::stochastic::ride::Histogram) -> Vec<(f64, f64, f64)> {
    let mg = |v: f64| v / crate::config::MILLI_G;
    let total: usize = h.counts.iter().sum();
    h.counts
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let (a, b) = (mg(h.edges[k]), mg(h.edges[k + 1]));
            let width = (b - a).max(f64::MIN_POSITIVE);
            (a, b, c as f64 / total.max(1) as f64 / width)
        })
        .collect()
}

/// A vertical line across a histogram at one value, with its legend entry.
struct Marker {
    x: f64,
    color: RGBColor,
    width: u32,
    dashed: bool,
    label: String,
}

impl Marker {
    fn draw(
        &self,
        chart: &mut super::frame::Chart<'_, '_>,
        what: &'static str,
        top: f64,
    ) -> Result<(), PlotError> {
        let ends = [(self.x, 0.0), (self.x, top)];
        let style = self.color.stroke_width(self.width);
        let drawn = if self.dashed {
            chart.draw_series(DashedLineSeries::new(ends, 6, 4, style))
        } else {
            chart.draw_series(LineSeries::new(ends, style))
        };
        drawn
            .map_err(err(what))?
            .label(self.label.clone())
            .legend(line_key(self.color.to_rgba()));
        Ok(())
    }
}

/// First-order Sobol indices over time, stacked, with the interactions
/// (1 − Σ S_i) on top; process mode scales them by the parameters' share
/// and adds the rail noise.
pub fn sobol(report: &Report) -> Result<String, PlotError> {
    let what = "the Sobol plot";
    let sens = &report.sensitivity;
    let t = &report.response.t;
    let t_end = *t.last().unwrap_or(&1.0);
    let mut layers: Vec<(String, Vec<f64>)> = Vec::new();
    let scale: Vec<f64> = match &sens.excitation_share {
        Some(e) => e.iter().map(|x| 1.0 - x).collect(),
        None => vec![1.0; t.len()],
    };
    for (name, s) in sens.variables.iter().zip(&sens.first_order) {
        layers.push((
            format!("{name} (first order)"),
            s.iter().zip(&scale).map(|(a, b)| a * b).collect(),
        ));
    }
    let any_variance: Vec<bool> = (0..t.len())
        .map(|n| sens.total.iter().any(|v| v[n] > 0.0))
        .collect();
    let interactions: Vec<f64> = (0..t.len())
        .map(|n| {
            let first: f64 = sens.first_order.iter().map(|v| v[n]).sum();
            if any_variance[n] {
                (1.0 - first).max(0.0) * scale[n]
            } else {
                0.0
            }
        })
        .collect();
    layers.push(("interactions".into(), interactions));
    if let Some(e) = &sens.excitation_share {
        layers.push(("rail noise".into(), e.clone()));
    }
    let title = format!(
        "Which variable drives the scatter: {} ({:.0} % of the variance in the window)",
        sens.dominant.name,
        100.0 * sens.dominant.share
    );
    chart(
        what,
        SIZE,
        &title,
        ("time (s)", "share of the variance"),
        0.0..t_end,
        0.0..1.3,
        SeriesLabelPosition::UpperRight,
        |chart| {
            let mut base = vec![0.0; t.len()];
            for (i, (name, layer)) in layers.iter().enumerate() {
                let top: Vec<f64> = base.iter().zip(layer).map(|(b, l)| b + l).collect();
                let color = Palette99::pick(i).mix(0.7);
                let polygon: Vec<(f64, f64)> = t
                    .iter()
                    .zip(&top)
                    .map(|(&x, &y)| (x, y))
                    .chain(t.iter().zip(&base).rev().map(|(&x, &y)| (x, y)))
                    .collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(polygon, color.filled())))
                    .map_err(err(what))?
                    .label(name.clone())
                    .legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 20, y + 5)], color.filled())
                    });
                base = top;
            }
            Ok(())
        },
    )
}

/// The predicted band and mean over the ride window with the measured
/// trace aligned on them (needs the report's `measured`).
pub fn measured_vs_predicted(report: &Report) -> Result<String, PlotError> {
    let what = "the measured ride against the prediction";
    let Some(m) = &report.measured else {
        return Err(PlotError {
            what,
            message: "the run holds no measured ride".into(),
        });
    };
    let r = &report.response;
    let dt = report.scenario.solver.dt;
    let [w0, w1] = report.ride.window;
    let steps: Vec<usize> = (0..r.t.len())
        .filter(|&n| r.t[n] >= w0 - 1e-9 * dt && r.t[n] <= w1 + 1e-9 * dt)
        .collect();
    let mg = |v: f64| v / crate::config::MILLI_G;
    let measured: Vec<(f64, f64)> = steps
        .iter()
        .filter_map(|&n| m.aligned[n].map(|v| (r.t[n], mg(v))))
        .collect();
    let (y0, y1) = range(
        steps
            .iter()
            .flat_map(|&n| [mg(r.p5[n]), mg(r.p95[n])])
            .chain(measured.iter().map(|p| p.1)),
    );
    let head = (y1 - y0) * 0.3;
    let title = format!(
        "Measured {} axis against the prediction: {:.1} % inside P5–P95, lag {:.3} s (r = {:.3})",
        m.axis.name(),
        100.0 * m.band_fraction,
        m.lag_s,
        m.correlation
    );
    chart(
        what,
        SIZE,
        &title,
        ("run time (s)", "car-floor lateral acceleration (mg)"),
        w0..w1,
        y0..y1 + head,
        SeriesLabelPosition::UpperRight,
        |chart| {
            let band = RGBColor(90, 140, 230).mix(0.35);
            let upper = steps.iter().map(|&n| (r.t[n], mg(r.p95[n])));
            let lower = steps.iter().rev().map(|&n| (r.t[n], mg(r.p5[n])));
            chart
                .draw_series([Polygon::new(
                    upper.chain(lower).collect::<Vec<_>>(),
                    band.filled(),
                )])
                .map_err(err(what))?
                .label(format!(
                    "predicted P5–P95 ({} samples)",
                    report.ride.band_samples
                ))
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], band.filled()));
            chart
                .draw_series(LineSeries::new(
                    steps.iter().map(|&n| (r.t[n], mg(r.mean[n]))),
                    RGBColor(20, 40, 140).stroke_width(2),
                ))
                .map_err(err(what))?
                .label("predicted mean")
                .legend(line_key(RGBColor(20, 40, 140).to_rgba()));
            chart
                .draw_series(LineSeries::new(
                    measured,
                    RGBColor(210, 40, 40).stroke_width(1),
                ))
                .map_err(err(what))?
                .label(format!("measured, aligned at lag {:.3} s", m.lag_s))
                .legend(line_key(RGBColor(210, 40, 40).to_rgba()));
            Ok(())
        },
    )
}
