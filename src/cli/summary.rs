//! The run summary printed on stdout (Table-1 style): the header, the ten
//! instants, the peaks, the expansion's trust, the ride verdict and the Monte
//! Carlo check, each a block of lines from the report.

use elevib::config::{MILLI_G, PceOrder, RideWeighting, value_name};
use elevib::report::Report;
use elevib::signal::Spread;
use elevib::stochastic::expansion::TruncationEstimator;
use elevib::stochastic::ride::{Exceedance, RideDistribution, RideQuality, RideSource};
use elevib::text::{num, plural};
use std::fmt::Write as _;

/// The whole summary, in the order a reader meets it.
pub fn summary_table(report: &Report) -> String {
    let mut out = String::new();
    header(report, &mut out);
    instants(report, &mut out);
    peaks(report, &mut out);
    expansion(report, &mut out);
    ride_block(report, &mut out);
    if let Some(mc) = &report.montecarlo {
        let a = &mc.agreement;
        let _ = writeln!(
            out,
            "Monte Carlo ({} samples): max |Δmean| {:.3e} m/s² ({:.3} % of max |mean_MC|), max |ΔSD| {:.3e} m/s² ({:.3} % of max SD_MC)",
            mc.samples,
            a.max_mean_deviation,
            100.0 * a.mean_relative,
            a.max_sd_deviation,
            100.0 * a.sd_relative
        );
    }
    out
}

/// The mode, the random variables, the basis and the car's frequencies.
fn header(report: &Report, out: &mut String) {
    let s = &report.scenario;
    let vars: Vec<String> = report
        .random_variables
        .iter()
        .map(|v| format!("{} {} (sd {:.4})", v.name, v.distribution, v.sd))
        .collect();
    let _ = writeln!(
        out,
        "elevib {} — {} mode, {} shoe, {}: {}",
        report.elevib_version,
        value_name(&s.stats.mode),
        value_name(&s.shoe.model),
        plural(vars.len(), "random variable", "random variables"),
        if vars.is_empty() {
            "none".to_string()
        } else {
            vars.join(", ")
        }
    );
    let _ = writeln!(
        out,
        "basis {} order {} ({}), natural frequencies {:.4} / {:.4} Hz, k_lin {:.0} N/m over {:.4} mm",
        report.basis.kind,
        report.basis.order,
        plural(report.basis.terms, "term", "terms"),
        report.natural_frequencies_hz[0],
        report.natural_frequencies_hz[1],
        report.shoe.k_lin,
        report.shoe.z_fit_mm
    );
    let _ = writeln!(out);
}

/// The table of the ten instants.
fn instants(report: &Report, out: &mut String) {
    let _ = writeln!(
        out,
        "  time (s)   a at mean (m/s²)   mean (m/s²)    SD (m/s²)        CV"
    );
    for r in &report.instants {
        let _ = writeln!(
            out,
            "  {:>8.3}   {:>16.5}   {:>11.5}   {:>10.5}   {:>7.4}",
            r.t, r.at_mean_parameters, r.mean, r.sd, r.cv
        );
    }
    let _ = writeln!(out);
}

/// The peaks and RMS of the acceleration.
fn peaks(report: &Report, out: &mut String) {
    let p = &report.peaks;
    let _ = writeln!(
        out,
        "peak |a| at mean parameters {:.5} m/s² ({:.1} mg), RMS {:.5} m/s² ({:.1} mg); peak |mean| {:.5} m/s², peak SD {:.5} m/s² ({:.2} mg)",
        p.max_abs_at_mean_parameters,
        p.max_abs_at_mean_parameters / MILLI_G,
        p.rms_at_mean_parameters,
        p.rms_at_mean_parameters / MILLI_G,
        p.max_abs_mean,
        p.max_sd,
        p.max_sd / MILLI_G
    );
}

/// The expansion's order and truncation estimate, then every input warning.
fn expansion(report: &Report, out: &mut String) {
    let e = &report.expansion;
    let tried: Vec<String> = e
        .orders_tried
        .iter()
        .map(|o| format!("{} → {:.3} %", o.order, 100.0 * o.change))
        .collect();
    let _ = writeln!(
        out,
        "expansion: {} order {}{}, truncation estimate {:.3} % of the peak SD (at t = {:.2} s, {}){}",
        value_name(&e.method),
        e.order,
        if e.order_requested == PceOrder::Auto {
            " (auto)"
        } else {
            ""
        },
        100.0 * e.truncation_estimate,
        e.truncation_estimate_t,
        match e.estimator {
            TruncationEstimator::OneMoreOrder => "against one more order",
            TruncationEstimator::HighestDegreeShare => "the highest-degree terms' share",
        },
        if tried.len() > 1 {
            format!("; orders tried {}", tried.join(", "))
        } else {
            String::new()
        }
    );
    if let Some(w) = &e.warning {
        let _ = writeln!(out, "warning: {w}");
    }
    for w in &report.warnings {
        let _ = writeln!(out, "warning: {w}");
    }
    if let Some(c) = report.noise_chaos_capture {
        let _ = writeln!(
            out,
            "noise chaos keeps {:.3} % of the shoe-force variance",
            100.0 * c
        );
    }
}

/// The ride lines: figures in m/s² and mg, the exceedance and the variable
/// behind the scatter.
fn ride_block(report: &Report, out: &mut String) {
    let r = &report.ride;
    let weighted = r.weighting == RideWeighting::Wd;
    let label = if weighted {
        "Wd-weighted"
    } else {
        "unweighted"
    };
    let _ = writeln!(
        out,
        "ride ({label}, window [{}, {}] s, limit {} mg on the max pk-pk):",
        short(r.window[0]),
        short(r.window[1]),
        num(r.limit_mg)
    );
    let at = &r.at_mean_parameters;
    let (max, a95) = if weighted {
        (at.max_pkpk, at.a95_pkpk)
    } else {
        (at.max_pkpk_unweighted, at.a95_pkpk_unweighted)
    };
    let both = |v: f64| format!("{v:.4} m/s² ({:.2} mg)", v / MILLI_G);
    let _ = writeln!(
        out,
        "  at the mean parameters: max pk-pk {}, A95 pk-pk {}",
        both(max),
        both(a95)
    );
    let _ = writeln!(out, "{}", spread_line(&r.distribution, weighted));
    if let Some(s) = &r.distribution.sampling {
        let _ = writeln!(out, "    {}", s.describe(r.distribution.samples));
    }
    let _ = writeln!(out, "{}", exceed_line(r, &r.exceedance));
    if let Some(mc) = &r.montecarlo {
        let _ = writeln!(out, "{}", spread_line(&mc.distribution, weighted));
        let _ = writeln!(out, "{}", exceed_line(r, &mc.exceedance));
    }
    scatter_line(report, out);
    for w in &r.warnings {
        let _ = writeln!(out, "  warning: {w}");
    }
}

/// "over N samples …: max pk-pk P50 [P5, P95] …; A95 …".
fn spread_line(d: &RideDistribution, weighted: bool) -> String {
    let (max, a95) = if weighted {
        (&d.max_pkpk, &d.a95_pkpk)
    } else {
        (&d.max_pkpk_unweighted, &d.a95_pkpk_unweighted)
    };
    let f = |s: &Spread| {
        format!(
            "{:.4} [{:.4}, {:.4}] m/s² = {:.2} [{:.2}, {:.2}] mg",
            s.p50,
            s.p5,
            s.p95,
            s.p50 / MILLI_G,
            s.p5 / MILLI_G,
            s.p95 / MILLI_G
        )
    };
    let (one, many) = match d.source {
        RideSource::Surrogate => ("sample of the expansion", "samples of the expansion"),
        RideSource::JointSampling => (
            "joint sample of parameters and rail noise",
            "joint samples of parameters and rail noise",
        ),
        RideSource::Montecarlo => ("Monte Carlo sample", "Monte Carlo samples"),
    };
    format!(
        "  over {}: max pk-pk P50 [P5, P95] {}; A95 {}",
        plural(d.samples, one, many),
        f(max),
        f(a95)
    )
}

/// "P(max pk-pk > L mg) = p % [lo, hi] %".
fn exceed_line(r: &RideQuality, e: &Exceedance) -> String {
    format!(
        "    P(max pk-pk > {} mg) = {:.2} % [{:.2}, {:.2}] % (95 % Wilson interval)",
        num(r.limit_mg),
        100.0 * e.probability,
        100.0 * e.ci95[0],
        100.0 * e.ci95[1]
    )
}

/// The variable behind most of the scatter and its max pk-pk indices.
fn scatter_line(report: &Report, out: &mut String) {
    let sens = &report.sensitivity;
    if sens.variables.is_empty() {
        return;
    }
    let d = &sens.dominant;
    let at = sens.variables.iter().position(|v| *v == d.name);
    let _ = writeln!(
        out,
        "  scatter driven by {}: {:.1} % of the acceleration variance in the window{}",
        d.name,
        100.0 * d.share,
        match at {
            Some(i) => format!("; its max pk-pk {}", sens.ride.max_pkpk.describe(i)),
            None => String::new(),
        }
    );
}

/// A time for a message: at most three decimals, no trailing zeros.
fn short(x: f64) -> String {
    let s = format!("{x:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.to_string()
    }
}
