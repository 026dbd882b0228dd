//! The plot of a rated axis of a measured ride: weighted and unweighted,
//! each with its max peak-to-peak pair marked (the measured trace over the
//! predicted band is `plot::measured_vs_predicted`).

use super::frame::{SIZE, chart, err, line_key, range};
use crate::config::MILLI_G;
use plotters::prelude::*;

/// One signal of a rated axis over its window, for [`rating_axis`].
pub struct RatedSignal<'a> {
    pub label: &'a str,
    /// Time (s) and value (m/s²) over the window.
    pub t: &'a [f64],
    pub x: &'a [f64],
    /// Indices (into `t`) of the max peak-to-peak pair.
    pub pair: Option<(usize, usize)>,
}

/// An axis of a measured ride, weighted and unweighted, each with its max
/// peak-to-peak pair marked.
pub fn rating_axis(
    title: &str,
    signals: &[RatedSignal],
) -> Result<String, super::frame::PlotError> {
    let what = "a rated axis";
    let t = signals.first().map_or(&[][..], |s| s.t);
    let (t0, t1) = (
        t.first().copied().unwrap_or(0.0),
        t.last().copied().unwrap_or(1.0),
    );
    let (y0, y1) = range(signals.iter().flat_map(|s| s.x.iter().map(|v| v / MILLI_G)));
    let head = (y1 - y0) * 0.25;
    chart(
        what,
        SIZE,
        title,
        ("time on the meter's clock (s)", "acceleration (mg)"),
        t0..t1,
        y0..y1 + head,
        SeriesLabelPosition::UpperRight,
        |chart| {
            let colours = [RGBColor(200, 60, 20), RGBColor(40, 90, 200)];
            for (s, colour) in signals.iter().zip(colours) {
                let points = s.t.iter().zip(s.x).map(|(&t, &v)| (t, v / MILLI_G));
                chart
                    .draw_series(LineSeries::new(points, colour.stroke_width(1)))
                    .map_err(err(what))?
                    .label(s.label.to_string())
                    .legend(line_key(colour.to_rgba()));
                if let Some((a, b)) = s.pair {
                    let pkpk = (s.x[a].abs() + s.x[b].abs()) / MILLI_G;
                    chart
                        .draw_series([a, b].map(|i| {
                            Circle::new((s.t[i], s.x[i] / MILLI_G), 6, colour.stroke_width(2))
                        }))
                        .map_err(err(what))?
                        .label(format!("max pk-pk pair of the above, {pkpk:.2} mg"))
                        .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.stroke_width(2)));
                }
            }
            Ok(())
        },
    )
}
