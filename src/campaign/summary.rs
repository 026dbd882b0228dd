//! What a campaign's archive says: `summary.md` with the runs' figures, each
//! study's finding (given as data in the campaign file, e.g. the paper's
//! Figs. 11–14 and Table 1 in `samples/paper-studies.json`) beside what the
//! runs show, and the comparison plots.

use super::error::CampaignError;
use super::manifest::{CV_MEAN_FLOOR, cv_counts, mean_cv};
use super::manifest::{KeyFigures, Manifest, RideKey};
use super::plan::{Study, StudyKind};
use crate::output::{Replace, write_atomically};
use crate::plot::PlotError;
use crate::plot::sweep::{self, SweepSeries};
use crate::record::{AccelerationMsg, RESPONSE_ACCELERATION, reader};
use serde::Serialize;
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// A finding of the paper next to ours.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Finding {
    pub study: String,
    pub paper: String,
    pub ours: String,
    /// Does our result show the paper's finding?
    pub agrees: bool,
    /// Where the agreement is only qualitative, how the numbers differ.
    pub caveat: String,
    /// Whether the study set expectations to check.
    pub checked: bool,
}

fn find<'a>(m: &'a Manifest, name: &str) -> Option<&'a KeyFigures> {
    m.runs
        .iter()
        .find(|r| r.name == name)
        .map(|r| &r.key_figures)
}

/// What each study shows, from the runs it names: its figures, and whether
/// they meet the study's expectations (a published finding, say, given as
/// data in the campaign file).
pub fn findings(m: &Manifest) -> Vec<Finding> {
    m.studies
        .iter()
        .map(|s| {
            let runs: Vec<Option<&KeyFigures>> = s.runs.iter().map(|n| find(m, n)).collect();
            let measured = match (s.kind, runs.as_slice()) {
                (StudyKind::PceVsMc, [Some(a), ..]) => pce_vs_mc(a),
                (StudyKind::ShoeLaw, [Some(nl), Some(lin), ..]) => Some(shoe_law(nl, lin)),
                (StudyKind::Cv, [Some(big), Some(small), ..]) => Some(cv_scaling(big, small)),
                (StudyKind::Irregularity, [Some(one), Some(half), ..]) => {
                    Some(irregularity(one, half))
                }
                _ => None,
            };
            match measured {
                Some((ours, figures)) => judged(s, ours, &figures),
                None => Finding {
                    study: s.title.clone(),
                    paper: String::new(),
                    ours: format!("runs {:?} not all in the manifest", s.runs),
                    agrees: false,
                    caveat: String::new(),
                    checked: !s.expect.is_empty(),
                },
            }
        })
        .collect()
}

/// A study's figures in words and by name.
type Measured = (String, Vec<(&'static str, f64)>);

/// The figures against the study's expectations (every bound met) and its
/// published values (ours further than `caveat_beyond` from any: the
/// caveat applies).
fn judged(study: &Study, ours: String, figures: &[(&'static str, f64)]) -> Finding {
    let value = |name: &str| figures.iter().find(|(n, _)| *n == name).map(|(_, v)| *v);
    let agrees = !study.expect.is_empty()
        && study
            .expect
            .iter()
            .all(|(name, bound)| value(name).is_some_and(|x| bound.holds(x)));
    let beyond = study.caveat_beyond.unwrap_or(0.0);
    let off = study
        .published
        .iter()
        .any(|(name, &p)| value(name).is_some_and(|x| (x / p - 1.0).abs() > beyond));
    Finding {
        study: study.title.clone(),
        paper: study.finding.clone(),
        ours,
        agrees,
        caveat: if off {
            study.caveat.clone()
        } else {
            String::new()
        },
        checked: !study.expect.is_empty(),
    }
}

/// The expansion against Monte Carlo (when the run has it).
fn pce_vs_mc(a: &KeyFigures) -> Option<Measured> {
    let (dm, ds) = (a.pce_mc_mean_relative?, a.pce_mc_sd_relative?);
    let ours = format!(
        "max |Δmean| = {:.3} % of max |mean_MC|, max |ΔSD| = {:.2} % of max SD_MC ({} samples)",
        100.0 * dm,
        100.0 * ds,
        a.montecarlo_samples
    );
    Some((ours, vec![("mean_relative", dm), ("sd_relative", ds)]))
}

/// One shoe law against another.
fn shoe_law(nl: &KeyFigures, lin: &KeyFigures) -> Measured {
    let ratio = nl.peak_abs_mean / lin.peak_abs_mean;
    let ours = format!(
        "peak |mean| {:.4} m/s² nonlinear vs {:.4} m/s² linear (ratio {:.2})",
        nl.peak_abs_mean, lin.peak_abs_mean, ratio
    );
    (ours, vec![("peak_ratio", ratio)])
}

/// A larger CV against a smaller one.
fn cv_scaling(big: &KeyFigures, small: &KeyFigures) -> Measured {
    let sd_ratio = big.mean_sd_at_instants / small.mean_sd_at_instants;
    // the CV over the instants both runs keep (a mean near zero
    // at one instant would dominate an average of ratios)
    let both = |i: usize| {
        cv_counts(&big.instants[i], big.peak_abs_mean)
            && small
                .instants
                .get(i)
                .is_some_and(|r| cv_counts(r, small.peak_abs_mean))
    };
    let kept = (0..big.instants.len()).filter(|&i| both(i)).count();
    let cv_ratio = mean_cv(&big.instants, both) / mean_cv(&small.instants, both);
    let mean_change = big
        .instants
        .iter()
        .zip(&small.instants)
        .map(|(a, b)| (a.mean - b.mean).abs())
        .fold(0.0, f64::max)
        / big.peak_abs_mean.max(f64::MIN_POSITIVE);
    let ours = format!(
        "SD ratio {sd_ratio:.2}×, CV ratio {cv_ratio:.2}× (over the {kept} of {} instants where |mean| ≥ {} % of its peak in both runs), largest change of the mean at the ten instants {:.1} % of the peak",
        big.instants.len(),
        100.0 * CV_MEAN_FLOOR,
        100.0 * mean_change
    );
    let figures = vec![
        ("sd_ratio", sd_ratio),
        ("cv_ratio", cv_ratio),
        ("mean_change", mean_change),
    ];
    (ours, figures)
}

/// The irregularity scaled against the original.
fn irregularity(one: &KeyFigures, half: &KeyFigures) -> Measured {
    let ratio = half.peak_abs_mean / one.peak_abs_mean;
    let ours = format!(
        "peak |mean| {:.4} → {:.4} m/s² (ratio {:.3}); peak SD {:.4} → {:.4} m/s²",
        one.peak_abs_mean, half.peak_abs_mean, ratio, one.peak_sd, half.peak_sd
    );
    (ours, vec![("peak_ratio", ratio)])
}

/// For every numeric path a campaign sweeps over at least three values,
/// P(exceed) against it, one series per combination of the other
/// overrides — e.g. against `motion.speed` per shoe law and mode.
pub fn exceedance_sweeps(m: &Manifest) -> Vec<(String, Vec<SweepSeries>)> {
    sweeps(m, |k| (k.p_exceed, k.p_exceed_ci95))
}

/// m/s² in mg.
const MG: f64 = 9.80665e-3;

/// The same sweeps for the rated max pk-pk: its P50 with the P5–P95 band
/// over the run's parameter scatter, in mg.
pub fn pkpk_sweeps(m: &Manifest) -> Vec<(String, Vec<SweepSeries>)> {
    sweeps(m, |k| {
        (
            k.max_pkpk_p50 / MG,
            [k.max_pkpk_p5 / MG, k.max_pkpk_p95 / MG],
        )
    })
}

/// A ride figure with its interval against every numeric path swept over
/// at least three values, one series per combination of the other
/// overrides.
fn sweeps(
    m: &Manifest,
    figure: impl Fn(&RideKey) -> (f64, [f64; 2]),
) -> Vec<(String, Vec<SweepSeries>)> {
    let mut paths: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for r in &m.runs {
        for (p, v) in &r.overrides {
            if let Some(x) = v.as_f64() {
                paths.entry(p.clone()).or_default().push(x);
            }
        }
    }
    // overrides every run shares say nothing about a series
    let mut strings: BTreeMap<&String, Vec<&Value>> = BTreeMap::new();
    for r in &m.runs {
        for (p, v) in &r.overrides {
            strings.entry(p).or_default().push(v);
        }
    }
    let shared: Vec<String> = strings
        .into_iter()
        .filter(|(_, v)| v.len() == m.runs.len() && v.iter().all(|x| *x == v[0]))
        .map(|(p, _)| p.clone())
        .collect();
    let mut out = Vec::new();
    for (path, mut values) in paths {
        values.sort_by(f64::total_cmp);
        values.dedup();
        if values.len() < 3 {
            continue;
        }
        let mut groups: BTreeMap<String, Vec<(f64, f64, [f64; 2])>> = BTreeMap::new();
        for r in &m.runs {
            let (Some(x), Some(ride)) = (
                r.overrides.get(&path).and_then(Value::as_f64),
                r.key_figures.ride.as_ref(),
            ) else {
                continue;
            };
            let label: Vec<String> = r
                .overrides
                .iter()
                .filter(|(p, _)| **p != path && !shared.contains(p))
                .map(|(p, v)| format!("{p}={}", v.as_str().map_or(v.to_string(), str::to_string)))
                .collect();
            groups.entry(label.join(" ")).or_default().push({
                let (y, interval) = figure(ride);
                (x, y, interval)
            });
        }
        let series = groups
            .into_iter()
            .map(|(label, mut points)| {
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                SweepSeries { label, points }
            })
            .collect();
        out.push((path, series));
    }
    out
}

/// `summary.md`: the runs in a table, the studies' findings, the plots.
pub fn summary_markdown(m: &Manifest, plots: &[&str]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Campaign `{}`\n", m.campaign);
    let _ = writeln!(
        s,
        "elevib {}; {}, {} failed.\n",
        m.elevib_version,
        crate::text::plural(m.runs.len(), "run", "runs"),
        m.failures.len()
    );
    let _ = writeln!(
        s,
        "| run | overrides | peak \\|mean\\| (m/s²) | peak SD (m/s²) | mean SD at 10 instants | mean CV (instants kept) | max pk-pk at mean (mg) | max pk-pk P50 [P5, P95] (mg) | P(> limit) [95 %] | drives the scatter | PCE vs MC (mean, SD) | file | sha256 |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &m.runs {
        run_row(&mut s, r);
    }
    for f in &m.failures {
        let _ = writeln!(s, "\nFAILED `{}`: {}", f.name, f.error);
    }
    findings_table(&mut s, m);
    for st in m.studies.iter().filter(|s| s.kind == StudyKind::Cv) {
        cv_table(&mut s, m, st);
    }
    plots_section(&mut s, m, plots);
    s
}

/// One run's row of the summary table.
fn run_row(s: &mut String, r: &super::manifest::ManifestRun) {
    let k = &r.key_figures;
    let over: Vec<String> = r
        .overrides
        .iter()
        .map(|(p, v)| format!("`{p}={}`", v.as_str().map_or(v.to_string(), str::to_string)))
        .collect();
    let mc = match (k.pce_mc_mean_relative, k.pce_mc_sd_relative) {
        (Some(a), Some(b)) => format!("{:.3} %, {:.2} %", 100.0 * a, 100.0 * b),
        _ => "—".into(),
    };
    let mg = |v: f64| v / crate::config::MILLI_G;
    let (at, spread, exceed, drives) = match &k.ride {
        Some(ride) => (
            format!("{:.2}", mg(ride.max_pkpk_at_mean)),
            format!(
                "{:.2} [{:.2}, {:.2}]",
                mg(ride.max_pkpk_p50),
                mg(ride.max_pkpk_p5),
                mg(ride.max_pkpk_p95)
            ),
            format!(
                "{:.2} % [{:.2}, {:.2}] (> {} mg)",
                100.0 * ride.p_exceed,
                100.0 * ride.p_exceed_ci95[0],
                100.0 * ride.p_exceed_ci95[1],
                crate::text::num(ride.limit_mg)
            ),
            format!("{} ({:.0} %)", ride.dominant, 100.0 * ride.dominant_share),
        ),
        None => ("—".into(), "—".into(), "—".into(), "—".into()),
    };
    let _ = writeln!(
        s,
        "| {} | {} | {:.4} | {:.4} | {:.4} | {:.3} ({}/{}) | {} | {} | {} | {} | {} | {} | `{}` |",
        r.name,
        if over.is_empty() {
            "—".into()
        } else {
            over.join(" ")
        },
        k.peak_abs_mean,
        k.peak_sd,
        k.mean_sd_at_instants,
        k.mean_cv_at_instants,
        k.instants.len() - k.cv_left_out_t.len(),
        k.instants.len(),
        at,
        spread,
        exceed,
        drives,
        mc,
        r.file,
        &r.sha256[..12.min(r.sha256.len())]
    );
}

/// Each study's expected finding beside what the runs show.
fn findings_table(s: &mut String, m: &Manifest) {
    let found = findings(m);
    if !found.is_empty() {
        let _ = writeln!(s, "\n## The studies' findings and ours\n");
        let _ = writeln!(s, "| study | the paper | elevib | agrees |");
        let _ = writeln!(s, "|---|---|---|---|");
        let cell = |t: &str| t.replace('|', "\\|");
        for f in &found {
            let verdict = match (f.agrees, f.caveat.is_empty()) {
                _ if !f.checked => "—".to_string(),
                (true, true) => "yes".to_string(),
                (true, false) => format!("yes — {}", f.caveat),
                (false, _) => "no".to_string(),
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                cell(&f.study),
                cell(&f.paper),
                cell(&f.ours),
                cell(&verdict)
            );
        }
    }
}

/// Table 1 analogue for a CV study: mean, SD and CV at the ten instants.
fn cv_table(s: &mut String, m: &Manifest, st: &super::plan::Study) {
    let _ = writeln!(
        s,
        "\n### {} — mean, SD and CV at the ten instants\n",
        st.title
    );
    let runs: Vec<(&String, &KeyFigures)> = st
        .runs
        .iter()
        .filter_map(|n| find(m, n).map(|k| (n, k)))
        .collect();
    if let Some((_, first)) = runs.first() {
        let header: Vec<String> = first
            .instants
            .iter()
            .map(|r| format!("{:.3}", r.t))
            .collect();
        let _ = writeln!(s, "| run | row | {} |", header.join(" | "));
        let _ = writeln!(s, "|---|---|{}", "---|".repeat(header.len()));
        for (name, k) in &runs {
            for (row, get) in [("mean", 0), ("SD", 1), ("CV", 2)] {
                let cells: Vec<String> = k
                    .instants
                    .iter()
                    .map(|r| {
                        let cell = format!("{:.4}", [r.mean, r.sd, r.cv][get]);
                        if get == 2 && !cv_counts(r, k.peak_abs_mean) {
                            format!("({cell})")
                        } else {
                            cell
                        }
                    })
                    .collect();
                let _ = writeln!(s, "| {name} | {row} | {} |", cells.join(" | "));
            }
        }
        let _ = writeln!(
            s,
            "\nA CV in parentheses is left out of the averages: there |mean| < {} % of the \
             run's peak |mean|, so SD/|mean| is unbounded and measures the mean's zero, not \
             the scatter.",
            100.0 * CV_MEAN_FLOOR
        );
    }
}

/// The plots' section, and why histories are not overlaid in large campaigns.
fn plots_section(s: &mut String, m: &Manifest, plots: &[&str]) {
    if !plots.is_empty() || m.runs.len() > MAX_OVERLAID_RUNS {
        let _ = writeln!(s, "\n## Plots\n");
    }
    if m.runs.len() > MAX_OVERLAID_RUNS {
        let _ = writeln!(
            s,
            "With {} runs the mean and SD histories are not overlaid (beyond \
             {MAX_OVERLAID_RUNS} curves hide each other); the plots show the rated max pk-pk \
             (P50 with its P5–P95 band) and P(exceed) against each swept value, at most \
             {MAX_SERIES} series each, evenly spread over the others.\n",
            m.runs.len()
        );
    }
    if !plots.is_empty() {
        for p in plots {
            let _ = writeln!(s, "![{p}]({p})\n");
        }
    }
}

fn read_acceleration(path: &Path) -> Result<Vec<AccelerationMsg>, CampaignError> {
    let bytes = std::fs::read(path).map_err(|cause| CampaignError::Io {
        action: "read",
        path: path.display().to_string(),
        cause,
    })?;
    let rec = reader::read(&bytes).map_err(|cause| CampaignError::Recording {
        path: path.display().to_string(),
        cause,
    })?;
    Ok(rec
        .topic_messages(RESPONSE_ACCELERATION.topic)
        .filter_map(|m| serde_json::from_slice(&m.data).ok())
        .collect())
}

/// Most runs whose mean and SD histories are overlaid in one plot.
pub(crate) const MAX_OVERLAID_RUNS: usize = 12;
/// A swept path as an axis label: with its unit, when it has one.
fn with_unit(path: &str) -> String {
    match crate::config::paths::find(path) {
        Some(spec) if !spec.unit.is_empty() => format!("{path} ({})", spec.unit),
        _ => path.to_string(),
    }
}

/// Most series of one plot against a swept value.
pub(crate) const MAX_SERIES: usize = 8;

/// At most [`MAX_SERIES`] of `series`, evenly spread over them (first and last kept).
fn thinned<T>(series: Vec<T>) -> Vec<T> {
    let n = series.len();
    if n <= MAX_SERIES {
        return series;
    }
    let keep: Vec<usize> = (0..MAX_SERIES)
        .map(|k| k * (n - 1) / (MAX_SERIES - 1))
        .collect();
    series
        .into_iter()
        .enumerate()
        .filter(|(i, _)| keep.contains(i))
        .map(|(_, s)| s)
        .collect()
}

/// Write `summary.md` and the comparison plots of `manifest` into `dir`.
pub fn write_summary(manifest: &Manifest, dir: &Path) -> Result<(), CampaignError> {
    let mut plots = Vec::new();
    if manifest.runs.len() <= MAX_OVERLAID_RUNS {
        let mut means = Vec::new();
        let mut sds = Vec::new();
        for r in &manifest.runs {
            let acc = read_acceleration(&dir.join(&r.file))?;
            let t: Vec<f64> = acc.iter().map(|m| m.t).collect();
            means.push((
                r.name.clone(),
                t.clone(),
                acc.iter().map(|m| m.mean).collect(),
            ));
            sds.push((r.name.clone(), t, acc.iter().map(|m| m.sd).collect()));
        }
        plots.push((
            "compare-mean.svg".to_string(),
            crate::plot::compare("Mean car-floor acceleration", "mean (m/s²)", &means)?,
        ));
        plots.push((
            "compare-sd.svg".to_string(),
            crate::plot::compare("SD of the car-floor acceleration", "SD (m/s²)", &sds)?,
        ));
    }
    let limit = manifest
        .runs
        .iter()
        .find_map(|r| r.key_figures.ride.as_ref().map(|k| k.limit_mg));
    type Against = fn(&str, Option<f64>, &[SweepSeries]) -> Result<String, PlotError>;
    let figures: [(&str, _, Against); 2] = [
        ("pkpk", pkpk_sweeps(manifest), sweep::pkpk_against),
        (
            "exceedance",
            exceedance_sweeps(manifest),
            sweep::exceedance_against,
        ),
    ];
    for (figure, sweeps, against) in figures {
        for (path, series) in sweeps {
            // path is a scenario path the campaign file validated: [a-z_.0-9]
            let name = format!("{figure}-vs-{}.svg", path.replace('.', "-"));
            plots.push((name, against(&with_unit(&path), limit, &thinned(series))?));
        }
    }
    for (name, svg) in &plots {
        write_atomically(&dir.join(name), Replace::Allowed, svg.as_bytes())?;
    }
    let names: Vec<&str> = plots.iter().map(|p| p.0.as_str()).collect();
    write_atomically(
        &dir.join("summary.md"),
        Replace::Allowed,
        summary_markdown(manifest, &names).as_bytes(),
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn study(json: &str) -> Study {
        serde_json::from_str(json).unwrap()
    }

    /// The expectations are the study's data: every bound must hold, a
    /// published value further off than `caveat_beyond` brings the caveat,
    /// and a study without expectations is not called agreeing.
    #[test]
    fn a_study_is_judged_by_the_expectations_it_carries() {
        let s = study(
            r#"{"title": "t", "kind": "cv", "runs": [], "finding": "f",
                "expect": {"sd_ratio": {"above": 3}, "mean_change": {"below": 0.2}},
                "published": {"sd_ratio": 8.1}, "caveat_beyond": 0.25, "caveat": "c"}"#,
        );
        let f = |sd: f64, change: f64| {
            judged(
                &s,
                String::new(),
                &[("sd_ratio", sd), ("mean_change", change)],
            )
        };
        assert!(f(8.0, 0.1).agrees && f(8.0, 0.1).caveat.is_empty());
        assert!(f(4.0, 0.1).agrees && f(4.0, 0.1).caveat == "c");
        assert!(!f(2.9, 0.1).agrees, "below the lower bound");
        assert!(!f(8.0, 0.2).agrees, "the bound is open");
        let bare = study(r#"{"title": "t", "kind": "cv", "runs": []}"#);
        let g = judged(&bare, String::new(), &[("sd_ratio", 8.0)]);
        assert!(!g.agrees && !g.checked && g.paper.is_empty());
    }
}
