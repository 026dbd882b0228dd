//! Reading MCAP files — elevib's own runs, imported surveys, anyone's.
//!
//! The `mcap` crate's sans-io linear reader walks the records, decompresses
//! chunks and checks the chunk, data-section and summary-section CRCs.
//! elevib adds what a user needs to act on damage: the byte offset of every
//! problem; a damaged chunk or section CRC reported while the rest is still
//! read; truncation said in the file's terms (everything before the break
//! kept); length fields checked before a record is parsed; the summary and
//! chunk index against what the data section holds; message order; and,
//! for `inspect`, every message against its channel's JSON Schema.

use mcap::records::{Record, Statistics};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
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

/// Largest uncompressed chunk accepted (elevib writes chunks of ~1 MiB).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// How a walk over records ended early.
struct Stop {
    /// Offset (in the walked buffer) of the record being read.
    at: usize,
    error: mcap::McapError,
}

/// Walk the records of `buf` with the `mcap` crate's sans-io linear reader,
/// handing it exactly the bytes it asks for: the bytes handed in so far
/// then end where the record just read ends, so each record's offset is
/// known (`visit(opcode, offset, body)`). Memory grows with the bytes
/// handed in, never with a length field.
fn walk(
    buf: &[u8],
    options: LinearReaderOptions,
    mut visit: impl FnMut(u8, usize, &[u8]),
) -> Result<(), Stop> {
    let mut reader = LinearReader::new_with_options(options);
    let mut fed = 0usize;
    // where the record being read starts: the first request after an event
    let mut record_start = 0usize;
    let mut between_records = true;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                if between_records {
                    record_start = fed;
                    between_records = false;
                }
                let take = need.min(buf.len() - fed);
                reader.insert(take).copy_from_slice(&buf[fed..fed + take]);
                reader.notify_read(take);
                fed += take;
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                // (inside a chunk the bytes come decompressed: no offset there)
                let offset = fed.saturating_sub(data.len() + 9);
                visit(opcode, offset, data);
                between_records = true;
            }
            Err(error) => {
                return Err(Stop {
                    at: record_start,
                    error,
                });
            }
        }
    }
    Ok(())
}

/// Why the record at `at` could not be read to its end, in the file's terms.
fn cut_short(buf: &[u8], at: usize) -> String {
    let left = buf.len() - at;
    if left < 9 {
        return format!("{left} bytes remain, too few for a record header");
    }
    let op = buf[at];
    let len = u64::from_le_bytes(buf[at + 1..at + 9].try_into().expect("8 bytes"));
    format!(
        "a {} record declares {len} bytes but only {} remain",
        op_name(op),
        left - 9
    )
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
///
/// The `mcap` crate's linear reader walks the records and checks the data
/// and summary section CRCs; each chunk is walked by a reader of its own
/// (which decompresses it and checks its CRC), so a damaged chunk is that
/// chunk's problem and the rest of the file is still read. On top, elevib
/// keeps where every problem is, what a truncation cut, and the checks of
/// [`check_consistency`].
pub fn read(buf: &[u8]) -> Result<Recording, ReadError> {
    if buf.len() < MAGIC.len() || &buf[..8] != MAGIC {
        return Err(ReadError::NotMcap { len: buf.len() });
    }
    let mut rec = Recording {
        file_len: buf.len() as u64,
        ..Recording::default()
    };
    let mut in_data = true;
    let mut footer_at = None;
    let mut start = 0usize;
    let mut check_data_crc = true;
    loop {
        let options = LinearReaderOptions::default()
            .with_skip_start_magic(start > 0)
            .with_emit_chunks(true)
            .with_validate_data_section_crc(check_data_crc)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            // no record is longer than the file (the crate needs a limit to
            // refuse a length field near usize::MAX before adding to it)
            .with_record_length_limit(buf.len());
        let outcome = walk(&buf[start..], options, |op, at, body| {
            let offset = start + at;
            match op {
                0x0F => in_data = false,
                0x02 => footer_at = Some(offset),
                0x06 if in_data => read_chunk(buf, offset, body, &mut rec),
                _ => read_record(op, body, offset as u64, in_data, &mut rec),
            }
        });
        let Err(stop) = outcome else { break };
        let at = start + stop.at;
        match stop.error {
            mcap::McapError::BadDataCrc { saved, calculated } => {
                rec.problem(
                    Severity::Error,
                    Some(at as u64),
                    format!("data section CRC failed (expected {saved:08X}, got {calculated:08X})"),
                );
                // read on from the data end, without that check
                start = at;
                check_data_crc = false;
            }
            mcap::McapError::BadSummaryCrc { saved, calculated } => {
                rec.problem(
                    Severity::Error,
                    Some(at as u64),
                    format!(
                        "summary section CRC failed (expected {saved:08X}, got {calculated:08X})"
                    ),
                );
                if buf.len() != at + 9 + 20 + 8 || &buf[at + 29..] != MAGIC {
                    rec.truncated = Some(closing_magic_missing(at));
                }
                break;
            }
            _ if footer_at.is_some() => {
                rec.truncated = Some(closing_magic_missing(footer_at.unwrap_or(at)));
                break;
            }
            mcap::McapError::UnexpectedEof if at == buf.len() => {
                rec.truncated = Some(format!(
                    "truncated: the file ends at byte {} without a footer",
                    buf.len()
                ));
                break;
            }
            mcap::McapError::UnexpectedEof | mcap::McapError::RecordTooLarge { .. } => {
                rec.truncated = Some(format!(
                    "truncated at byte {at} of {}: {}",
                    buf.len(),
                    cut_short(buf, at)
                ));
                break;
            }
            other => {
                rec.truncated = Some(format!(
                    "truncated at byte {at} of {}: {}",
                    buf.len(),
                    reason(&other)
                ));
                break;
            }
        }
    }
    Ok(rec)
}

fn closing_magic_missing(footer: usize) -> String {
    format!("the footer at byte {footer} is not followed by the closing magic bytes")
}

/// The crate's error in a sentence.
fn reason(e: &mcap::McapError) -> String {
    let text = e.to_string();
    crate::text::clip(&text)
}

/// A chunk: decompressed and CRC-checked by a linear reader over the chunk
/// record alone; its records are kept only if the whole chunk is sound
/// (a CRC failure skips them all, a break keeps what came before it).
fn read_chunk(buf: &[u8], offset: usize, body: &[u8], rec: &mut Recording) {
    rec.chunk_offsets.push(offset as u64);
    let header = match parse_checked(0x06, body) {
        Ok(Record::Chunk { header, .. }) => header,
        Ok(_) => return,
        Err(e) => {
            rec.problem(
                Severity::Error,
                Some(offset as u64),
                format!("chunk at byte {offset} does not parse: {e}"),
            );
            return;
        }
    };
    if header.uncompressed_size > MAX_CHUNK_BYTES {
        rec.problem(
            Severity::Error,
            Some(offset as u64),
            format!(
                "chunk at byte {offset} does not decompress: it declares {} uncompressed bytes; \
                 at most {MAX_CHUNK_BYTES} are accepted",
                header.uncompressed_size
            ),
        );
        return;
    }
    let record = &buf[offset..offset + 9 + body.len()];
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_validate_chunk_crcs(true)
        // no inner record is longer than the chunk's content, and no more
        // compressed input than the record holds is ever buffered
        .with_record_length_limit((header.uncompressed_size as usize).max(record.len()));
    let mut inner: Vec<(u8, Vec<u8>)> = Vec::new();
    let outcome = walk(record, options, |op, _, body| {
        inner.push((op, body.to_vec()))
    });
    let mut keep = true;
    if let Err(stop) = outcome {
        let message = match &stop.error {
            mcap::McapError::BadChunkCrc { saved, calculated } => {
                keep = false;
                format!(
                    "chunk at byte {offset}: CRC failed (expected {saved:08X}, got {calculated:08X}); \
                     its messages are skipped"
                )
            }
            mcap::McapError::DecompressionError(_)
            | mcap::McapError::UnsupportedCompression(_)
            | mcap::McapError::ChunkTooLarge(_) => {
                format!(
                    "chunk at byte {offset} does not decompress: {}",
                    reason(&stop.error)
                )
            }
            other => format!("chunk at byte {offset}: {}", reason(other)),
        };
        rec.problem(Severity::Error, Some(offset as u64), message);
    }
    if keep {
        for (op, body) in &inner {
            read_record(*op, body, offset as u64, true, rec);
        }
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
