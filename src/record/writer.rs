//! Writing a run: chunked, zstd-compressed MCAP with summary, indexes and
//! statistics. A run file is a pure function of its scenario, its inputs and
//! the elevib version: nothing time- or host-dependent goes in.

use super::packed::Unpacked;
use super::packed::template::{Fitted, Row, Template, take_apart};
pub use super::sink::Encoding;
use super::sink::{NewChannel, Sink};
use super::*;
use crate::config::value_name;
use crate::model::Model;
use crate::model::rail::joint_heights;
use crate::report::Report;
use crate::stochastic::StochasticResult;
use mcap::records::Metadata;
use rayon::prelude::*;
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::{Seek, Write};
use std::sync::Arc;

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// Says its cause, so does not also return it as its source.
    #[error("MCAP write failed: {0}")]
    Mcap(mcap::McapError),
    #[error(
        "{topic} at t = {t} s: `{field}` is not a finite number (NaN or infinity); nothing was recorded"
    )]
    NonFinite {
        topic: &'static str,
        t: f64,
        field: String,
    },
    #[error("cannot encode a {topic} message: {message}")]
    Encode {
        topic: &'static str,
        message: String,
    },
}

impl From<mcap::McapError> for RecordError {
    fn from(e: mcap::McapError) -> Self {
        RecordError::Mcap(e)
    }
}

/// What a run file records besides the results.
#[derive(Debug, Clone, Default)]
pub struct RecordOptions {
    /// Per-step channels keep every N-th step (and the last); 1 = all.
    pub record_every: usize,
    /// The command line without paths, for the metadata record.
    pub command_line: String,
    /// `generated` or `survey`.
    pub rail_source: crate::record::RailSource,
    /// Extra string values for the `elevib` metadata record (e.g. the input
    /// file of `analyse`).
    pub extra_metadata: BTreeMap<String, String>,
    /// JSON messages, or packed blocks of them on the per-step channels.
    pub encoding: Encoding,
}

/// JSON bytes of a message; a NaN or infinity (which serde_json would write
/// as `null`) is an error naming the field. A null value always shows as the
/// bytes `null`, so only a message containing them (a non-finite number, or
/// text such as the scenario inside `scenario_json`) is walked as a JSON tree
/// to tell the two apart and name the field.
pub(crate) fn encode_json<T: Serialize>(
    topic: &'static str,
    t: f64,
    msg: &T,
) -> Result<Vec<u8>, RecordError> {
    let encode_error = |e: serde_json::Error| RecordError::Encode {
        topic,
        message: e.to_string(),
    };
    let bytes = serde_json::to_vec(msg).map_err(encode_error)?;
    if !bytes.windows(4).any(|w| w == b"null") {
        return Ok(bytes);
    }
    let value = serde_json::to_value(msg).map_err(encode_error)?;
    match find_null(&value, String::new()) {
        Some(field) => Err(RecordError::NonFinite { topic, t, field }),
        None => Ok(bytes),
    }
}

fn find_null(v: &Value, path: String) -> Option<String> {
    match v {
        Value::Null => Some(path),
        Value::Array(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, x)| find_null(x, format!("{path}[{i}]"))),
        Value::Object(map) => map.iter().find_map(|(k, x)| {
            let p = if path.is_empty() {
                k.clone()
            } else {
                format!("{path}.{k}")
            };
            find_null(x, p)
        }),
        _ => None,
    }
}

/// Steps recorded on per-step channels.
pub(crate) fn recorded_steps(steps: usize, every: usize) -> Vec<usize> {
    let every = every.max(1);
    let mut v: Vec<usize> = (0..=steps).step_by(every).collect();
    if v.last() != Some(&steps) {
        v.push(steps);
    }
    v
}

/// The `/run/config` message of a run.
pub(crate) fn run_config(
    model: &Model,
    result: &StochasticResult,
    opts: &RecordOptions,
) -> RunConfigMsg {
    let s = model.scenario.scenario();
    let scenario_json = serde_json::to_string_pretty(s).expect("a scenario serializes");
    RunConfigMsg {
        elevib_version: crate::VERSION.to_string(),
        scenario_sha256: sha256_hex(scenario_json.as_bytes()),
        scenario_json,
        stats_mode: value_name(&s.stats.mode),
        shoe_model: value_name(&s.shoe.model),
        k_lin_n_per_m: model.law.k_lin,
        z_fit_mm: model.law.z_fit * 1e3,
        rail_source: opts.rail_source,
        rail_seed: s.rail.seed,
        montecarlo_seed: s.montecarlo.seed,
        montecarlo_samples: s.montecarlo.samples as u64,
        random_variables: crate::report::variable_summaries(s, &result.variables),
        basis_kind: value_name(&result.basis.kind),
        basis_order: result.basis.order as u64,
        basis_terms: result.basis.len() as u64,
        basis_variables: result.basis.dims() as u64,
        basis_indices: result
            .basis
            .indices
            .iter()
            .flatten()
            .map(|&a| a as u64)
            .collect(),
        pce_recorded_terms: result.pce.recorded.iter().map(|&a| a as u64).collect(),
        natural_frequencies_hz: model.car.natural_frequencies_hz().to_vec(),
        dt: s.solver.dt,
        steps: s.steps() as u64,
        record_every: opts.record_every.max(1) as u64,
    }
}

/// The `/rail/profile` message of a model.
pub fn rail_profile(model: &Model, source: RailSource) -> RailProfileMsg {
    let r = &model.rail;
    let (lo, hi) = r.range();
    RailProfileMsg {
        source,
        position_m: r.position_m.clone(),
        deviation_mm: r.deviation_mm.clone(),
        pulse_mm: r.pulse_mm.clone().unwrap_or_default(),
        noise_mm: r.noise_mm.clone().unwrap_or_default(),
        joints_m: if source == RailSource::Generated {
            joint_heights(&model.scenario.rail, lo, hi)
        } else {
            Vec::new()
        },
    }
}

/// The `/response/acceleration` message at step n.
pub fn acceleration(report: &Report, n: usize) -> AccelerationMsg {
    let r = &report.response;
    AccelerationMsg {
        t: r.t[n],
        mean: r.mean[n],
        sd: r.sd[n],
        sd_param: r.sd_param[n],
        sd_exc: r.sd_exc[n],
        mean_plus_sd: r.mean[n] + r.sd[n],
        mean_minus_sd: r.mean[n] - r.sd[n],
        at_mean_parameters: r.at_mean_parameters[n],
        mean_xdd: r.mean_xdd[n],
        mean_thetadd: r.mean_thetadd[n],
        p5: r.p5[n],
        p95: r.p95[n],
    }
}

/// The `/sensitivity/sobol` message at step n.
pub fn sobol(report: &Report, n: usize) -> SobolMsg {
    let s = &report.sensitivity;
    SobolMsg {
        t: report.response.t[n],
        variables: s.variables.clone(),
        first_order: s.first_order.iter().map(|v| v[n]).collect(),
        total: s.total.iter().map(|v| v[n]).collect(),
        excitation_share: s.excitation_share.as_ref().map_or(0.0, |e| e[n]),
        indices: s
            .variables
            .iter()
            .enumerate()
            .map(|(i, name)| SobolIndexMsg {
                variable: name.clone(),
                first_order: s.first_order[i][n],
                total: s.total[i][n],
            })
            .collect(),
    }
}

/// The `/ride/quality` message: the report's `ride` with `t` (the end of
/// the run) and without the Monte Carlo part when none ran (a run file
/// holds no nulls).
pub fn ride_quality(report: &Report) -> Value {
    let mut v = serde_json::to_value(&report.ride).expect("ride figures serialize");
    if let Value::Object(map) = &mut v {
        map.retain(|_, x| !x.is_null());
        let t = report.response.t.last().copied().unwrap_or(0.0);
        map.insert("t".into(), Value::from(t));
        map.insert(
            "verdict".into(),
            Value::from(super::verdict::ride_lines(report)),
        );
    }
    v
}

/// The `/response/summary` message.
pub fn summary(report: &Report) -> SummaryMsg {
    let p = &report.peaks;
    let a = report.montecarlo.as_ref().map(|m| m.agreement);
    SummaryMsg {
        instants: report.instants.clone(),
        max_abs_mean: p.max_abs_mean,
        max_sd: p.max_sd,
        rms_mean: p.rms_mean,
        max_abs_at_mean_parameters: p.max_abs_at_mean_parameters,
        rms_at_mean_parameters: p.rms_at_mean_parameters,
        montecarlo_samples: report.montecarlo.as_ref().map_or(0, |m| m.samples as u64),
        max_mean_deviation: a.map_or(0.0, |a| a.max_mean_deviation),
        max_sd_deviation: a.map_or(0.0, |a| a.max_sd_deviation),
        mean_relative: a.map_or(0.0, |a| a.mean_relative),
        sd_relative: a.map_or(0.0, |a| a.sd_relative),
        noise_chaos_capture: report.noise_chaos_capture.unwrap_or(1.0),
        expansion: (&report.expansion).into(),
        solver: report.solver.clone(),
        verdict: super::verdict::summary_lines(report),
    }
}

struct Channels<W: Write + Seek> {
    sink: Sink<W>,
    ids: BTreeMap<&'static str, u16>,
    sequence: u32,
}

impl<W: Write + Seek> Channels<W> {
    fn write<T: Serialize>(&mut self, topic: &Topic, t: f64, msg: &T) -> Result<(), RecordError> {
        let data = encode_json(topic.topic, t, msg)?;
        self.write_encoded(topic, t, data)
    }

    /// The next message's sequence number and its time in nanoseconds.
    fn next(&mut self, t: f64) -> (u32, u64) {
        self.sequence += 1;
        (self.sequence, nanos(t))
    }

    fn write_row(&mut self, topic: &Topic, t: f64, numbers: Fitted) -> Result<(), RecordError> {
        let (sequence, time) = self.next(t);
        let row = Row {
            numbers,
            sequence,
            log_time: time,
            publish_time: time,
        };
        self.sink.write_row(self.ids[topic.topic], row)?;
        Ok(())
    }

    fn write_encoded(&mut self, topic: &Topic, t: f64, data: Vec<u8>) -> Result<(), RecordError> {
        let (sequence, time) = self.next(t);
        let message = Unpacked {
            sequence,
            log_time: time,
            publish_time: time,
            data,
        };
        self.sink.write(self.ids[topic.topic], message)?;
        Ok(())
    }
}

/// Steps encoded together before they are written (bounds the memory of
/// the encoded messages of long runs).
const ENCODE_BATCH: usize = 4096;

/// A per-step message as the sink takes it.
enum Payload {
    Json(Vec<u8>),
    /// Its numbers, for a packed channel whose template it fits.
    Row(Fitted),
}

type Encoded = (&'static Topic, f64, Payload);

/// How the per-step messages of a step are turned into what is kept of them.
trait StepEncoding: Sync {
    type Out: Send;
    fn encoded<T: Serialize>(
        &self,
        topic: &'static Topic,
        t: f64,
        msg: &T,
    ) -> Result<Self::Out, RecordError>;
}

/// JSON, except where a packed channel's template fits: then the numbers
/// alone, which the sink packs into the same block without printing them.
struct Rows(BTreeMap<&'static str, Arc<Template>>);

impl StepEncoding for Rows {
    type Out = Encoded;
    fn encoded<T: Serialize>(
        &self,
        topic: &'static Topic,
        t: f64,
        msg: &T,
    ) -> Result<Encoded, RecordError> {
        if let Some(template) = self.0.get(topic.topic)
            && let Some(taken) = take_apart(msg, template.text_len())
            && let Some(numbers) = template.fit(taken)
        {
            return Ok((topic, t, Payload::Row(numbers)));
        }
        Ok((topic, t, Payload::Json(encode_json(topic.topic, t, msg)?)))
    }
}

/// Each channel's template, from its first message and that message's JSON.
struct Templates;

impl StepEncoding for Templates {
    type Out = Option<(&'static str, Arc<Template>)>;
    fn encoded<T: Serialize>(
        &self,
        topic: &'static Topic,
        t: f64,
        msg: &T,
    ) -> Result<Self::Out, RecordError> {
        let json = encode_json(topic.topic, t, msg)?;
        Ok(take_apart(msg, json.len())
            .and_then(|taken| Template::new(taken, &json))
            .map(|template| (topic.topic, Arc::new(template))))
    }
}

/// The per-step messages of step n, encoded, in channel order.
fn step_messages<E: StepEncoding>(
    encoding: &E,
    model: &Model,
    result: &StochasticResult,
    report: &Report,
    n: usize,
    kept: usize,
    by_law: &(dyn Fn(f64, f64) -> (f64, f64) + Sync),
) -> Result<Vec<E::Out>, RecordError> {
    let e = &model.excitation;
    let mut out = Vec::with_capacity(5);
    let t = e.t[n];
    let (upper_nonlinear, upper_linear) = by_law(e.f_upper[n], e.f_upper_other[n]);
    let (lower_nonlinear, lower_linear) = by_law(e.f_lower[n], e.f_lower_other[n]);
    out.push(encoding.encoded(
        &SHOE_FORCES,
        t,
        &ShoeForcesMsg {
            t,
            y_upper_m: e.y_upper[n],
            y_lower_m: e.y_lower[n],
            d_upper_mm: e.d_upper_mm[n],
            d_lower_mm: e.d_lower_mm[n],
            f_upper_n: e.f_upper[n],
            f_lower_n: e.f_lower[n],
            f_upper_nonlinear_n: upper_nonlinear,
            f_upper_linear_n: upper_linear,
            f_lower_nonlinear_n: lower_nonlinear,
            f_lower_linear_n: lower_linear,
            fx_n: e.load.force_x[n],
            m_theta_nm: e.load.moment[n],
        },
    )?);
    let pce = &result.pce;
    out.push(encoding.encoded(
        &PCE_COEFFICIENTS,
        t,
        &PceCoefficientsMsg {
            t,
            accel: pce.accel.at(n, kept).to_vec(),
            x: pce.x.at(n, kept).to_vec(),
            theta: pce.theta.at(n, kept).to_vec(),
            accel_rest_energy: pce.accel.rest_energy[n],
            x_rest_energy: pce.x.rest_energy[n],
            theta_rest_energy: pce.theta.rest_energy[n],
        },
    )?);
    out.push(encoding.encoded(&RESPONSE_ACCELERATION, t, &acceleration(report, n))?);
    out.push(encoding.encoded(&SENSITIVITY_SOBOL, t, &sobol(report, n))?);
    if let Some(mc) = &result.montecarlo {
        out.push(encoding.encoded(
            &MONTECARLO_ACCELERATION,
            t,
            &MonteCarloMsg {
                t,
                samples: mc.samples as u64,
                mean: mc.mean[n],
                sd: mc.sd[n],
                se_mean: mc.se_mean[n],
                se_sd: mc.se_sd[n],
            },
        )?);
    }
    if let Some(m) = &report.measured
        && let Some(sample) = aligned_sample(m, t, n)
    {
        out.push(encoding.encoded(&MEASURED_ACCELERATION, t, &sample)?);
    }
    Ok(out)
}

/// Write a complete run: its configuration and rail, every recorded step,
/// the closing summaries, the metadata and the scenario attachment.
/// `finish()` is called here and its error returned.
pub fn write_run<W: Write + Seek>(
    out: W,
    model: &Model,
    result: &StochasticResult,
    report: &Report,
    opts: &RecordOptions,
) -> Result<W, RecordError> {
    let mut ch = open_channels(out, result, report, opts)?;
    let config = run_config(model, result, opts);
    ch.write(&RUN_CONFIG, 0.0, &config)?;
    ch.write(&RAIL_PROFILE, 0.0, &rail_profile(model, opts.rail_source))?;
    write_steps(&mut ch, model, result, report, opts)?;
    let t_end = *model.excitation.t.last().expect("at least one step");
    ch.write(&RESPONSE_SUMMARY, t_end, &summary(report))?;
    ch.write(&RIDE_QUALITY, t_end, &ride_quality(report))?;
    if let Some(m) = &report.measured {
        let msg = ComparisonSummaryMsg::of(m, report.measured_lines());
        ch.write(&COMPARISON_SUMMARY, t_end, &msg)?;
    }
    if let Some(c) = &report.calibration {
        ch.write(
            &super::calibration::CALIBRATION_POSTERIOR,
            t_end,
            &super::calibration::CalibrationPosteriorMsg::of(c),
        )?;
    }
    let mut metadata = BTreeMap::from([
        ("version".to_string(), crate::VERSION.to_string()),
        (
            "scenario_sha256".to_string(),
            config.scenario_sha256.clone(),
        ),
        ("command".to_string(), opts.command_line.clone()),
    ]);
    metadata.extend(opts.extra_metadata.clone());
    ch.sink.flush_all()?;
    ch.sink.writer.write_metadata(&Metadata {
        name: METADATA_NAME.to_string(),
        metadata,
    })?;
    ch.sink.writer.attach(&mcap::Attachment {
        log_time: 0,
        create_time: 0,
        name: SCENARIO_ATTACHMENT.to_string(),
        media_type: "application/json".to_string(),
        data: std::borrow::Cow::Borrowed(config.scenario_json.as_bytes()),
    })?;
    Ok(ch.sink.finish()?)
}

/// A writer with every channel of the run registered, in the order of
/// `TOPICS` (the per-step ones packed when the encoding is).
fn open_channels<W: Write + Seek>(
    out: W,
    result: &StochasticResult,
    report: &Report,
    opts: &RecordOptions,
) -> Result<Channels<W>, RecordError> {
    let library = format!("elevib {}", crate::VERSION);
    let writer = sink::write_options(opts.encoding, &library, "").create(out)?;
    let mut sink = Sink::new(writer);
    let mut ids = BTreeMap::new();
    let with_mc = result.montecarlo.is_some();
    let mut register =
        |sink: &mut Sink<W>, topic: Topic, packed: bool| -> Result<(), RecordError> {
            let schema =
                sink.writer
                    .add_schema(topic.schema_name, "jsonschema", topic.schema.as_bytes())?;
            let channel = NewChannel {
                id: None,
                schema_id: schema,
                topic: topic.topic,
                encoding: "json",
                metadata: &BTreeMap::new(),
            };
            ids.insert(topic.topic, sink.add_channel(channel, packed)?);
            Ok(())
        };
    for topic in TOPICS {
        if topic == MONTECARLO_ACCELERATION && !with_mc {
            continue;
        }
        let packed = opts.encoding == Encoding::Packed && PER_STEP.contains(&topic);
        register(&mut sink, topic, packed)?;
    }
    if report.measured.is_some() {
        // a measured trace stays JSON whatever the encoding
        for topic in [MEASURED_ACCELERATION, COMPARISON_SUMMARY] {
            register(&mut sink, topic, false)?;
        }
    }
    if report.calibration.is_some() {
        register(&mut sink, super::calibration::CALIBRATION_POSTERIOR, false)?;
    }
    Ok(Channels {
        sink,
        ids,
        sequence: 0,
    })
}

/// Every recorded step's messages. They are encoded in parallel a batch of
/// steps at a time (JSON encoding is most of a recording's cost) and
/// written in order, so the bytes are those of a sequential write.
fn write_steps<W: Write + Seek>(
    ch: &mut Channels<W>,
    model: &Model,
    result: &StochasticResult,
    report: &Report,
    opts: &RecordOptions,
) -> Result<(), RecordError> {
    let e = &model.excitation;
    let kept = result.pce.recorded.len();
    // The excitation holds both laws' forces: the chosen one and the other.
    let by_law = |chosen: f64, other: f64| match model.law.model {
        crate::config::ShoeModel::Nonlinear => (chosen, other),
        crate::config::ShoeModel::Linear => (other, chosen),
    };
    let steps = recorded_steps(e.t.len() - 1, opts.record_every);
    let rows = match opts.encoding {
        Encoding::Json => Rows(BTreeMap::new()),
        Encoding::Packed => {
            let first = step_messages(&Templates, model, result, report, steps[0], kept, &by_law)?;
            // only the per-step channels are packed (a measured trace stays JSON)
            Rows(
                first
                    .into_iter()
                    .flatten()
                    .filter(|(topic, _)| PER_STEP.iter().any(|p| p.topic == *topic))
                    .collect(),
            )
        }
    };
    for batch in steps.chunks(ENCODE_BATCH) {
        let encoded: Vec<Vec<Encoded>> = batch
            .par_iter()
            .map(|&n| step_messages(&rows, model, result, report, n, kept, &by_law))
            .collect::<Result<_, RecordError>>()?;
        for (topic, t, payload) in encoded.into_iter().flatten() {
            match payload {
                Payload::Json(data) => ch.write_encoded(topic, t, data)?,
                Payload::Row(numbers) => ch.write_row(topic, t, numbers)?,
            }
        }
    }
    Ok(())
}
