//! Re-running the stochastic response against a recorded rail: the input
//! side of `elevib analyse` (which file, which profile, which scenario) and
//! the comparison of a re-run with what was recorded.

use crate::config::Scenario;
use crate::model::rail::RailProfile;
use crate::record::reader::{self, ReadError, Recording};
use crate::record::{AccelerationMsg, RAIL_PROFILE, RUN_CONFIG, RailProfileMsg};
use crate::report::Report;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("{file}: {cause}")]
    NotMcap { file: String, cause: ReadError },
    #[error("{file} is damaged: {problem}")]
    Damaged { file: String, problem: String },
    #[error(
        "{file} has no `{topic}` channel (its topics: {topics}); pass --rail-topic to name the rail profile"
    )]
    NoRail {
        file: String,
        topic: String,
        topics: String,
    },
    #[error(
        "{file}: channel `{topic}` has schema `{schema}`, not {expected}; it is not an elevib rail profile"
    )]
    WrongSchema {
        file: String,
        topic: String,
        schema: String,
        expected: &'static str,
    },
    #[error(
        "{file}: message {index} on `{topic}` does not match the rail-profile schema: {message}"
    )]
    BadRailMessage {
        file: String,
        topic: String,
        index: usize,
        message: String,
    },
    #[error("{file}: the recorded /run/config does not hold a usable scenario: {message}")]
    BadConfig { file: String, message: String },
}

/// What an input file offers to a re-run.
#[derive(Debug, Clone)]
pub struct Input {
    pub recording: Recording,
    /// The rail profile (from the first message on the rail topic).
    pub rail: RailProfile,
    /// `generated` or `survey`.
    pub rail_source: crate::record::RailSource,
    /// The recorded run's scenario, if the file is a run.
    pub scenario: Option<Scenario>,
    /// The recorded `/response/acceleration`, if any.
    pub recorded: Vec<AccelerationMsg>,
    /// Where the file breaks off, if it does (what precedes it is read).
    pub truncated: Option<Truncated>,
}

/// A file read by linear scan up to a break.
#[derive(Debug, Clone, PartialEq)]
pub struct Truncated {
    pub file: String,
    /// Where and why reading stopped.
    pub why: String,
    /// Messages read before the break.
    pub messages: usize,
}

impl std::fmt::Display for Truncated {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}: {}; read by linear scan up to the break ({} messages)",
            self.file, self.why, self.messages
        )
    }
}

/// Read an input file: a run or an imported survey.
pub fn load(bytes: &[u8], file: &str, rail_topic: &str) -> Result<Input, ReplayError> {
    let recording = reader::read(bytes).map_err(|cause| ReplayError::NotMcap {
        file: file.to_string(),
        cause,
    })?;
    if let Some(p) = recording.errors().next() {
        let at = p.offset.map(|o| format!(" (byte {o})")).unwrap_or_default();
        return Err(ReplayError::Damaged {
            file: file.to_string(),
            problem: format!("{}{at}", p.message),
        });
    }
    let truncated = recording.truncated.as_ref().map(|why| Truncated {
        file: file.to_string(),
        why: why.clone(),
        messages: recording.messages.len(),
    });
    check_rail_channel(&recording, file, rail_topic)?;
    let (rail, rail_source) = rail_profile(&recording, file, rail_topic)?;
    let scenario = recorded_scenario(&recording, file)?;
    let recorded = recording
        .topic_messages(crate::record::RESPONSE_ACCELERATION.topic)
        .filter_map(|m| serde_json::from_slice(&m.data).ok())
        .collect();
    Ok(Input {
        rail_source,
        recording,
        rail,
        scenario,
        recorded,
        truncated,
    })
}

/// The rail topic is there and carries the rail-profile schema.
fn check_rail_channel(
    recording: &Recording,
    file: &str,
    rail_topic: &str,
) -> Result<(), ReplayError> {
    let channel = recording.channels.values().find(|c| c.topic == rail_topic);
    let Some(channel) = channel else {
        let topics = recording.topics();
        return Err(ReplayError::NoRail {
            file: file.to_string(),
            topic: rail_topic.to_string(),
            topics: if topics.is_empty() {
                "none".to_string()
            } else {
                topics.join(", ")
            },
        });
    };
    let schema = recording
        .schemas
        .get(&channel.schema_id)
        .map_or("", |s| s.name.as_str());
    if schema != RAIL_PROFILE.schema_name {
        return Err(ReplayError::WrongSchema {
            file: file.to_string(),
            topic: rail_topic.to_string(),
            schema: schema.to_string(),
            expected: RAIL_PROFILE.schema_name,
        });
    }
    Ok(())
}

/// The rail profile of the topic's first message, with its pulse and noise
/// parts when recorded.
fn rail_profile(
    recording: &Recording,
    file: &str,
    rail_topic: &str,
) -> Result<(RailProfile, crate::record::RailSource), ReplayError> {
    let bad = |index: usize, message: String| ReplayError::BadRailMessage {
        file: file.to_string(),
        topic: rail_topic.to_string(),
        index,
        message,
    };
    let msg = recording
        .topic_messages(rail_topic)
        .next()
        .ok_or_else(|| bad(0, "the channel has no messages".to_string()))?;
    let profile: RailProfileMsg =
        serde_json::from_slice(&msg.data).map_err(|e| bad(0, e.to_string()))?;
    let mut rail = RailProfile::survey(profile.position_m.clone(), profile.deviation_mm.clone())
        .map_err(|e| bad(0, e.to_string()))?;
    if !profile.pulse_mm.is_empty() && profile.pulse_mm.len() == rail.position_m.len() {
        rail.pulse_mm = Some(profile.pulse_mm);
    }
    if !profile.noise_mm.is_empty() && profile.noise_mm.len() == rail.position_m.len() {
        rail.noise_mm = Some(profile.noise_mm);
    }
    Ok((rail, profile.source))
}

/// The recorded run's scenario, if the file is a run.
fn recorded_scenario(recording: &Recording, file: &str) -> Result<Option<Scenario>, ReplayError> {
    Ok(match recording.topic_messages(RUN_CONFIG.topic).next() {
        None => None,
        Some(m) => {
            // Only the scenario text is needed: read it alone, so run files
            // whose /run/config has other fields (other versions) still replay.
            let bad = |message: String| ReplayError::BadConfig {
                file: file.to_string(),
                message,
            };
            let config: serde_json::Value =
                serde_json::from_slice(&m.data).map_err(|e| bad(e.to_string()))?;
            let text = config["scenario_json"]
                .as_str()
                .ok_or_else(|| bad("no `scenario_json` text field".to_string()))?;
            Some(Scenario::from_json(text, file).map_err(|e| bad(e.to_string()))?)
        }
    })
}

/// A re-run against the recorded response, at the recorded instants.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ReplayComparison {
    /// Recorded instants that the re-run also has.
    pub compared: usize,
    pub max_abs_diff_mean: f64,
    pub max_abs_diff_sd: f64,
    /// Every compared value equal to the bit.
    pub identical: bool,
}

pub fn compare(recorded: &[AccelerationMsg], rerun: &Report) -> ReplayComparison {
    let r = &rerun.response;
    let dt = rerun.scenario.solver.dt;
    let mut out = ReplayComparison {
        compared: 0,
        max_abs_diff_mean: 0.0,
        max_abs_diff_sd: 0.0,
        identical: true,
    };
    for m in recorded {
        let n = (m.t / dt).round() as usize;
        if n >= r.t.len() || r.t[n] != m.t {
            continue;
        }
        out.compared += 1;
        out.max_abs_diff_mean = out.max_abs_diff_mean.max((r.mean[n] - m.mean).abs());
        out.max_abs_diff_sd = out.max_abs_diff_sd.max((r.sd[n] - m.sd).abs());
        out.identical &= r.mean[n].to_bits() == m.mean.to_bits()
            && r.sd[n].to_bits() == m.sd.to_bits()
            && r.sd_param[n].to_bits() == m.sd_param.to_bits()
            && r.sd_exc[n].to_bits() == m.sd_exc.to_bits();
    }
    out.identical &= out.compared > 0;
    out
}
