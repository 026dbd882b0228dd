//! The plots of a calibration: each parameter's posterior over its prior
//! (the 90 % interval marked), the pairs of parameters, and the measured
//! trace over the posterior predictive band.

use super::frame::{PlotError, SIZE, chart, err, line_key, range};
use crate::calibrate::Outcome;
use crate::config::MILLI_G;
use crate::report::Report;
use plotters::prelude::*;

const BLUE_BARS: RGBColor = RGBColor(70, 110, 200);
const PRIOR: RGBColor = RGBColor(230, 120, 20);
const INTERVAL: RGBColor = RGBColor(20, 20, 20);

/// The unit a parameter is plotted in and its factor from the physical
/// one: moduli in MPa, spring rates of 10⁵ N/m and more in kN/m (tick
/// labels of seven digits crowd the axis titles).
fn display_unit(unit: &str, typical: f64) -> (f64, String) {
    match unit {
        "Pa" => (1e-6, "MPa".into()),
        "N/m" if typical.abs() >= 1e5 => (1e-3, "kN/m".into()),
        _ => (1.0, unit.into()),
    }
}

/// Tick labels with as many decimals as the axis's range needs (about
/// five ticks), so small densities do not all print as 0.0.
fn ticks(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let step = ((hi - lo) / 5.0).abs();
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).clamp(0.0, 12.0) as usize
    } else {
        1
    };
    move |v| format!("{v:.decimals$}")
}

fn histogram(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<(f64, f64, f64)> {
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0usize; bins];
    for &v in values {
        let k = (((v - lo) / width).floor().max(0.0) as usize).min(bins - 1);
        counts[k] += 1;
    }
    let n = values.len().max(1) as f64;
    counts
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            (
                lo + k as f64 * width,
                lo + (k + 1) as f64 * width,
                c as f64 / n / width,
            )
        })
        .collect()
}

/// The prior's normalised density in physical units.
fn prior_density(prior: &crate::stochastic::basis::RandomVariable, x: f64) -> f64 {
    use crate::stochastic::basis::Family;
    let density = crate::calibrate::posterior::log_prior(prior, x).exp();
    match prior.family {
        Family::Hermite => density / (prior.scale * (2.0 * std::f64::consts::PI).sqrt()),
        Family::Legendre => density / (2.0 * prior.scale),
        Family::Laguerre => density / prior.scale,
    }
}

/// Panel j of the marginals: parameter j's posterior over its prior.
fn marginal(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    outcome: &Outcome,
    j: usize,
) -> Result<(), PlotError> {
    let what = "the posterior marginals";
    let p = &outcome.calibration.parameters[j];
    let (factor, unit) = display_unit(&p.unit, p.prior.mean);
    let values: Vec<f64> = outcome.draws.iter().map(|x| x[j] * factor).collect();
    let q = &p.posterior;
    let (lo, hi) = range(values.iter().copied());
    let bars = histogram(&values, lo, hi, 40);
    // headroom above the bars for the legend's three lines
    let top = bars.iter().map(|b| b.2).fold(0.0, f64::max) * 1.7;
    let prior = &outcome.priors[j];
    let g = |v: f64| crate::text::significant(v * factor, 5);
    let title = format!(
        "{}: prior {} ± {} {u} → posterior {} [{}, {}] {u} (90 %)",
        p.name,
        g(p.prior.mean),
        g(p.prior.sd),
        g(q.mean),
        g(q.q05),
        g(q.q95),
        u = unit
    );
    let mut ch = ChartBuilder::on(area)
        .caption(title, ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(70)
        .build_cartesian_2d(lo..hi, 0.0..top)
        .map_err(err(what))?;
    ch.configure_mesh()
        .x_desc(format!("{} ({unit})", p.name))
        .y_desc(format!("density (1/{unit})"))
        .x_label_formatter(&ticks(lo, hi))
        .y_label_formatter(&ticks(0.0, top))
        .draw()
        .map_err(err(what))?;
    ch.draw_series(
        bars.iter()
            .map(|&(a, b, d)| Rectangle::new([(a, 0.0), (b, d)], BLUE_BARS.mix(0.5).filled())),
    )
    .map_err(err(what))?
    .label(format!("posterior, {} draws", values.len()))
    .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], BLUE_BARS.mix(0.5).filled()));
    let curve: Vec<(f64, f64)> = (0..=200)
        .map(|k| lo + (hi - lo) * k as f64 / 200.0)
        .map(|x| (x, prior_density(prior, x / factor) / factor))
        .collect();
    ch.draw_series(LineSeries::new(curve, PRIOR.stroke_width(3)))
        .map_err(err(what))?
        .label("prior density (flat at this scale when the ride pins the parameter)")
        .legend(line_key(PRIOR.to_rgba()));
    for (k, x) in [q.q05 * factor, q.q95 * factor].into_iter().enumerate() {
        let s = ch
            .draw_series(DashedLineSeries::new(
                [(x, 0.0), (x, top)],
                6,
                4,
                INTERVAL.stroke_width(2),
            ))
            .map_err(err(what))?;
        if k == 0 {
            s.label("90 % interval")
                .legend(line_key(INTERVAL.to_rgba()));
        }
    }
    ch.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(err(what))?;
    Ok(())
}

/// Each parameter's posterior histogram with its prior density (orange)
/// and 90 % interval (dashed), one panel each.
pub fn marginals(outcome: &Outcome) -> Result<String, PlotError> {
    let what = "the posterior marginals";
    let c = &outcome.calibration;
    let n = c.parameters.len();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (1000, 300 * n as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(err(what))?;
        for (j, area) in root.split_evenly((n, 1)).iter().enumerate() {
            marginal(area, outcome, j)?;
        }
        root.present().map_err(err(what))?;
    }
    Ok(svg)
}

/// Every pair of parameters' posterior draws, one scatter each.
pub fn pairs(outcome: &Outcome) -> Result<String, PlotError> {
    let what = "the posterior pairs";
    let c = &outcome.calibration;
    let n = c.parameters.len();
    let pairs: Vec<(usize, usize)> = (0..n)
        .flat_map(|a| (a + 1..n).map(move |b| (a, b)))
        .collect();
    let cols = pairs.len().clamp(1, 3);
    let rows = pairs.len().div_ceil(cols);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (360 * cols as u32, 340 * rows as u32))
            .into_drawing_area();
        root.fill(&WHITE).map_err(err(what))?;
        for (area, &(a, b)) in root.split_evenly((rows, cols)).iter().zip(&pairs) {
            let (pa, pb) = (&c.parameters[a], &c.parameters[b]);
            let (fa, ua) = display_unit(&pa.unit, pa.prior.mean);
            let (fb, ub) = display_unit(&pb.unit, pb.prior.mean);
            let xs = range(outcome.draws.iter().map(|x| x[a] * fa));
            let ys = range(outcome.draws.iter().map(|x| x[b] * fb));
            let mut ch = ChartBuilder::on(area)
                .caption(
                    format!("{} against {}", pb.name, pa.name),
                    ("sans-serif", 16),
                )
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(65)
                .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
                .map_err(err(what))?;
            ch.configure_mesh()
                .x_desc(format!("{} ({ua})", pa.name))
                .y_desc(format!("{} ({ub})", pb.name))
                .x_labels(4)
                .x_label_formatter(&ticks(xs.0, xs.1))
                .y_label_formatter(&ticks(ys.0, ys.1))
                .draw()
                .map_err(err(what))?;
            ch.draw_series(
                outcome
                    .draws
                    .iter()
                    .map(|x| Circle::new((x[a] * fa, x[b] * fb), 2, BLUE_BARS.mix(0.4).filled())),
            )
            .map_err(err(what))?;
        }
        root.present().map_err(err(what))?;
    }
    Ok(svg)
}

/// The measured trace over the posterior predictive band.
pub fn predictive(outcome: &Outcome) -> Result<String, PlotError> {
    let what = "the posterior predictive band";
    let [t, p5, mean, p95] = &outcome.band;
    let mg = |v: f64| v / MILLI_G;
    let measured: Vec<(f64, f64)> = t
        .iter()
        .zip(&outcome.measured)
        .filter_map(|(&t, m)| m.map(|v| (t, mg(v))))
        .collect();
    let (y0, y1) = range(
        p5.iter()
            .chain(p95.iter())
            .map(|&v| mg(v))
            .chain(measured.iter().map(|p| p.1)),
    );
    let (t0, t1) = (t[0], t[t.len() - 1]);
    chart(
        what,
        SIZE,
        "Measured ride over the posterior predictive P5–P95 band",
        ("run time (s)", "car-floor lateral acceleration (mg)"),
        t0..t1,
        y0..y1 + 0.3 * (y1 - y0),
        SeriesLabelPosition::UpperRight,
        |ch| {
            let band = RGBColor(90, 140, 230).mix(0.35);
            let upper = t.iter().zip(p95).map(|(&t, &v)| (t, mg(v)));
            let lower = t.iter().zip(p5).rev().map(|(&t, &v)| (t, mg(v)));
            ch.draw_series([Polygon::new(
                upper.chain(lower).collect::<Vec<_>>(),
                band.filled(),
            )])
            .map_err(err(what))?
            .label("posterior predictive P5–P95")
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 20, y + 5)], band.filled()));
            ch.draw_series(LineSeries::new(
                t.iter().zip(mean).map(|(&t, &v)| (t, mg(v))),
                RGBColor(20, 40, 140).stroke_width(2),
            ))
            .map_err(err(what))?
            .label("posterior predictive mean")
            .legend(line_key(RGBColor(20, 40, 140).to_rgba()));
            ch.draw_series(LineSeries::new(
                measured,
                RGBColor(210, 40, 40).stroke_width(1),
            ))
            .map_err(err(what))?
            .label("measured, at the posterior lag")
            .legend(line_key(RGBColor(210, 40, 40).to_rgba()));
            Ok(())
        },
    )
}

/// Every plot of a calibration, as (file name, SVG text).
pub fn all(_report: &Report, outcome: &Outcome) -> Result<Vec<(&'static str, String)>, PlotError> {
    let mut out = vec![
        ("calibration-marginals.svg", marginals(outcome)?),
        ("calibration-predictive.svg", predictive(outcome)?),
    ];
    if outcome.calibration.parameters.len() >= 2 {
        out.push(("calibration-pairs.svg", pairs(outcome)?));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A modulus plots in MPa and a shoe's spring in kN/m, a car's
    /// stiffness in its own N/m; ticks keep the digits their axis needs.
    #[test]
    fn parameters_plot_in_readable_units_and_ticks() {
        assert_eq!(display_unit("Pa", 25e6), (1e-6, "MPa".to_string()));
        assert_eq!(display_unit("N/m", 1.2e6), (1e-3, "kN/m".to_string()));
        assert_eq!(display_unit("N/m", 7500.0), (1.0, "N/m".to_string()));
        assert_eq!(display_unit("kg", 1000.0), (1.0, "kg".to_string()));
        // a density axis up to 0.02: steps of 0.004 need three decimals
        assert_eq!(ticks(0.0, 0.02)(&0.004), "0.004");
        assert_eq!(ticks(1018.0, 1023.0)(&1020.0), "1020");
        assert_eq!(ticks(1.6082, 1.6118)(&1.6095), "1.6095");
    }
}
