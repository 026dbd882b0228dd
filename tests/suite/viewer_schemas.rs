//! Every channel schema in the shapes a Foxglove-style viewer's JSON
//! Schema reader accepts (Lichtblick 1.28.1's `parseJsonSchema`): a schema
//! it cannot turn into a message definition stops the whole channel, so
//! the ride verdict would never show. Held for the schemas in schemas/
//! and for every schema written into run files of every mode.

use elevib::config::Scenario;
use elevib::model::Model;
use elevib::record::reader;
use elevib::record::writer::{Encoding, RecordOptions, write_run};
use serde_json::Value;
use std::io::Cursor;

const PROPERTY_TYPES: [&str; 6] = ["boolean", "string", "number", "integer", "object", "array"];
const ITEM_TYPES: [&str; 5] = ["boolean", "string", "number", "integer", "object"];

/// Where `node` (a property or array items at `path`) breaks the rules.
fn check_property(node: &Value, path: &str, out: &mut Vec<String>) {
    if let Some(alternatives) = node.get("oneOf") {
        let numeric = alternatives.as_array().is_some_and(|a| {
            a.iter()
                .all(|x| x.get("const").is_some_and(Value::is_number))
        });
        if !numeric {
            out.push(format!(
                "{path}: oneOf with alternatives other than numeric consts"
            ));
        }
        return;
    }
    let kind = match node.get("type") {
        Some(Value::String(t)) if PROPERTY_TYPES.contains(&t.as_str()) => t.as_str(),
        other => {
            out.push(format!("{path}: needs exactly one type, has {other:?}"));
            return;
        }
    };
    if let Some(encoding) = node.get("contentEncoding")
        && !(kind == "string" && encoding == "base64")
    {
        out.push(format!(
            "{path}: contentEncoding {encoding} (only base64 strings)"
        ));
    }
    match kind {
        "object" => check_object(node, path, out),
        "array" => {
            let items = &node["items"];
            match items.get("type").and_then(Value::as_str) {
                Some(t) if ITEM_TYPES.contains(&t) => {
                    check_property(items, &format!("{path}[]"), out)
                }
                other => out.push(format!(
                    "{path}: items need one type of {ITEM_TYPES:?}, have {other:?}"
                )),
            }
        }
        _ => {}
    }
}

fn check_object(node: &Value, path: &str, out: &mut Vec<String>) {
    if node.get("type").and_then(Value::as_str) != Some("object") {
        out.push(format!("{path}: an object needs \"type\": \"object\""));
    }
    if let Some(props) = node.get("properties").and_then(Value::as_object) {
        for (name, child) in props {
            check_property(child, &format!("{path}.{name}"), out);
        }
    }
}

pub fn violations(schema: &Value, name: &str) -> Vec<String> {
    let mut out = Vec::new();
    check_object(schema, name, &mut out);
    out
}

/// The rules can fail: the two schemas the viewer refused before they
/// were changed, and the other shapes its reader refuses.
#[test]
fn the_rules_refuse_what_the_viewer_refuses() {
    for (bad, why) in [
        (
            r#"{"type":"object","properties":{"order_requested":{"oneOf":[{"type":"integer"},{"const":"auto"}]}}}"#,
            "oneOf",
        ),
        (
            r#"{"type":"object","properties":{"weighting":{"enum":["wd","none"]}}}"#,
            "exactly one type",
        ),
        (
            r#"{"type":"object","properties":{"x":{"type":["number","null"]}}}"#,
            "exactly one type",
        ),
        (
            r#"{"type":"object","properties":{"x":{"type":"array","items":{"type":"array","items":{"type":"number"}}}}}"#,
            "items need",
        ),
        (
            r#"{"properties":{"x":{"type":"number"}}}"#,
            "\"type\": \"object\"",
        ),
        (
            r#"{"type":"object","properties":{"x":{"type":"string","contentEncoding":"hex"}}}"#,
            "contentEncoding",
        ),
    ] {
        let v = violations(&serde_json::from_str(bad).unwrap(), "t");
        assert!(v.iter().any(|m| m.contains(why)), "{bad}: {v:?}");
    }
    let good = r#"{"type":"object","properties":{"a":{"type":"array","items":{"type":"object","properties":{"b":{"type":"string"}}}},"c":{"oneOf":[{"const":1},{"const":2}]}}}"#;
    assert!(violations(&serde_json::from_str(good).unwrap(), "t").is_empty());
}

/// Every channel schema in schemas/, and schemas/ holds nothing else but
/// the four files users and scripts write or read outside a viewer (the
/// scenario, the report, campaign files and manifests keep their unions:
/// `pce.order` is a number or "auto" in a file a person writes).
#[test]
fn every_channel_schema_in_schemas_is_readable_by_the_viewer() {
    let dir = format!("{}/schemas", env!("CARGO_MANIFEST_DIR"));
    let not_channels = [
        "scenario.schema.json",
        "report.schema.json",
        "campaign.schema.json",
        "manifest.schema.json",
    ];
    let mut channels = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        if !name.ends_with(".schema.json") || not_channels.contains(&name.as_str()) {
            continue;
        }
        let text = std::fs::read_to_string(format!("{dir}/{name}")).unwrap();
        assert!(
            elevib::record::measured::all_topics()
                .iter()
                .any(|t| t.schema == text),
            "{name} is no channel's schema: add it to the channels or to not_channels"
        );
        let v = violations(&serde_json::from_str(&text).unwrap(), &name);
        assert!(v.is_empty(), "{v:#?}");
        channels += 1;
    }
    assert_eq!(channels, elevib::record::measured::all_topics().len());
}

fn run_file(overrides: &[&str], encoding: Encoding) -> Vec<u8> {
    let s = Scenario::default().with_overrides(overrides).unwrap();
    let model = Model::build(&s.validate().unwrap(), None).unwrap();
    let (result, report) = elevib::report::run(&model, &|_| {}).unwrap();
    let opts = RecordOptions {
        record_every: 1,
        command_line: "elevib simulate".into(),
        encoding,
        ..Default::default()
    };
    write_run(Cursor::new(Vec::new()), &model, &result, &report, &opts)
        .unwrap()
        .into_inner()
}

/// The schemas a run file carries, in every mode: realization, Monte
/// Carlo, process mode, collocation with random shoe parameters, and the
/// packed encoding's JSON channels.
#[test]
fn every_schema_written_into_a_run_file_is_readable_by_the_viewer() {
    let short = "motion.duration=1.5";
    for (overrides, encoding) in [
        (vec![short], Encoding::Json),
        (vec![short, "montecarlo.samples=50"], Encoding::Json),
        (
            vec![short, "stats.mode=process", "ride.samples=100"],
            Encoding::Json,
        ),
        (
            vec![
                short,
                "pce.method=collocation",
                "random.shoe_E.cv=0.1",
                "pce.order=auto",
            ],
            Encoding::Json,
        ),
        (vec![short, "montecarlo.samples=50"], Encoding::Packed),
    ] {
        let bytes = run_file(&overrides, encoding);
        let rec = reader::read(&bytes).unwrap();
        let mut checked = 0;
        for schema in rec.schemas.values() {
            if schema.encoding != "jsonschema" {
                continue;
            }
            let value: Value = serde_json::from_slice(&schema.data).unwrap();
            let v = violations(&value, &schema.name);
            assert!(v.is_empty(), "{overrides:?}: {v:#?}");
            checked += 1;
        }
        assert!(checked >= 8, "{overrides:?}: {checked} schemas");
    }
}

/// A run file written before these schemas changed (the number in
/// `order_requested`, no `verdict`, no `indices`) still reads, checks and
/// decodes into today's message types.
#[test]
fn a_run_file_of_the_earlier_schemas_still_reads() {
    use elevib::record::{RESPONSE_SUMMARY, SENSITIVITY_SOBOL, SobolMsg, SummaryMsg};
    let bytes = include_bytes!("../data/run-before-viewer-schemas.mcap");
    let mut rec = reader::read(bytes).unwrap();
    elevib::record::integrity::check_consistency(&mut rec, true);
    assert!(rec.problems.is_empty(), "{:?}", rec.problems);
    let summary: SummaryMsg = serde_json::from_slice(
        &rec.topic_messages(RESPONSE_SUMMARY.topic)
            .next()
            .unwrap()
            .data,
    )
    .unwrap();
    assert_eq!(summary.expansion.order_requested, Value::from(3));
    assert!(summary.verdict.is_empty());
    let sobol: Vec<SobolMsg> = rec
        .topic_messages(SENSITIVITY_SOBOL.topic)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect();
    assert_eq!(sobol.len(), 51);
    assert!(
        sobol
            .iter()
            .all(|m| m.indices.is_empty() && m.variables.len() == 2)
    );
}
