//! `elevib export --csv`: a recording as one CSV per channel, for
//! spreadsheets and tools that do not read MCAP. Per-step channels become
//! one row per message with the time first; array fields become columns
//! `name[i]`, nested fields `a.b`; a one-message channel of equal-length
//! arrays (the rail profile) becomes one row per element. Units come from
//! the channel's own JSON Schema. Numbers are written in shortest
//! round-trip form, so every f64 reads back bit for bit.

use crate::record::reader::Recording;
use serde_json::Value;
use std::collections::BTreeMap;

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(
        "{file}: damaged: {problem}; export refuses a damaged file (run `elevib inspect {file}`)"
    )]
    Damaged { file: String, problem: String },
    #[error(
        "{file}: truncated ({why}); export refuses a truncated file (`elevib inspect {file}` shows what is intact)"
    )]
    Truncated { file: String, why: String },
    #[error("{file}: message {index} on {topic} is not JSON: {message}")]
    NotJson {
        file: String,
        topic: String,
        index: usize,
        message: String,
    },
}

/// One CSV file: its name in the output folder and its text.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvFile {
    pub name: String,
    pub text: String,
}

/// A file name for a topic: `/response/acceleration` →
/// `response_acceleration.csv`; anything outside `[A-Za-z0-9_.-]` becomes
/// `_` (topics of foreign files are arbitrary text), at most 100 characters.
pub fn file_stem(topic: &str) -> String {
    let mut s: String = topic
        .trim_start_matches('/')
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .take(100)
        .collect();
    if s.is_empty() || s.starts_with('.') {
        s.insert_str(0, "channel");
    }
    s
}

/// Unit symbols a schema description may name.
const UNIT_SYMBOLS: [&str; 14] = [
    "m", "s", "N", "kg", "Pa", "rad", "Hz", "mm", "mg", "ns", "µm", "J", "W",
    // percentage points
    "pp",
];

/// The unit of a schema description: its first parenthesised group that
/// reads as a unit ("Mean (m/s²)." → "m/s²"), or "".
pub fn unit_of(description: &str) -> String {
    let mut rest = description;
    while let Some(open) = rest.find('(') {
        let after = &rest[open + 1..];
        let Some(close) = after.find(')') else { break };
        // "(mg; 1 mg = …)": the unit before any remark
        let inner = after[..close].split([';', ',']).next().unwrap_or("").trim();
        // products and quotients of SI symbols only ("m/s²", "N·m", "kg·m²")
        let unitlike = !inner.is_empty()
            && inner.split(['/', '·']).all(|piece| {
                UNIT_SYMBOLS.contains(&piece.trim_end_matches(['²', '³', '⁴', '⁻', '¹']))
            });
        if unitlike {
            return inner.to_string();
        }
        rest = &after[close + 1..];
    }
    String::new()
}

/// The unit of a flattened column (`accel[3]`, `distribution.max_pkpk.p5`)
/// from the descriptions along its path in the schema, the innermost that
/// names one.
fn column_unit(schema: &Value, column: &str) -> String {
    let mut node = schema;
    let mut unit = String::new();
    for part in column.split('.') {
        let (name, indexed) = match part.find('[') {
            Some(i) => (&part[..i], true),
            None => (part, false),
        };
        let Some(next) = node.get("properties").and_then(|p| p.get(name)) else {
            break;
        };
        node = next;
        let found = node
            .get("description")
            .and_then(Value::as_str)
            .map(unit_of)
            .unwrap_or_default();
        if !found.is_empty() {
            unit = found;
        }
        if indexed {
            // arrays (of arrays) down to their items
            while let Some(items) = node.get("items") {
                node = items;
            }
        }
    }
    unit
}

/// `v` as (column, scalar) pairs: objects by `a.b`, arrays by `name[i]`.
fn flatten(v: &Value, prefix: &str, out: &mut Vec<(String, Value)>) {
    match v {
        Value::Object(map) => {
            for (k, x) in map {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(x, &key, out);
            }
        }
        Value::Array(items) => {
            for (i, x) in items.iter().enumerate() {
                flatten(x, &format!("{prefix}[{i}]"), out);
            }
        }
        scalar => out.push((prefix.to_string(), scalar.clone())),
    }
}

/// A CSV cell: numbers as serde_json writes them (shortest round trip),
/// text as it is (the writer quotes what needs quoting).
fn cell(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Null => String::new(),
        other => other.to_string(),
    }
}

/// The header cells: each column with its unit from the schema.
fn header(schema: &Value, columns: &[String]) -> Vec<String> {
    columns
        .iter()
        .map(|c| {
            let unit = column_unit(schema, c);
            if unit.is_empty() {
                c.clone()
            } else {
                format!("{c} ({unit})")
            }
        })
        .collect()
}

/// Rows as CSV text, quoted where a cell needs it (csv's `Necessary`).
fn csv_text(rows: impl IntoIterator<Item = Vec<String>>) -> String {
    let mut writer = csv::WriterBuilder::new()
        .flexible(true)
        .from_writer(Vec::new());
    for row in rows {
        writer
            .write_record(&row)
            .expect("writing CSV into memory cannot fail");
    }
    let bytes = writer.into_inner().expect("an in-memory CSV flushes");
    String::from_utf8(bytes).expect("CSV of UTF-8 cells is UTF-8")
}

/// One message of equal-length arrays of numbers as one row per element
/// (the arrays of the longest length; the rest of the message in
/// `<stem>_fields.csv`).
fn element_rows(stem: &str, schema: &Value, msg: &Value) -> Option<Vec<CsvFile>> {
    let map = msg.as_object()?;
    let longest = map
        .values()
        .filter_map(|v| v.as_array().map(Vec::len))
        .max()
        .filter(|&n| n > 2)?;
    let (arrays, rest): (Vec<_>, Vec<_>) = map.iter().partition(|(_, v)| {
        v.as_array().is_some_and(|a| {
            a.len() == longest && a.iter().all(|x| !x.is_object() && !x.is_array())
        })
    });
    // a table of samples needs at least two columns of them (the rail's
    // positions and deviations); otherwise the message is one flat row
    if arrays.len() < 2 {
        return None;
    }
    let names: Vec<String> = arrays.iter().map(|(k, _)| (*k).clone()).collect();
    let head = std::iter::once("index".to_string()).chain(header(schema, &names));
    let rows = (0..longest).map(|i| {
        std::iter::once(i.to_string())
            .chain(
                arrays
                    .iter()
                    .map(|(_, v)| cell(&v.as_array().expect("partitioned")[i])),
            )
            .collect()
    });
    let mut files = vec![CsvFile {
        name: format!("{stem}.csv"),
        text: csv_text(std::iter::once(head.collect()).chain(rows)),
    }];
    if !rest.is_empty() {
        let mut flat = Vec::new();
        for (k, v) in rest {
            flatten(v, k, &mut flat);
        }
        let columns: Vec<String> = flat.iter().map(|(c, _)| c.clone()).collect();
        let values: Vec<String> = flat.iter().map(|(_, v)| cell(v)).collect();
        files.push(CsvFile {
            name: format!("{stem}_fields.csv"),
            text: csv_text([header(schema, &columns), values]),
        });
    }
    Some(files)
}

/// Every JSON channel of a recording as CSV. A damaged or truncated file is
/// refused, as `analyse` refuses it.
pub fn csv_files(rec: &Recording, file: &str) -> Result<Vec<CsvFile>, ExportError> {
    if let Some(p) = rec.errors().next() {
        return Err(ExportError::Damaged {
            file: file.to_string(),
            problem: p.message.clone(),
        });
    }
    if let Some(why) = &rec.truncated {
        return Err(ExportError::Truncated {
            file: file.to_string(),
            why: why.clone(),
        });
    }
    let mut out = Vec::new();
    let mut stems: BTreeMap<String, u16> = BTreeMap::new();
    for (&id, channel) in &rec.channels {
        if channel.message_encoding != "json" {
            continue;
        }
        let schema: Value = rec
            .schemas
            .get(&channel.schema_id)
            .and_then(|s| serde_json::from_slice(&s.data).ok())
            .unwrap_or(Value::Null);
        let mut stem = file_stem(&channel.topic);
        if stems.contains_key(&stem) {
            stem = format!("{stem}_{id}");
        }
        stems.insert(stem.clone(), id);
        let messages: Vec<(u64, Value)> = rec
            .messages
            .iter()
            .filter(|m| m.channel_id == id)
            .enumerate()
            .map(|(index, m)| {
                serde_json::from_slice(&m.data)
                    .map(|v| (m.log_time, v))
                    .map_err(|e| ExportError::NotJson {
                        file: file.to_string(),
                        topic: channel.topic.clone(),
                        index,
                        message: e.to_string(),
                    })
            })
            .collect::<Result<_, _>>()?;
        if let [(_, only)] = messages.as_slice()
            && let Some(files) = element_rows(&stem, &schema, only)
        {
            out.extend(files);
            continue;
        }
        out.push(CsvFile {
            name: format!("{stem}.csv"),
            text: per_message_rows(&schema, &messages),
        });
    }
    Ok(out)
}

/// One row per message, `t` (or the log time) first.
fn per_message_rows(schema: &Value, messages: &[(u64, Value)]) -> String {
    let flat: Vec<Vec<(String, Value)>> = messages
        .iter()
        .map(|(_, v)| {
            let mut f = Vec::new();
            flatten(v, "", &mut f);
            f
        })
        .collect();
    let has_t = flat
        .first()
        .is_some_and(|f| f.iter().any(|(c, _)| c == "t"));
    let mut columns: Vec<String> = Vec::new();
    for f in &flat {
        for (c, _) in f {
            if c != "t" && !columns.contains(c) {
                columns.push(c.clone());
            }
        }
    }
    let first = if has_t { "t (s)" } else { "log_time (s)" };
    let head = std::iter::once(first.to_string()).chain(header(schema, &columns));
    let rows = messages.iter().zip(&flat).map(|((log_time, _), f)| {
        let lookup: BTreeMap<&str, &Value> = f.iter().map(|(c, v)| (c.as_str(), v)).collect();
        let time = match lookup.get("t") {
            Some(t) if has_t => cell(t),
            _ => (*log_time as f64 / 1e9).to_string(),
        };
        std::iter::once(time)
            .chain(
                columns
                    .iter()
                    .map(|c| lookup.get(c.as_str()).map_or(String::new(), |v| cell(v))),
            )
            .collect()
    });
    csv_text(std::iter::once(head.collect()).chain(rows))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_come_from_descriptions() {
        assert_eq!(unit_of("Mean (m/s²)."), "m/s²");
        assert_eq!(
            unit_of("SD from the random rail noise (m/s²); 0 in realization mode."),
            "m/s²"
        );
        assert_eq!(unit_of("Moment (N·m)"), "N·m");
        assert_eq!(
            unit_of("Seed of the generator (ChaCha8, one stream per sample)."),
            ""
        );
        assert_eq!(unit_of("Coefficient of variation"), "");
    }

    #[test]
    fn topics_become_safe_file_names() {
        assert_eq!(file_stem("/response/acceleration"), "response_acceleration");
        assert_eq!(file_stem("/../../etc/passwd"), "______etc_passwd");
        assert_eq!(file_stem(""), "channel");
        assert!(file_stem(&"x".repeat(500)).len() <= 100);
    }
}
