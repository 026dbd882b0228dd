//! In-repo fuzzing on stable Rust: property tests that feed every reader
//! mutated and random input — survey and meter CSV, MCAP files (bit flips,
//! truncations, huge length fields, duplicated and spliced records),
//! scenario JSON and `--set` values, campaign files — and assert no panic,
//! bounded memory (this binary runs under a 4 GiB address-space limit, so
//! an allocation sized by a damaged field aborts it) and either a clean
//! error or a result that holds its invariants.
//!
//! Seeded: the same cases every run. `ELEVIB_FUZZ_CASES=100000` multiplies
//! the default counts (a few thousand in all) for a long hunt.

#[path = "common/lz4.rs"]
mod common;

use elevib::config::Scenario;
use elevib::record::reader;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::sync::Once;

/// Cases for a target: its default share, or the environment's count.
fn cases(default: u32) -> u32 {
    std::env::var("ELEVIB_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn limit_memory() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let limit = libc::rlimit {
            rlim_cur: 4 << 30,
            rlim_max: 4 << 30,
        };
        // SAFETY: setting this process's own limit with a valid struct.
        let r = unsafe { libc::setrlimit(libc::RLIMIT_AS, &limit) };
        assert_eq!(r, 0, "cannot limit the address space");
    });
}

fn runner(cases: u32) -> TestRunner {
    limit_memory();
    let config = Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 200,
        ..Config::default()
    };
    TestRunner::new_with_rng(config, TestRng::deterministic_rng(RngAlgorithm::ChaCha))
}

fn short_message(e: &dyn std::fmt::Display) -> Result<(), TestCaseError> {
    let m = e.to_string();
    prop_assert!(m.len() < 2000, "a {}-byte message", m.len());
    Ok(())
}

// ---------------------------------------------------------------- CSV

/// A valid text with one byte changed and cut short somewhere.
fn damaged(valid: &'static str) -> impl Strategy<Value = String> {
    (0..valid.len(), any::<u8>(), 0..valid.len()).prop_map(move |(at, byte, cut)| {
        let mut b = valid.as_bytes().to_vec();
        b[at] = byte;
        b.truncate(cut.max(1));
        String::from_utf8_lossy(&b).into_owned()
    })
}

fn csv_text() -> impl Strategy<Value = String> {
    let valid = "# survey\nposition_m,deviation_mm\n0,0.1\n0.5,-0.2\n1.0,0.05\n2.5,0.3\n";
    let cell = prop_oneof![
        Just("".to_string()),
        "-?[0-9]{0,4}(\\.[0-9]{0,3})?(e-?[0-9]{1,3})?",
        Just("NaN".to_string()),
        Just("inf".to_string()),
        "[ a-z\"#;\t,]{0,6}",
        Just("9".repeat(400)),
    ];
    let row = prop::collection::vec(cell, 0..4).prop_map(|c| c.join(","));
    prop_oneof![
        prop::collection::vec(row, 0..12)
            .prop_map(|rows| format!("position_m,deviation_mm\n{}", rows.join("\n"))),
        damaged(valid),
        "[\\PC]{0,200}",
    ]
}

#[test]
fn survey_csv_never_panics() {
    let format = elevib::survey::SurveyFormat::default();
    runner(cases(3000))
        .run(&csv_text(), |text| {
            match elevib::survey::parse(&text, "fuzz.csv", &format) {
                Ok(p) => {
                    prop_assert!(p.position_m.len() >= 2);
                    prop_assert!(p.position_m.windows(2).all(|w| w[0] < w[1]));
                    prop_assert!(p.deviation_mm.iter().all(|d| d.is_finite()));
                }
                Err(e) => short_message(&e)?,
            }
            Ok(())
        })
        .unwrap();
}

fn meter_csv_text() -> impl Strategy<Value = String> {
    let valid = "# meter\ntime_s,acc_x,acc_y [mg],z\n0,0.1,3,0\n0.002,-0.2,4,0.1\n0.004,0.05,-2,0\n0.006,0.3,1,0.2\n";
    let cell = prop_oneof![
        Just("".to_string()),
        "-?[0-9]{0,4}(\\.[0-9]{0,3})?(e-?[0-9]{1,3})?",
        Just("NaN".to_string()),
        Just("-inf".to_string()),
        "[ a-z\"#;\t,\\[\\]()]{0,6}",
        Just("9".repeat(400)),
    ];
    let header = prop_oneof![
        Just("t,y".to_string()),
        Just("time_ms,ax,ay,az".to_string()),
        Just("Time [s];Acc Y (g)".to_string()),
        "[a-z_ \\[\\]()]{0,8}(,[a-z_ \\[\\]()]{0,8}){0,3}",
    ];
    let row = prop::collection::vec(cell, 0..5).prop_map(|c| c.join(","));
    prop_oneof![
        (header, prop::collection::vec(row, 0..12))
            .prop_map(|(h, rows)| format!("{h}\n{}", rows.join("\n"))),
        damaged(valid),
        "[\\PC]{0,200}",
    ]
}

#[test]
fn meter_csv_never_panics() {
    use elevib::measured::import::{RideFormat, parse};
    let formats = [
        RideFormat::default(),
        RideFormat {
            time_column: Some("time_ms".into()),
            axis_columns: vec![(elevib::measured::MeterAxis::Y, "ay".into())],
            accept_large: true,
            ..RideFormat::default()
        },
    ];
    runner(cases(3000))
        .run(&(meter_csv_text(), 0..formats.len()), |(text, which)| {
            match parse(&text, "fuzz.csv", &formats[which]) {
                Ok(r) => {
                    let ride = &r.ride;
                    prop_assert!(ride.t.len() >= 2);
                    prop_assert!(ride.t.windows(2).all(|w| w[0] < w[1]));
                    prop_assert!(!ride.axes.is_empty());
                    for (_, v) in &ride.axes {
                        prop_assert_eq!(v.len(), ride.t.len());
                        prop_assert!(v.iter().all(|a| a.is_finite()));
                    }
                    let step = ride.step();
                    prop_assert!(step > 0.0);
                    if let Err(e) = elevib::measured::rating::rate(ride, None, step, false) {
                        short_message(&e)?;
                    }
                }
                Err(e) => short_message(&e)?,
            }
            Ok(())
        })
        .unwrap();
}

// ---------------------------------------------------------------- MCAP

/// A real run file (short, so each case is cheap) and a foreign lz4 one.
fn seed_files() -> Vec<Vec<u8>> {
    let s = Scenario::default()
        .with_overrides(&["motion.duration=0.05", "montecarlo.samples=4"])
        .unwrap();
    s.validate().unwrap();
    let model = elevib::model::Model::build(&s.validate().unwrap(), None).unwrap();
    let (result, report) = elevib::report::run(&model, &|_| {}).unwrap();
    let options = elevib::record::writer::RecordOptions {
        record_every: 1,
        ..Default::default()
    };
    let run = elevib::record::writer::write_run(
        std::io::Cursor::new(Vec::new()),
        &model,
        &result,
        &report,
        &options,
    )
    .unwrap()
    .into_inner();
    let packed = elevib::record::writer::write_run(
        std::io::Cursor::new(Vec::new()),
        &model,
        &result,
        &report,
        &elevib::record::writer::RecordOptions {
            encoding: elevib::record::writer::Encoding::Packed,
            ..options
        },
    )
    .unwrap()
    .into_inner();
    let lz4 = common::lz4_file(
        Some(256),
        40,
        b"{\"type\":\"object\"}",
        b"{\"position_m\": [0, 1], \"deviation_mm\": [0, 0]}",
    );
    // a measured ride: the meter's record of a short run
    let ride = elevib::measured::synthetic::record(
        &model.excitation.t,
        &result.mean,
        elevib::measured::MeterAxis::Y,
        true,
        &elevib::measured::synthetic::Meter {
            rate_hz: 256.0,
            lead_s: 0.02,
            tail_s: 0.0,
            noise: 1e-3,
            seed: 1,
        },
    );
    let source = elevib::record::MeasuredSourceMsg {
        file_name: "m.csv".into(),
        sha256: "00".into(),
        time_column: "t".into(),
        axes: vec!["x".into(), "y".into(), "z".into()],
        columns: vec!["x".into(), "y".into(), "z".into()],
        units: "m/s2".into(),
        time_units: "s".into(),
        rate_hz: 256.0,
        samples: ride.t.len() as u64,
        start_s: 0.0,
        duration_s: ride.duration(),
    };
    let ride_file =
        elevib::record::measured::write_ride(std::io::Cursor::new(Vec::new()), &ride, &source)
            .unwrap()
            .into_inner();
    vec![run, lz4, packed, ride_file]
}

#[derive(Debug, Clone)]
enum Mutation {
    Flip {
        at: usize,
        bit: u8,
    },
    Truncate {
        at: usize,
    },
    /// Overwrite 8 bytes (a length, size or offset field) with a huge value.
    Huge {
        at: usize,
        value: u64,
    },
    /// A 4-byte length field set to 0xFFFFFFFF-ish.
    Huge32 {
        at: usize,
        value: u32,
    },
    /// Copy a span elsewhere (duplicated or spliced records).
    Splice {
        from: usize,
        len: usize,
        to: usize,
    },
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let at = any::<usize>();
    prop_oneof![
        (at, 0u8..8).prop_map(|(at, bit)| Mutation::Flip { at, bit }),
        at.prop_map(|at| Mutation::Truncate { at }),
        (
            at,
            prop_oneof![
                Just(u64::MAX),
                Just(64u64 << 30),
                Just(1u64 << 33),
                any::<u64>()
            ]
        )
            .prop_map(|(at, value)| Mutation::Huge { at, value }),
        (
            at,
            prop_oneof![Just(u32::MAX), Just(1u32 << 31), any::<u32>()]
        )
            .prop_map(|(at, value)| Mutation::Huge32 { at, value }),
        (at, 0usize..4096, at).prop_map(|(from, len, to)| Mutation::Splice { from, len, to }),
    ]
}

/// Offsets of the top-level record headers (where length fields live).
fn record_starts(buf: &[u8]) -> Vec<usize> {
    let mut out = Vec::new();
    let mut pos = 8;
    while pos + 9 <= buf.len() {
        out.push(pos);
        let len = u64::from_le_bytes(buf[pos + 1..pos + 9].try_into().unwrap());
        match usize::try_from(len)
            .ok()
            .and_then(|l| pos.checked_add(9 + l))
        {
            Some(next) if buf[pos] != 0x02 => pos = next,
            _ => break,
        }
    }
    out
}

fn apply(mut b: Vec<u8>, m: &Mutation, starts: &[usize]) -> Vec<u8> {
    let n = b.len();
    // Length fields sit right after a record's opcode or early in its
    // body: aim half of the big-value writes there.
    let near_field = |at: usize| {
        let r = starts[at % starts.len()];
        (r + 1 + (at / starts.len()) % 40).min(n.saturating_sub(8))
    };
    match *m {
        Mutation::Flip { at, bit } => b[at % n] ^= 1 << bit,
        Mutation::Truncate { at } => b.truncate(at % n),
        Mutation::Huge { at, value } => {
            let p = if at % 2 == 0 {
                near_field(at / 2)
            } else {
                at % (n - 8)
            };
            b[p..p + 8].copy_from_slice(&value.to_le_bytes());
        }
        Mutation::Huge32 { at, value } => {
            let p = if at % 2 == 0 {
                near_field(at / 2)
            } else {
                at % (n - 4)
            };
            b[p..p + 4].copy_from_slice(&value.to_le_bytes());
        }
        Mutation::Splice { from, len, to } => {
            let from = from % n;
            let span: Vec<u8> = b[from..(from + len).min(n)].to_vec();
            let to = to % n;
            b.splice(to..to, span);
        }
    }
    b
}

/// A seed with the mutations applied in turn (until it is too short).
fn mutated(seed: &[u8], mutations: &[Mutation], starts: &[usize]) -> Vec<u8> {
    let mut bytes = seed.to_vec();
    for m in mutations {
        if bytes.len() < 16 {
            break;
        }
        bytes = apply(bytes, m, starts);
    }
    bytes
}

#[test]
fn mcap_reader_never_panics_or_allocates_by_a_damaged_field() {
    let seeds = seed_files();
    let starts: Vec<Vec<usize>> = seeds.iter().map(|s| record_starts(s)).collect();
    let strategy = (0..seeds.len(), prop::collection::vec(mutation(), 1..4));
    runner(cases(1500))
        .run(&strategy, |(which, mutations)| {
            let bytes = mutated(&seeds[which], &mutations, &starts[which]);
            let before = bytes.clone();
            match reader::read(&bytes) {
                Ok(mut rec) => {
                    elevib::record::integrity::check_consistency(&mut rec, true);
                    for p in &rec.problems {
                        short_message(&p.message)?;
                    }
                    // export: refuses damage, and names files safely
                    match elevib::export::csv_files(&rec, "fuzz.mcap") {
                        Ok(files) => {
                            for f in &files {
                                prop_assert!(
                                    f.name
                                        .chars()
                                        .all(|c| c.is_ascii_alphanumeric() || "_-.".contains(c))
                                        && !f.name.starts_with('.')
                                        && f.name.len() <= 120,
                                    "unsafe CSV name {:?}",
                                    f.name
                                );
                            }
                        }
                        Err(e) => short_message(&e)?,
                    }
                }
                Err(e) => short_message(&e)?,
            }
            if let Err(e) = elevib::replay::load(&bytes, "fuzz.mcap", "/rail/profile") {
                short_message(&e)?;
            }
            // the measured-ride reader, and a rating of what it reads
            match elevib::record::measured::read_rateable(&bytes, "fuzz.mcap") {
                Ok(elevib::record::measured::Rateable::Measured { ride, .. })
                | Ok(elevib::record::measured::Rateable::Run { ride, .. }) => {
                    prop_assert!(ride.t.len() >= 2 && ride.t.windows(2).all(|w| w[0] < w[1]));
                    prop_assert!(ride.axes.iter().all(|(_, v)| v.len() == ride.t.len()));
                    let step = ride.step();
                    if step > 0.0
                        && step.is_finite()
                        && let Err(e) = elevib::measured::rating::rate(&ride, None, step, false)
                    {
                        short_message(&e)?;
                    }
                }
                Err(e) => short_message(&e)?,
            }
            prop_assert_eq!(&bytes, &before, "the input was modified");
            Ok(())
        })
        .unwrap();
}

/// Blocks of the seed run's per-step channels, uncompressed, so the
/// mutations reach the block decoder itself (in a file, most damage stops
/// at the chunk's CRC).
fn seed_blocks() -> Vec<Vec<u8>> {
    let rec = reader::read(&seed_files()[0]).unwrap();
    rec.channels
        .keys()
        .filter_map(|&id| {
            let messages: Vec<_> = rec
                .messages
                .iter()
                .filter(|m| m.channel_id == id)
                .map(elevib::record::packed::Message::from)
                .collect();
            (messages.len() > 1).then(|| elevib::record::packed::pack(&messages).unwrap())
        })
        .collect()
}

#[test]
fn packed_blocks_never_panic_or_expand_without_bound() {
    let seeds = seed_blocks();
    assert!(seeds.len() >= 4, "the seed run has its per-step channels");
    // the header's counts and lengths, and the first columns' fields
    let starts: Vec<usize> = (0..16).map(|k| 4 * k).collect();
    let strategy = (0..seeds.len(), prop::collection::vec(mutation(), 1..4));
    runner(cases(1500))
        .run(&strategy, |(which, mutations)| {
            let bytes = mutated(&seeds[which], &mutations, &starts);
            match elevib::record::packed::decode::unpack(&bytes) {
                Ok(messages) => {
                    let out: usize = messages.iter().map(|m| m.data.len()).sum();
                    prop_assert!(
                        out <= 100 * bytes.len(),
                        "{} bytes from {}",
                        out,
                        bytes.len()
                    );
                }
                Err(e) => short_message(&e)?,
            }
            Ok(())
        })
        .unwrap();
}

// ---------------------------------------------------------------- scenarios

fn override_value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0".to_string()),
        Just("-0".to_string()),
        Just("-1".to_string()),
        Just("1e-300".to_string()),
        Just("1e300".to_string()),
        Just("1e20".to_string()),
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just("null".to_string()),
        Just("true".to_string()),
        Just("18446744073709551615".to_string()),
        Just("99999999999999999999999".to_string()),
        Just("linear".to_string()),
        Just("process".to_string()),
        Just("uniform".to_string()),
        Just("exponential".to_string()),
        Just("[1, 2]".to_string()),
        Just("{\"a\": 1}".to_string()),
        (-1e3f64..1e3).prop_map(|v| v.to_string()),
        (0f64..0.6).prop_map(|v| v.to_string()),
        (0u32..20).prop_map(|v| v.to_string()),
        "[a-z.=]{0,12}",
    ]
}

#[test]
fn scenario_overrides_and_files_never_panic() {
    let paths = Scenario::leaf_paths();
    let strategy = (
        prop::collection::vec((0..paths.len(), override_value()), 1..5),
        "[\\PC]{0,40}",
    );
    runner(cases(1500))
        .run(&strategy, |(sets, junk)| {
            // a scenario file of random text
            if let Err(e) = Scenario::from_json(&junk, "fuzz.json") {
                short_message(&e)?;
            }
            // short runs, so a valid draw can be run to the end
            let mut overrides = vec![
                "motion.duration=0.05".to_string(),
                "montecarlo.samples=3".to_string(),
            ];
            overrides.extend(sets.iter().map(|(i, v)| format!("{}={v}", paths[*i])));
            let scenario = match Scenario::default().with_overrides(&overrides) {
                Ok(s) => s,
                Err(e) => return short_message(&e),
            };
            if let Err(e) = scenario.validate() {
                return short_message(&e);
            }
            let f = elevib::validate::footprint::Footprint::of(&scenario);
            let affordable = f.steps <= 5e4
                && f.rail_points <= 1e6
                && f.basis_terms <= 64
                && scenario.montecarlo.samples <= 64;
            match elevib::model::Model::build(&scenario.validate().unwrap(), None) {
                Ok(model) if affordable => {
                    if let Err(e) = elevib::report::run(&model, &|_| {}) {
                        short_message(&e)?;
                    }
                }
                Ok(_) => {}
                Err(e) => short_message(&e)?,
            }
            Ok(())
        })
        .unwrap();
}

// ---------------------------------------------------------------- campaigns

fn name() -> impl Strategy<Value = String> {
    prop_oneof![
        "[A-Za-z0-9._-]{1,12}",
        Just("../escaped".to_string()),
        Just("/etc/passwd".to_string()),
        Just("..".to_string()),
        Just(".hidden".to_string()),
        Just("a/b".to_string()),
        Just("".to_string()),
        Just("x".repeat(300)),
        "[\\PC]{0,10}",
    ]
}

fn sweep_value() -> impl Strategy<Value = serde_json::Value> {
    prop_oneof![
        (0.1f64..2.0).prop_map(serde_json::Value::from),
        Just(serde_json::json!(".5")),
        Just(serde_json::json!("../up")),
        Just(serde_json::json!(1e300)),
        Just(serde_json::json!(null)),
        Just(serde_json::json!("x".repeat(150))),
    ]
}

#[test]
fn campaign_files_never_panic_and_only_name_safe_files() {
    let paths = [
        "rail.scale",
        "car.m",
        "motion.speed",
        "shoe.model",
        "random.l1.cv",
        "no.such",
    ];
    let strategy = (
        prop::collection::vec(name(), 0..4),
        prop::collection::btree_map(
            prop::sample::select(paths.to_vec()),
            prop::collection::vec(sweep_value(), 0..4),
            0..3,
        ),
        prop::collection::vec(1usize..200, 0..12),
    );
    let base = Scenario::default();
    runner(cases(600))
        .run(&strategy, |(names, sweep, wide)| {
            let runs: Vec<serde_json::Value> = names
                .iter()
                .map(|n| serde_json::json!({"name": n}))
                .collect();
            let text = serde_json::json!({"runs": runs, "sweep": sweep}).to_string();
            match elevib::campaign::CampaignFile::parse(&text, "fuzz.json") {
                Ok(file) => match file.expand(&base, "fuzz.json") {
                    Ok(planned) => {
                        for r in &planned {
                            prop_assert!(elevib::campaign::is_safe_name(&r.name), "{}", r.name);
                        }
                    }
                    Err(e) => short_message(&e)?,
                },
                Err(e) => short_message(&e)?,
            }
            // a wide sweep is refused by its count, before expansion
            let sweep: serde_json::Map<String, serde_json::Value> = wide
                .iter()
                .enumerate()
                .map(|(i, &n)| (format!("p{i}"), serde_json::json!(vec![1; n])))
                .collect();
            let text = serde_json::json!({ "sweep": sweep }).to_string();
            let file = elevib::campaign::CampaignFile::parse(&text, "wide.json").unwrap();
            if file
                .run_count()
                .is_none_or(|n| n > elevib::campaign::MAX_RUNS)
            {
                let e = file.expand(&base, "wide.json").unwrap_err();
                prop_assert!(e.to_string().contains("at most"), "{e}");
            }
            Ok(())
        })
        .unwrap();
}
