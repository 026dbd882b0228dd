//! MCAP recording: round trip, reproducibility, integrity checks, and our
//! reader against the MCAP project's conformance files.

use elevib::config::Scenario;
use elevib::model::Model;
use elevib::record::convert::convert;
use elevib::record::reader::{self, Severity};
use elevib::record::writer::{Encoding, RecordOptions, write_run};
use elevib::record::*;
use elevib::report::Report;
use std::path::PathBuf;

fn record(overrides: &[&str]) -> (Vec<u8>, Report) {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    s.validate().unwrap();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let (result, report) = elevib::report::run(&model, &|_| {}).unwrap();
    let opts = RecordOptions {
        record_every: 1,
        command_line: "elevib simulate".into(),
        rail_source: elevib::record::RailSource::Generated,
        extra_metadata: Default::default(),
        encoding: Default::default(),
    };
    let out = write_run(
        std::io::Cursor::new(Vec::new()),
        &model,
        &result,
        &report,
        &opts,
    )
    .unwrap();
    (out.into_inner(), report)
}

#[test]
fn acceleration_reads_back_bit_for_bit_and_runs_are_reproducible() {
    let (bytes, report) = record(&["montecarlo.samples=64", "motion.duration=2"]);
    let mut rec = reader::read(&bytes).unwrap();
    elevib::record::integrity::check_consistency(&mut rec, true);
    assert!(
        rec.truncated.is_none() && rec.problems.is_empty(),
        "{:?}",
        rec.problems
    );
    let back: Vec<AccelerationMsg> = rec
        .topic_messages(RESPONSE_ACCELERATION.topic)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert_eq!(back.len(), report.response.t.len());
    for (n, m) in back.iter().enumerate() {
        assert_eq!(m.mean.to_bits(), report.response.mean[n].to_bits());
        assert_eq!(m.sd.to_bits(), report.response.sd[n].to_bits());
        assert_eq!(m.sd_param.to_bits(), report.response.sd_param[n].to_bits());
        assert_eq!(m.t.to_bits(), report.response.t[n].to_bits());
        assert_eq!(
            rec.topic_messages(RESPONSE_ACCELERATION.topic)
                .nth(n)
                .unwrap()
                .log_time,
            nanos(m.t)
        );
    }
    let mc = report.montecarlo.as_ref().unwrap();
    let back: Vec<MonteCarloMsg> = rec
        .topic_messages(MONTECARLO_ACCELERATION.topic)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert!(
        back.iter()
            .zip(&mc.sd)
            .all(|(m, s)| m.sd.to_bits() == s.to_bits())
    );
    // the recorded scenario is the scenario
    let config: RunConfigMsg =
        serde_json::from_slice(&rec.topic_messages(RUN_CONFIG.topic).next().unwrap().data).unwrap();
    let scenario = Scenario::from_json(&config.scenario_json, "run").unwrap();
    assert_eq!(scenario, report.scenario);
    assert_eq!(config.basis_terms, 16);
    assert_eq!(config.basis_indices.len(), 32);
    assert_eq!(rec.attachments[0].name, SCENARIO_ATTACHMENT);
    assert_eq!(rec.metadata[0].1["scenario_sha256"], config.scenario_sha256);
    assert!(rec.library.starts_with("elevib "));
    // the same scenario gives the same bytes
    let (again, _) = record(&["montecarlo.samples=64", "motion.duration=2"]);
    assert!(bytes == again, "two runs of one scenario differ");
}

#[test]
fn every_message_is_written_in_time_order_and_matches_its_schema() {
    let (bytes, _) = record(&["stats.mode=process", "motion.duration=1"]);
    let mut rec = reader::read(&bytes).unwrap();
    elevib::record::integrity::check_consistency(&mut rec, true);
    assert!(rec.problems.is_empty(), "{:?}", rec.problems);
    assert!(
        rec.messages
            .windows(2)
            .all(|w| w[0].log_time <= w[1].log_time)
    );
    // both laws side by side, independent of which one the run uses
    let shoe = elevib::model::shoe::HertzShoe::from_config(&Scenario::default().shoe);
    let config: RunConfigMsg =
        serde_json::from_slice(&rec.topic_messages(RUN_CONFIG.topic).next().unwrap().data).unwrap();
    for m in rec.topic_messages(SHOE_FORCES.topic).step_by(97) {
        let f: ShoeForcesMsg = serde_json::from_slice(&m.data).unwrap();
        for (d, nl, lin, used) in [
            (
                f.d_upper_mm,
                f.f_upper_nonlinear_n,
                f.f_upper_linear_n,
                f.f_upper_n,
            ),
            (
                f.d_lower_mm,
                f.f_lower_nonlinear_n,
                f.f_lower_linear_n,
                f.f_lower_n,
            ),
        ] {
            assert!((nl - shoe.force(d * 1e-3)).abs() <= 1e-12 * (1.0 + nl.abs()));
            assert!((lin - config.k_lin_n_per_m * d * 1e-3).abs() <= 1e-9 * (1.0 + lin.abs()));
            assert_eq!(used, nl, "the run uses the nonlinear law");
        }
    }
    let stats = rec.statistics.as_ref().unwrap();
    assert_eq!(stats.message_count as usize, rec.messages.len());
    assert!(
        stats.chunk_count >= 1 && !rec.chunk_indexes.is_empty(),
        "chunked and indexed"
    );
}

/// Each message type's fields are exactly its schema's properties.
#[test]
fn schemas_list_exactly_the_fields_written() {
    let (bytes, _) = record(&["montecarlo.samples=32", "motion.duration=0.5"]);
    let rec = reader::read(&bytes).unwrap();
    for topic in TOPICS {
        let schema: serde_json::Value = serde_json::from_str(topic.schema).unwrap();
        let mut want: Vec<&str> = schema["properties"]
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        want.sort();
        let msg = rec
            .topic_messages(topic.topic)
            .next()
            .unwrap_or_else(|| panic!("{} missing", topic.topic));
        let value: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        let mut got: Vec<&str> = value
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        got.sort();
        assert_eq!(got, want, "{}", topic.topic);
        assert_eq!(schema["type"], "object");
    }
}

#[test]
fn damage_is_found_and_located() {
    let (bytes, _) = record(&["motion.duration=1"]);
    // truncated: messages before the break survive, and the reading says where
    let cut = &bytes[..bytes.len() * 2 / 3];
    let rec = reader::read(cut).unwrap();
    let why = rec.truncated.clone().expect("truncation reported");
    assert!(why.contains("truncated at byte"), "{why}");
    // a flipped byte inside a chunk: the chunk CRC fails, with its offset
    let mut flipped = bytes.clone();
    let full = reader::read(&bytes).unwrap();
    let chunk = full.chunk_offsets[0] as usize;
    flipped[chunk + 200] ^= 0x40;
    let rec = reader::read(&flipped).unwrap();
    let errors: Vec<String> = rec.errors().map(|p| p.message.clone()).collect();
    assert!(
        errors
            .iter()
            .any(|e| e.contains(&format!("chunk at byte {chunk}"))
                && (e.contains("CRC") || e.contains("decompress"))),
        "{errors:?}"
    );
    // not MCAP at all
    let e = reader::read(b"position_m,deviation_mm\n0,0\n").unwrap_err();
    assert!(e.to_string().contains("not an MCAP file"));
}

/// Offset of the last record with opcode `op` (walking the file's own
/// record framing: opcode, u64 length, body).
fn last_record(bytes: &[u8], op: u8) -> usize {
    let mut pos = 8;
    let mut found = None;
    while pos + 9 <= bytes.len() - 8 {
        if bytes[pos] == op {
            found = Some(pos);
        }
        pos += 9 + u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
    }
    found.expect("record present")
}

#[test]
fn section_crcs_are_checked_and_the_rest_is_still_read() {
    let (bytes, _) = record(&["motion.duration=0.5"]);
    let whole = reader::read(&bytes).unwrap();
    assert!(whole.problems.is_empty() && whole.truncated.is_none());
    // the data end's CRC field: the data section CRC fails at the data end,
    // and the summary after it is read all the same
    let data_end = last_record(&bytes, 0x0F);
    let mut damaged = bytes.clone();
    damaged[data_end + 9] ^= 0x01;
    let rec = reader::read(&damaged).unwrap();
    let errors: Vec<(Option<u64>, String)> = rec
        .errors()
        .map(|p| (p.offset, p.message.clone()))
        .collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].1.contains("data section CRC failed"),
        "{errors:?}"
    );
    assert_eq!(errors[0].0, Some(data_end as u64));
    assert!(rec.statistics.is_some() && rec.truncated.is_none());
    assert_eq!(rec.messages.len(), whole.messages.len());
    // the footer's summary CRC field
    let footer = last_record(&bytes, 0x02);
    let mut damaged = bytes.clone();
    damaged[footer + 9 + 16] ^= 0x01;
    let rec = reader::read(&damaged).unwrap();
    let errors: Vec<String> = rec.errors().map(|p| p.message.clone()).collect();
    assert!(
        errors.len() == 1 && errors[0].contains("summary section CRC failed"),
        "{errors:?}"
    );
    assert!(rec.truncated.is_none(), "{:?}", rec.truncated);
    // a file cut inside its first record header: said from byte 8, after the magic
    let rec = reader::read(&bytes[..11]).unwrap();
    assert_eq!(
        rec.truncated.as_deref(),
        Some("truncated at byte 8 of 11: 3 bytes remain, too few for a record header")
    );
    // a length field near u64::MAX is a truncation said in the file's terms
    let mut huge = bytes.clone();
    huge[data_end + 1..data_end + 9].copy_from_slice(&(u64::MAX - 3).to_le_bytes());
    let rec = reader::read(&huge).unwrap();
    let why = rec.truncated.expect("reported");
    assert!(
        why.contains(&format!("truncated at byte {data_end}")) && why.contains("declares"),
        "{why}"
    );
}

fn conformance_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("ELEVIB_MCAP_CONFORMANCE")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/mcap-conformance")
        });
    if dir.is_dir() {
        Some(dir)
    } else if std::env::var_os("CI").is_some() {
        panic!(
            "the MCAP conformance files are missing at {}",
            dir.display()
        );
    } else {
        eprintln!(
            "skipping: no MCAP conformance files at {} (set ELEVIB_MCAP_CONFORMANCE)",
            dir.display()
        );
        None
    }
}

/// Every conformance file reads without error and yields exactly the
/// messages (channel, sequence, times, bytes) its .json lists.
#[test]
fn conformance_files_read_exactly() {
    let Some(dir) = conformance_dir() else { return };
    let mut checked = 0;
    for group in std::fs::read_dir(&dir).unwrap() {
        let group = group.unwrap().path();
        if !group.is_dir() {
            continue;
        }
        for entry in std::fs::read_dir(&group).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "mcap") {
                continue;
            }
            let bytes = std::fs::read(&path).unwrap();
            let mut rec =
                reader::read(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            elevib::record::integrity::check_consistency(&mut rec, true);
            assert!(
                rec.truncated.is_none(),
                "{}: {:?}",
                path.display(),
                rec.truncated
            );
            let errors: Vec<_> = rec
                .problems
                .iter()
                .filter(|p| p.severity == Severity::Error)
                .collect();
            assert!(errors.is_empty(), "{}: {errors:?}", path.display());
            let expected: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(path.with_extension("json")).unwrap(),
            )
            .unwrap();
            let want: Vec<(u16, u32, u64, u64, Vec<u8>)> = expected["records"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|r| r["type"] == "Message")
                .map(|r| {
                    let f = |name: &str| {
                        r["fields"]
                            .as_array()
                            .unwrap()
                            .iter()
                            .find(|x| x[0] == name)
                            .unwrap()[1]
                            .clone()
                    };
                    let n = |name: &str| f(name).as_str().unwrap().parse::<u64>().unwrap();
                    let data = f("data")
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|b| b.as_str().unwrap().parse::<u8>().unwrap())
                        .collect();
                    (
                        n("channel_id") as u16,
                        n("sequence") as u32,
                        n("log_time"),
                        n("publish_time"),
                        data,
                    )
                })
                .collect();
            let got: Vec<(u16, u32, u64, u64, Vec<u8>)> = rec
                .messages
                .iter()
                .map(|m| {
                    (
                        m.channel_id,
                        m.sequence,
                        m.log_time,
                        m.publish_time,
                        m.data.clone(),
                    )
                })
                .collect();
            assert_eq!(got, want, "{}", path.display());
            // `elevib convert` keeps everything a foreign file holds
            for encoding in [Encoding::Json, Encoding::Packed] {
                let out = convert(&rec, encoding, std::io::Cursor::new(Vec::new()))
                    .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
                    .into_inner();
                let back = reader::read(&out).unwrap();
                let what = format!("{} as {encoding:?}", path.display());
                assert!(
                    back.errors().next().is_none(),
                    "{what}: {:?}",
                    back.problems
                );
                assert_eq!(back.messages, rec.messages, "{what}");
                assert_eq!(back.channels, rec.channels, "{what}");
                assert_eq!(back.schemas, rec.schemas, "{what}");
                assert_eq!(back.metadata, rec.metadata, "{what}");
                assert_eq!(back.attachments, rec.attachments, "{what}");
                assert_eq!(
                    (&back.library, &back.profile),
                    (&rec.library, &rec.profile),
                    "{what}"
                );
            }
            checked += 1;
        }
    }
    assert!(checked >= 400, "only {checked} conformance files found");
}
