//! Measured rail surveys: CSV in, a rail profile out.
//!
//! A survey is a CSV with a header row; `#` lines are comments; positions
//! must increase strictly (non-uniform spacing is fine). Every problem names
//! the file, the line and the column.

use crate::model::rail::RailProfile;
use crate::text::{clip, clip_quoted, num};

/// Unit of the deviation column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviationUnit {
    #[default]
    Mm,
    Um,
    M,
}

impl DeviationUnit {
    /// Factor to millimetres.
    pub(crate) fn to_mm(self) -> f64 {
        match self {
            DeviationUnit::Mm => 1.0,
            DeviationUnit::Um => 1e-3,
            DeviationUnit::M => 1e3,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            DeviationUnit::Mm => "mm",
            DeviationUnit::Um => "um",
            DeviationUnit::M => "m",
        }
    }
}

/// How to read a survey CSV.
#[derive(Debug, Clone, PartialEq)]
pub struct SurveyFormat {
    pub position_column: String,
    pub deviation_column: String,
    pub units: DeviationUnit,
    /// Take deviations beyond `PLAUSIBLE_DEVIATION_MM` as they are.
    pub accept_large_deviations: bool,
}

/// Largest |deviation| (mm) of any real guide rail survey: beyond it the
/// values are most likely in another unit (µm read as mm).
pub(crate) const PLAUSIBLE_DEVIATION_MM: f64 = 20.0;

impl Default for SurveyFormat {
    fn default() -> Self {
        Self {
            position_column: "position_m".into(),
            deviation_column: "deviation_mm".into(),
            units: DeviationUnit::Mm,
            accept_large_deviations: false,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SurveyError {
    #[error("{file}: {message}")]
    File { file: String, message: String },
    #[error("{file}, line {line}, column `{column}`: {message}")]
    Cell {
        file: String,
        line: u64,
        column: String,
        message: String,
    },
}

/// Parse survey CSV text; `file` names it in messages.
pub fn parse(text: &str, file: &str, format: &SurveyFormat) -> Result<RailProfile, SurveyError> {
    let file_err = |message: String| SurveyError::File {
        file: file.to_string(),
        message,
    };
    let Some(header_line) = crate::csv_input::header_line(text) else {
        return Err(file_err(
            "empty: no header row and no data (a survey starts with a header row, e.g. \
             `position_m,deviation_mm`)"
                .into(),
        ));
    };
    let (delimiter, delimiter_name) = crate::csv_input::delimiter_of(header_line);
    let mut reader = crate::csv_input::reader(text, delimiter);
    let headers = reader
        .headers()
        .map_err(|e| file_err(format!("cannot read the header row: {e}")))?
        .clone();
    let (pi, di) = column_indices(&headers, format, delimiter_name, file)?;
    let mut position_m = Vec::new();
    let mut deviation_mm = Vec::new();
    for row in reader.records() {
        let row = row.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            SurveyError::Cell {
                file: file.to_string(),
                line,
                column: String::new(),
                message: format!("malformed row: {}", clip_quoted(&e.to_string())),
            }
        })?;
        let line = row.position().map_or(0, |p| p.line());
        let cell = |i: usize, name: &str| -> Result<f64, SurveyError> {
            let raw = row.get(i).unwrap_or("");
            let bad = |message: String| SurveyError::Cell {
                file: file.to_string(),
                line,
                column: name.to_string(),
                message,
            };
            crate::csv_input::finite_number(raw).map_err(bad)
        };
        let y = cell(pi, &format.position_column)?;
        let d = cell(di, &format.deviation_column)? * format.units.to_mm();
        check_point(position_m.last().copied(), y, d, line, format, file)?;
        position_m.push(y);
        deviation_mm.push(d);
    }
    if position_m.len() < 2 {
        return Err(file_err(format!(
            "a survey needs at least 2 points, found {}",
            position_m.len()
        )));
    }
    RailProfile::survey(position_m, deviation_mm).map_err(|e| file_err(e.to_string()))
}

/// The positions of the survey's two columns in the header row.
fn column_indices(
    headers: &csv::StringRecord,
    format: &SurveyFormat,
    delimiter_name: &str,
    file: &str,
) -> Result<(usize, usize), SurveyError> {
    let file_err = |message: String| SurveyError::File {
        file: file.to_string(),
        message,
    };
    let find = |name: &str| {
        headers.iter().position(|h| h == name).ok_or_else(|| {
            file_err(format!(
                "no column `{}`; the header has {} (read with `{}` between columns; choose the \
                 columns with --position-column / --deviation-column)",
                clip(name),
                clip(&format!("{:?}", headers.iter().collect::<Vec<_>>())),
                delimiter_name
            ))
        })
    };
    Ok((
        find(&format.position_column)?,
        find(&format.deviation_column)?,
    ))
}

/// One point against the previous position (rising, no duplicates) and a
/// plausible deviation.
fn check_point(
    prev: Option<f64>,
    y: f64,
    d: f64,
    line: u64,
    format: &SurveyFormat,
    file: &str,
) -> Result<(), SurveyError> {
    if let Some(prev) = prev {
        if y == prev {
            return Err(SurveyError::Cell {
                file: file.to_string(),
                line,
                column: format.position_column.clone(),
                message: format!("duplicate position {} m", num(y)),
            });
        }
        if y < prev {
            return Err(SurveyError::Cell {
                file: file.to_string(),
                line,
                column: format.position_column.clone(),
                message: format!(
                    "position {} m is below the previous {} m; sort the survey by position",
                    num(y),
                    num(prev)
                ),
            });
        }
    }
    if d.abs() > PLAUSIBLE_DEVIATION_MM && !format.accept_large_deviations {
        return Err(SurveyError::Cell {
            file: file.to_string(),
            line,
            column: format.deviation_column.clone(),
            message: format!(
                "deviation {} mm is beyond any real rail (> {} mm); most likely the column \
                 is in µm read as mm: pass --units um, or --accept-large-deviations to take \
                 it as it is",
                num(d),
                num(PLAUSIBLE_DEVIATION_MM)
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(text: &str) -> String {
        parse(text, "s.csv", &SurveyFormat::default())
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn parses_comments_spacing_and_units() {
        let p = parse(
            "# laser survey\nposition_m,deviation_mm\n0,0.1\n0.3,-0.2\n# gap\n1.0,0.05\n",
            "s.csv",
            &SurveyFormat::default(),
        )
        .unwrap();
        assert_eq!(p.position_m, [0.0, 0.3, 1.0]);
        assert_eq!(p.deviation_mm, [0.1, -0.2, 0.05]);
        let um = SurveyFormat {
            position_column: "h".into(),
            deviation_column: "dev".into(),
            units: DeviationUnit::Um,
            accept_large_deviations: false,
        };
        let p = parse("dev,h\n100,0\n-50,2\n", "u.csv", &um).unwrap();
        assert_eq!(p.deviation_mm, [0.1, -0.05]);
    }

    #[test]
    fn every_bad_input_names_file_line_and_column() {
        let e = err("position_m,deviation_mm\n0,0\n1,abc\n");
        assert!(
            e.contains("s.csv, line 3, column `deviation_mm`") && e.contains("abc"),
            "{e}"
        );
        let e = err("position_m,deviation_mm\n0,0\n1,NaN\n");
        assert!(e.contains("line 3") && e.contains("finite"), "{e}");
        let e = err("position_m,deviation_mm\n0,0\n1,inf\n");
        assert!(e.contains("finite"), "{e}");
        let e = err("position_m,deviation_mm\n0,0\n0,1\n");
        assert!(e.contains("line 3") && e.contains("duplicate"), "{e}");
        let e = err("position_m,deviation_mm\n1,0\n0,1\n");
        assert!(e.contains("line 3") && e.contains("sort"), "{e}");
        let e = err("position_m,deviation_mm\n0,0\n");
        assert!(e.contains("at least 2"), "{e}");
        let e = err("height,deviation_mm\n0,0\n1,1\n");
        assert!(
            e.contains("no column `position_m`") && e.contains("height"),
            "{e}"
        );
        let e = err("position_m,deviation_mm\n0,0\n1,1,7\n");
        assert!(e.contains("line 3") && e.contains("malformed"), "{e}");
    }

    #[test]
    fn implausible_surveys_are_refused_with_the_likely_fix() {
        assert_eq!(
            err("# only a comment\n\n"),
            "s.csv: empty: no header row and no data (a survey starts with a header row, e.g. \
             `position_m,deviation_mm`)"
        );
        assert_eq!(
            err("position_m,deviation_mm\n0,0\n1,150\n"),
            "s.csv, line 3, column `deviation_mm`: deviation 150 mm is beyond any real rail \
             (> 20 mm); most likely the column is in µm read as mm: pass --units um, or \
             --accept-large-deviations to take it as it is"
        );
        let large = SurveyFormat {
            accept_large_deviations: true,
            ..SurveyFormat::default()
        };
        assert!(parse("position_m,deviation_mm\n0,0\n1,150\n", "s.csv", &large).is_ok());
        // semicolons and tabs are recognised by the header
        for sep in [";", "\t"] {
            let text = format!("position_m{sep}deviation_mm\n0{sep}0.1\n1{sep}0.2\n");
            let p = parse(&text, "s.csv", &SurveyFormat::default()).unwrap();
            assert_eq!(p.deviation_mm, [0.1, 0.2]);
        }
        let e = err("position_m|deviation_mm\n0|0\n");
        assert!(e.contains("read with `commas` between columns"), "{e}");
    }
}
