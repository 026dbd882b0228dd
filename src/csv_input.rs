//! What the CSV readers (rail surveys, meter records) share: the delimiter
//! told by the header row, and a cell read as a finite number.

/// The first line that is neither blank nor a `#` comment: the header row.
pub(crate) fn header_line(text: &str) -> Option<&str> {
    text.lines()
        .map(str::trim)
        .find(|l| !l.is_empty() && !l.starts_with('#'))
}

/// The delimiter of a header row: commas, or semicolons or tabs when the
/// header has no comma; with its name for messages.
pub(crate) fn delimiter_of(header: &str) -> (u8, &'static str) {
    if header.contains(',') {
        (b',', "commas")
    } else if header.contains(';') {
        (b';', "semicolons")
    } else if header.contains('\t') {
        (b'\t', "tabs")
    } else {
        (b',', "commas")
    }
}

/// A reader of the CSV rows after the header (`#` lines are comments,
/// cells trimmed, every row as wide as the header).
pub fn reader(text: &str, delimiter: u8) -> csv::Reader<&[u8]> {
    csv::ReaderBuilder::new()
        .delimiter(delimiter)
        .comment(Some(b'#'))
        .trim(csv::Trim::All)
        .flexible(false)
        .from_reader(text.as_bytes())
}

/// A cell as a finite number, or what is wrong with it in words.
pub(crate) fn finite_number(raw: &str) -> Result<f64, String> {
    if raw.is_empty() {
        return Err("the cell is blank".to_string());
    }
    let v: f64 = raw
        .parse()
        .map_err(|_| format!("`{}` is not a number", crate::text::clip(raw)))?;
    if !v.is_finite() {
        return Err(format!(
            "`{}` is not a finite number",
            crate::text::clip(raw)
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delimiters_and_cells() {
        assert_eq!(delimiter_of("a;b").0, b';');
        assert_eq!(delimiter_of("a\tb").0, b'\t');
        assert_eq!(delimiter_of("a,b;c").0, b',');
        assert_eq!(header_line("# c\n\n t,x \n1,2"), Some("t,x"));
        assert_eq!(finite_number("1.5"), Ok(1.5));
        assert!(finite_number("").unwrap_err().contains("blank"));
        assert!(finite_number("NaN").unwrap_err().contains("finite"));
        assert!(finite_number("abc").unwrap_err().contains("not a number"));
    }
}
