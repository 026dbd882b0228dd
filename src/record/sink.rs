//! Where a file's messages go: straight into the MCAP writer, or, for the
//! channels chosen for packing, into blocks (`packed`) written when full or
//! before the file's metadata. `write_run` and `convert` both
//! write through it, so a run packed as it is simulated and a JSON run
//! packed afterwards are the same bytes. `write_run` hands over most
//! messages of its packed channels as rows of numbers
//! (`packed::template`), which make the same blocks without JSON.

use super::packed::template::{self, Row};
use super::packed::{self, BLOCK_MESSAGES, Message, PACKED_ENCODING, Unpacked};
use mcap::records::MessageHeader;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// How a file stores its many-message channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    /// One JSON message per step: what Foxglove and any MCAP tool read.
    #[default]
    Json,
    /// Blocks of the same JSON messages in the lossless `elevib-packed`
    /// columnar form, for archives (`elevib convert` turns them back).
    Packed,
}

/// The writer options of every file elevib writes, by encoding.
pub(crate) fn write_options(
    encoding: Encoding,
    library: &str,
    profile: &str,
) -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        // JSON: level 1, a third faster than the default 3 on these files
        // and 10 % smaller (4.93 vs 5.47 MB on the default run). Packed: the
        // planes are a quarter of the JSON's bytes; on the default run level
        // 3 gives 1.189 MB against 1.202 at level 1 (above the archive's
        // 1.2 MB) and 1.180 at 9, which takes 25-40 ms more a run
        // (docs/performance.md, "Choices these figures rest on").
        .compression_level(match encoding {
            Encoding::Json => 1,
            Encoding::Packed => 3,
        })
        .profile(profile)
        .library(library)
        .use_chunks(true)
        .emit_statistics(true)
        .emit_summary_offsets(true)
        .emit_message_indexes(true)
        .emit_chunk_indexes(true)
        .emit_attachment_indexes(true)
        .emit_metadata_indexes(true)
}

/// A channel to register.
pub(crate) struct NewChannel<'a> {
    /// The id to keep (a converted file's), or `None` for the next free one.
    pub id: Option<u16>,
    pub schema_id: u16,
    pub topic: &'a str,
    /// The message encoding when not packed.
    pub encoding: &'a str,
    pub metadata: &'a BTreeMap<String, String>,
}

/// A packed channel's messages waiting for their block.
struct Pending {
    schema_id: u16,
    topic: String,
    /// The JSON twin a block falls back to if its messages will not pack
    /// (registered when first needed).
    json_channel: Option<u16>,
    messages: Vec<Waiting>,
}

/// A message waiting for its block: JSON, or a row of a template.
enum Waiting {
    Json(Unpacked),
    Row(Row),
}

impl Waiting {
    /// Sequence, log time and publish time.
    fn header(&self) -> (u32, u64, u64) {
        match self {
            Waiting::Json(m) => (m.sequence, m.log_time, m.publish_time),
            Waiting::Row(r) => (r.sequence, r.log_time, r.publish_time),
        }
    }

    fn json(&self) -> std::borrow::Cow<'_, Unpacked> {
        match self {
            Waiting::Json(m) => std::borrow::Cow::Borrowed(m),
            Waiting::Row(r) => std::borrow::Cow::Owned(r.unpacked()),
        }
    }
}

/// The block of the messages, or `None` if they do not pack. Rows of one
/// template pack from their numbers; anything else as JSON, which gives
/// the same block where both can.
fn pack(messages: &[Waiting]) -> Option<Vec<u8>> {
    let rows: Option<Vec<&Row>> = messages
        .iter()
        .map(|m| match m {
            Waiting::Row(r) => Some(r),
            Waiting::Json(_) => None,
        })
        .collect();
    if let Some(block) = rows.and_then(|rows| template::pack_rows(&rows)) {
        return Some(block);
    }
    let json: Vec<_> = messages.iter().map(Waiting::json).collect();
    packed::pack(&json.iter().map(|m| Message::from(&**m)).collect::<Vec<_>>())
}

pub(crate) struct Sink<W: Write + Seek> {
    pub writer: mcap::Writer<W>,
    pending: BTreeMap<u16, Pending>,
}

impl<W: Write + Seek> Sink<W> {
    pub fn new(writer: mcap::Writer<W>) -> Self {
        Sink {
            writer,
            pending: BTreeMap::new(),
        }
    }

    /// Register a channel of JSON messages (`encoding` otherwise); with
    /// `packed`, its messages are gathered into blocks. Returns the channel
    /// id (`id`, if given, is kept).
    pub fn add_channel(
        &mut self,
        channel: NewChannel,
        packed: bool,
    ) -> Result<u16, mcap::McapError> {
        let NewChannel {
            id,
            schema_id,
            topic,
            encoding,
            metadata,
        } = channel;
        let encoding = if packed { PACKED_ENCODING } else { encoding };
        let id = match id {
            Some(id) => self
                .writer
                .add_channel_with_id(id, schema_id, topic, encoding, metadata)?,
            None => self
                .writer
                .add_channel(schema_id, topic, encoding, metadata)?,
        };
        if packed {
            self.pending.insert(
                id,
                Pending {
                    schema_id,
                    topic: topic.to_string(),
                    json_channel: None,
                    messages: Vec::new(),
                },
            );
        }
        Ok(id)
    }

    /// A message on its channel; a packed channel's waits for its block,
    /// written when full or by `flush_all` (readers put the messages back
    /// in sequence order).
    pub fn write(&mut self, channel: u16, message: Unpacked) -> Result<(), mcap::McapError> {
        let Some(pending) = self.pending.get_mut(&channel) else {
            return self.write_direct(channel, &message);
        };
        pending.messages.push(Waiting::Json(message));
        self.flush_if_full(channel)
    }

    /// A message given as a row of numbers, as `write` would have it as JSON.
    pub(crate) fn write_row(&mut self, channel: u16, row: Row) -> Result<(), mcap::McapError> {
        let Some(pending) = self.pending.get_mut(&channel) else {
            return self.write_direct(channel, &row.unpacked());
        };
        pending.messages.push(Waiting::Row(row));
        self.flush_if_full(channel)
    }

    fn flush_if_full(&mut self, channel: u16) -> Result<(), mcap::McapError> {
        match self.pending.get(&channel) {
            Some(p) if p.messages.len() >= BLOCK_MESSAGES => self.flush(channel),
            _ => Ok(()),
        }
    }

    fn write_direct(&mut self, channel: u16, m: &Unpacked) -> Result<(), mcap::McapError> {
        self.writer.write_to_known_channel(
            &MessageHeader {
                channel_id: channel,
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
            },
            &m.data,
        )
    }

    /// Write every waiting block, in channel order (packed in parallel):
    /// before the metadata and attachments, and at the end.
    pub(crate) fn flush_all(&mut self) -> Result<(), mcap::McapError> {
        let waiting: Vec<(u16, Vec<Waiting>)> = self
            .pending
            .iter_mut()
            .filter(|(_, p)| !p.messages.is_empty())
            .map(|(&id, p)| (id, std::mem::take(&mut p.messages)))
            .collect();
        if waiting.is_empty() {
            return Ok(());
        }
        let blocks: Vec<Option<Vec<u8>>> = waiting.par_iter().map(|(_, m)| pack(m)).collect();
        for ((id, messages), block) in waiting.into_iter().zip(blocks) {
            self.write_block(id, messages, block)?;
        }
        Ok(())
    }

    fn flush(&mut self, channel: u16) -> Result<(), mcap::McapError> {
        let Some(pending) = self.pending.get_mut(&channel) else {
            return Ok(());
        };
        let messages = std::mem::take(&mut pending.messages);
        let block = pack(&messages);
        self.write_block(channel, messages, block)
    }

    /// The block, or the messages as JSON if they did not pack.
    fn write_block(
        &mut self,
        channel: u16,
        messages: Vec<Waiting>,
        block: Option<Vec<u8>>,
    ) -> Result<(), mcap::McapError> {
        let Some(first) = messages.first() else {
            return Ok(());
        };
        if let Some(block) = block {
            let (sequence, log_time, publish_time) = first.header();
            let header = Unpacked {
                sequence,
                log_time,
                publish_time,
                data: block,
            };
            return self.write_direct(channel, &header);
        }
        let Some(pending) = self.pending.get(&channel) else {
            return Ok(());
        };
        let json = match pending.json_channel {
            Some(id) => id,
            None => {
                let (schema, topic) = (pending.schema_id, pending.topic.clone());
                let id = self
                    .writer
                    .add_channel(schema, &topic, "json", &BTreeMap::new())?;
                if let Some(p) = self.pending.get_mut(&channel) {
                    p.json_channel = Some(id);
                }
                id
            }
        };
        messages
            .iter()
            .try_for_each(|m| self.write_direct(json, &m.json()))
    }

    pub fn finish(mut self) -> Result<W, mcap::McapError> {
        self.flush_all()?;
        self.writer.finish()?;
        Ok(self.writer.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::packed::template::{Template, take_apart};
    use std::sync::Arc;

    /// A file of one packed channel, its messages given by `put`.
    fn file(put: impl Fn(&mut Sink<std::io::Cursor<Vec<u8>>>, u16)) -> Vec<u8> {
        let out = std::io::Cursor::new(Vec::new());
        let mut sink = Sink::new(
            write_options(Encoding::Packed, "test", "")
                .create(out)
                .unwrap(),
        );
        let schema = sink.writer.add_schema("s", "jsonschema", b"{}").unwrap();
        let channel = NewChannel {
            id: None,
            schema_id: schema,
            topic: "/x",
            encoding: "json",
            metadata: &BTreeMap::new(),
        };
        let id = sink.add_channel(channel, true).unwrap();
        put(&mut sink, id);
        sink.finish().unwrap().into_inner()
    }

    fn json(i: usize, xs: &[f64]) -> Unpacked {
        Unpacked {
            sequence: i as u32,
            log_time: i as u64,
            publish_time: i as u64,
            data: serde_json::to_vec(&xs).unwrap(),
        }
    }

    #[test]
    fn rows_mixed_with_json_write_what_json_alone_writes() {
        let value = |i: usize| vec![i as f64 * 0.1, (i as f64).sqrt()];
        let template = {
            let v = value(0);
            let text = serde_json::to_vec(&v).unwrap();
            Arc::new(Template::new(take_apart(&v, 0).unwrap(), &text).unwrap())
        };
        let row = |i: usize| Row {
            numbers: template.fit(take_apart(&value(i), 0).unwrap()).unwrap(),
            sequence: i as u32,
            log_time: i as u64,
            publish_time: i as u64,
        };
        // a third array entry at message 7 keeps its block from packing, so
        // that block goes to the JSON twin channel
        let odd = |i: usize| {
            if i == 7 {
                vec![1.0, 2.0, 3.0]
            } else {
                value(i)
            }
        };
        for odd_one in [false, true] {
            let v = |i| if odd_one { odd(i) } else { value(i) };
            let all_json = file(|s, id| (0..20).for_each(|i| s.write(id, json(i, &v(i))).unwrap()));
            let mixed = file(|s, id| {
                for i in 0..20 {
                    match i {
                        3 | 7 => s.write(id, json(i, &v(i))).unwrap(),
                        _ => s.write_row(id, row(i)).unwrap(),
                    }
                }
            });
            let rows_only = file(|s, id| (0..20).for_each(|i| s.write_row(id, row(i)).unwrap()));
            assert_eq!(mixed, all_json, "odd message {odd_one}");
            if !odd_one {
                assert_eq!(rows_only, all_json);
            }
        }
    }
}
