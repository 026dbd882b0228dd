//! The command line at the process boundary: exit codes, messages, files.

use crate::util::{elevib, files_in, stderr, stdout};
use std::path::Path;
use std::process::Output;

fn text(o: &Output) -> (String, String) {
    (stdout(o), stderr(o))
}

#[test]
fn simulate_runs_the_embedded_default_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(&["simulate"], dir.path());
    let (out, err) = text(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        out.contains("time (s)") && out.contains("6.250") && out.contains("peak |a|"),
        "{out}"
    );
    assert_eq!(
        out.lines()
            .filter(|l| l.trim_start().starts_with(|c: char| c.is_ascii_digit()))
            .count(),
        10
    );
}

#[test]
fn print_config_prints_the_resolved_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &["simulate", "--print-config", "--set", "rail.scale=0.5"],
        dir.path(),
    );
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["rail"]["scale"], 0.5);
    assert_eq!(v["car"]["m"], 1000.0);
}

/// Each bad input: exit 1, a message naming the place, no panic, no file.
#[test]
fn bad_configuration_is_reported_and_nothing_is_written() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.json"),
        "{\n  \"car\": {\"m\": 1000,}\n}",
    )
    .unwrap();
    let shapes = [
        ("section.json", r#"{"car": 5}"#),
        ("key.json", r#"{"car": {"mass": 1}}"#),
        ("element.json", r#"{"ride": {"window": ["a", 2]}}"#),
    ];
    for (name, text) in shapes {
        std::fs::write(dir.path().join(name), text).unwrap();
    }
    let cases: [(&[&str], &[&str]); 11] = [
        (&["--set", "car.m=-1"], &["car.m", "> 0"]),
        (&["--set", "car.mass=1"], &["unknown key `car.mass`"]),
        (&["--config", "bad.json"], &["bad.json", "line 2", "column"]),
        (
            &["--set", "car.m=heavy"],
            &["car.m expects a number in kg (> 0), got 'heavy'"],
        ),
        (&["--set", "random.l1.cv=-0.1"], &["random.l1.cv"]),
        (
            &["--set", "random.l1.dist=cauchy"],
            &["random.l1.dist", "normal"],
        ),
        (&["--set", "pce.order=11"], &["pce.order", "at most 10"]),
        (&["--config", "missing.json"], &["missing.json"]),
        // the scenario's shape and the path table's words, not serde's
        (
            &["--config", "section.json"],
            &[
                "section.json: `car` must be an object of {m, J, k, c, l1, l2, observation_height}, got '5'",
            ],
        ),
        (
            &["--config", "key.json"],
            &["key.json: unknown key `car.mass`; known keys here: car.{m, J"],
        ),
        (
            &["--config", "element.json"],
            &["element.json: ride.window expects cruise or [t0, t1] in s"],
        ),
    ];
    let mut inputs = vec!["bad.json"];
    inputs.extend(shapes.map(|(name, _)| name));
    inputs.sort();
    for (args, needles) in cases {
        let mut all = vec!["simulate", "--report", "r.json"];
        all.extend_from_slice(args);
        let o = elevib(&all, dir.path());
        let (_, err) = text(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in {err}");
        }
        assert!(!err.contains("panicked"), "{err}");
        assert!(
            !err.contains("expected struct"),
            "{args:?}: Rust's words in {err}"
        );
        said_once(&err);
        assert_eq!(files_in(dir.path()), inputs, "{args:?} left a file");
    }
}

/// No part of an error line repeats: every error prints its cause or
/// returns it as its source, not both.
fn said_once(err: &str) {
    for line in err.lines().filter(|l| l.starts_with("Error: ")) {
        let parts: Vec<&str> = line.split(": ").map(str::trim).collect();
        for (i, a) in parts.iter().enumerate() {
            let again = parts[i + 1..].iter().any(|b| b == a);
            assert!(a.len() < 8 || !again, "`{a}` twice in {line}");
        }
    }
}

/// A cause under a context is said once: a missing campaign file, a
/// missing scenario file, a damaged run file.
#[test]
fn every_cause_is_said_once() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("cut.mcap"), b"\x89MCAP0\r\n\x01\x00").unwrap();
    for args in [
        &["campaign", "missing.json", "-o", "out"][..],
        &["simulate", "--config", "missing.json"],
        &["inspect", "cut.mcap"],
        &["analyse", "cut.mcap", "-o", "x.mcap"],
        &["analyse", "missing.mcap", "-o", "x.mcap"],
    ] {
        let o = elevib(args, dir.path());
        let (_, err) = text(&o);
        assert_ne!(o.status.code(), Some(0), "{args:?}");
        said_once(&err);
        let os = "No such file or directory";
        assert!(err.matches(os).count() <= 1, "{args:?}: {err}");
    }
}

#[test]
fn bad_arguments_exit_with_two() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(&["simulate", "--no-such-flag"], dir.path());
    assert_eq!(o.status.code(), Some(2));
    let o = elevib(&["simulate", "--set", "car.m"], dir.path());
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).1.contains("path=value"));
}

#[test]
fn report_is_written_whole_and_validates_against_its_schema() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &[
            "simulate",
            "--report",
            "r.json",
            "--set",
            "montecarlo.samples=64",
            "--quiet",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", text(&o).1);
    assert_eq!(
        files_in(dir.path()),
        ["r.json", "run.mcap"],
        "no temporary file left behind"
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("r.json")).unwrap()).unwrap();
    let schema_dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas");
    let load = |n: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(schema_dir.join(n)).unwrap()).unwrap()
    };
    let mut schema = load("report.schema.json");
    // resolve the scenario reference locally
    schema["properties"]["scenario"] = load("scenario.schema.json");
    let v = jsonschema::validator_for(&schema).unwrap();
    let errors: Vec<String> = v
        .iter_errors(&report)
        .map(|e| format!("{e} at {}", e.instance_path))
        .collect();
    assert!(errors.is_empty(), "{errors:?}");
    let steps = report["response"]["t"].as_array().unwrap().len();
    assert_eq!(steps, 6251);
    for key in ["mean", "sd", "sd_param", "sd_exc"] {
        assert_eq!(
            report["response"][key].as_array().unwrap().len(),
            steps,
            "{key}"
        );
    }
    assert_eq!(report["montecarlo"]["samples"], 64);
    assert_eq!(
        report["montecarlo"]["mean"].as_array().unwrap().len(),
        steps
    );
    assert_eq!(
        report["rail"]["position_m"].as_array().unwrap().len(),
        report["rail"]["deviation_mm"].as_array().unwrap().len()
    );
}

#[test]
fn simulate_records_to_run_mcap_and_never_overwrites_silently() {
    let dir = tempfile::tempdir().unwrap();
    let args = ["simulate", "--quiet", "--set", "motion.duration=0.5"];
    let o = elevib(&args, dir.path());
    assert!(o.status.success(), "{}", text(&o).1);
    assert_eq!(files_in(dir.path()), ["run.mcap"]);
    let first = std::fs::read(dir.path().join("run.mcap")).unwrap();
    let o = elevib(&args, dir.path());
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).1.contains("--force"), "{}", text(&o).1);
    let mut forced = args.to_vec();
    forced.push("--force");
    let o = elevib(&forced, dir.path());
    assert!(o.status.success());
    assert_eq!(
        std::fs::read(dir.path().join("run.mcap")).unwrap(),
        first,
        "same scenario, same bytes"
    );
    let o = elevib(
        &[
            "simulate",
            "-q",
            "-o",
            "other.mcap",
            "--record-every",
            "10",
            "--set",
            "motion.duration=0.5",
        ],
        dir.path(),
    );
    assert!(o.status.success());
    let o = elevib(&["inspect", "--json", "other.mcap"], dir.path());
    assert!(o.status.success(), "{}", text(&o).1);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let acc = v["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/response/acceleration")
        .unwrap();
    assert_eq!(acc["messages"], 51, "every 10th of 501 steps, and the last");
    assert_eq!(v["ok"], true);
}

#[test]
fn inspect_reports_damage_with_a_place_and_fails() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &["simulate", "-q", "--set", "motion.duration=0.5"],
        dir.path(),
    );
    assert!(o.status.success());
    let bytes = std::fs::read(dir.path().join("run.mcap")).unwrap();
    std::fs::write(dir.path().join("cut.mcap"), &bytes[..bytes.len() / 2]).unwrap();
    let mut flipped = bytes.clone();
    // the first chunk starts after the header; flip a byte well inside it
    flipped[400] ^= 0x01;
    std::fs::write(dir.path().join("flip.mcap"), &flipped).unwrap();
    std::fs::write(dir.path().join("text.mcap"), "not mcap").unwrap();
    for (file, needle) in [
        ("cut.mcap", "truncated at byte"),
        ("flip.mcap", "chunk at byte"),
        ("text.mcap", "not an MCAP file"),
    ] {
        let o = elevib(&["inspect", file], dir.path());
        let (out, err) = text(&o);
        assert_eq!(o.status.code(), Some(1), "{file}: {out}{err}");
        assert!(
            err.contains(needle) || out.contains(needle),
            "{file}: {out}{err}"
        );
        assert!(!err.contains("panicked"));
    }
    let o = elevib(&["inspect", "run.mcap"], dir.path());
    assert!(o.status.success());
    assert!(text(&o).0.contains("integrity: ok"));
}
