//! `elevib inspect`: what an MCAP file holds and whether it is sound.

use anyhow::{Context, Result, bail};
use clap::Args;
use elevib::record::reader::{self, Problem, Severity};
use serde::Serialize;
use std::path::PathBuf;

#[derive(Debug, Args)]
#[command(after_help = "Examples:
  elevib inspect run.mcap          # channels, counts, the recorded scenario, integrity
  elevib inspect --json run.mcap   # the same for scripts (JSON even for a broken file)

Exit code 1 when the file is damaged (CRC, truncation, a message that does
not fit its schema).")]
pub struct InspectArgs {
    /// The MCAP file.
    pub file: PathBuf,
    /// Print the findings as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct ChannelRow {
    id: u16,
    topic: String,
    schema: String,
    schema_encoding: String,
    message_encoding: String,
    /// `elevib-packed` blocks holding the messages (0: stored one by one).
    packed_blocks: u64,
    messages: u64,
    first_log_time_ns: Option<u64>,
    last_log_time_ns: Option<u64>,
}

#[derive(Debug, Serialize)]
struct Inspection {
    file: String,
    bytes: u64,
    library: String,
    profile: String,
    messages: u64,
    start_time_ns: Option<u64>,
    end_time_ns: Option<u64>,
    channels: Vec<ChannelRow>,
    metadata: Vec<(String, std::collections::BTreeMap<String, String>)>,
    attachments: Vec<String>,
    /// The recorded scenario (from /run/config), if any.
    scenario: Option<serde_json::Value>,
    truncated: Option<String>,
    problems: Vec<Problem>,
    ok: bool,
}

pub fn run(args: InspectArgs) -> Result<()> {
    let name = args.file.display().to_string();
    let opened = std::fs::read(&args.file)
        .with_context(|| format!("cannot read {name}"))
        .and_then(|bytes| reader::read(&bytes).with_context(|| name.clone()));
    let mut rec = match opened {
        Ok(rec) => rec,
        Err(e) => {
            // scripts reading --json get JSON whatever happened
            if args.json {
                let error = serde_json::json!({
                    "file": name,
                    "ok": false,
                    "error": super::error_chain(&e),
                });
                println!("{}", serde_json::to_string_pretty(&error)?);
            }
            return Err(e);
        }
    };
    elevib::record::integrity::check_consistency(&mut rec, true);
    let channels = channel_rows(&rec);
    let scenario = rec
        .topic_messages(elevib::record::RUN_CONFIG.topic)
        .next()
        .and_then(|m| serde_json::from_slice::<elevib::record::RunConfigMsg>(&m.data).ok())
        .and_then(|c| serde_json::from_str(&c.scenario_json).ok());
    let ok = rec.truncated.is_none() && rec.errors().next().is_none();
    let report = Inspection {
        file: name.clone(),
        bytes: rec.file_len,
        library: rec.library.clone(),
        profile: rec.profile.clone(),
        messages: rec.messages.len() as u64,
        start_time_ns: rec.messages.iter().map(|m| m.log_time).min(),
        end_time_ns: rec.messages.iter().map(|m| m.log_time).max(),
        channels,
        metadata: rec.metadata.clone(),
        attachments: rec.attachments.iter().map(|a| a.name.clone()).collect(),
        scenario,
        truncated: rec.truncated.clone(),
        problems: rec.problems.clone(),
        ok,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    if !ok {
        let first = report
            .truncated
            .clone()
            .or_else(|| {
                report
                    .problems
                    .iter()
                    .find(|p| p.severity == Severity::Error)
                    .map(|p| p.message.clone())
            })
            .unwrap_or_default();
        bail!("{name} is damaged: {first}");
    }
    Ok(())
}

/// Each channel with its schema, encoding and message times.
fn channel_rows(rec: &elevib::record::reader::Recording) -> Vec<ChannelRow> {
    rec.channels
        .iter()
        .map(|(&id, c)| {
            let times: Vec<u64> = rec
                .messages
                .iter()
                .filter(|m| m.channel_id == id)
                .map(|m| m.log_time)
                .collect();
            let schema = rec.schemas.get(&c.schema_id);
            ChannelRow {
                id,
                topic: c.topic.clone(),
                schema: schema.map_or(String::new(), |s| s.name.clone()),
                schema_encoding: schema.map_or(String::new(), |s| s.encoding.clone()),
                message_encoding: c.message_encoding.clone(),
                packed_blocks: rec
                    .packed_records
                    .get(&id)
                    .map_or(0, |p| p.log_times.len() as u64),
                messages: times.len() as u64,
                first_log_time_ns: times.iter().min().copied(),
                last_log_time_ns: times.iter().max().copied(),
            }
        })
        .collect()
}

fn print_text(r: &Inspection) {
    println!(
        "{}: {} bytes, library `{}`, profile `{}`",
        r.file, r.bytes, r.library, r.profile
    );
    let span = match (r.start_time_ns, r.end_time_ns) {
        (Some(a), Some(b)) => format!("{:.6} s … {:.6} s", a as f64 * 1e-9, b as f64 * 1e-9),
        _ => "no messages".to_string(),
    };
    println!("{} messages, {span}", r.messages);
    println!();
    println!(
        "  {:<26} {:<30} {:<10} {:<6} {:>9}",
        "topic", "schema", "schema enc", "enc", "messages"
    );
    for c in &r.channels {
        let encoding = if c.packed_blocks > 0 {
            "packed"
        } else {
            &c.message_encoding
        };
        println!(
            "  {:<26} {:<30} {:<10} {:<6} {:>9}",
            c.topic, c.schema, c.schema_encoding, encoding, c.messages
        );
    }
    let blocks: u64 = r.channels.iter().map(|c| c.packed_blocks).sum();
    if blocks > 0 {
        println!(
            "packed: JSON messages in {blocks} lossless elevib-packed block(s); \
             `elevib convert FILE -o view.mcap` writes them one by one for Foxglove"
        );
    }
    for (name, values) in &r.metadata {
        println!("metadata `{name}`: {values:?}");
    }
    if !r.attachments.is_empty() {
        println!("attachments: {}", r.attachments.join(", "));
    }
    if let Some(s) = &r.scenario {
        println!(
            "recorded scenario:\n{}",
            serde_json::to_string_pretty(s).unwrap_or_default()
        );
    }
    if let Some(t) = &r.truncated {
        println!("TRUNCATED: {t}");
    }
    for p in &r.problems {
        let at = p.offset.map(|o| format!(" (byte {o})")).unwrap_or_default();
        println!(
            "{}{at}: {}",
            elevib::config::value_name(&p.severity),
            p.message
        );
    }
    println!(
        "{}",
        if r.ok {
            "integrity: ok"
        } else {
            "integrity: FAILED"
        }
    );
}
