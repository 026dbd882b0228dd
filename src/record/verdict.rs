//! The run's verdict in words on the run file: short lines that a
//! viewer's message panel shows as they are, at the end of the run
//! (`verdict` of `/ride/quality` and of `/response/summary`). Figures in
//! mg, intervals beside their estimates.

use crate::config::{MILLI_G, RideWeighting};
use crate::report::Report;
use crate::signal::Spread;
use crate::stochastic::ride::{Exceedance, RideDistribution, RideSource};

fn mg(v: f64) -> String {
    format!("{:.2} mg", v / MILLI_G)
}

/// The rated figure's spread of a distribution.
fn rated(weighting: RideWeighting, d: &RideDistribution) -> (&Spread, &Spread) {
    match weighting {
        RideWeighting::Wd => (&d.max_pkpk, &d.a95_pkpk),
        RideWeighting::None => (&d.max_pkpk_unweighted, &d.a95_pkpk_unweighted),
    }
}

fn source_name(source: RideSource) -> &'static str {
    match source {
        RideSource::Surrogate => "samples of the expansion",
        RideSource::JointSampling => "joint samples of parameters and rail noise",
        RideSource::Montecarlo => "Monte Carlo samples",
    }
}

fn spread_line(label: &str, s: &Spread) -> String {
    format!(
        "{label} P50 {} [P5 {}, P95 {}]",
        mg(s.p50),
        mg(s.p5),
        mg(s.p95)
    )
}

fn exceedance_line(limit_mg: f64, e: &Exceedance) -> String {
    format!(
        "P(max pk-pk > {} mg) = {:.2} % [{:.2}, {:.2}] (95 % Wilson)",
        crate::text::num(limit_mg),
        100.0 * e.probability,
        100.0 * e.ci95[0],
        100.0 * e.ci95[1]
    )
}

fn distribution_lines(
    weighting: RideWeighting,
    limit_mg: f64,
    d: &RideDistribution,
    e: &Exceedance,
) -> Vec<String> {
    let (max, a95) = rated(weighting, d);
    let mut lines = vec![
        format!("over {} {}:", d.samples, source_name(d.source)),
        spread_line("  max pk-pk", max),
        spread_line("  A95 pk-pk", a95),
        format!("  {}", exceedance_line(limit_mg, e)),
    ];
    if let Some(s) = &d.sampling {
        lines.push(format!("  {}", s.describe(d.samples)));
    }
    lines
}

/// `/ride/quality`'s `verdict`.
pub(crate) fn ride_lines(report: &Report) -> Vec<String> {
    let r = &report.ride;
    let weighted = r.weighting == RideWeighting::Wd;
    let at = &r.at_mean_parameters;
    let (max, a95) = if weighted {
        (at.max_pkpk, at.a95_pkpk)
    } else {
        (at.max_pkpk_unweighted, at.a95_pkpk_unweighted)
    };
    let mut lines = vec![
        format!(
            "{} pk-pk, window [{}, {}] s, limit {} mg",
            if weighted {
                "Wd-weighted"
            } else {
                "unweighted"
            },
            crate::text::num(r.window[0]),
            crate::text::num(r.window[1]),
            crate::text::num(r.limit_mg)
        ),
        format!("at the mean parameters: max {}, A95 {}", mg(max), mg(a95)),
    ];
    lines.extend(distribution_lines(
        r.weighting,
        r.limit_mg,
        &r.distribution,
        &r.exceedance,
    ));
    if let Some(mc) = &r.montecarlo {
        lines.extend(distribution_lines(
            r.weighting,
            r.limit_mg,
            &mc.distribution,
            &mc.exceedance,
        ));
    }
    let sens = &report.sensitivity;
    let f = &sens.ride.max_pkpk;
    for (i, name) in sens.variables.iter().enumerate() {
        lines.push(format!("{name}: max pk-pk {}", f.describe(i)));
    }
    lines.extend(r.warnings.iter().map(|w| format!("warning: {w}")));
    lines
}

/// `/response/summary`'s `verdict`.
pub(crate) fn summary_lines(report: &Report) -> Vec<String> {
    let p = &report.peaks;
    let e = &report.expansion;
    let mut lines = vec![
        format!(
            "peak |mean| {:.4} m/s² ({}), peak SD {:.4} m/s² ({})",
            p.max_abs_mean,
            mg(p.max_abs_mean),
            p.max_sd,
            mg(p.max_sd)
        ),
        format!(
            "at the mean parameters: peak |a| {}, RMS {}",
            mg(p.max_abs_at_mean_parameters),
            mg(p.rms_at_mean_parameters)
        ),
        format!(
            "expansion: {} order {}{}, {} terms",
            crate::config::value_name(&e.method),
            e.order,
            if e.order_requested == crate::config::PceOrder::Auto {
                " (auto)"
            } else {
                ""
            },
            report.basis.terms
        ),
        format!(
            "truncation estimate {:.3} % of the peak SD at t = {:.2} s (tolerance {} %)",
            100.0 * e.truncation_estimate,
            e.truncation_estimate_t,
            crate::text::num(100.0 * e.tolerance)
        ),
    ];
    if let Some(mc) = &report.montecarlo {
        let a = &mc.agreement;
        lines.push(format!(
            "Monte Carlo ({} samples): mean within {:.3} %, SD within {:.3} % of their peaks",
            mc.samples,
            100.0 * a.mean_relative,
            100.0 * a.sd_relative
        ));
    }
    let r = &report.ride;
    let (max, _) = rated(r.weighting, &r.distribution);
    lines.push(format!("ride: {}", spread_line("max pk-pk", max)));
    lines.push(format!(
        "ride: {}",
        exceedance_line(r.limit_mg, &r.exceedance)
    ));
    lines.extend(e.warning.iter().map(|w| format!("warning: {w}")));
    lines.extend(report.warnings.iter().map(|w| format!("warning: {w}")));
    lines
}
