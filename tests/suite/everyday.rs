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

#[test]
fn a_trapezoid_takes_its_travel_and_derives_the_duration() {
    // the default duration is too short for a trapezoid to 8 m/s: the error
    // says what would fit and that the travel can be given instead
    fails_with(
        &["simulate", "--set", "motion.profile=trapezoid"],
        "a trapezoid to 8 m/s needs at least 13.3333 s (two ramps of 6.6667 s); raise \
         motion.duration or motion.acceleration, lower motion.speed, or give the distance \
         instead (motion.travel in m) and the duration follows from it",
    );
    let s = elevib::config::Scenario::default()
        .with_overrides(&["motion.profile=trapezoid", "motion.travel=60"])
        .unwrap();
    s.validate().unwrap();
    // 60 m at 8 m/s plus one ramp of 8/1.2 s, rounded up to a whole step
    assert!((s.motion.duration - (60.0 / 8.0 + 8.0 / 1.2)).abs() <= s.solver.dt);
    let motion = elevib::model::motion::Motion::from_config(&s.motion);
    let end = motion.at(s.motion.duration).position;
    assert!((end - 60.0).abs() < 8.0 * s.solver.dt, "{end}");
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &[
            "simulate",
            "--no-record",
            "--set",
            "motion.profile=trapezoid",
            "--set",
            "motion.travel=60",
            "--set",
            "ride.samples=100",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    // the cruise window is the constant-speed phase
    assert!(
        stdout(&o).contains("window [6.667, 7.5] s"),
        "{}",
        stdout(&o)
    );
}

/// `export --csv` round trip: every CSV number is the MCAP message's f64,
/// bit for bit; the rail profile is one row per sample.
#[test]
fn export_writes_every_channel_as_csv_bit_for_bit() {
    use elevib::record::{RailProfileMsg, reader};
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &[
            "simulate",
            "-o",
            "run.mcap",
            "--quiet",
            "--set",
            "motion.duration=1",
            "--set",
            "montecarlo.samples=32",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = elevib(&["export", "run.mcap", "--csv", "csv"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let files = files_in(&dir.path().join("csv"));
    for want in [
        "response_acceleration.csv",
        "montecarlo_acceleration.csv",
        "rail_profile.csv",
        "shoe_forces.csv",
        "ride_quality.csv",
        "sensitivity_sobol.csv",
    ] {
        assert!(files.contains(&want.to_string()), "{files:?}");
    }
    let bytes = std::fs::read(dir.path().join("run.mcap")).unwrap();
    let rec = reader::read(&bytes).unwrap();
    let mut csv = csv::Reader::from_path(dir.path().join("csv/response_acceleration.csv")).unwrap();
    let header: Vec<String> = csv.headers().unwrap().iter().map(str::to_string).collect();
    assert_eq!(header[0], "t (s)");
    assert_eq!(header[1], "mean (m/s²)");
    let messages: Vec<serde_json::Value> = rec
        .topic_messages("/response/acceleration")
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    let rows: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), messages.len());
    for (row, msg) in rows.iter().zip(&messages) {
        for (name, cell) in header.iter().zip(row.iter()) {
            let field = name.split(' ').next().unwrap();
            let want = msg[field].as_f64().unwrap();
            let got: f64 = cell.parse().unwrap();
            assert_eq!(got.to_bits(), want.to_bits(), "{field}: {cell} vs {want}");
        }
    }
    let profile: RailProfileMsg =
        serde_json::from_slice(&rec.topic_messages("/rail/profile").next().unwrap().data).unwrap();
    let mut csv = csv::Reader::from_path(dir.path().join("csv/rail_profile.csv")).unwrap();
    assert_eq!(
        csv.headers().unwrap().iter().collect::<Vec<_>>()[..3],
        ["index", "position_m (m)", "deviation_mm (mm)"]
    );
    let rows: Vec<csv::StringRecord> = csv.records().map(Result::unwrap).collect();
    assert_eq!(rows.len(), profile.position_m.len());
    for (i, row) in rows.iter().enumerate() {
        assert_eq!(
            row[1].parse::<f64>().unwrap().to_bits(),
            profile.position_m[i].to_bits()
        );
        assert_eq!(
            row[2].parse::<f64>().unwrap().to_bits(),
            profile.deviation_mm[i].to_bits()
        );
    }
    // the same files again need --force
    let o = elevib(&["export", "run.mcap", "--csv", "csv"], dir.path());
    assert!(
        !o.status.success() && stderr(&o).contains("pass --force"),
        "{}",
        stderr(&o)
    );
    // a damaged file is refused and nothing is written
    let mut cut = bytes.clone();
    cut.truncate(bytes.len() / 2);
    std::fs::write(dir.path().join("cut.mcap"), cut).unwrap();
    let o = elevib(&["export", "cut.mcap", "--csv", "cut"], dir.path());
    assert!(!o.status.success());
    assert!(stderr(&o).contains("cut.mcap: truncated"), "{}", stderr(&o));
    assert!(!dir.path().join("cut").exists());
}

#[test]
fn import_takes_micrometres_by_either_spelling_and_refuses_implausible_rails() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("um.csv"),
        "position_m;deviation_um\n0;150\n10;-200\n20;50\n",
    )
    .unwrap();
    // µm read as mm: refused, with the fix
    let o = elevib(
        &[
            "import",
            "um.csv",
            "-o",
            "a.mcap",
            "--deviation-column",
            "deviation_um",
        ],
        dir.path(),
    );
    assert!(!o.status.success());
    assert!(stderr(&o).contains("pass --units um"), "{}", stderr(&o));
    for units in ["um", "µm"] {
        let o = elevib(
            &[
                "import",
                "um.csv",
                "-o",
                "a.mcap",
                "--force",
                "--deviation-column",
                "deviation_um",
                "--units",
                units,
            ],
            dir.path(),
        );
        assert!(o.status.success(), "{units}: {}", stderr(&o));
        assert!(
            stdout(&o).contains("max |deviation| 0.2000 mm"),
            "{}",
            stdout(&o)
        );
    }
}

#[test]
fn analyse_says_what_it_used() {
    let dir = tempfile::tempdir().unwrap();
    let survey = format!("{}/samples/survey.csv", env!("CARGO_MANIFEST_DIR"));
    let o = elevib(&["import", &survey, "-o", "s.mcap"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let o = elevib(
        &[
            "analyse",
            "s.mcap",
            "--no-record",
            "--set",
            "ride.samples=100",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.starts_with(
            "scenario: the defaults (the file records no scenario), then --set ride.samples=100\n\
             rail: s.mcap covers [-1.628, 51.838] m; the shoes reach [-1.400, 51.600] m; not used: \
             [-1.628, -1.400) m and (51.600, 51.838] m"
        ),
        "{out}"
    );
    assert!(!out.contains("recorded to"));
    assert_eq!(files_in(dir.path()), ["s.mcap"]);
    let o = elevib(&["analyse", "s.mcap", "--print-config"], dir.path());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["car"]["m"], 1000.0);
}

#[test]
fn every_subcommand_teaches_by_example() {
    let dir = tempfile::tempdir().unwrap();
    for sub in [
        &["simulate"][..],
        &["analyse"],
        &["import"],
        &["inspect"],
        &["campaign"],
        &["campaign", "merge"],
        &["export"],
        &["convert"],
        &["paths"],
    ] {
        let o = elevib(&[sub, &["--help"]].concat(), dir.path());
        assert!(o.status.success());
        let help = stdout(&o);
        assert!(help.contains("Examples:\n  elevib "), "{sub:?}: {help}");
    }
    let o = elevib(&["campaign", "merge", "--help"], dir.path());
    assert!(stdout(&o).contains("checks every run file against its shard's manifest"));
}

#[test]
fn plots_mark_the_joints_and_the_natural_frequencies() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &[
            "simulate",
            "--no-record",
            "--plot",
            "p",
            "--set",
            "ride.samples=100",
            "--set",
            "motion.duration=2",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let names = files_in(&dir.path().join("p"));
    assert_eq!(
        names,
        [
            "acceleration-band.svg",
            "acceleration-spectrum.svg",
            "rail-profile.svg",
            "ride-histogram.svg",
            "shoe-force.svg",
            "sobol-indices.svg"
        ]
    );
    let band = std::fs::read_to_string(dir.path().join("p/acceleration-band.svg")).unwrap();
    assert!(band.contains("upper shoe at a joint") && band.contains("generated rail"));
    let spectrum = std::fs::read_to_string(dir.path().join("p/acceleration-spectrum.svg")).unwrap();
    assert!(
        spectrum.contains("natural frequency 1 0.866 Hz"),
        "{}",
        &spectrum[..500]
    );
    let rail = std::fs::read_to_string(dir.path().join("p/rail-profile.svg")).unwrap();
    assert!(
        rail.contains("joints"),
        "the rail plot's joints have no legend entry"
    );
}

/// Long steps say what they are and how far they are: the expansion's
/// steps (each order solved), Monte Carlo, the ride samples.
#[test]
fn long_steps_report_labelled_progress() {
    let s = elevib::config::Scenario::default()
        .with_overrides(&[
            "montecarlo.samples=64",
            "motion.duration=2",
            "ride.samples=100",
        ])
        .unwrap();
    s.validate().unwrap();
    let model = elevib::model::Model::build(&s.validate().unwrap(), None).unwrap();
    let seen = std::sync::Mutex::new(Vec::new());
    elevib::report::run(&model, &|stage| seen.lock().unwrap().push(stage)).unwrap();
    let seen = seen.into_inner().unwrap();
    let labels: Vec<&str> = seen.iter().map(|s| s.label).collect();
    for want in ["expansion", "Monte Carlo", "ride samples"] {
        assert!(labels.contains(&want), "{labels:?}");
    }
    assert!(seen.iter().all(|s| s.done <= s.total), "{seen:?}");
    let mc: Vec<u64> = seen
        .iter()
        .filter(|s| s.label == "Monte Carlo")
        .map(|s| s.done)
        .collect();
    assert_eq!(mc.iter().max(), Some(&64));
    // without a terminal the bar stays hidden: nothing on stderr
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &["simulate", "--no-record", "--set", "montecarlo.samples=64"],
        dir.path(),
    );
    assert!(o.status.success());
    assert_eq!(stderr(&o), "");
}

#[test]
fn stdout_gives_peaks_in_milli_g_too() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &["simulate", "--no-record", "--set", "ride.samples=100"],
        dir.path(),
    );
    let out = stdout(&o);
    let line = out.lines().find(|l| l.starts_with("peak |a|")).unwrap();
    // 0.53486 m/s² / 9.80665e-3 = 54.5 mg
    assert!(line.contains("0.53486 m/s² (54.5 mg)"), "{line}");
}
