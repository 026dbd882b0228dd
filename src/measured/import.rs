//! A meter's CSV export read as a [`MeasuredRide`]: the time column and one
//! to three axis columns found by their common spellings (or named), units
//! from the caller or the header, the delimiter from the header row. Every
//! problem names the file, the line and the column, and the fix.

use super::{MeasuredRide, MeterAxis};
use crate::csv_input;
use crate::text::{clip, num};

/// Acceleration unit of the axis columns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AccelUnit {
    MetresPerSecondSquared,
    /// Standard gravity, 9.80665 m/s².
    G,
    MilliG,
    /// 1 Gal = 1 cm/s².
    Gal,
}

impl AccelUnit {
    pub(crate) fn to_si(self) -> f64 {
        match self {
            AccelUnit::MetresPerSecondSquared => 1.0,
            AccelUnit::G => STANDARD_GRAVITY,
            AccelUnit::MilliG => crate::config::MILLI_G,
            AccelUnit::Gal => 0.01,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            AccelUnit::MetresPerSecondSquared => "m/s2",
            AccelUnit::G => "g",
            AccelUnit::MilliG => "mg",
            AccelUnit::Gal => "gal",
        }
    }

    /// The unit a header's unit text names (`m/s^2`, `ms2`, `g`, `mg`, `gal`).
    fn from_hint(hint: &str) -> Option<Self> {
        match hint {
            "m/s2" | "m/s^2" | "m/s²" | "ms2" | "ms-2" | "m/s/s" => {
                Some(AccelUnit::MetresPerSecondSquared)
            }
            "g" => Some(AccelUnit::G),
            "mg" => Some(AccelUnit::MilliG),
            "gal" => Some(AccelUnit::Gal),
            _ => None,
        }
    }
}

/// Standard gravity (m/s²).
pub(crate) const STANDARD_GRAVITY: f64 = 9.806_65;

/// Largest |acceleration| a ride meter on a car floor can mean: beyond 2 g
/// the column is most likely in another unit (mg read as m/s²).
pub(crate) const PLAUSIBLE_ACCELERATION: f64 = 2.0 * STANDARD_GRAVITY;

/// Time unit of the time column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeUnit {
    Seconds,
    Milliseconds,
}

impl TimeUnit {
    pub(crate) fn to_si(self) -> f64 {
        match self {
            TimeUnit::Seconds => 1.0,
            TimeUnit::Milliseconds => 1e-3,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            TimeUnit::Seconds => "s",
            TimeUnit::Milliseconds => "ms",
        }
    }

    fn from_hint(hint: &str) -> Option<Self> {
        match hint {
            "s" | "sec" => Some(TimeUnit::Seconds),
            "ms" | "msec" => Some(TimeUnit::Milliseconds),
            _ => None,
        }
    }
}

/// How to read a meter's CSV. `None` means: found from the header (a
/// column's name, a unit in its name), else the usual (seconds, m/s²).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RideFormat {
    pub time_column: Option<String>,
    /// Columns named for axes (`--axis x=COL`); the other axes are found.
    pub axis_columns: Vec<(MeterAxis, String)>,
    pub units: Option<AccelUnit>,
    pub time_units: Option<TimeUnit>,
    /// Take accelerations beyond 2 g as they are.
    pub accept_large: bool,
}

/// A record read, with what it was read as (the provenance of the import).
#[derive(Debug, Clone, PartialEq)]
pub struct ImportedRide {
    pub ride: MeasuredRide,
    pub time_column: String,
    pub axis_columns: Vec<(MeterAxis, String)>,
    pub units: AccelUnit,
    pub time_units: TimeUnit,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RideCsvError {
    #[error("{file}: {message}")]
    File { file: String, message: String },
    #[error("{file}, line {line}: {message}")]
    Line {
        file: String,
        line: u64,
        message: String,
    },
    #[error("{file}, line {line}, column `{column}`: {message}")]
    Cell {
        file: String,
        line: u64,
        column: String,
        message: String,
    },
}

/// A header cell taken apart: its name without separators or unit
/// (`Acc_X [mg]` → `accx`) and the unit it names, if any (`mg`).
fn header_parts(header: &str) -> (String, Option<String>) {
    let lower = header.trim().to_lowercase();
    let (name, bracketed) = match lower.find(['(', '[']) {
        Some(i) => {
            let inside = lower[i + 1..].trim_end_matches([')', ']']).trim();
            (lower[..i].to_string(), Some(inside.replace(' ', "")))
        }
        None => (lower.clone(), None),
    };
    let mut tokens: Vec<&str> = name
        .split(|c: char| !c.is_alphanumeric())
        .filter(|t| !t.is_empty())
        .collect();
    let mut hint = bracketed;
    // a trailing unit token (`time_ms`, `ax_g`, `acc_x_m_s2`)
    if hint.is_none() && tokens.len() >= 3 && tokens[tokens.len() - 2..] == ["m", "s2"] {
        tokens.truncate(tokens.len() - 2);
        hint = Some("m/s2".into());
    }
    if hint.is_none() && tokens.len() >= 2 {
        let last = tokens[tokens.len() - 1];
        if TimeUnit::from_hint(last).is_some() || AccelUnit::from_hint(last).is_some() {
            hint = Some(last.to_string());
            tokens.pop();
        }
    }
    (tokens.concat(), hint)
}

/// Whether a compact header name is a time column's.
fn is_time_name(name: &str) -> bool {
    matches!(name, "t" | "time" | "timestamp" | "seconds" | "elapsed")
}

/// The axis a compact header name is (`x`, `ax`, `accx`, `xacc`, `accelx`,
/// `accelerationx`, …).
fn axis_of_name(name: &str) -> Option<MeterAxis> {
    const STEMS: [&str; 5] = ["", "a", "acc", "accel", "acceleration"];
    MeterAxis::ALL.into_iter().find(|axis| {
        let letter = axis.name();
        STEMS.iter().any(|stem| {
            name == format!("{stem}{letter}")
                || (!stem.is_empty() && name == format!("{letter}{stem}"))
        })
    })
}

/// Columns of the header: which is time and which are the axes.
struct Columns {
    time: usize,
    axes: Vec<(MeterAxis, usize)>,
}

fn find_columns(
    headers: &[String],
    format: &RideFormat,
    file: &str,
    sep: &str,
) -> Result<Columns, RideCsvError> {
    let file_err = |message: String| RideCsvError::File {
        file: file.to_string(),
        message,
    };
    let listed = || clip(&headers.join(", "));
    let named = |name: &str, flag: &str| {
        headers.iter().position(|h| h == name).ok_or_else(|| {
            file_err(format!(
                "no column `{}` ({flag}); the header has {} (read with {sep} between columns)",
                clip(name),
                listed()
            ))
        })
    };
    let time = match &format.time_column {
        Some(name) => named(name, "--time-column")?,
        None => headers
            .iter()
            .position(|h| is_time_name(&header_parts(h).0))
            .ok_or_else(|| {
                file_err(format!(
                    "no time column among {} (read with {sep} between columns); name it with \
                     --time-column COL",
                    listed()
                ))
            })?,
    };
    let mut axes: Vec<(MeterAxis, usize)> = Vec::new();
    for (axis, name) in &format.axis_columns {
        axes.push((
            *axis,
            named(name, &format!("--axis {}={}", axis.name(), clip(name)))?,
        ));
    }
    for (i, h) in headers.iter().enumerate() {
        let Some(axis) = axis_of_name(&header_parts(h).0) else {
            continue;
        };
        if i == time || axes.iter().any(|&(a, j)| a == axis || j == i) {
            if let Some(&(_, j)) = axes.iter().find(|&&(a, j)| a == axis && j != i)
                && !format.axis_columns.iter().any(|(a, _)| *a == axis)
            {
                return Err(file_err(format!(
                    "columns `{}` and `{}` both read as axis {}; name the one to use with \
                     --axis {}=COL",
                    clip(&headers[j]),
                    clip(h),
                    axis.name(),
                    axis.name()
                )));
            }
            continue;
        }
        axes.push((axis, i));
    }
    if axes.is_empty() {
        return Err(file_err(format!(
            "no acceleration column among {} (read with {sep} between columns; x, y, z, ax, \
             acc_x, a_x … are recognised); name them with --axis y=COL",
            listed()
        )));
    }
    axes.sort();
    Ok(Columns { time, axes })
}

/// The unit given, else the one the header names, else the usual; a header
/// naming another unit than the one given is refused (one of them is wrong).
fn unit_of<U: Copy + PartialEq>(
    given: Option<U>,
    hints: &[(String, Option<U>)],
    usual: U,
    name: fn(U) -> &'static str,
    flag: &str,
    file: &str,
) -> Result<U, RideCsvError> {
    let named: Vec<(&String, U)> = hints
        .iter()
        .filter_map(|(h, u)| u.map(|u| (h, u)))
        .collect();
    match given {
        Some(u) => {
            if let Some((h, other)) = named.iter().find(|(_, v)| *v != u) {
                return Err(RideCsvError::File {
                    file: file.to_string(),
                    message: format!(
                        "column `{}` names {} but {flag} says {}; drop {flag} or correct it",
                        clip(h),
                        name(*other),
                        name(u)
                    ),
                });
            }
            Ok(u)
        }
        None => match named.first() {
            Some(&(h, u)) => {
                if let Some((h2, v)) = named.iter().find(|(_, v)| *v != u) {
                    return Err(RideCsvError::File {
                        file: file.to_string(),
                        message: format!(
                            "columns `{}` ({}) and `{}` ({}) name different units; give {flag}",
                            clip(h),
                            name(u),
                            clip(h2),
                            name(*v)
                        ),
                    });
                }
                Ok(u)
            }
            None => Ok(usual),
        },
    }
}

/// The time and acceleration units: given, or named by the headers.
fn units_of(
    headers: &[String],
    columns: &Columns,
    format: &RideFormat,
    file: &str,
) -> Result<(TimeUnit, AccelUnit), RideCsvError> {
    let time_units = unit_of(
        format.time_units,
        &[(
            headers[columns.time].clone(),
            header_parts(&headers[columns.time])
                .1
                .and_then(|h| TimeUnit::from_hint(&h)),
        )],
        TimeUnit::Seconds,
        TimeUnit::name,
        "--time-units",
        file,
    )?;
    let accel_hints: Vec<_> = columns
        .axes
        .iter()
        .map(|&(_, i)| {
            (
                headers[i].clone(),
                header_parts(&headers[i])
                    .1
                    .and_then(|h| AccelUnit::from_hint(&h)),
            )
        })
        .collect();
    let units = unit_of(
        format.units,
        &accel_hints,
        AccelUnit::MetresPerSecondSquared,
        AccelUnit::name,
        "--units",
        file,
    )?;
    Ok((time_units, units))
}

/// Parse a meter's CSV text; `file` names it in messages.
pub fn parse(text: &str, file: &str, format: &RideFormat) -> Result<ImportedRide, RideCsvError> {
    let file_err = |message: String| RideCsvError::File {
        file: file.to_string(),
        message,
    };
    let Some(header) = csv_input::header_line(text) else {
        return Err(file_err(
            "empty: no header row and no data (a meter export starts with a header row, e.g. \
             `time_s,x,y,z`)"
                .into(),
        ));
    };
    let (delimiter, sep) = csv_input::delimiter_of(header);
    let mut reader = csv_input::reader(text, delimiter);
    let headers: Vec<String> = reader
        .headers()
        .map_err(|e| file_err(format!("cannot read the header row: {e}")))?
        .iter()
        .map(str::to_string)
        .collect();
    let columns = find_columns(&headers, format, file, sep)?;
    let (time_units, units) = units_of(&headers, &columns, format, file)?;
    let (t, values, lines) = read_rows(
        &mut reader,
        &headers,
        &columns,
        (time_units, units),
        format.accept_large,
        file,
    )?;
    match t.len() {
        0 => return Err(file_err("has a header row but no data rows".into())),
        1 => {
            return Err(file_err(
                "holds one sample; a rate needs two or more (a ride is seconds of samples at \
                 256 per second and more)"
                    .into(),
            ));
        }
        _ => {}
    }
    check_steps(&t, &lines, file)?;
    let axes = columns.axes.iter().map(|&(a, _)| a).zip(values).collect();
    Ok(ImportedRide {
        ride: MeasuredRide { t, axes },
        time_column: headers[columns.time].clone(),
        axis_columns: columns
            .axes
            .iter()
            .map(|&(a, i)| (a, headers[i].clone()))
            .collect(),
        units,
        time_units,
    })
}

type Rows = (Vec<f64>, Vec<Vec<f64>>, Vec<u64>);

/// Every data row: time (s), each axis (m/s²) and the row's line.
fn read_rows(
    reader: &mut csv::Reader<&[u8]>,
    headers: &[String],
    columns: &Columns,
    (time_units, units): (TimeUnit, AccelUnit),
    accept_large: bool,
    file: &str,
) -> Result<Rows, RideCsvError> {
    let mut t = Vec::new();
    let mut values = vec![Vec::new(); columns.axes.len()];
    let mut lines = Vec::new();
    for row in reader.records() {
        let row = row.map_err(|e| RideCsvError::Line {
            file: file.to_string(),
            line: e.position().map_or(0, |p| p.line()),
            message: format!(
                "malformed row: {} (every row has the header's {} columns)",
                crate::text::clip_quoted(&e.to_string()),
                headers.len()
            ),
        })?;
        let line = row.position().map_or(0, |p| p.line());
        let cell = |i: usize| {
            csv_input::finite_number(row.get(i).unwrap_or("")).map_err(|message| {
                RideCsvError::Cell {
                    file: file.to_string(),
                    line,
                    column: headers[i].clone(),
                    message,
                }
            })
        };
        t.push(cell(columns.time)? * time_units.to_si());
        for (slot, &(_, i)) in values.iter_mut().zip(&columns.axes) {
            let a = cell(i)? * units.to_si();
            if a.abs() > PLAUSIBLE_ACCELERATION && !accept_large {
                return Err(RideCsvError::Cell {
                    file: file.to_string(),
                    line,
                    column: headers[i].clone(),
                    message: format!(
                        "{} m/s² is beyond 2 g, more than a car floor can mean; most likely the \
                         column is in another unit than {}: pass --units (g, mg, gal), or \
                         --accept-large to take it as it is",
                        num(a),
                        units.name()
                    ),
                });
            }
            slot.push(a);
        }
        lines.push(line);
    }
    Ok((t, values, lines))
}

/// Time increases strictly, each step within 0.5–1.5 times the median.
fn check_steps(t: &[f64], lines: &[u64], file: &str) -> Result<(), RideCsvError> {
    let at = |k: usize, message: String| RideCsvError::Line {
        file: file.to_string(),
        line: lines[k],
        message,
    };
    for k in 1..t.len() {
        if t[k] <= t[k - 1] {
            return Err(at(
                k,
                format!(
                    "time {} s does not follow {} s (a repeated or unsorted row); time must \
                     increase strictly",
                    num(t[k]),
                    num(t[k - 1])
                ),
            ));
        }
    }
    let step = super::median_step(t);
    for k in 1..t.len() {
        let ratio = (t[k] - t[k - 1]) / step;
        if !(0.5..=1.5).contains(&ratio) {
            let what = if ratio > 1.0 {
                "a gap (samples missing)"
            } else {
                "an extra row"
            };
            return Err(at(
                k,
                format!(
                    "the step from {} s to {} s is {:.2} times the record's step of {} s: {what}; \
                     a ride record is sampled evenly — cut the record there or fill the gap",
                    num(t[k - 1]),
                    num(t[k]),
                    ratio,
                    num(step)
                ),
            ));
        }
    }
    Ok(())
}
