//! Every class a mutation fuzzer found against 0.1.0, at the process
//! boundary: sizes a scenario implies, damaged length fields, campaign
//! limits and names, races on one output, kills during a write, closed
//! pipes and messages. Each test fails if its defect comes back.

use crate::util::{elevib, files_in, stderr, stdout};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const SHORT: &str = "motion.duration=0.2";

fn no_panic(o: &std::process::Output) {
    let e = stderr(o);
    assert!(
        !e.contains("panicked") && o.status.code() != Some(101),
        "{e}"
    );
    assert!(o.status.code().is_some(), "killed by a signal: {e}");
}

/// The binary in `dir` with the write-hold test hook on `flag`.
fn spawn_held(args: &[&str], dir: &Path, flag: &Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_elevib"))
        .args(args)
        .current_dir(dir)
        .env(elevib::output::HOLD_BEFORE_RENAME, flag)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until a held write has created `flag`; returns the temporary's path.
fn wait_for_hold(flag: &Path, child: &mut Child) -> PathBuf {
    let start = Instant::now();
    while !flag.exists() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("exited before holding its write: {status}");
        }
        assert!(start.elapsed() < Duration::from_secs(60), "no hold");
        std::thread::sleep(Duration::from_millis(5));
    }
    // the flag is written in one call; wait until it is complete
    loop {
        let text = std::fs::read_to_string(flag).unwrap_or_default();
        if text.ends_with(".partial") {
            return PathBuf::from(text);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn signal(child: &Child, sig: i32) {
    // SAFETY: sending a signal to our own child process.
    assert_eq!(unsafe { libc::kill(child.id() as i32, sig) }, 0);
}

fn partials(dir: &Path) -> Vec<String> {
    files_in(dir)
        .into_iter()
        .filter(|f| f.ends_with(".partial"))
        .collect()
}

#[test]
fn sizes_a_scenario_implies_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    for (set, path) in [
        ("motion.speed=1e300", "motion.speed"),
        ("car.l2=1e100", "car.l2"),
        ("motion.start=1e20", "motion.start"),
        ("rail.grid=1e-300", "rail.grid"),
        ("car.l1=1e9", "car.l1"),
        ("rail.grid=1e-12", "rail.grid"),
    ] {
        let o = elevib(&["simulate", "--no-record", "--set", set], dir.path());
        no_panic(&o);
        assert_eq!(o.status.code(), Some(1), "{set}");
        let e = stderr(&o);
        assert!(e.contains(&format!("`{path}`")), "{set}: {e}");
        assert!(e.contains("at most") || e.contains("beyond"), "{set}: {e}");
    }
    let o = elevib(
        &[
            "simulate",
            "--no-record",
            "--set",
            "stats.mode=process",
            "--set",
            "motion.duration=10000",
        ],
        dir.path(),
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("GiB"), "{}", stderr(&o));
    assert!(files_in(dir.path()).is_empty());
}

/// The top-level records of an MCAP file: (opcode, offset of the opcode).
fn top_records(buf: &[u8]) -> Vec<(u8, usize)> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= buf.len() {
        let op = buf[pos];
        let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap()) as usize;
        out.push((op, pos));
        if op == 0x02 {
            break;
        }
        pos += 9 + len;
    }
    out
}

/// A small MCAP file with lz4 chunks, written by the mcap crate.
fn lz4_file() -> Vec<u8> {
    crate::common::lz4_file(None, 10, b"{}", b"{\"x\": 1}")
}

#[test]
fn damaged_length_fields_are_refused_without_allocating_by_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = elevib(&["simulate", "-o", "run.mcap", "--set", SHORT], d);
    assert!(o.status.success(), "{}", stderr(&o));
    let zstd = std::fs::read(d.join("run.mcap")).unwrap();
    let mut cases: Vec<(&str, Vec<u8>)> = Vec::new();
    for (label, base) in [("lz4", lz4_file()), ("zstd", zstd)] {
        let recs = top_records(&base);
        let chunk = recs.iter().find(|r| r.0 == 0x06).expect("a chunk").1;
        // chunk body: start time, end time, then the uncompressed size
        for size in [u64::MAX, 64 << 30] {
            let mut f = base.clone();
            f[chunk + 9 + 16..chunk + 9 + 24].copy_from_slice(&size.to_le_bytes());
            cases.push((label, f));
        }
        // a schema record's name length (after the u16 id) set to 0xFFFFFFFF
        let schema = recs.iter().find(|r| r.0 == 0x03).expect("a schema").1;
        let mut f = base.clone();
        f[schema + 9 + 2..schema + 9 + 6].copy_from_slice(&u32::MAX.to_le_bytes());
        cases.push((label, f));
    }
    for (k, (label, bytes)) in cases.iter().enumerate() {
        let name = format!("bad-{k}.mcap");
        std::fs::write(d.join(&name), bytes).unwrap();
        for args in [
            vec!["inspect", name.as_str()],
            vec!["inspect", "--json", name.as_str()],
            vec!["analyse", name.as_str(), "-o", "out.mcap"],
        ] {
            // 4 GiB of address space: an allocation sized by the field aborts
            let line = format!(
                "ulimit -v 4194304; exec '{}' {}",
                env!("CARGO_BIN_EXE_elevib"),
                args.join(" ")
            );
            let o = Command::new("sh")
                .args(["-c", &line])
                .current_dir(d)
                .output()
                .unwrap();
            no_panic(&o);
            assert_eq!(o.status.code(), Some(1), "{label} {args:?}: {}", stderr(&o));
            assert!(
                stderr(&o).contains("declares"),
                "{label} {args:?}: {}",
                stderr(&o)
            );
            assert!(!d.join("out.mcap").exists());
        }
    }
}

fn campaign_file(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).unwrap();
}

#[test]
fn campaign_limits_names_and_merge_paths() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    campaign_file(d, "ok.json", r#"{"base": {"motion": {"duration": 0.2}}}"#);
    let o = elevib(
        &["campaign", "ok.json", "-o", "out", "--jobs", "1000000"],
        d,
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("--jobs 1000000 is more than"),
        "{}",
        stderr(&o)
    );

    let paths = [
        "car.m",
        "car.J",
        "car.k",
        "car.c",
        "car.l1",
        "car.l2",
        "rail.scale",
        "rail.seed",
        "motion.speed",
        "shoe.E",
    ];
    let sweep: Vec<String> = paths
        .iter()
        .map(|p| {
            format!(
                "\"{p}\": [{}]",
                (1..=10)
                    .map(|v| v.to_string())
                    .collect::<Vec<_>>()
                    .join(",")
            )
        })
        .collect();
    campaign_file(
        d,
        "huge.json",
        &format!("{{\"sweep\": {{{}}}}}", sweep.join(",")),
    );
    let start = Instant::now();
    let o = elevib(&["campaign", "huge.json", "-o", "out"], d);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("10000000000 runs"), "{}", stderr(&o));
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "expanded before refusing"
    );

    for bad in ["../escaped", "/tmp/elevib-absolute", ".hidden", "a/b", ""] {
        campaign_file(
            d,
            "names.json",
            &format!(
                r#"{{"base": {{"motion": {{"duration": 0.2}}}}, "runs": [{{"name": "{bad}"}}]}}"#
            ),
        );
        let o = elevib(&["campaign", "names.json", "-o", "out"], d);
        no_panic(&o);
        assert_eq!(o.status.code(), Some(1), "{bad}");
        assert!(
            stderr(&o).contains("not a safe file name"),
            "{bad}: {}",
            stderr(&o)
        );
    }
    assert!(!d.join("escaped.mcap").exists());
    assert!(!Path::new("/tmp/elevib-absolute.mcap").exists());
    assert!(!d.join("out").exists(), "nothing was created");

    // merge trusts no file name in a manifest
    std::fs::create_dir(d.join("shard")).unwrap();
    std::fs::write(d.join("victim.mcap"), b"keep me").unwrap();
    let manifest = serde_json::json!({
        "campaign": "c", "elevib_version": "0.1.0", "shard": {"index": 0, "count": 1},
        "runs": [{"name": "x", "overrides": {}, "file": "../victim.mcap", "sha256": "00",
                  "scenario_sha256": "00", "elevib_version": "0.1.0", "wall_time_s": 0.0,
                  "file_bytes": 0, "key_figures": {"peak_abs_mean": 0.0, "peak_sd": 0.0,
                  "mean_cv_at_instants": 0.0, "mean_sd_at_instants": 0.0, "instants": [],
                  "pce_mc_mean_relative": null, "pce_mc_sd_relative": null,
                  "montecarlo_samples": 0}}],
        "failures": [], "studies": []
    });
    std::fs::write(
        d.join("shard/manifest-shard-0-of-1.json"),
        serde_json::to_vec(&manifest).unwrap(),
    )
    .unwrap();
    let o = elevib(&["campaign", "merge", "shard"], d);
    no_panic(&o);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("not a run file name"), "{}", stderr(&o));
    assert_eq!(std::fs::read(d.join("victim.mcap")).unwrap(), b"keep me");
}

#[test]
fn a_run_failing_while_running_is_listed_and_the_others_finish() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // A normal CV just below its limit: about 6 of 10⁵ Monte Carlo samples
    // draw a non-positive l1 or l2, which fails that run mid-way.
    campaign_file(
        d,
        "c.json",
        r#"{"base": {"motion": {"duration": 0.02}},
            "runs": [{"name": "first"},
                     {"name": "unlucky", "set": {"random.l1.cv": 0.2499, "random.l2.cv": 0.2499,
                                                  "montecarlo.samples": 100000}},
                     {"name": "last", "set": {"rail.scale": 0.5}}]}"#,
    );
    let o = elevib(&["campaign", "c.json", "-o", "out", "-q"], d);
    no_panic(&o);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("out/manifest.json")).unwrap()).unwrap();
    let names: Vec<&str> = m["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["first", "last"]);
    assert_eq!(m["failures"][0]["name"], "unlucky");
    let error = m["failures"][0]["error"].as_str().unwrap();
    assert!(error.contains("sample"), "{error}");
    assert!(
        stderr(&o).contains("run `unlucky` failed"),
        "{}",
        stderr(&o)
    );

    // a run whose scenario is out of bounds is refused before any run
    campaign_file(
        d,
        "c2.json",
        r#"{"runs": [{"name": "fine"}, {"name": "wild", "set": {"motion.speed": 1e300}}]}"#,
    );
    let o = elevib(&["campaign", "c2.json", "-o", "out2", "-q"], d);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains("run `wild`") && e.contains("motion.speed"),
        "{e}"
    );
    assert!(!d.join("out2").exists());
}

#[test]
fn a_file_that_appears_while_computing_is_not_replaced() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let flag = d.join("flag");
    let mut first = spawn_held(&["simulate", "-o", "same.mcap", "--set", SHORT], d, &flag);
    wait_for_hold(&flag, &mut first);
    let second = elevib(
        &[
            "simulate",
            "-o",
            "same.mcap",
            "--set",
            SHORT,
            "--set",
            "rail.scale=0.5",
        ],
        d,
    );
    assert!(second.status.success(), "{}", stderr(&second));
    let theirs = std::fs::read(d.join("same.mcap")).unwrap();
    std::fs::remove_file(&flag).unwrap();
    let o = first.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("appeared while this run was computing"),
        "{}",
        stderr(&o)
    );
    assert!(
        !stderr(&o).contains(".partial"),
        "no temporary name: {}",
        stderr(&o)
    );
    assert_eq!(std::fs::read(d.join("same.mcap")).unwrap(), theirs);
    assert!(partials(d).is_empty());
}

#[test]
fn a_kill_during_the_write_leaves_no_final_file_and_the_next_run_clears_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let flag = d.join("flag");
    let mut child = spawn_held(&["simulate", "-o", "run.mcap", "--set", SHORT], d, &flag);
    let partial = wait_for_hold(&flag, &mut child);
    // the whole run is in the temporary now: only the rename is missing
    assert!(std::fs::metadata(&partial).unwrap().len() > 1000);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !d.join("run.mcap").exists(),
        "a killed write left a final file"
    );
    assert_eq!(partials(d).len(), 1);
    std::fs::remove_file(&flag).unwrap();
    let o = elevib(&["simulate", "-o", "run.mcap", "--set", SHORT], d);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("removed") && stderr(&o).contains("no longer running"));
    assert!(partials(d).is_empty());
    assert!(d.join("run.mcap").exists());
}

#[test]
fn ctrl_c_and_sigterm_remove_the_temporary() {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let flag = d.join("flag");
        let mut child = spawn_held(&["simulate", "-o", "run.mcap", "--set", SHORT], d, &flag);
        wait_for_hold(&flag, &mut child);
        signal(&child, sig);
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(130), "signal {sig}");
        assert!(
            partials(d).is_empty(),
            "signal {sig} left {:?}",
            files_in(d)
        );
        assert!(!d.join("run.mcap").exists());
    }
}

#[test]
fn a_killed_campaign_resumes_from_its_manifest_and_a_second_one_is_locked_out() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    campaign_file(
        d,
        "c.json",
        r#"{"base": {"motion": {"duration": 0.2}}, "sweep": {"rail.scale": [0.5, 1.0, 1.5]}}"#,
    );
    let flag = d.join("flag");
    let args = ["campaign", "c.json", "-o", "out", "--jobs", "1", "-q"];
    let mut child = spawn_held(&args, d, &flag);
    // hold 1: the first run's file; hold 2: the manifest listing it;
    // hold 3: the second run's file — killed there
    for _ in 0..2 {
        wait_for_hold(&flag, &mut child);
        std::fs::remove_file(&flag).unwrap();
        while !flag.exists() && child.try_wait().unwrap().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    wait_for_hold(&flag, &mut child);
    // meanwhile a second campaign into the same folder is refused
    let o = elevib(&args, d);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains("in use by another elevib process"),
        "{}",
        stderr(&o)
    );
    child.kill().unwrap();
    child.wait().unwrap();
    std::fs::remove_file(&flag).unwrap();
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(d.join("out/manifest.json")).unwrap()).unwrap();
    assert_eq!(m["runs"].as_array().unwrap().len(), 1, "{m}");
    let o = elevib(&args, d);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("2 runs, 1 already done"),
        "{}",
        stdout(&o)
    );
    assert!(stderr(&o).contains("took over"), "{}", stderr(&o));
    assert!(partials(&d.join("out")).is_empty());
    assert!(!d.join("out/.elevib.lock").exists());
}

#[test]
fn a_closed_stdout_ends_the_process_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let o = elevib(&["simulate", "-o", "run.mcap", "--set", SHORT], d);
    assert!(o.status.success());
    for args in [
        &["simulate", "--print-config"][..],
        &["inspect", "--json", "run.mcap"][..],
        &["simulate", "--no-record", "--set", SHORT][..],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_elevib"))
            .args(args)
            .current_dir(d)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take()); // the reader is gone before anything is printed
        let o = child.wait_with_output().unwrap();
        use std::os::unix::process::ExitStatusExt;
        assert!(
            o.status.code() == Some(0) || o.status.signal() == Some(libc::SIGPIPE),
            "{args:?}: {:?}",
            o.status
        );
        assert!(o.stderr.is_empty(), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn messages_are_short_readable_and_say_each_thing_once() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let said_once = |e: &str| {
        let parts: Vec<&str> = e.trim().split(": ").collect();
        for (i, a) in parts.iter().enumerate() {
            for b in &parts[i + 1..] {
                assert!(a.len() < 12 || a != b, "`{a}` twice in {e}");
            }
        }
    };
    let o = elevib(
        &["simulate", "--no-record", "--set", "rail.length=1e-300"],
        d,
    );
    let e = stderr(&o);
    assert!(e.contains("1e-300") && e.len() < 300, "{e}");
    let long = format!("car.m={}", "7".repeat(40_000));
    let o = elevib(&["simulate", "--no-record", "--set", &long], d);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        e.len() < 400 && e.contains("40000 characters"),
        "{}",
        e.len()
    );
    for set in ["car.m=abc", "pce.order=1.5"] {
        let o = elevib(&["simulate", "--no-record", "--set", set], d);
        let e = stderr(&o);
        assert!(!e.contains("f64") && !e.contains("usize"), "{e}");
        said_once(&e);
    }
    // a huge CSV cell
    let csv = format!("position_m,deviation_mm\n0,0\n1,{}\n", "x".repeat(1 << 20));
    std::fs::write(d.join("s.csv"), csv).unwrap();
    let o = elevib(&["import", "s.csv", "-o", "s.mcap"], d);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1));
    assert!(e.len() < 400 && e.contains("line 3"), "{}", e.len());
    // a campaign override of the wrong type, said once
    campaign_file(d, "c.json", r#"{"sweep": {"car.m": ["heavy"]}}"#);
    let o = elevib(&["campaign", "c.json", "-o", "out"], d);
    let e = stderr(&o);
    assert!(
        e.contains("car.m expects a number in kg (> 0), got 'heavy'"),
        "{e}"
    );
    said_once(&e);
    // not MCAP: said once, and --json still prints JSON
    std::fs::write(d.join("x.mcap"), b"hello").unwrap();
    let o = elevib(&["inspect", "--json", "x.mcap"], d);
    assert_eq!(o.status.code(), Some(1));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON on stdout");
    assert_eq!(v["ok"], false);
    assert!(v["error"].as_str().unwrap().contains("not an MCAP file"));
    let e = stderr(&o);
    assert_eq!(e.matches("not an MCAP file").count(), 1, "{e}");
    let o = elevib(&["analyse", "x.mcap"], d);
    let e = stderr(&o);
    assert_eq!(e.matches("not an MCAP file").count(), 1, "{e}");
}
