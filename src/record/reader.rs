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

pub use super::recording::*;
use mcap::records::Record;
use mcap::records::op as opcode;
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// A file that cannot be read as MCAP at all.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    #[error("not an MCAP file: it does not start with the MCAP magic bytes ({len} bytes in all)")]
    NotMcap { len: usize },
}

fn op_name(op: u8) -> &'static str {
    match op {
        opcode::HEADER => "header",
        opcode::FOOTER => "footer",
        opcode::SCHEMA => "schema",
        opcode::CHANNEL => "channel",
        opcode::MESSAGE => "message",
        opcode::CHUNK => "chunk",
        opcode::MESSAGE_INDEX => "message index",
        opcode::CHUNK_INDEX => "chunk index",
        opcode::ATTACHMENT => "attachment",
        opcode::ATTACHMENT_INDEX => "attachment index",
        opcode::STATISTICS => "statistics",
        opcode::METADATA => "metadata",
        opcode::METADATA_INDEX => "metadata index",
        opcode::SUMMARY_OFFSET => "summary offset",
        opcode::DATA_END => "data end",
        _ => "unknown",
    }
}

/// Largest uncompressed chunk accepted (elevib writes chunks of ~1 MiB).
pub(crate) const MAX_CHUNK_BYTES: u64 = 1 << 30;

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
    // the opening magic, when the reader reads it, ends before the first record
    let magic = if options.skip_start_magic {
        0
    } else {
        MAGIC.len()
    };
    let mut reader = LinearReader::new_with_options(options);
    let mut fed = 0usize;
    // where the record being read starts: the first request after an event
    let mut record_start = 0usize;
    let mut between_records = true;
    while let Some(event) = reader.next_event() {
        match event {
            Ok(LinearReadEvent::ReadRequest(need)) => {
                if between_records || (fed == magic && record_start < magic) {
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

/// `mcap::parse_record` after the length fields are known to fit.
fn parse_checked(op: u8, body: &[u8]) -> Result<Record<'_>, String> {
    super::lengths::check_lengths(op, body)?;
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
/// [`super::integrity::check_consistency`].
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
                opcode::DATA_END => in_data = false,
                opcode::FOOTER => footer_at = Some(offset),
                opcode::CHUNK if in_data => read_chunk(buf, offset, body, &mut rec),
                _ => read_record(op, body, offset as u64, in_data, &mut rec),
            }
        });
        let Err(stop) = outcome else { break };
        let at = start + stop.at;
        if stopped(&mut rec, buf, at, stop.error, footer_at) == Walk::Stop {
            break;
        }
        // a data CRC failure: read on from the data end, without that check
        start = at;
        check_data_crc = false;
    }
    super::unpacking::expand(&mut rec);
    Ok(rec)
}

/// Whether the walk goes on after the crate's reader stopped.
#[derive(Debug, PartialEq)]
enum Walk {
    On,
    Stop,
}

/// One way the crate's reader can stop, said in the file's terms: a data
/// CRC failure is read past, the rest end the walk (a truncation).
fn stopped(
    rec: &mut Recording,
    buf: &[u8],
    at: usize,
    error: mcap::McapError,
    footer_at: Option<usize>,
) -> Walk {
    match error {
        mcap::McapError::BadDataCrc { saved, calculated } => {
            rec.problem(
                Severity::Error,
                Some(at as u64),
                format!("data section CRC failed (expected {saved:08X}, got {calculated:08X})"),
            );
            Walk::On
        }
        mcap::McapError::BadSummaryCrc { saved, calculated } => {
            rec.problem(
                Severity::Error,
                Some(at as u64),
                format!("summary section CRC failed (expected {saved:08X}, got {calculated:08X})"),
            );
            if buf.len() != at + 9 + 20 + 8 || &buf[at + 29..] != MAGIC {
                rec.truncated = Some(closing_magic_missing(at));
            }
            Walk::Stop
        }
        _ if footer_at.is_some() => {
            rec.truncated = Some(closing_magic_missing(footer_at.unwrap_or(at)));
            Walk::Stop
        }
        mcap::McapError::UnexpectedEof if at == buf.len() => {
            rec.truncated = Some(format!(
                "truncated: the file ends at byte {} without a footer",
                buf.len()
            ));
            Walk::Stop
        }
        mcap::McapError::UnexpectedEof | mcap::McapError::RecordTooLarge { .. } => {
            rec.truncated = Some(format!(
                "truncated at byte {at} of {}: {}",
                buf.len(),
                cut_short(buf, at)
            ));
            Walk::Stop
        }
        other => {
            rec.truncated = Some(format!(
                "truncated at byte {at} of {}: {}",
                buf.len(),
                reason(&other)
            ));
            Walk::Stop
        }
    }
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
    let header = match parse_checked(opcode::CHUNK, body) {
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

/// One record into the recording, its problems named by its offset.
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
        Record::Schema { header, data } => add_schema(rec, header, data.into_owned(), offset),
        Record::Channel(c) => add_channel(rec, c, offset),
        Record::Message { header, data } if in_data => {
            add_message(rec, header, data.into_owned(), offset)
        }
        Record::Attachment { header, data, crc } => {
            add_attachment(rec, header, data.into_owned(), crc, body, offset)
        }
        Record::Metadata(m) => rec.metadata.push((m.name, m.metadata)),
        Record::Statistics(s) => rec.statistics = Some(s),
        Record::ChunkIndex(c) => rec.chunk_indexes.push(c),
        _ => {}
    }
}

fn add_schema(
    rec: &mut Recording,
    header: mcap::records::SchemaHeader,
    data: Vec<u8>,
    offset: u64,
) {
    let info = SchemaInfo {
        name: header.name,
        encoding: header.encoding,
        data,
    };
    if redefined(&mut rec.schemas, header.id, info) {
        rec.problem(
            Severity::Error,
            Some(offset),
            format!("schema {} is defined twice, differently", header.id),
        );
    }
}

fn add_channel(rec: &mut Recording, c: mcap::records::Channel, offset: u64) {
    let info = ChannelInfo {
        topic: c.topic,
        schema_id: c.schema_id,
        message_encoding: c.message_encoding,
        metadata: c.metadata,
    };
    if redefined(&mut rec.channels, c.id, info) {
        rec.problem(
            Severity::Error,
            Some(offset),
            format!("channel {} is defined twice, differently", c.id),
        );
    }
}

/// Store a schema's or channel's definition under its id (the last one
/// read wins); whether an earlier, different definition had that id.
fn redefined<V: PartialEq>(
    defined: &mut std::collections::BTreeMap<u16, V>,
    id: u16,
    info: V,
) -> bool {
    let differs = defined.get(&id).is_some_and(|old| *old != info);
    defined.insert(id, info);
    differs
}

fn add_message(
    rec: &mut Recording,
    header: mcap::records::MessageHeader,
    data: Vec<u8>,
    offset: u64,
) {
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
        data,
    });
}

/// An attachment, its CRC checked when it has one.
fn add_attachment(
    rec: &mut Recording,
    header: mcap::records::AttachmentHeader,
    data: Vec<u8>,
    crc: u32,
    body: &[u8],
    offset: u64,
) {
    if crc != 0 {
        // CRC of every field before the CRC itself (records may
        // carry trailing padding after it)
        let fields = 16 + 4 + header.name.len() + 4 + header.media_type.len() + 8 + data.len();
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
        log_time: header.log_time,
        create_time: header.create_time,
        data,
    });
}
