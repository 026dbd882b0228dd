//! Reading MCAP files — elevib's own runs, imported surveys, anyone's.
//!
//! A linear walk over the records (chunks decompressed and walked too) that
//! keeps byte offsets, so every problem says where it is: CRCs of chunks,
//! attachments, the data and summary sections (the `mcap` crate checks none
//! of them unless asked); truncation (everything before the break is kept,
//! and the reading says where it stopped); summary and index consistency;
//! and, for `inspect`, every message against its channel's JSON Schema.

use mcap::records::{Record, Statistics};
use std::collections::BTreeMap;

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// A file that cannot be read as MCAP at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    #[error("not an MCAP file: it does not start with the MCAP magic bytes ({len} bytes in all)")]
    NotMcap { len: usize },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// Worth knowing; the file is still sound.
    Note,
    /// The file is damaged or inconsistent.
    Error,
}

/// One integrity finding, with where it is.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Problem {
    pub severity: Severity,
    /// Byte offset of the record concerned, when there is one.
    pub offset: Option<u64>,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct SchemaInfo {
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    pub topic: String,
    pub schema_id: u16,
    pub message_encoding: String,
}

#[derive(Debug, Clone, PartialEq)]
pub struct MessageRecord {
    pub channel_id: u16,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct AttachmentRecord {
    pub name: String,
    pub media_type: String,
    pub data: Vec<u8>,
}

/// Everything read from a file, in file order.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub library: String,
    pub profile: String,
    pub schemas: BTreeMap<u16, SchemaInfo>,
    pub channels: BTreeMap<u16, ChannelInfo>,
    pub messages: Vec<MessageRecord>,
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    pub attachments: Vec<AttachmentRecord>,
    pub statistics: Option<Statistics>,
    pub chunk_indexes: Vec<mcap::records::ChunkIndex>,
    /// Offsets of the chunks found in the data section.
    pub chunk_offsets: Vec<u64>,
    /// Where and why reading stopped early, if it did.
    pub truncated: Option<String>,
    pub problems: Vec<Problem>,
    pub file_len: u64,
}

impl Recording {
    /// Messages of one topic.
    pub fn topic_messages<'a>(
        &'a self,
        topic: &'a str,
    ) -> impl Iterator<Item = &'a MessageRecord> + 'a {
        let ids: Vec<u16> = self
            .channels
            .iter()
            .filter(|(_, c)| c.topic == topic)
            .map(|(&id, _)| id)
            .collect();
        self.messages
            .iter()
            .filter(move |m| ids.contains(&m.channel_id))
    }

    /// Distinct topics, in channel-id order.
    pub fn topics(&self) -> Vec<String> {
        let mut t: Vec<String> = Vec::new();
        for c in self.channels.values() {
            if !t.contains(&c.topic) {
                t.push(c.topic.clone());
            }
        }
        t
    }

    /// Problems that make the content untrustworthy (truncation aside).
    pub fn errors(&self) -> impl Iterator<Item = &Problem> {
        self.problems
            .iter()
            .filter(|p| p.severity == Severity::Error)
    }

    fn problem(&mut self, severity: Severity, offset: Option<u64>, message: String) {
        self.problems.push(Problem {
            severity,
            offset,
            message,
        });
    }
}

fn op_name(op: u8) -> &'static str {
    match op {
        0x01 => "header",
        0x02 => "footer",
        0x03 => "schema",
        0x04 => "channel",
        0x05 => "message",
        0x06 => "chunk",
        0x07 => "message index",
        0x08 => "chunk index",
        0x09 => "attachment",
        0x0A => "attachment index",
        0x0B => "statistics",
        0x0C => "metadata",
        0x0D => "metadata index",
        0x0E => "summary offset",
        0x0F => "data end",
        _ => "unknown",
    }
}

/// One top-level or in-chunk record: opcode, offset, body.
struct RawRecord<'a> {
    op: u8,
    offset: usize,
    body: &'a [u8],
}

/// Split `buf[start..]` into records; returns them and, if the records do
/// not fill the buffer exactly, the offset and reason they stopped.
fn split_records(
    buf: &[u8],
    start: usize,
    stop_after_footer: bool,
) -> (Vec<RawRecord<'_>>, Option<(usize, String)>) {
    let mut out = Vec::new();
    let mut pos = start;
    while pos < buf.len() {
        if buf.len() - pos < 9 {
            return (
                out,
                Some((
                    pos,
                    format!(
                        "{} bytes remain, too few for a record header",
                        buf.len() - pos
                    ),
                )),
            );
        }
        let op = buf[pos];
        let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().expect("8 bytes"));
        let body_start = pos + 9;
        let available = (buf.len() - body_start) as u64;
        if len > available {
            return (
                out,
                Some((
                    pos,
                    format!(
                        "a {} record declares {len} bytes but only {available} remain",
                        op_name(op)
                    ),
                )),
            );
        }
        let end = body_start + len as usize;
        out.push(RawRecord {
            op,
            offset: pos,
            body: &buf[body_start..end],
        });
        pos = end;
        if stop_after_footer && op == 0x02 {
            break;
        }
    }
    (out, None)
}

/// Largest uncompressed chunk accepted (elevib writes chunks of ~1 MiB).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// Decompress a chunk to exactly its declared size. Memory grows with the
/// bytes actually produced, never with the declared size, so a damaged
/// size field cannot make the reader allocate beyond the data.
fn decompress(compression: &str, data: &[u8], size: u64) -> Result<Vec<u8>, String> {
    use std::io::Read;
    if size > MAX_CHUNK_BYTES {
        return Err(format!(
            "it declares {size} uncompressed bytes; at most {MAX_CHUNK_BYTES} are accepted"
        ));
    }
    let mut out = Vec::new();
    let produced = match compression {
        "" => {
            out.extend_from_slice(data);
            Ok(out.len())
        }
        "zstd" => zstd::stream::read::Decoder::with_buffer(data)
            .and_then(|d| d.take(size + 1).read_to_end(&mut out)),
        "lz4" => lz4::Decoder::new(data).and_then(|d| d.take(size + 1).read_to_end(&mut out)),
        other => {
            return Err(format!(
                "unsupported compression `{}`",
                crate::text::clip(other)
            ));
        }
    }
    .map_err(|e| e.to_string())?;
    if produced as u64 != size {
        return Err(format!(
            "it declares {size} uncompressed bytes but holds {}{produced}",
            if produced as u64 > size {
                "more than "
            } else {
                ""
            }
        ));
    }
    Ok(out)
}

/// A cursor over a record body that checks every length field against
/// what remains before anything is sized by it.
struct Fields<'a> {
    body: &'a [u8],
    pos: usize,
}

impl Fields<'_> {
    fn skip(&mut self, n: u64, what: &str) -> Result<(), String> {
        let left = (self.body.len() - self.pos) as u64;
        if n > left {
            return Err(format!(
                "{what} declares {n} bytes but only {left} remain in the record"
            ));
        }
        self.pos += n as usize;
        Ok(())
    }

    fn uint(&mut self, width: usize, what: &str) -> Result<u64, String> {
        let start = self.pos;
        self.skip(width as u64, what)?;
        let mut v = [0u8; 8];
        v[..width].copy_from_slice(&self.body[start..self.pos]);
        Ok(u64::from_le_bytes(v))
    }

    /// A u32-prefixed string or byte array.
    fn prefixed(&mut self, what: &str) -> Result<(), String> {
        let n = self.uint(4, what)?;
        self.skip(n, what)
    }

    /// A u32-prefixed map (byte length, then entries): each string entry checked.
    fn string_map(&mut self, what: &str) -> Result<(), String> {
        let n = self.uint(4, what)?;
        let start = self.pos;
        self.skip(n, what)?;
        self.pos = start;
        let end = start + n as usize;
        while self.pos < end {
            self.prefixed(what)?;
            self.prefixed(what)?;
        }
        Ok(())
    }
}

/// Check the length fields of a record whose parse would allocate by them
/// (strings and byte arrays): each must fit inside the record.
fn check_lengths(op: u8, body: &[u8]) -> Result<(), String> {
    let mut f = Fields { body, pos: 0 };
    match op {
        0x01 => {
            f.prefixed("the profile")?;
            f.prefixed("the library")?;
        }
        0x03 => {
            f.uint(2, "the schema id")?;
            f.prefixed("the schema name")?;
            f.prefixed("the schema encoding")?;
            f.prefixed("the schema data")?;
        }
        0x04 => {
            f.uint(4, "the channel ids")?;
            f.prefixed("the topic")?;
            f.prefixed("the message encoding")?;
            f.string_map("the channel metadata")?;
        }
        0x06 => {
            f.uint(8, "the chunk start time")?;
            f.uint(8, "the chunk end time")?;
            f.uint(8, "the uncompressed size")?;
            f.uint(4, "the uncompressed CRC")?;
            f.prefixed("the compression")?;
            let n = f.uint(8, "the compressed size")?;
            f.skip(n, "the compressed data")?;
        }
        0x08 => {
            f.skip(32, "the chunk index")?;
            let n = f.uint(4, "the message index offsets")?;
            f.skip(n, "the message index offsets")?;
            f.uint(8, "the message index length")?;
            f.prefixed("the compression")?;
        }
        0x09 => {
            f.skip(16, "the attachment times")?;
            f.prefixed("the attachment name")?;
            f.prefixed("the media type")?;
            let n = f.uint(8, "the attachment data")?;
            f.skip(n, "the attachment data")?;
            f.uint(4, "the attachment CRC")?;
        }
        0x0A => {
            f.skip(40, "the attachment index")?;
            f.prefixed("the attachment name")?;
            f.prefixed("the media type")?;
        }
        0x0C => {
            f.prefixed("the metadata name")?;
            f.string_map("the metadata")?;
        }
        0x0D => {
            f.skip(16, "the metadata index")?;
            f.prefixed("the metadata name")?;
        }
        _ => {}
    }
    Ok(())
}

/// `mcap::parse_record` after the length fields are known to fit.
fn parse_checked(op: u8, body: &[u8]) -> Result<Record<'_>, String> {
    check_lengths(op, body)?;
    mcap::parse_record(op, body).map_err(|e| e.to_string())
}

/// Read a whole file. Only a file that is not MCAP at all is an `Err`;
/// damage is listed in `problems` and truncation in `truncated`.
pub fn read(buf: &[u8]) -> Result<Recording, ReadError> {
    if buf.len() < MAGIC.len() || &buf[..8] != MAGIC {
        return Err(ReadError::NotMcap { len: buf.len() });
    }
    let mut rec = Recording {
        file_len: buf.len() as u64,
        ..Recording::default()
    };
    let (records, stop) = split_records(buf, 8, true);
    let mut in_data = true;
    let mut footer_seen = false;
    for r in &records {
        let offset = Some(r.offset as u64);
        match r.op {
            0x0F => {
                in_data = false;
                match parse_checked(r.op, r.body) {
                    Ok(Record::DataEnd(end)) if end.data_section_crc != 0 => {
                        let crc = crc32fast::hash(&buf[..r.offset]);
                        if crc != end.data_section_crc {
                            rec.problem(
                                Severity::Error,
                                offset,
                                format!(
                                    "data section CRC failed (expected {:08X}, got {crc:08X})",
                                    end.data_section_crc
                                ),
                            );
                        }
                    }
                    Ok(_) => {}
                    Err(e) => {
                        rec.problem(Severity::Error, offset, format!("bad data end record: {e}"))
                    }
                }
            }
            0x02 => {
                footer_seen = true;
                check_footer(buf, r, &mut rec);
            }
            0x06 if in_data => read_chunk(r, &mut rec),
            _ => read_record(r.op, r.body, r.offset as u64, in_data, &mut rec),
        }
    }
    if let Some((at, why)) = stop {
        rec.truncated = Some(format!("truncated at byte {at} of {}: {why}", buf.len()));
    } else if !footer_seen {
        rec.truncated = Some(format!(
            "truncated: the file ends at byte {} without a footer",
            buf.len()
        ));
    } else {
        let end = records
            .last()
            .map(|r| r.offset + 9 + r.body.len())
            .unwrap_or(8);
        if buf.len() - end != 8 || &buf[end..] != MAGIC {
            rec.truncated = Some(format!(
                "the footer at byte {} is not followed by the closing magic bytes",
                records.last().map_or(0, |r| r.offset)
            ));
        }
    }
    Ok(rec)
}

fn check_footer(buf: &[u8], r: &RawRecord<'_>, rec: &mut Recording) {
    match parse_checked(r.op, r.body) {
        Ok(Record::Footer(f)) => {
            if f.summary_crc != 0 {
                let start = if f.summary_start == 0 {
                    r.offset
                } else {
                    f.summary_start as usize
                };
                // The CRC covers the summary section and the footer up to the CRC field.
                let end = r.offset + 9 + 16;
                if start <= end && end <= buf.len() {
                    let crc = crc32fast::hash(&buf[start..end]);
                    if crc != f.summary_crc {
                        rec.problem(
                            Severity::Error,
                            Some(r.offset as u64),
                            format!(
                                "summary section CRC failed (expected {:08X}, got {crc:08X})",
                                f.summary_crc
                            ),
                        );
                    }
                }
            }
        }
        Ok(_) => {}
        Err(e) => rec.problem(
            Severity::Error,
            Some(r.offset as u64),
            format!("bad footer: {e}"),
        ),
    }
}

fn read_chunk(r: &RawRecord<'_>, rec: &mut Recording) {
    let offset = r.offset as u64;
    rec.chunk_offsets.push(offset);
    let (header, data) = match parse_checked(r.op, r.body) {
        Ok(Record::Chunk { header, data }) => (header, data),
        Ok(_) => return,
        Err(e) => {
            rec.problem(
                Severity::Error,
                Some(offset),
                format!("chunk at byte {offset} does not parse: {e}"),
            );
            return;
        }
    };
    let plain = match decompress(&header.compression, &data, header.uncompressed_size) {
        Ok(p) => p,
        Err(e) => {
            rec.problem(
                Severity::Error,
                Some(offset),
                format!("chunk at byte {offset} does not decompress: {e}"),
            );
            return;
        }
    };
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&plain);
        if crc != header.uncompressed_crc {
            rec.problem(
                Severity::Error,
                Some(offset),
                format!(
                    "chunk at byte {offset}: CRC failed (expected {:08X}, got {crc:08X}); its messages are skipped",
                    header.uncompressed_crc
                ),
            );
            return;
        }
    }
    let (records, stop) = split_records(&plain, 0, false);
    for inner in &records {
        read_record(inner.op, inner.body, offset, true, rec);
    }
    if let Some((at, why)) = stop {
        rec.problem(
            Severity::Error,
            Some(offset),
            format!("chunk at byte {offset}, inner byte {at}: {why}"),
        );
    }
}

fn read_record(op: u8, body: &[u8], offset: u64, in_data: bool, rec: &mut Recording) {
    let parsed = match parse_checked(op, body) {
        Ok(p) => p,
        Err(e) => {
            rec.problem(
                Severity::Error,
                Some(offset),
                format!(
                    "{} record at byte {offset} does not parse: {e}",
                    op_name(op)
                ),
            );
            return;
        }
    };
    match parsed {
        Record::Header(h) => {
            rec.library = h.library;
            rec.profile = h.profile;
        }
        Record::Schema { header, data } => {
            let info = SchemaInfo {
                name: header.name,
                encoding: header.encoding,
                data: data.into_owned(),
            };
            if let Some(old) = rec.schemas.get(&header.id)
                && *old != info
            {
                rec.problem(
                    Severity::Error,
                    Some(offset),
                    format!("schema {} is defined twice, differently", header.id),
                );
            }
            rec.schemas.insert(header.id, info);
        }
        Record::Channel(c) => {
            let info = ChannelInfo {
                topic: c.topic,
                schema_id: c.schema_id,
                message_encoding: c.message_encoding,
            };
            if let Some(old) = rec.channels.get(&c.id)
                && *old != info
            {
                rec.problem(
                    Severity::Error,
                    Some(offset),
                    format!("channel {} is defined twice, differently", c.id),
                );
            }
            rec.channels.insert(c.id, info);
        }
        Record::Message { header, data } if in_data => {
            if !rec.channels.contains_key(&header.channel_id) {
                rec.problem(
                    Severity::Error,
                    Some(offset),
                    format!(
                        "message {} refers to unknown channel {}",
                        header.sequence, header.channel_id
                    ),
                );
            }
            rec.messages.push(MessageRecord {
                channel_id: header.channel_id,
                sequence: header.sequence,
                log_time: header.log_time,
                publish_time: header.publish_time,
                data: data.into_owned(),
            });
        }
        Record::Attachment { header, data, crc } => {
            if crc != 0 {
                // CRC of every field before the CRC itself (records may
                // carry trailing padding after it)
                let fields =
                    16 + 4 + header.name.len() + 4 + header.media_type.len() + 8 + data.len();
                let got = crc32fast::hash(&body[..fields.min(body.len())]);
                if got != crc {
                    rec.problem(
                        Severity::Error,
                        Some(offset),
                        format!(
                            "attachment `{}`: CRC failed (expected {crc:08X}, got {got:08X})",
                            header.name
                        ),
                    );
                }
            }
            rec.attachments.push(AttachmentRecord {
                name: header.name,
                media_type: header.media_type,
                data: data.into_owned(),
            });
        }
        Record::Metadata(m) => rec.metadata.push((m.name, m.metadata)),
        Record::Statistics(s) => rec.statistics = Some(s),
        Record::ChunkIndex(c) => rec.chunk_indexes.push(c),
        _ => {}
    }
}

/// Integrity checks beyond the records themselves: the summary against
/// what the data section holds, message order, and each message against
/// its schema. Adds to `rec.problems`.
pub fn check_consistency(rec: &mut Recording, check_schemas: bool) {
    let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
    for m in &rec.messages {
        *counts.entry(m.channel_id).or_default() += 1;
    }
    if let Some(stats) = rec.statistics.clone() {
        if rec.truncated.is_none() && stats.message_count != rec.messages.len() as u64 {
            rec.problem(
                Severity::Error,
                None,
                format!(
                    "statistics say {} messages, the data section holds {}",
                    stats.message_count,
                    rec.messages.len()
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
        if let (Some(first), Some(last)) = (
            rec.messages.iter().map(|m| m.log_time).min(),
            rec.messages.iter().map(|m| m.log_time).max(),
        ) && rec.truncated.is_none()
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
    // Message order: elevib writes in time order; other writers may not.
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
    if check_schemas {
        validate_messages(rec);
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
