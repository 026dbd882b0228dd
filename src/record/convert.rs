//! A recording rewritten in another encoding: the same schemas, channels,
//! messages, metadata and attachments, with the many-message channels
//! packed or unpacked. A JSON run packed here is the same bytes as the run
//! packed while it was simulated, and a packed run unpacked here is the
//! same bytes as the run recorded as JSON.

use super::PER_STEP;
use super::packed::Unpacked;
use super::reader::Recording;
use super::sink::{Encoding, NewChannel, Sink, write_options};
use super::writer::RecordError;
use std::io::{Seek, Write};

/// Write `rec` in `encoding`. With `Packed`, elevib's per-step channels
/// and any other channel of more than one message are packed.
pub fn convert<W: Write + Seek>(
    rec: &Recording,
    encoding: Encoding,
    out: W,
) -> Result<W, RecordError> {
    let writer = write_options(encoding, &rec.library, &rec.profile).create(out)?;
    let mut sink = Sink::new(writer);
    // each channel after its schema, as `write_run` registers them
    let mut added = std::collections::BTreeSet::new();
    let mut add_schema = |sink: &mut Sink<W>, id: u16| -> Result<(), RecordError> {
        if let Some(s) = rec.schemas.get(&id)
            && added.insert(id)
        {
            sink.writer
                .add_schema_with_id(id, &s.name, &s.encoding, &s.data)?;
        }
        Ok(())
    };
    let mut counts = std::collections::BTreeMap::<u16, usize>::new();
    for m in &rec.messages {
        *counts.entry(m.channel_id).or_default() += 1;
    }
    for (&id, c) in &rec.channels {
        add_schema(&mut sink, c.schema_id)?;
        let messages = counts.get(&id).copied().unwrap_or(0);
        let per_step = PER_STEP.iter().any(|t| t.topic == c.topic);
        let packed = encoding == Encoding::Packed
            && c.message_encoding == "json"
            && (per_step || messages > 1);
        let channel = NewChannel {
            id: Some(id),
            schema_id: c.schema_id,
            topic: &c.topic,
            encoding: &c.message_encoding,
            metadata: &c.metadata,
        };
        sink.add_channel(channel, packed)?;
    }
    for &id in rec.schemas.keys() {
        add_schema(&mut sink, id)?;
    }
    for m in &rec.messages {
        sink.write(
            m.channel_id,
            Unpacked {
                sequence: m.sequence,
                log_time: m.log_time,
                publish_time: m.publish_time,
                data: m.data.clone(),
            },
        )?;
    }
    sink.flush_all()?;
    for (name, metadata) in &rec.metadata {
        sink.writer.write_metadata(&mcap::records::Metadata {
            name: name.clone(),
            metadata: metadata.clone(),
        })?;
    }
    for a in &rec.attachments {
        sink.writer.attach(&mcap::Attachment {
            log_time: a.log_time,
            create_time: a.create_time,
            name: a.name.clone(),
            media_type: a.media_type.clone(),
            data: std::borrow::Cow::Borrowed(&a.data),
        })?;
    }
    Ok(sink.finish()?)
}
