//! `elevib rate`: the ride figures of a measured ride or of a run file.

use anyhow::{Context, Result};
use clap::Args;
use elevib::config::MILLI_G;
use elevib::measured::rating::{Rating, max_pkpk_pair, rate, window_indices};
use elevib::measured::{MeasuredRide, MeterAxis};
use elevib::record::measured::{Rateable, read_rateable};
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib rate ride.mcap                       # every axis, the cruise found from z
  elevib rate ride.mcap --window 3,9.25       # over [3, 9.25] s of the meter's clock
  elevib rate run.mcap                        # a run's response at the mean parameters
  elevib rate ride.mcap --json | jq .axes.y
  elevib rate ride.mcap --plot rate-plots

The window is --window, else (with a z axis) the constant-speed region found
from z (docs/measured.md states the rule), else the whole record; a run file
is rated over its own ride.window. Horizontal axes are Wd-weighted at the
record's own rate and unweighted; z is unweighted.")]
pub struct RateArgs {
    /// A measured ride (`elevib import-ride`) or a run file.
    pub input: PathBuf,
    /// The window `t0,t1` in s (the meter's clock; a run's time for a run file).
    #[arg(long, value_name = "T0,T1", value_parser = window)]
    pub window: Option<[f64; 2]>,
    /// Print the figures as JSON (m/s²).
    #[arg(long)]
    pub json: bool,
    /// Write one SVG per axis (weighted and unweighted, the max pk-pk pair marked) into DIR.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Overwrite existing plots.
    #[arg(long)]
    pub force: bool,
}

/// `t0,t1` or `[t0, t1]`, finite, t0 < t1.
fn window(text: &str) -> Result<[f64; 2], String> {
    let inner = text.trim().trim_start_matches('[').trim_end_matches(']');
    let parts: Vec<&str> = inner.split(',').map(str::trim).collect();
    let bad = || {
        format!(
            "expected T0,T1 in s with T0 < T1, e.g. 3,9.25, got '{}'",
            elevib::text::clip(text)
        )
    };
    let [a, b] = parts[..] else {
        return Err(bad());
    };
    let (a, b): (f64, f64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
    if !(a.is_finite() && b.is_finite() && a < b) {
        return Err(bad());
    }
    Ok([a, b])
}

pub fn run(args: RateArgs) -> Result<()> {
    let name = args.input.display().to_string();
    let bytes = std::fs::read(&args.input).with_context(|| format!("cannot read {name}"))?;
    let (ride, what, step, window) = match read_rateable(&bytes, &name)? {
        Rateable::Measured { ride, source } => {
            let what = match source {
                Some(s) => format!("measured ride from {} ({})", s.file_name, name),
                None => format!("measured ride {name}"),
            };
            let step = ride.step();
            (ride, what, step, args.window)
        }
        Rateable::Run { ride, scenario } => {
            // the run's own step and window, so the figures are its ride block's
            let dt = scenario.solver.dt;
            let step = if (ride.step() / dt - 1.0).abs() < 1e-6 {
                dt
            } else {
                ride.step()
            };
            let window = args.window.or(Some(scenario.ride_window()));
            let what = format!(
                "run file {name} (its response at the mean parameters as axis {})",
                scenario.measured.axis.name()
            );
            (ride, what, step, window)
        }
    };
    let rating = rate(&ride, window, step, args.window.is_some())
        .with_context(|| format!("cannot rate {name}"))?;
    if let Some(dir) = &args.plot {
        write_plots(dir, &ride, &rating, step, args.force)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json(&rating))?);
    } else {
        print!("{}", words(&what, &rating, args.window.is_some()));
    }
    for w in &rating.warnings {
        eprintln!("warning: {w}");
    }
    if let Some(dir) = &args.plot {
        println!("plots in {}", dir.display());
    }
    Ok(())
}

/// `{"window", "rate_hz", "axes": {axis: figures}}` (docs/measured.md).
fn json(r: &Rating) -> serde_json::Value {
    let axes: serde_json::Map<String, serde_json::Value> = r
        .axes
        .iter()
        .map(|a| {
            let mut v = serde_json::to_value(a.figures).expect("figures serialize");
            v["weighted"] = a.weighted.into();
            v["values"] = a.values.into();
            (a.axis.name().to_string(), v)
        })
        .collect();
    serde_json::json!({
        "window": r.window,
        "window_rule": r.window_rule,
        "rate_hz": r.rate_hz,
        "axes": axes,
        "warnings": r.warnings,
    })
}

fn words(what: &str, r: &Rating, given: bool) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let rule = if given {
        "as given".to_string()
    } else {
        r.window_rule.describe()
    };
    let _ = writeln!(out, "rate: {what}");
    let _ = writeln!(
        out,
        "  {} samples/s; window [{:.3}, {:.3}] s ({rule})",
        elevib::text::num((r.rate_hz * 1000.0).round() / 1000.0),
        r.window[0],
        r.window[1]
    );
    let both = |v: f64| format!("{v:.4} m/s² ({:.2} mg)", v / MILLI_G);
    for a in &r.axes {
        let f = &a.figures;
        if a.weighted {
            let _ = writeln!(
                out,
                "  {}: Wd max pk-pk {}, A95 {}\n     unweighted max pk-pk {}, A95 {}",
                a.axis.name(),
                both(f.max_pkpk),
                both(f.a95_pkpk),
                both(f.max_pkpk_unweighted),
                both(f.a95_pkpk_unweighted)
            );
        } else {
            let _ = writeln!(
                out,
                "  {}: unweighted max pk-pk {}, A95 {} (vertical: not weighted)",
                a.axis.name(),
                both(f.max_pkpk_unweighted),
                both(f.a95_pkpk_unweighted)
            );
        }
    }
    out
}

fn write_plots(
    dir: &std::path::Path,
    ride: &MeasuredRide,
    r: &Rating,
    step: f64,
    force: bool,
) -> Result<()> {
    super::check_output_folder(dir, "plots")?;
    let range = window_indices(&ride.t, r.window, step).expect("rated above");
    let t = &ride.t[range.0..=range.1];
    let mut staged = Vec::new();
    let replace = elevib::output::Replace::from_force(force);
    for (axis, x) in &ride.axes {
        let raw = &x[range.0..=range.1];
        let weighted = elevib::signal::Filter::wd(step).apply(x);
        let weighted = &weighted[range.0..=range.1];
        let mut signals = vec![];
        if axis.is_horizontal() {
            signals.push(elevib::plot::measured::RatedSignal {
                label: "Wd-weighted",
                t,
                x: weighted,
                pair: max_pkpk_pair(weighted),
            });
        }
        signals.push(elevib::plot::measured::RatedSignal {
            label: "unweighted",
            t,
            x: raw,
            pair: max_pkpk_pair(raw),
        });
        let title = format!("Axis {} ({})", axis.name(), axis_words(*axis));
        let svg = elevib::plot::measured::rating_axis(&title, &signals)?;
        let path = dir.join(format!("rate-{}.svg", axis.name()));
        if !force && path.exists() {
            anyhow::bail!("{} exists; pass --force to replace it", path.display());
        }
        staged.push(elevib::output::prepare(
            &path,
            super::folder_of(dir),
            replace,
            |w| std::io::Write::write_all(w, svg.as_bytes()),
        )?);
    }
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for s in staged {
        s.commit()?;
    }
    Ok(())
}

fn axis_words(axis: MeterAxis) -> &'static str {
    match axis {
        MeterAxis::X => "front to back",
        MeterAxis::Y => "side to side",
        MeterAxis::Z => "vertical",
    }
}
