//! The JSON Schemas in schemas/ describe what the code reads and writes.

use elevib::config::Scenario;
use serde_json::Value;

fn load(name: &str) -> Value {
    let path = format!("{}/schemas/{name}", env!("CARGO_MANIFEST_DIR"));
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

fn scenario_validator() -> jsonschema::Validator {
    jsonschema::validator_for(&load("scenario.schema.json")).unwrap()
}

#[test]
fn the_default_scenario_validates_against_its_schema() {
    let v = scenario_validator();
    let default = serde_json::to_value(Scenario::default()).unwrap();
    let errors: Vec<String> = v.iter_errors(&default).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{errors:?}");
    assert!(v.is_valid(&serde_json::json!({})));
}

#[test]
fn the_scenario_schema_rejects_what_the_code_rejects() {
    let v = scenario_validator();
    for bad in [
        r#"{"car": {"mass": 1}}"#,
        r#"{"car": {"m": -1}}"#,
        r#"{"random": {"l1": {"dist": "cauchy"}}}"#,
        r#"{"pce": {"order": "three"}}"#,
        r#"{"solver": {"dt": 0}}"#,
    ] {
        let value: Value = serde_json::from_str(bad).unwrap();
        assert!(!v.is_valid(&value), "schema accepts {bad}");
        let code = Scenario::from_json(bad, "t").and_then(|s| s.validate());
        assert!(code.is_err(), "code accepts {bad}");
    }
}

/// Every leaf path of the scenario has a schema entry with a description
/// and the code's default, and the schema has no path the code lacks.
#[test]
fn schema_and_scenario_have_the_same_paths_and_defaults() {
    let schema = load("scenario.schema.json");
    let default = serde_json::to_value(Scenario::default()).unwrap();
    let mut schema_paths = Vec::new();
    fn walk(node: &Value, prefix: &str, out: &mut Vec<(String, Value)>) {
        if let Some(props) = node.get("properties").and_then(Value::as_object) {
            for (k, child) in props {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                walk(child, &p, out);
            }
        } else {
            assert!(
                node.get("description").is_some(),
                "{prefix} has no description"
            );
            out.push((
                prefix.to_string(),
                node.get("default").cloned().unwrap_or(Value::Null),
            ));
        }
    }
    walk(&schema, "", &mut schema_paths);
    let mut code_paths = Scenario::leaf_paths();
    code_paths.sort();
    let mut names: Vec<String> = schema_paths.iter().map(|p| p.0.clone()).collect();
    names.sort();
    assert_eq!(names, code_paths);
    for (path, want) in schema_paths {
        let got = path.split('.').fold(&default, |v, k| &v[k]);
        assert_eq!(got, &want, "default of {path}");
    }
}

fn foxglove_layout() -> Value {
    let path = format!(
        "{}/samples/foxglove-layout.json",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Every message path of the Foxglove layout names a channel elevib writes
/// and a field of its schema.
#[test]
fn foxglove_layout_paths_exist() {
    let layout = foxglove_layout();
    let mut paths = Vec::new();
    for (id, panel) in layout["configById"].as_object().unwrap() {
        if let Some(list) = panel["paths"].as_array() {
            paths.extend(
                list.iter()
                    .map(|p| p["value"].as_str().unwrap().to_string()),
            );
        }
        for key in ["xAxisPath"] {
            if let Some(v) = panel[key]["value"].as_str() {
                paths.push(v.to_string());
            }
        }
        if let Some(t) = panel["topicPath"].as_str() {
            let t = t.split_once('.').map_or(t, |(topic, _)| topic);
            assert!(
                elevib::record::measured::all_topics()
                    .iter()
                    .any(|x| x.topic == t),
                "{id}: {t}"
            );
        }
        assert!(
            layout["layout"].to_string().contains(id.as_str()),
            "{id} not placed"
        );
    }
    assert!(paths.len() >= 10);
    for path in paths {
        // topics hold no '.': `/rail/profile.deviation_mm[:]`,
        // `/sensitivity/sobol.indices[:]{variable=="l2"}.first_order`
        let (topic, rest) = path.split_once('.').unwrap();
        let field = rest.split(['[', '{', '.']).next().unwrap();
        let t = elevib::record::measured::all_topics()
            .into_iter()
            .find(|t| t.topic == topic)
            .unwrap_or_else(|| panic!("{topic}"));
        let schema: Value = serde_json::from_str(t.schema).unwrap();
        assert!(schema["properties"].get(field).is_some(), "{path}");
    }
}

#[test]
fn sample_campaigns_validate_and_expand() {
    let v = jsonschema::validator_for(&load("campaign.schema.json")).unwrap();
    for name in ["paper-studies.json", "speed-sweep.json", "sweep-1000.json"] {
        let path = format!("{}/samples/{name}", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap();
        let value: Value = serde_json::from_str(&text).unwrap();
        let errors: Vec<String> = v.iter_errors(&value).map(|e| e.to_string()).collect();
        assert!(errors.is_empty(), "{name}: {errors:?}");
        let file = elevib::campaign::CampaignFile::parse(&text, name).unwrap();
        let base = match &file.base {
            Some(Value::String(rel)) => {
                let text = std::fs::read_to_string(format!(
                    "{}/samples/{rel}",
                    env!("CARGO_MANIFEST_DIR")
                ))
                .unwrap();
                Scenario::from_json(&text, rel).unwrap()
            }
            _ => Scenario::default(),
        };
        let runs = file.expand(&base, name).unwrap();
        assert!(!runs.is_empty());
        if name == "sweep-1000.json" {
            assert_eq!(runs.len(), 1000, "25 speeds × 40 CVs");
        }
        for study in &file.studies {
            for r in &study.runs {
                assert!(
                    runs.iter().any(|p| &p.name == r),
                    "{name}: study run {r} does not exist"
                );
            }
        }
    }
}

/// The layout's array plot takes its x values from the current message
/// (a viewer pairs "accumulated" x values of every message with the y
/// values of one and draws nothing), and the Monte Carlo series draw on
/// top of the expansion's, thinner, so both show where they agree. The
/// viewer draws a plot's first series on top (seen in Lichtblick 1.28.1:
/// a thin series listed after a thick one vanishes under it), so Monte
/// Carlo comes first.
#[test]
fn foxglove_layout_draws_arrays_and_overlapping_series() {
    let layout = foxglove_layout();
    for (id, panel) in layout["configById"].as_object().unwrap() {
        let paths: Vec<&Value> = panel["paths"]
            .as_array()
            .map_or(Vec::new(), |p| p.iter().collect());
        if paths
            .iter()
            .any(|p| p["value"].as_str().unwrap().ends_with("[:]"))
        {
            assert_eq!(panel["xAxisVal"], "currentCustom", "{id}");
        }
        let mc: Vec<usize> = (0..paths.len())
            .filter(|&i| {
                paths[i]["value"]
                    .as_str()
                    .unwrap()
                    .starts_with("/montecarlo")
            })
            .collect();
        let pce: Vec<usize> = (0..paths.len())
            .filter(|&i| paths[i]["value"].as_str().unwrap().starts_with("/response"))
            .collect();
        if !mc.is_empty() && !pce.is_empty() {
            assert!(
                mc.iter().max() < pce.iter().min(),
                "{id}: Monte Carlo must be listed first (drawn on top)"
            );
            for (&m, &p) in mc.iter().zip(&pce) {
                assert!(
                    paths[m]["lineSize"].as_f64() < paths[p]["lineSize"].as_f64(),
                    "{id}"
                );
                assert_ne!(paths[m]["color"], paths[p]["color"], "{id}");
            }
        }
    }
}

/// Every number a schema describes says its unit — "(m/s²)" — or that it
/// has none: "(dimensionless)", "(count)", "(integer)", "(bytes)", "(unit
/// of the parameter)"; array items may take it from their array.
#[test]
fn every_number_in_every_schema_names_its_unit() {
    const MARKERS: [&str; 5] = [
        "(dimensionless)",
        "(count)",
        "(integer)",
        "(bytes)",
        "(unit of the parameter)",
    ];
    fn says_unit(node: &Value) -> bool {
        let d = node["description"].as_str().unwrap_or("");
        !elevib::export::unit_of(d).is_empty() || MARKERS.iter().any(|m| d.contains(m))
    }
    fn is_number(node: &Value) -> bool {
        match &node["type"] {
            Value::String(t) => t == "number" || t == "integer",
            Value::Array(ts) => ts.iter().any(|t| t == "number" || t == "integer"),
            _ => false,
        }
    }
    fn walk(node: &Value, path: &str, inherited: bool, missing: &mut Vec<String>) {
        if !node.is_object() {
            return;
        }
        if is_number(node) && !inherited && !says_unit(node) {
            missing.push(path.to_string());
        }
        let mine = inherited || says_unit(node);
        if let Some(props) = node["properties"].as_object() {
            for (k, v) in props {
                walk(v, &format!("{path}.{k}"), false, missing);
            }
        }
        walk(&node["items"], &format!("{path}[]"), mine, missing);
        for key in ["oneOf", "anyOf"] {
            for x in node[key].as_array().into_iter().flatten() {
                walk(x, path, mine, missing);
            }
        }
    }
    let mut missing = Vec::new();
    for entry in std::fs::read_dir(format!("{}/schemas", env!("CARGO_MANIFEST_DIR"))).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            let schema: Value =
                serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
            walk(&schema, &name, false, &mut missing);
        }
    }
    assert!(missing.is_empty(), "numbers without a unit: {missing:#?}");
}
