//! Surveys and `analyse`: import, replay, coverage, bad input.

use crate::util::{elevib, stderr, stdout};
use elevib::record::reader;
use elevib::record::{AccelerationMsg, RAIL_PROFILE, RESPONSE_ACCELERATION, RailProfileMsg};
use std::path::Path;

/// An MCAP file with one `/rail/profile` channel of the given schema and one message.
fn one_message_mcap(schema_name: &str, schema: &[u8], data: &[u8]) -> Vec<u8> {
    use mcap::records::MessageHeader;
    let mut out = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new().create(&mut out).unwrap();
    let s = w.add_schema(schema_name, "jsonschema", schema).unwrap();
    let c = w
        .add_channel(s, "/rail/profile", "json", &Default::default())
        .unwrap();
    let header = MessageHeader {
        channel_id: c,
        sequence: 0,
        log_time: 0,
        publish_time: 0,
    };
    w.write_to_known_channel(&header, data).unwrap();
    w.finish().unwrap();
    drop(w);
    out.into_inner()
}

fn accel(path: &Path) -> Vec<AccelerationMsg> {
    let rec = reader::read(&std::fs::read(path).unwrap()).unwrap();
    rec.topic_messages(RESPONSE_ACCELERATION.topic)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect()
}

#[test]
fn analysing_a_run_replays_it_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let o = elevib(
        &[
            "simulate",
            "-q",
            "-o",
            "run.mcap",
            "--set",
            "motion.duration=2",
            "--set",
            "stats.mode=process",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = elevib(
        &[
            "analyse",
            "run.mcap",
            "-q",
            "-o",
            "again.mcap",
            "--plot",
            "plots",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stdout(&o).contains("identical") && stdout(&o).contains("max |Δ| = 0"),
        "{}",
        stdout(&o)
    );
    let (a, b) = (
        accel(&dir.path().join("run.mcap")),
        accel(&dir.path().join("again.mcap")),
    );
    assert_eq!(a, b);
    for svg in [
        "acceleration-band.svg",
        "rail-profile.svg",
        "shoe-force.svg",
    ] {
        let text = std::fs::read_to_string(dir.path().join("plots").join(svg)).unwrap();
        assert!(
            text.starts_with("<svg") && text.contains("polyline"),
            "{svg}"
        );
    }
    // with an override the two are shown side by side
    let o = elevib(
        &[
            "analyse",
            "run.mcap",
            "-q",
            "-o",
            "linear.mcap",
            "--set",
            "shoe.model=linear",
        ],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let out = stdout(&o);
    assert!(
        out.contains("re-run with overrides") && out.contains("recorded mean   re-run mean"),
        "{out}"
    );
    // the analysis records where it came from
    let rec = reader::read(&std::fs::read(dir.path().join("again.mcap")).unwrap()).unwrap();
    let meta = &rec.metadata.iter().find(|m| m.0 == "elevib").unwrap().1;
    assert_eq!(meta["input_file"], "run.mcap");
    assert_eq!(
        meta["input_sha256"],
        elevib::record::sha256_hex(&std::fs::read(dir.path().join("run.mcap")).unwrap())
    );
}

/// A survey written from a run's own rail samples, imported and analysed with
/// the run's scenario, gives the run's response to the rounding of the CSV
/// (deviations to 1e-6 mm: relative error ~1e-6 of the response).
#[test]
fn a_survey_of_a_runs_rail_reproduces_the_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert!(
        elevib(
            &[
                "simulate",
                "-q",
                "-o",
                "run.mcap",
                "--set",
                "motion.duration=3"
            ],
            d
        )
        .status
        .success()
    );
    let rec = reader::read(&std::fs::read(d.join("run.mcap")).unwrap()).unwrap();
    let profile: RailProfileMsg =
        serde_json::from_slice(&rec.topic_messages(RAIL_PROFILE.topic).next().unwrap().data)
            .unwrap();
    let mut csv = String::from("# written from run.mcap\nheight,dev_um\n");
    for (y, dev) in profile.position_m.iter().zip(&profile.deviation_mm) {
        csv.push_str(&format!("{y},{:.3}\n", dev * 1000.0));
    }
    std::fs::write(d.join("survey.csv"), &csv).unwrap();
    let scenario = rec
        .attachments
        .iter()
        .find(|a| a.name == "scenario.json")
        .unwrap();
    std::fs::write(d.join("scenario.json"), &scenario.data).unwrap();
    let o = elevib(
        &[
            "import",
            "survey.csv",
            "-o",
            "survey.mcap",
            "--position-column",
            "height",
            "--deviation-column",
            "dev_um",
            "--units",
            "um",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = elevib(
        &[
            "analyse",
            "survey.mcap",
            "-q",
            "-o",
            "out.mcap",
            "--config",
            "scenario.json",
        ],
        d,
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (a, b) = (accel(&d.join("run.mcap")), accel(&d.join("out.mcap")));
    assert_eq!(a.len(), b.len());
    let peak = a.iter().fold(0.0f64, |m, x| m.max(x.mean.abs()));
    for (x, y) in a.iter().zip(&b) {
        assert!(
            (x.mean - y.mean).abs() < 1e-5 * peak,
            "t {}: {} vs {}",
            x.t,
            x.mean,
            y.mean
        );
        assert!((x.sd - y.sd).abs() < 1e-5 * peak, "t {}", x.t);
    }
    // the import's metadata says where the survey came from
    let s = reader::read(&std::fs::read(d.join("survey.mcap")).unwrap()).unwrap();
    let meta = &s.metadata.iter().find(|m| m.0 == "survey").unwrap().1;
    assert_eq!(meta["source_file"], "survey.csv");
    assert_eq!(meta["units"], "um");
    assert_eq!(meta["points"], profile.position_m.len().to_string());
    assert_eq!(
        meta["source_sha256"],
        elevib::record::sha256_hex(csv.as_bytes())
    );
}

#[test]
fn the_sample_survey_imports_and_analyses() {
    let dir = tempfile::tempdir().unwrap();
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("samples/survey.csv");
    let o = elevib(
        &["import", sample.to_str().unwrap(), "-o", "s.mcap"],
        dir.path(),
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = elevib(&["analyse", "s.mcap", "-q"], dir.path());
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(dir.path().join("s.analysis.mcap").exists());
}

/// Each: exit 1, a message naming the file and the place, no panic, the
/// inputs unchanged, no output left behind.
#[test]
fn bad_input_is_refused_clearly() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    assert!(
        elevib(
            &[
                "simulate",
                "-q",
                "-o",
                "run.mcap",
                "--set",
                "motion.duration=1"
            ],
            d
        )
        .status
        .success()
    );
    let run = std::fs::read(d.join("run.mcap")).unwrap();
    std::fs::write(d.join("cut.mcap"), &run[..run.len() / 2]).unwrap();
    let mut flipped = run.clone();
    flipped[400] ^= 0x10;
    std::fs::write(d.join("flip.mcap"), &flipped).unwrap();
    std::fs::write(d.join("bad.csv"), "position_m,deviation_mm\n0,0\n1,x\n").unwrap();
    std::fs::write(d.join("short.csv"), "position_m,deviation_mm\n0,0\n30,0\n").unwrap();
    assert!(
        elevib(&["import", "short.csv", "-o", "short.mcap"], d)
            .status
            .success()
    );
    // a rail channel with a foreign schema, and one whose message does not fit
    std::fs::write(
        d.join("foreign.mcap"),
        one_message_mcap("foreign.Thing", b"{}", b"{}"),
    )
    .unwrap();
    let bad_profile = br#"{"position_m": "high"}"#;
    std::fs::write(
        d.join("mismatch.mcap"),
        one_message_mcap(
            RAIL_PROFILE.schema_name,
            RAIL_PROFILE.schema.as_bytes(),
            bad_profile,
        ),
    )
    .unwrap();
    let before = |f: &str| std::fs::read(d.join(f)).unwrap();
    let inputs = [
        "run.mcap",
        "cut.mcap",
        "flip.mcap",
        "bad.csv",
        "short.mcap",
        "foreign.mcap",
        "mismatch.mcap",
    ];
    let snapshot: Vec<Vec<u8>> = inputs.iter().map(|f| before(f)).collect();
    let cases: [(&[&str], &[&str]); 9] = [
        (
            &["import", "bad.csv", "-o", "x.mcap"],
            &[
                "bad.csv, line 3, column `deviation_mm`",
                "`x` is not a number",
            ],
        ),
        (
            &["analyse", "bad.csv", "-o", "x.mcap"],
            &["bad.csv", "not an MCAP file"],
        ),
        (
            &["analyse", "cut.mcap", "-o", "x.mcap"],
            &["cut.mcap", "truncated at byte", "--accept-truncated"],
        ),
        (
            &["analyse", "flip.mcap", "-o", "x.mcap"],
            &["flip.mcap", "chunk at byte", "byte"],
        ),
        (
            &["analyse", "short.mcap", "-o", "x.mcap"],
            &["short.mcap", "uncovered", "motion.duration ≤"],
        ),
        (
            &["analyse", "foreign.mcap", "-o", "x.mcap"],
            &[
                "foreign.mcap",
                "foreign.Thing",
                "not an elevib rail profile",
            ],
        ),
        (
            &["analyse", "mismatch.mcap", "-o", "x.mcap"],
            &["mismatch.mcap", "message 0", "rail-profile schema"],
        ),
        (
            &["analyse", "run.mcap", "-o", "x.mcap", "--set", "car.mass=1"],
            &["unknown key `car.mass`"],
        ),
        (
            &["analyse", "run.mcap", "-o", "run.mcap"],
            &["run.mcap exists", "--force"],
        ),
    ];
    for (args, needles) in cases {
        let o = elevib(args, d);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        for n in needles {
            assert!(err.contains(n), "{args:?}: `{n}` not in: {err}");
        }
        assert!(!err.contains("panicked"), "{err}");
        assert!(!d.join("x.mcap").exists(), "{args:?} left an output");
        let leftovers: Vec<_> = std::fs::read_dir(d)
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".partial"))
            .collect();
        assert!(leftovers.is_empty(), "{args:?} left a temporary file");
    }
    for (f, bytes) in inputs.iter().zip(&snapshot) {
        assert_eq!(&before(f), bytes, "{f} was modified");
    }
}

/// Every conformance file gets the clear "no rail profile" answer, listing its topics.
#[test]
fn conformance_files_have_no_rail_profile() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/mcap-conformance");
    if !dir.is_dir() {
        assert!(
            std::env::var_os("CI").is_none(),
            "conformance files missing in CI"
        );
        return;
    }
    let mut n = 0;
    for group in std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().is_dir())
    {
        for f in std::fs::read_dir(group.path())
            .unwrap()
            .filter_map(|e| e.ok())
        {
            let p = f.path();
            if p.extension().is_none_or(|e| e != "mcap") {
                continue;
            }
            let e = elevib::replay::load(&std::fs::read(&p).unwrap(), "f.mcap", "/rail/profile")
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("has no `/rail/profile` channel (its topics: "),
                "{}: {e}",
                p.display()
            );
            n += 1;
        }
    }
    assert!(n >= 400);
    // and one through the command line
    let p = dir.join("OneMessage/OneMessage-ch-chx-mx-pad-rch-rsh-st-sum.mcap");
    let o = elevib(
        &["analyse", p.to_str().unwrap(), "-o", "x.mcap"],
        &std::env::temp_dir(),
    );
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("its topics: example"), "{}", stderr(&o));
}
