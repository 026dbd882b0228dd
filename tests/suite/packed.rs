//! The packed encoding end to end: run files packed while simulated and
//! packed afterwards are the same bytes, unpack to the very bytes of the
//! JSON file, read the same everywhere, and the default run fits 1.2 MB.

use super::util::{elevib, stdout};
use elevib::config::Scenario;
use elevib::model::Model;
use elevib::record::convert::convert;
use elevib::record::reader::{self, Recording};
use elevib::record::writer::{Encoding, RecordOptions, write_run};
use std::io::Cursor;

fn run_files(overrides: &[&str], record_every: usize) -> (Vec<u8>, Vec<u8>) {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let (result, report) = elevib::report::run(&model, &|_| {}).unwrap();
    let write = |encoding| {
        let opts = RecordOptions {
            record_every,
            command_line: "elevib simulate".into(),
            encoding,
            ..Default::default()
        };
        write_run(Cursor::new(Vec::new()), &model, &result, &report, &opts)
            .unwrap()
            .into_inner()
    };
    (write(Encoding::Json), write(Encoding::Packed))
}

fn read_checked(bytes: &[u8]) -> Recording {
    let mut rec = reader::read(bytes).unwrap();
    elevib::record::integrity::check_consistency(&mut rec, true);
    assert!(
        rec.truncated.is_none() && rec.problems.is_empty(),
        "{:?}",
        rec.problems
    );
    rec
}

fn converted(bytes: &[u8], encoding: Encoding) -> Vec<u8> {
    convert(&read_checked(bytes), encoding, Cursor::new(Vec::new()))
        .unwrap()
        .into_inner()
}

/// Both directions byte for byte, and the same messages read from both.
fn assert_lossless(json: &[u8], packed: &[u8], what: &str) {
    assert!(
        converted(packed, Encoding::Json) == json,
        "{what}: unpacked ≠ JSON run"
    );
    assert!(
        converted(json, Encoding::Packed) == packed,
        "{what}: packed ≠ packed run"
    );
    let (a, b) = (read_checked(json), read_checked(packed));
    assert_eq!(a.messages, b.messages, "{what}");
    assert_eq!(a.metadata, b.metadata, "{what}");
    assert_eq!(a.attachments, b.attachments, "{what}");
    assert!(
        b.packed_records.len() >= 4,
        "{what}: per-step channels are packed"
    );
    assert!(a.packed_records.is_empty());
}

#[test]
fn the_default_run_packs_within_1_2_mb_and_unpacks_to_its_json_file() {
    let (json, packed) = run_files(&[], 1);
    // the target for an archived default run; measured 1 189 183 B (zstd
    // level 3), so a change that costs more than 0.9 % of the file fails here
    assert!(packed.len() <= 1_200_000, "{} bytes", packed.len());
    assert!(
        packed.len() * 4 < json.len(),
        "{} vs {}",
        packed.len(),
        json.len()
    );
    assert_lossless(&json, &packed, "default");
}

#[test]
fn every_kind_of_run_packs_losslessly() {
    for (overrides, every) in [
        (&["montecarlo.samples=200", "motion.duration=1.5"][..], 1),
        (&["stats.mode=process", "motion.duration=1"][..], 1),
        (&["random.shoe_E.cv=0.05", "motion.duration=1"][..], 1),
        (&["shoe.model=linear", "motion.duration=1"][..], 7),
        (&["pce.method=collocation", "motion.duration=0.5"][..], 1),
        (&["motion.duration=0.05"][..], 1),
    ] {
        let (json, packed) = run_files(overrides, every);
        assert!(packed.len() < json.len(), "{overrides:?}");
        assert_lossless(&json, &packed, &format!("{overrides:?}"));
    }
}

#[test]
fn the_command_line_packs_inspects_analyses_exports_and_converts_back() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let short = ["--set", "motion.duration=1", "--quiet"];
    let args = |extra: &[&'static str]| [&["simulate"][..], &short, extra].concat();
    assert!(elevib(&args(&["-o", "j.mcap"]), d).status.success());
    let o = elevib(&args(&["-o", "p.mcap", "--encoding", "packed"]), d);
    assert!(o.status.success(), "{o:?}");
    let inspect = elevib(&["inspect", "p.mcap"], d);
    assert!(inspect.status.success());
    assert!(stdout(&inspect).contains("packed"), "{}", stdout(&inspect));
    let o = elevib(&["convert", "p.mcap", "-o", "back.mcap"], d);
    assert!(o.status.success(), "{o:?}");
    assert!(
        std::fs::read(d.join("back.mcap")).unwrap() == std::fs::read(d.join("j.mcap")).unwrap()
    );
    for f in ["j", "p"] {
        let o = elevib(
            &[
                "analyse",
                &format!("{f}.mcap"),
                "--no-record",
                "--quiet",
                "--report",
                &format!("{f}.json"),
            ],
            d,
        );
        assert!(o.status.success(), "{o:?}");
        let o = elevib(
            &["export", &format!("{f}.mcap"), "--csv", &format!("{f}-csv")],
            d,
        );
        assert!(o.status.success(), "{o:?}");
    }
    let report = |f: &str| {
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(d.join(f)).unwrap()).unwrap();
        v.as_object_mut().map(|o| o.remove("input"));
        v
    };
    assert_eq!(
        report("j.json"),
        report("p.json"),
        "analyse reads both alike"
    );
    for csv in super::util::files_in(&d.join("j-csv")) {
        assert!(
            std::fs::read(d.join("j-csv").join(&csv)).unwrap()
                == std::fs::read(d.join("p-csv").join(&csv)).unwrap(),
            "{csv}"
        );
    }
    let o = elevib(&["convert", "p.mcap", "-o", "p.mcap", "--force"], d);
    assert!(!o.status.success(), "the input is never the output");
    assert!(std::fs::read(d.join("p.mcap")).unwrap().len() > 1000);
}

#[test]
fn a_damaged_block_is_an_error_naming_its_channel() {
    let (_, packed) = run_files(&["motion.duration=0.2"], 1);
    let mut rec = read_checked(&packed);
    // rewrite the file with one block's planes cut short
    let id = *rec.packed_records.keys().next().unwrap();
    let topic = rec.channels[&id].topic.clone();
    let messages: Vec<_> = rec
        .messages
        .iter()
        .filter(|m| m.channel_id == id)
        .cloned()
        .collect();
    let inputs: Vec<elevib::record::packed::Message> = messages.iter().map(Into::into).collect();
    let mut block = elevib::record::packed::pack(&inputs).unwrap();
    block.truncate(block.len() - 3);
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
    let ch = w
        .add_channel(
            schema,
            &topic,
            elevib::record::packed::PACKED_ENCODING,
            &Default::default(),
        )
        .unwrap();
    w.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 1,
            log_time: 0,
            publish_time: 0,
        },
        &block,
    )
    .unwrap();
    w.finish().unwrap();
    let bytes = w.into_inner().into_inner();
    rec = reader::read(&bytes).unwrap();
    let errors: Vec<_> = rec.errors().map(|p| p.message.clone()).collect();
    assert!(
        errors
            .iter()
            .any(|e| e.contains(&topic) && e.contains("does not decode")),
        "{errors:?}"
    );
    assert!(rec.messages.is_empty());
}

/// A foreign file: a JSON channel whose messages change shape stays JSON
/// (on a twin channel of its topic), one whose messages share a shape is
/// packed, and every message reads back as it was.
#[test]
fn foreign_json_channels_pack_where_they_can_and_lose_nothing() {
    let mut w = mcap::Writer::new(Cursor::new(Vec::new())).unwrap();
    let schema = w.add_schema("s", "jsonschema", b"{}").unwrap();
    let none = Default::default();
    let even = w.add_channel(schema, "/even", "json", &none).unwrap();
    let uneven = w.add_channel(schema, "/uneven", "json", &none).unwrap();
    let other = w.add_channel(schema, "/cbor", "cbor", &none).unwrap();
    let mut sequence = 0;
    for i in 0..40u64 {
        let texts = [
            (even, format!(r#"{{"t":{}.5,"v":[{}, 2]}}"#, i, i * i)),
            (
                uneven,
                format!(r#"{{"v":[{}]}}"#, "1.5,".repeat(i as usize % 3) + "0.5"),
            ),
            (other, format!("{i}")),
        ];
        for (channel, text) in texts {
            sequence += 1;
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence,
                log_time: i,
                publish_time: i,
            };
            w.write_to_known_channel(&header, text.as_bytes()).unwrap();
        }
    }
    w.finish().unwrap();
    let original = w.into_inner().into_inner();
    let rec = read_checked(&original);
    let packed = converted(&original, Encoding::Packed);
    let back = read_checked(&packed);
    let by_topic = |r: &Recording, topic: &str| -> Vec<(u32, Vec<u8>)> {
        r.topic_messages(topic)
            .map(|m| (m.sequence, m.data.clone()))
            .collect()
    };
    for topic in ["/even", "/uneven", "/cbor"] {
        assert_eq!(by_topic(&rec, topic), by_topic(&back, topic), "{topic}");
        assert_eq!(by_topic(&rec, topic).len(), 40);
    }
    let packed_topics: Vec<&str> = back
        .packed_records
        .keys()
        .map(|id| back.channels[id].topic.as_str())
        .collect();
    assert!(packed_topics.contains(&"/even"), "{packed_topics:?}");
    // "/uneven" was given a packed channel, but its block went to a JSON twin
    let uneven_ids: Vec<_> = back
        .channels
        .iter()
        .filter(|(_, c)| c.topic == "/uneven")
        .collect();
    assert_eq!(uneven_ids.len(), 2, "{uneven_ids:?}");
    assert!(
        back.channels
            .values()
            .any(|c| c.topic == "/cbor" && c.message_encoding == "cbor")
    );
    assert!(!back.packed_records.contains_key(&other));
}
