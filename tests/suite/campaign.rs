//! Campaigns at the process boundary: shards, resume, kills, bad input.

use crate::util::elevib;
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn manifest(path: &Path) -> Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

fn runs(m: &Value) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = m["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["name"].as_str().unwrap().to_string(),
                r["sha256"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    v.sort();
    v
}

const SMALL: &str = r#"{
  "name": "small",
  "base": {"motion": {"duration": 0.6}},
  "sweep": {"rail.scale": [1, 0.5], "shoe.model": ["nonlinear", "linear"]},
  "runs": [{"name": "a"}, {"name": "mc", "set": {"montecarlo.samples": 40}}],
  "studies": [{"title": "shoe", "kind": "shoe_law", "runs": ["a_rail.scale-1_shoe.model-nonlinear", "a_rail.scale-1_shoe.model-linear"]}]
}"#;

#[test]
fn shards_together_equal_one_unsharded_run_and_resume_skips_done_runs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("c.json"), SMALL).unwrap();
    let o = elevib(
        &["campaign", "c.json", "-o", "whole", "--jobs", "2", "-q"],
        d,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let whole = manifest(&d.join("whole/manifest.json"));
    assert_eq!(runs(&whole).len(), 8);
    let schema: Value = serde_json::from_str(
        &std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("schemas/manifest.schema.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let v = jsonschema::validator_for(&schema).unwrap();
    let errors: Vec<String> = v
        .iter_errors(&whole)
        .map(|e| format!("{e} at {}", e.instance_path))
        .collect();
    assert!(errors.is_empty(), "{errors:?}");
    let summary = std::fs::read_to_string(d.join("whole/summary.md")).unwrap();
    assert!(
        summary.contains("| a_rail.scale-0.5_shoe.model-linear |")
            && summary.contains("compare-mean.svg"),
        "{summary}"
    );
    assert!(d.join("whole/compare-sd.svg").exists());
    // three shards in separate folders (separate machines), then merged
    for i in 0..3 {
        let shard = format!("{i}/3");
        let out = format!("shard{i}");
        let o = elevib(
            &["campaign", "c.json", "-o", &out, "--shard", &shard, "-q"],
            d,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let o = elevib(&["campaign", "merge", "shard0", "shard1", "shard2"], d);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let merged = manifest(&d.join("shard0/manifest.json"));
    assert_eq!(runs(&merged), runs(&whole), "same names, same sha256");
    for (name, _) in runs(&whole) {
        let a = std::fs::read(d.join("whole").join(format!("{name}.mcap"))).unwrap();
        let b = std::fs::read(d.join("shard0").join(format!("{name}.mcap"))).unwrap();
        assert!(a == b, "{name} differs");
    }
    // resume: nothing to do; a damaged file is re-run
    let o = elevib(&["campaign", "c.json", "-o", "whole", "-q"], d);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(out.contains("0 runs, 8 already done"), "{out}");
    std::fs::write(
        d.join("whole/a_rail.scale-1_shoe.model-linear.mcap"),
        b"damaged",
    )
    .unwrap();
    let o = elevib(&["campaign", "c.json", "-o", "whole", "-q"], d);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(out.contains("1 run, 7 already done"), "{out}");
    assert_eq!(
        runs(&manifest(&d.join("whole/manifest.json"))),
        runs(&whole)
    );
    // a changed base scenario re-runs everything, though names are unchanged
    std::fs::write(d.join("c.json"), SMALL.replace("0.6", "0.5")).unwrap();
    let o = elevib(&["campaign", "c.json", "-o", "whole", "-q"], d);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(out.contains("8 runs, 0 already done"), "{out}");
    // merging an incomplete set of shards is refused
    let o = elevib(&["campaign", "merge", "shard1"], d);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("have no manifest"));
}

#[test]
fn a_killed_campaign_leaves_no_partial_file_under_a_final_name() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(
        d.join("c.json"),
        r#"{"runs": [{"name": "long", "set": {"montecarlo.samples": 400}}]}"#,
    )
    .unwrap();
    // The write-hold hook stops the run with its whole file in the
    // temporary, just before the rename: the kill lands inside the write.
    let flag = d.join("flag");
    let mut child = Command::new(env!("CARGO_BIN_EXE_elevib"))
        .args(["campaign", "c.json", "-o", "out", "-q"])
        .current_dir(d)
        .env(elevib::output::HOLD_BEFORE_RENAME, &flag)
        .spawn()
        .unwrap();
    let start = std::time::Instant::now();
    while !std::fs::read_to_string(&flag).is_ok_and(|t| t.ends_with(".partial")) {
        assert!(child.try_wait().unwrap().is_none(), "finished unheld");
        assert!(start.elapsed().as_secs() < 60);
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let partial = std::fs::read_to_string(&flag).unwrap();
    assert!(
        std::fs::metadata(&partial).unwrap().len() > 100_000,
        "the run is written"
    );
    // SIGKILL: no cleanup code runs
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!d.join("out/long.mcap").exists());
    assert!(!d.join("out/manifest.json").exists());
}

#[test]
fn bad_campaigns_are_refused_before_any_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (text, args, needle) in [
        (
            r#"{"sweep": {"car.mass": [1, 2]}}"#,
            &[][..],
            "unknown key `car.mass`",
        ),
        (
            r#"{"sweep": {"rail.scale": []}}"#,
            &[],
            "`rail.scale` has no values",
        ),
        (
            r#"{"sweep": {"rail.scale": [1]}}"#,
            &["--shard", "3/3"],
            "not of the form i/N",
        ),
        (
            r#"{"sweep": {"rail.scale": [1]}}"#,
            &["--shard", "x"],
            "not of the form i/N",
        ),
        (r#"{"sweep": {"rail.scale": [-1]}}"#, &[], "rail.scale"),
        (r#"{"base": "missing.json"}"#, &[], "missing.json"),
    ] {
        std::fs::write(d.join("c.json"), text).unwrap();
        let mut all = vec!["campaign", "c.json", "-o", "out"];
        all.extend_from_slice(args);
        let o = elevib(&all, d);
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        assert_eq!(o.status.code(), Some(1), "{text}: {err}");
        assert!(err.contains(needle), "{text}: `{needle}` not in {err}");
        assert!(!d.join("out").exists(), "{text}: ran something");
    }
}

#[test]
fn a_failing_run_is_reported_and_the_others_go_on() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // h = 1e308 passes validation but overflows a = ẍ − h·θ̈ to infinity,
    // which the recorder refuses (NaN/∞ never become a silent null).
    std::fs::write(
        d.join("c.json"),
        r#"{"base": {"motion": {"duration": 0.3}}, "runs": [{"name": "ok"}, {"name": "overflow", "set": {"car.observation_height": 1e308}}, {"name": "ok2", "set": {"rail.scale": 0.5}}]}"#,
    )
    .unwrap();
    let o = elevib(&["campaign", "c.json", "-o", "out", "-q"], d);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("run `overflow` failed") && err.contains("not a finite number"),
        "{err}"
    );
    let m = manifest(&d.join("out/manifest.json"));
    assert_eq!(
        runs(&m).iter().map(|r| r.0.as_str()).collect::<Vec<_>>(),
        ["ok", "ok2"]
    );
    assert_eq!(m["failures"][0]["name"], "overflow");
    assert!(d.join("out/ok2.mcap").exists() && !d.join("out/overflow.mcap").exists());
}

/// Found on a real Slurm: array tasks share the campaign's folder, so two
/// shards running at once must not refuse each other; and the merge keeps
/// the campaign file's order, not the names'.
#[test]
fn concurrent_shards_share_a_folder_and_merge_in_campaign_order() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("c.json"),
        r#"{"name": "order",
            "base": {"motion": {"duration": 0.5}, "ride": {"samples": 100}},
            "runs": [{"name": "zeta"}, {"name": "alpha", "set": {"rail.scale": 0.5}},
                     {"name": "mu", "set": {"shoe.model": "linear"}}, {"name": "beta", "set": {"car.m": 900}}]}"#,
    )
    .unwrap();
    let bin = env!("CARGO_BIN_EXE_elevib");
    let shards: Vec<std::process::Child> = (0..2)
        .map(|i| {
            std::process::Command::new(bin)
                .args(["campaign", "c.json", "-o", "out", "--quiet", "--shard"])
                .arg(format!("{i}/2"))
                .current_dir(dir.path())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for child in shards {
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let o = elevib(&["campaign", "merge", "out"], dir.path());
    assert!(o.status.success(), "{}", crate::util::stderr(&o));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out/manifest.json")).unwrap())
            .unwrap();
    let names: Vec<&str> = m["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["zeta", "alpha", "mu", "beta"]);
    let summary = std::fs::read_to_string(dir.path().join("out/summary.md")).unwrap();
    let at = |n: &str| summary.find(&format!("| {n} |")).unwrap();
    assert!(at("zeta") < at("alpha") && at("alpha") < at("mu") && at("mu") < at("beta"));
}

#[test]
fn a_wide_sweep_keeps_its_summary_and_plots_readable() {
    // 3 speeds × 9 CVs: 27 runs, more than are overlaid, 9 series a speed plot
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cvs: Vec<String> = (1..=9).map(|k| format!("{}", 0.005 * k as f64)).collect();
    let text = format!(
        r#"{{"name": "wide", "base": {{"motion": {{"duration": 0.3}}, "ride": {{"window": [0, 0.3], "samples": 100}}}},
            "sweep": {{"motion.speed": [6, 7, 8], "random.l1.cv": [{}]}}}}"#,
        cvs.join(", ")
    );
    std::fs::write(d.join("w.json"), text).unwrap();
    let o = elevib(&["campaign", "w.json", "-o", "out", "-q"], d);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = d.join("out");
    assert_eq!(runs(&manifest(&out.join("manifest.json"))).len(), 27);
    assert!(!out.join("compare-mean.svg").exists() && !out.join("compare-sd.svg").exists());
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("27 runs the mean and SD histories are not overlaid"),
        "{summary}"
    );
    let speed = std::fs::read_to_string(out.join("exceedance-vs-motion-speed.svg")).unwrap();
    let series = speed.matches("random.l1.cv=").count();
    assert_eq!(series, 8, "legend entries of 9 series thinned to 8");
    assert!(out.join("exceedance-vs-random-l1-cv.svg").exists());
    // the rated max pk-pk against each swept value, thinned the same way,
    // with the limit drawn
    let pkpk = std::fs::read_to_string(out.join("pkpk-vs-motion-speed.svg")).unwrap();
    assert_eq!(pkpk.matches("random.l1.cv=").count(), 8);
    assert!(pkpk.contains("limit 15 mg (dashed)") && pkpk.contains("max pk-pk (mg)"));
    assert!(out.join("pkpk-vs-random-l1-cv.svg").exists());
    assert!(summary.contains("pkpk-vs-motion-speed.svg"), "{summary}");
    // its points are each run's P50 and P5–P95 of the rated max pk-pk, in mg
    let m: elevib::campaign::Manifest =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let sweeps = elevib::campaign::pkpk_sweeps(&m);
    let (path, series) = sweeps
        .iter()
        .find(|(p, _)| p == "motion.speed")
        .expect("motion.speed is swept");
    assert_eq!(path, "motion.speed");
    assert_eq!(series.len(), 9, "one series per CV of l1");
    let mg = 9.80665e-3;
    for s in series {
        assert_eq!(s.points.len(), 3, "{}", s.label);
        for &(speed, p50, [p5, p95]) in &s.points {
            let run = m
                .runs
                .iter()
                .find(|r| {
                    r.overrides["motion.speed"].as_f64() == Some(speed)
                        && s.label == format!("random.l1.cv={}", r.overrides["random.l1.cv"])
                })
                .expect("the series' run");
            let ride = run.key_figures.ride.as_ref().unwrap();
            assert_eq!(p50, ride.max_pkpk_p50 / mg);
            assert_eq!([p5, p95], [ride.max_pkpk_p5 / mg, ride.max_pkpk_p95 / mg]);
            assert!(p5 <= p50 && p50 <= p95);
        }
    }
}

#[test]
fn a_packed_campaign_archives_the_same_runs_in_under_half_the_space() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let small: Value = serde_json::from_str(SMALL).unwrap();
    let mut packed = small.clone();
    packed["encoding"] = "packed".into();
    std::fs::write(d.join("json.json"), SMALL).unwrap();
    std::fs::write(d.join("packed.json"), packed.to_string()).unwrap();
    for (file, out) in [("json.json", "j"), ("packed.json", "p")] {
        let o = elevib(&["campaign", file, "-o", out, "-q"], d);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let (j, p) = (
        manifest(&d.join("j/manifest.json")),
        manifest(&d.join("p/manifest.json")),
    );
    let figures = |m: &Value| -> Vec<Value> {
        m["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["key_figures"].clone())
            .collect()
    };
    assert_eq!(figures(&j), figures(&p), "the same runs, the same figures");
    let bytes = |m: &Value| -> u64 {
        m["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["file_bytes"].as_u64().unwrap())
            .sum()
    };
    // short runs: the schemas and summary weigh more than in a 6 s run (4×)
    assert!(
        bytes(&p) * 2 < bytes(&j),
        "{} vs {} bytes",
        bytes(&p),
        bytes(&j)
    );
    // the summaries differ only in the files' sha256 (the last column)
    let summary = |dir: &str| -> Vec<String> {
        std::fs::read_to_string(d.join(dir).join("summary.md"))
            .unwrap()
            .lines()
            .map(|l| match l.contains(".mcap |") {
                true => l.rsplitn(3, '|').nth(2).unwrap().to_string(),
                false => l.to_string(),
            })
            .collect()
    };
    assert_eq!(summary("j"), summary("p"));
    for (name, _) in runs(&j) {
        let file = format!("{name}.mcap");
        let o = elevib(
            &[
                "convert",
                &format!("p/{file}"),
                "-o",
                &format!("{name}.json.mcap"),
            ],
            d,
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            std::fs::read(d.join(format!("{name}.json.mcap"))).unwrap()
                == std::fs::read(d.join("j").join(&file)).unwrap(),
            "{name}: the packed run converts to the JSON run"
        );
    }
}
