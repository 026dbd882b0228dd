//! Measured rides as MCAP files: an imported record written
//! (`/measured/source`, and `/measured/acceleration` one message a sample),
//! and read back — or a run's own response — as something to rate.

use super::reader::{self, ReadError};
use super::{
    COMPARISON_SUMMARY, MEASURED_ACCELERATION, MEASURED_SOURCE, MeasuredAccelerationMsg,
    MeasuredSourceMsg, RESPONSE_ACCELERATION, RUN_CONFIG, Topic, nanos, samples,
};
use crate::config::Scenario;
use crate::measured::{MeasuredRide, MeterAxis};
use mcap::records::{MessageHeader, Metadata};
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// The channels of measured rides, of a run held against one and of a
/// calibration.
pub(crate) const MEASURED_TOPICS: [Topic; 4] = [
    MEASURED_ACCELERATION,
    MEASURED_SOURCE,
    COMPARISON_SUMMARY,
    super::calibration::CALIBRATION_POSTERIOR,
];

/// Every channel of any file elevib writes: a run's, and those of measured
/// rides, of a run held against one and of a calibration.
pub fn all_topics() -> Vec<Topic> {
    super::TOPICS
        .iter()
        .chain(&MEASURED_TOPICS)
        .copied()
        .collect()
}

/// Write an imported ride: `/measured/source` and `/measured/acceleration`
/// (log time = the meter's clock less its first sample, so it starts at 0)
/// and a `ride` metadata record.
pub fn write_ride<W: Write + Seek>(
    out: W,
    ride: &MeasuredRide,
    source: &MeasuredSourceMsg,
) -> Result<W, super::writer::RecordError> {
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(format!("elevib {}", crate::VERSION));
    let mut writer = options.create(out)?;
    let mut ids = BTreeMap::new();
    for topic in [MEASURED_SOURCE, MEASURED_ACCELERATION] {
        let schema = writer.add_schema(topic.schema_name, "jsonschema", topic.schema.as_bytes())?;
        ids.insert(
            topic.topic,
            writer.add_channel(schema, topic.topic, "json", &BTreeMap::new())?,
        );
    }
    let mut sequence = 0u32;
    let mut put = |writer: &mut mcap::Writer<W>, topic: &Topic, t: f64, data: Vec<u8>| {
        sequence += 1;
        let time = nanos(t);
        writer.write_to_known_channel(
            &MessageHeader {
                channel_id: ids[topic.topic],
                sequence,
                log_time: time,
                publish_time: time,
            },
            &data,
        )
    };
    let start = ride.t[0];
    put(
        &mut writer,
        &MEASURED_SOURCE,
        0.0,
        super::writer::encode_json(MEASURED_SOURCE.topic, 0.0, source)?,
    )?;
    for m in samples(ride) {
        let data = super::writer::encode_json(MEASURED_ACCELERATION.topic, m.t, &m)?;
        put(&mut writer, &MEASURED_ACCELERATION, m.t - start, data)?;
    }
    let metadata = BTreeMap::from([
        ("source_file".to_string(), source.file_name.clone()),
        ("source_sha256".to_string(), source.sha256.clone()),
        ("samples".to_string(), source.samples.to_string()),
        ("rate_hz".to_string(), crate::text::num(source.rate_hz)),
    ]);
    writer.write_metadata(&Metadata {
        name: "ride".to_string(),
        metadata,
    })?;
    writer.finish()?;
    Ok(writer.into_inner())
}

#[derive(Debug, thiserror::Error)]
pub enum RideReadError {
    #[error("{file}: {cause}")]
    NotMcap { file: String, cause: ReadError },
    #[error("{file} is damaged: {problem}")]
    Damaged { file: String, problem: String },
    #[error(
        "{file} holds neither a measured ride (/measured/acceleration) nor a run's \
         /response/acceleration (its topics: {topics}); import a meter's CSV with \
         `elevib import-ride`"
    )]
    Nothing { file: String, topics: String },
    #[error("{file}: message {index} on {topic}: {message}")]
    BadMessage {
        file: String,
        topic: &'static str,
        index: usize,
        message: String,
    },
}

/// What a file offers to rate.
#[derive(Debug, Clone)]
pub enum Rateable {
    /// An imported ride (or a run file's aligned trace).
    Measured {
        ride: MeasuredRide,
        source: Option<MeasuredSourceMsg>,
    },
    /// A run's response at the mean parameters as its lateral axis, with
    /// the run's scenario (its step and ride window).
    Run {
        ride: MeasuredRide,
        scenario: Box<Scenario>,
    },
}

/// Read a file's measured ride, or a run's response when it has none.
pub fn read_rateable(bytes: &[u8], file: &str) -> Result<Rateable, RideReadError> {
    let rec = reader::read(bytes).map_err(|cause| RideReadError::NotMcap {
        file: file.to_string(),
        cause,
    })?;
    if let Some(p) = rec.errors().next() {
        return Err(RideReadError::Damaged {
            file: file.to_string(),
            problem: p.message.clone(),
        });
    }
    if let Some(t) = &rec.truncated {
        return Err(RideReadError::Damaged {
            file: file.to_string(),
            problem: t.clone(),
        });
    }
    if rec.topic_messages(RUN_CONFIG.topic).next().is_some() {
        return run_of(&rec, file);
    }
    if rec
        .topic_messages(MEASURED_ACCELERATION.topic)
        .next()
        .is_some()
    {
        return measured_of(&rec, file);
    }
    Err(RideReadError::Nothing {
        file: file.to_string(),
        topics: {
            let t = rec.topics();
            if t.is_empty() {
                "none".into()
            } else {
                t.join(", ")
            }
        },
    })
}

/// A message that does not decode, named by topic and index.
fn bad_message(file: &str) -> impl Fn(&'static str, usize, String) -> RideReadError + '_ {
    move |topic, index, message| RideReadError::BadMessage {
        file: file.to_string(),
        topic,
        index,
        message,
    }
}

/// An imported ride's record and source.
fn measured_of(rec: &reader::Recording, file: &str) -> Result<Rateable, RideReadError> {
    let bad = bad_message(file);
    let messages: Vec<MeasuredAccelerationMsg> = rec
        .topic_messages(MEASURED_ACCELERATION.topic)
        .enumerate()
        .map(|(i, m)| {
            serde_json::from_slice(&m.data)
                .map_err(|e| bad(MEASURED_ACCELERATION.topic, i, e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let source = rec
        .topic_messages(MEASURED_SOURCE.topic)
        .next()
        .map(|m| {
            serde_json::from_slice(&m.data)
                .map_err(|e| bad(MEASURED_SOURCE.topic, 0, e.to_string()))
        })
        .transpose()?;
    let ride =
        ride_of(&messages).map_err(|(i, message)| bad(MEASURED_ACCELERATION.topic, i, message))?;
    Ok(Rateable::Measured { ride, source })
}

/// A run's response at the mean parameters as its lateral axis.
fn run_of(rec: &reader::Recording, file: &str) -> Result<Rateable, RideReadError> {
    let bad = bad_message(file);
    let config: serde_json::Value = rec
        .topic_messages(RUN_CONFIG.topic)
        .next()
        .map(|m| serde_json::from_slice(&m.data))
        .expect("checked above")
        .map_err(|e| bad(RUN_CONFIG.topic, 0, e.to_string()))?;
    let scenario = config["scenario_json"]
        .as_str()
        .ok_or_else(|| bad(RUN_CONFIG.topic, 0, "no `scenario_json` text field".into()))
        .and_then(|text| {
            Scenario::from_json(text, file).map_err(|e| bad(RUN_CONFIG.topic, 0, e.to_string()))
        })?;
    let messages: Vec<super::AccelerationMsg> = rec
        .topic_messages(RESPONSE_ACCELERATION.topic)
        .enumerate()
        .map(|(i, m)| {
            serde_json::from_slice(&m.data)
                .map_err(|e| bad(RESPONSE_ACCELERATION.topic, i, e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let lateral = MeterAxis::from(scenario.measured.axis);
    let as_meter: Vec<MeasuredAccelerationMsg> = messages
        .iter()
        .map(|m| {
            let mut s = MeasuredAccelerationMsg {
                t: m.t,
                x: None,
                y: None,
                z: None,
            };
            s.set(lateral, m.at_mean_parameters);
            s
        })
        .collect();
    let ride =
        ride_of(&as_meter).map_err(|(i, message)| bad(RESPONSE_ACCELERATION.topic, i, message))?;
    Ok(Rateable::Run {
        ride,
        scenario: Box::new(scenario),
    })
}

/// A record from its messages: every message has the first one's axes,
/// time increases strictly, and there are at least two.
fn ride_of(messages: &[MeasuredAccelerationMsg]) -> Result<MeasuredRide, (usize, String)> {
    let Some(first) = messages.first() else {
        return Err((0, "the channel has no messages".into()));
    };
    if messages.len() < 2 {
        return Err((0, "a record needs two samples or more".into()));
    }
    let axes: Vec<MeterAxis> = MeterAxis::ALL
        .into_iter()
        .filter(|a| first.get(*a).is_some())
        .collect();
    if axes.is_empty() {
        return Err((0, "the first sample has no x, y or z".into()));
    }
    let mut t = Vec::with_capacity(messages.len());
    let mut values = vec![Vec::with_capacity(messages.len()); axes.len()];
    for (i, m) in messages.iter().enumerate() {
        if !m.t.is_finite() || t.last().is_some_and(|&prev| m.t <= prev) {
            return Err((
                i,
                format!(
                    "time {} s does not follow the one before",
                    crate::text::num(m.t)
                ),
            ));
        }
        t.push(m.t);
        for (slot, axis) in values.iter_mut().zip(&axes) {
            let v = m.get(*axis).filter(|v| v.is_finite()).ok_or_else(|| {
                (
                    i,
                    format!("no finite {} where the first sample has one", axis.name()),
                )
            })?;
            slot.push(v);
        }
    }
    Ok(MeasuredRide {
        t,
        axes: axes.into_iter().zip(values).collect(),
    })
}
