//! Figures of a campaign against its swept values: one line per
//! combination of the other overrides, the figure's interval as whiskers.

use super::frame::{PlotError, SIZE, chart, distinct, err, line_key, range};
use plotters::prelude::*;

/// One line of a figure against a swept value: runs that differ only in
/// `path`.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSeries {
    /// The other overrides the runs share ("" when none).
    pub label: String,
    /// (value of the path, the figure, its interval), by value.
    pub points: Vec<(f64, f64, [f64; 2])>,
}

/// P(exceed limit) against a swept value, with 95 % intervals as whiskers.
pub(crate) fn exceedance_against(
    path: &str,
    limit_mg: Option<f64>,
    series: &[SweepSeries],
) -> Result<String, PlotError> {
    let title = match limit_mg {
        Some(l) => format!("P(max pk-pk > {} mg) against {path}", crate::text::num(l)),
        None => format!("P(max pk-pk > limit) against {path}"),
    };
    // the legend sits above the data: one row per series
    let top = 1.05 + 0.08 * series.len() as f64;
    against(
        "an exceedance plot",
        &title,
        (path, "probability of exceeding the limit"),
        -0.02..top,
        ("P(exceed)", None),
        series,
    )
}

/// The rated max pk-pk (P50, with its P5–P95 band as whiskers) against a
/// swept value, the limit as a dashed line.
pub(crate) fn pkpk_against(
    path: &str,
    limit_mg: Option<f64>,
    series: &[SweepSeries],
) -> Result<String, PlotError> {
    let high = series
        .iter()
        .flat_map(|s| s.points.iter().map(|p| p.2[1]))
        .chain(limit_mg)
        .fold(0.0f64, f64::max)
        .max(1e-9);
    // room above the data for the legend: one row per series and the limit
    let top = high * (1.08 + 0.08 * (series.len() + 1) as f64);
    against(
        "a max pk-pk plot",
        &format!("Rated max pk-pk (P50, P5–P95) against {path}"),
        (path, "max pk-pk (mg)"),
        0.0..top,
        ("max pk-pk", limit_mg),
        series,
    )
}

/// Lines with markers and whiskers against a swept value; `key` names a
/// series without a label of its own and may add a dashed limit line.
fn against(
    what: &'static str,
    title: &str,
    axes: (&str, &str),
    y: std::ops::Range<f64>,
    key: (&str, Option<f64>),
    series: &[SweepSeries],
) -> Result<String, PlotError> {
    let (x0, x1) = range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    chart(
        what,
        SIZE,
        title,
        axes,
        x0..x1,
        y,
        SeriesLabelPosition::UpperLeft,
        |chart| {
            if let Some(limit) = key.1 {
                let grey = RGBColor(90, 90, 90).to_rgba();
                chart
                    .draw_series(DashedLineSeries::new(
                        [(x0, limit), (x1, limit)],
                        6,
                        4,
                        grey.stroke_width(2),
                    ))
                    .map_err(err(what))?
                    .label(format!("limit {} mg (dashed)", crate::text::num(limit)))
                    .legend(line_key(grey));
            }
            for (i, s) in series.iter().enumerate() {
                let color = distinct(i).0;
                let line: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0, p.1)).collect();
                chart
                    .draw_series(LineSeries::new(line.clone(), color.stroke_width(2)))
                    .map_err(err(what))?
                    .label(if s.label.is_empty() {
                        key.0.to_string()
                    } else {
                        s.label.clone()
                    })
                    .legend(line_key(color));
                chart
                    .draw_series(line.iter().map(|&p| Circle::new(p, 4, color.filled())))
                    .map_err(err(what))?;
                chart
                    .draw_series(s.points.iter().map(|&(x, _, ci)| {
                        PathElement::new([(x, ci[0]), (x, ci[1])], color.stroke_width(1))
                    }))
                    .map_err(err(what))?;
            }
            Ok(())
        },
    )
}
