//! The run file of an imported survey: the rail profile alone, on the
//! channel and schema a simulated run's rail uses, and where it came from.

use super::writer::{RecordError, encode_json};
use super::{RAIL_PROFILE, RailProfileMsg, RailSource};
use mcap::records::{MessageHeader, Metadata};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// Write an imported survey: `/rail/profile` (the simulated runs' schema)
/// and a `survey` metadata record describing the source.
pub fn write_survey<W: Write + Seek>(
    out: W,
    profile: &crate::model::rail::RailProfile,
    metadata: BTreeMap<String, String>,
) -> Result<W, RecordError> {
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(format!("elevib {}", crate::VERSION));
    let mut writer = options.create(out)?;
    let schema = writer.add_schema(
        RAIL_PROFILE.schema_name,
        "jsonschema",
        RAIL_PROFILE.schema.as_bytes(),
    )?;
    let id = writer.add_channel(schema, RAIL_PROFILE.topic, "json", &BTreeMap::new())?;
    let msg = RailProfileMsg {
        source: RailSource::Survey,
        position_m: profile.position_m.clone(),
        deviation_mm: profile.deviation_mm.clone(),
        pulse_mm: Vec::new(),
        noise_mm: Vec::new(),
        joints_m: Vec::new(),
    };
    let data = encode_json(RAIL_PROFILE.topic, 0.0, &msg)?;
    writer.write_to_known_channel(
        &MessageHeader {
            channel_id: id,
            sequence: 1,
            log_time: 0,
            publish_time: 0,
        },
        &data,
    )?;
    writer.write_metadata(&Metadata {
        name: "survey".to_string(),
        metadata,
    })?;
    writer.finish()?;
    Ok(writer.into_inner())
}
