//! Checks of a whole recording beyond its records: the summary against
//! what the data section holds, the chunk index against the chunks, message
//! order, and each message against its channel's JSON Schema.

use super::reader::{Recording, Severity};
use std::collections::BTreeMap;

/// Integrity checks beyond the records themselves: the summary against
/// what the data section holds, message order, and each message against
/// its schema. Adds to `rec.problems`.
pub fn check_consistency(rec: &mut Recording, check_schemas: bool) {
    check_statistics(rec);
    check_chunk_index(rec);
    check_message_order(rec);
    if check_schemas {
        validate_messages(rec);
    }
}

/// The statistics record against the messages and their times.
fn check_statistics(rec: &mut Recording) {
    // the statistics count records: a packed block is one
    let counts = super::unpacking::stored_counts(rec);
    let stored: u64 = counts.values().sum();
    if let Some(stats) = rec.statistics.clone() {
        if rec.truncated.is_none() && stats.message_count != stored {
            rec.problem(
                Severity::Error,
                None,
                format!(
                    "statistics say {} messages, the data section holds {stored}",
                    stats.message_count,
                ),
            );
        }
        for (id, &n) in &stats.channel_message_counts {
            let have = counts.get(id).copied().unwrap_or(0);
            if rec.truncated.is_none() && have != n {
                rec.problem(
                    Severity::Error,
                    None,
                    format!("statistics say channel {id} has {n} messages, found {have}"),
                );
            }
        }
        let stored_times = || {
            rec.messages
                .iter()
                .filter(|m| !rec.packed_records.contains_key(&m.channel_id))
                .map(|m| m.log_time)
                .chain(
                    rec.packed_records
                        .values()
                        .flat_map(|p| p.log_times.iter().copied()),
                )
        };
        if let (Some(first), Some(last)) = (stored_times().min(), stored_times().max())
            && rec.truncated.is_none()
            && (stats.message_start_time != first || stats.message_end_time != last)
        {
            rec.problem(
                Severity::Error,
                None,
                format!(
                    "statistics time range [{}, {}] ns differs from the messages' [{first}, {last}] ns",
                    stats.message_start_time, stats.message_end_time
                ),
            );
        }
    }
}

/// The chunk index against the chunks the data section has.
fn check_chunk_index(rec: &mut Recording) {
    if rec.truncated.is_none() && !rec.chunk_indexes.is_empty() {
        let indexed: Vec<u64> = rec
            .chunk_indexes
            .iter()
            .map(|c| c.chunk_start_offset)
            .collect();
        if indexed != rec.chunk_offsets {
            rec.problem(
                Severity::Error,
                None,
                format!(
                    "chunk index lists chunks at {indexed:?}, the data section has them at {:?}",
                    rec.chunk_offsets
                ),
            );
        }
    }
}

/// Each channel's log times rising.
fn check_message_order(rec: &mut Recording) {
    // elevib writes in time order; other writers may not
    let mut last: BTreeMap<u16, u64> = BTreeMap::new();
    let severity = if rec.library.starts_with("elevib") {
        Severity::Error
    } else {
        Severity::Note
    };
    let mut out_of_order = 0usize;
    for m in &rec.messages {
        if let Some(&prev) = last.get(&m.channel_id)
            && m.log_time < prev
        {
            out_of_order += 1;
        }
        last.insert(m.channel_id, m.log_time);
    }
    if out_of_order > 0 {
        rec.problem(severity, None, format!("{out_of_order} message(s) have a log time earlier than the one before on their channel"));
    }
}

fn validate_messages(rec: &mut Recording) {
    let mut validators: BTreeMap<u16, Result<jsonschema::Validator, String>> = BTreeMap::new();
    let mut found = Vec::new();
    for (i, m) in rec.messages.iter().enumerate() {
        let Some(channel) = rec.channels.get(&m.channel_id) else {
            continue;
        };
        if channel.message_encoding != "json" {
            continue;
        }
        let value: serde_json::Value = match serde_json::from_slice(&m.data) {
            Ok(v) => v,
            Err(e) => {
                found.push(format!("message {i} on {}: not JSON: {e}", channel.topic));
                continue;
            }
        };
        let Some(schema) = rec.schemas.get(&channel.schema_id) else {
            continue;
        };
        if schema.encoding != "jsonschema" {
            continue;
        }
        let validator = validators.entry(channel.schema_id).or_insert_with(|| {
            serde_json::from_slice::<serde_json::Value>(&schema.data)
                .map_err(|e| e.to_string())
                .and_then(|s| jsonschema::validator_for(&s).map_err(|e| e.to_string()))
        });
        match validator {
            Ok(v) => {
                if let Some(e) = v.iter_errors(&value).next() {
                    found.push(format!(
                        "message {i} on {} (log time {} ns) does not match schema {}: {e} at `{}`",
                        channel.topic, m.log_time, schema.name, e.instance_path
                    ));
                }
            }
            Err(e) => found.push(format!(
                "schema {} of {} is not a valid JSON Schema: {e}",
                schema.name, channel.topic
            )),
        }
        if found.len() >= 20 {
            break;
        }
    }
    found.dedup();
    for f in found {
        rec.problem(Severity::Error, None, f);
    }
}
