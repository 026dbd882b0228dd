//! Packed channels as they are read: each `elevib-packed` block record is
//! replaced by the JSON messages it holds, so every reader of a
//! [`Recording`] sees a packed file exactly as the JSON file it came from.

use super::packed::PACKED_ENCODING;
use super::packed::decode::unpack;
use super::recording::{MessageRecord, Recording, Severity};

/// Unpack every packed block in place; a block that does not decode is an
/// error naming its channel, and its messages are missing.
pub fn expand(rec: &mut Recording) {
    let packed: Vec<u16> = rec
        .channels
        .iter()
        .filter(|(_, c)| c.message_encoding == PACKED_ENCODING)
        .map(|(&id, _)| id)
        .collect();
    if packed.is_empty() {
        return;
    }
    let stored = std::mem::take(&mut rec.messages);
    let mut problems = Vec::new();
    for m in stored {
        if !packed.contains(&m.channel_id) {
            rec.messages.push(m);
            continue;
        }
        let entry = rec.packed_records.entry(m.channel_id).or_default();
        entry.log_times.push(m.log_time);
        match unpack(&m.data) {
            Ok(messages) => rec
                .messages
                .extend(messages.into_iter().map(|u| MessageRecord {
                    channel_id: m.channel_id,
                    sequence: u.sequence,
                    log_time: u.log_time,
                    publish_time: u.publish_time,
                    data: u.data,
                })),
            Err(e) => {
                let topic = rec.channels.get(&m.channel_id).map_or("", |c| &c.topic);
                problems.push(format!(
                    "{topic}: the block at log time {} ns: {e}; its messages are missing",
                    m.log_time
                ));
            }
        }
    }
    for p in problems {
        rec.problem(Severity::Error, None, p);
    }
    for id in &packed {
        rec.packed_records.entry(*id).or_default();
        if let Some(c) = rec.channels.get_mut(id) {
            c.message_encoding = "json".to_string();
        }
    }
    // the order they were written in: elevib numbers every message of a
    // file in turn
    rec.messages.sort_by_key(|m| m.sequence);
}

/// Messages per channel as the file stores them (a packed block is one):
/// what the file's statistics count.
pub(crate) fn stored_counts(rec: &Recording) -> std::collections::BTreeMap<u16, u64> {
    let mut counts = std::collections::BTreeMap::new();
    for m in &rec.messages {
        if !rec.packed_records.contains_key(&m.channel_id) {
            *counts.entry(m.channel_id).or_default() += 1;
        }
    }
    for (&id, p) in &rec.packed_records {
        *counts.entry(id).or_default() += p.log_times.len() as u64;
    }
    counts
}
