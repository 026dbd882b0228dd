//! A new user's first hour: messages in words, checks before work, the
//! path list, plurals. Each test pins the exact text the user sees.

use crate::util::{elevib, files_in, stderr, stdout};

fn fails_with(args: &[&str], expected: &str) {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(args, dir.path());
    assert!(!o.status.success(), "{args:?} succeeded");
    assert!(stderr(&o).contains(expected), "{args:?}: {}", stderr(&o));
    // nothing was written
    assert!(
        files_in(dir.path()).is_empty(),
        "{:?}",
        files_in(dir.path())
    );
}

#[test]
fn misfits_are_said_in_the_paths_words() {
    fails_with(
        &["simulate", "--set", "motion.speed=abc"],
        "Error: motion.speed expects a number in m/s (> 0), got 'abc'",
    );
    fails_with(
        &["simulate", "--set", "random.l1.dist=gauss"],
        "random.l1.dist expects one of normal, uniform, exponential, got 'gauss'",
    );
    fails_with(
        &["simulate", "--record-every", "0"],
        "must be a whole number ≥ 1 (1 keeps every step), got '0'",
    );
    // in a campaign the run is named and no `--set:` the user never typed
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("c.json"),
        r#"{"name": "c", "runs": [{"name": "a", "set": {"motion.speed": "abc"}}]}"#,
    )
    .unwrap();
    let o = elevib(&["campaign", "c.json", "-o", "out"], dir.path());
    assert_eq!(
        stderr(&o).trim(),
        "Error: c.json: run `a`: motion.speed expects a number in m/s (> 0), got 'abc'"
    );
}

#[test]
fn a_dt_that_does_not_divide_the_run_is_refused_with_both_fixes() {
    fails_with(
        &["simulate", "--set", "solver.dt=0.0007"],
        "`solver.dt` = 0.0007: does not divide motion.duration = 6.25 s into whole steps \
         (8928.57 of them); use solver.dt = 0.0005 (12500 steps) or motion.duration = 6.2496 s \
         (8928 steps)",
    );
}

#[test]
fn a_dt_too_coarse_for_the_cars_modes_warns() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &[
            "simulate",
            "--no-record",
            "--set",
            "solver.dt=0.05",
            "--set",
            "motion.duration=10",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains(
            "warning: solver.dt = 0.05 s is 18.6 steps per period of the car's 1.075 Hz mode; \
             below 20 the integration's phase error grows (lower solver.dt to 0.046 s or less)"
        ),
        "{}",
        stdout(&o)
    );
}

#[test]
fn paths_lists_every_scenario_path_with_unit_default_and_range() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(&["paths"], dir.path());
    assert!(o.status.success());
    let out = stdout(&o);
    let lines: Vec<&str> = out.lines().collect();
    assert!(lines[0].starts_with("path") && lines[0].contains("unit"));
    assert_eq!(
        lines.len() - 1,
        elevib::config::Scenario::leaf_paths().len()
    );
    let speed = lines
        .iter()
        .find(|l| l.starts_with("motion.speed "))
        .unwrap();
    let words: Vec<&str> = speed
        .split("  ")
        .map(str::trim)
        .filter(|w| !w.is_empty())
        .collect();
    assert_eq!(words, ["motion.speed", "a number", "m/s", "8.0", "> 0"]);
}

#[test]
fn counts_are_in_words() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &[
            "simulate",
            "--no-record",
            "--set",
            "random.l2.cv=0",
            "--set",
            "pce.order=0",
            "--set",
            "motion.duration=1",
        ],
        dir.path(),
    );
    let out = stdout(&o);
    assert!(out.contains("1 random variable: l1"), "{out}");
    assert!(out.contains("(1 term)"), "{out}");
}

#[test]
fn every_output_is_checked_before_any_work() {
    // a missing folder for any output stops the run before it computes
    fails_with(
        &["simulate", "--report", "nodir/r.json"],
        "cannot write nodir/r.json: the folder nodir does not exist",
    );
    fails_with(
        &["simulate", "--plot", "nodir/plots"],
        "cannot write plots into nodir/plots: the folder nodir does not exist",
    );
    // an existing report without --force: neither it nor run.mcap is touched
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("r.json"), "mine").unwrap();
    let o = elevib(&["simulate", "--report", "r.json"], dir.path());
    assert!(!o.status.success());
    assert_eq!(files_in(dir.path()), ["r.json"]);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("r.json")).unwrap(),
        "mine"
    );
    assert!(!stderr(&o).contains(".partial"), "{}", stderr(&o));
}
