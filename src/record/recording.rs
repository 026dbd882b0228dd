//! What a read file holds: its records in file order, the problems found,
//! and for packed channels what the file stored. `reader` fills it,
//! `unpacking` expands its packed blocks, `integrity` checks it.

use mcap::records::Statistics;
use std::collections::BTreeMap;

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
    /// `json` for packed channels too once read: their messages are
    /// unpacked into `Recording::messages` (see `packed_records`).
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
}

/// What a packed channel held in the file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PackedRecords {
    /// The block records' log times, in file order.
    pub log_times: Vec<u64>,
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
    pub log_time: u64,
    pub create_time: u64,
    pub data: Vec<u8>,
}

/// Everything read from a file, in file order (a file with packed
/// channels: its messages unpacked and in sequence order).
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
    /// Channels stored as `elevib-packed` blocks, by channel id.
    pub packed_records: BTreeMap<u16, PackedRecords>,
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

    pub(super) fn problem(&mut self, severity: Severity, offset: Option<u64>, message: String) {
        self.problems.push(Problem {
            severity,
            offset,
            message,
        });
    }
}
