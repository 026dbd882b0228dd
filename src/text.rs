//! How elevib words things in messages: numbers a person can read, input
//! echoed back without flooding the terminal, and plurals.
//!
//! Every message that repeats a user's value goes through here, so a
//! 40 KB `--set` value or a `1e-300` comes back as a line, not a page.

/// Longest piece of a user's input repeated in a message (characters).
pub(crate) const ECHO_LIMIT: usize = 80;

/// A number as a person writes it: shortest round-trip digits, switching to
/// exponent form when plain form would be long (`1e-300`, not 300 zeros).
pub fn num(value: f64) -> String {
    let magnitude = value.abs();
    if value == 0.0 || !value.is_finite() || (1e-4..1e9).contains(&magnitude) {
        format!("{value}")
    } else {
        format!("{value:e}")
    }
}

/// A number to `digits` significant digits, in plain form (8398.9, 96.300,
/// 0.0012345).
pub(crate) fn significant(value: f64, digits: usize) -> String {
    if value == 0.0 || !value.is_finite() {
        return format!("{value}");
    }
    let magnitude = value.abs().log10().floor() as i32;
    let decimals = (digits as i32 - 1 - magnitude).max(0) as usize;
    format!("{value:.decimals$}")
}

/// `text`, cut to `ECHO_LIMIT` characters with a note of how long it was.
pub fn clip(text: &str) -> String {
    let count = text.chars().count();
    if count <= ECHO_LIMIT {
        return text.to_string();
    }
    let head: String = text.chars().take(ECHO_LIMIT - 20).collect();
    format!("{head}… ({count} characters)")
}

/// Every quoted or back-quoted span of `message` clipped (parsers quote the
/// offending input whole).
pub(crate) fn clip_quoted(message: &str) -> String {
    let mut out = String::with_capacity(message.len().min(1024));
    let mut rest = message;
    while let Some(open) = rest.find(['"', '`']) {
        let quote = rest[open..].chars().next().expect("found above");
        out.push_str(&rest[..=open]);
        let after = &rest[open + 1..];
        match after.find(quote) {
            Some(close) => {
                out.push_str(&clip(&after[..close]));
                out.push(quote);
                rest = &after[close + 1..];
            }
            None => {
                out.push_str(&clip(after));
                return out;
            }
        }
    }
    out.push_str(rest);
    out
}

/// `"1 run"`, `"8 runs"`.
pub fn plural(count: usize, singular: &str, plural: &str) -> String {
    if count == 1 {
        format!("{count} {singular}")
    } else {
        format!("{count} {plural}")
    }
}

/// Serialises a type as its `Display` text: the report and the run files
/// hold warnings in words, while the code matches their variants.
macro_rules! serialize_as_text {
    ($($t:ty),+ $(,)?) => {$(
        impl serde::Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.collect_str(self)
            }
        }
    )+};
}
pub(crate) use serialize_as_text;

/// An error and its causes on one line, joined by ": ". Every error type
/// of elevib prints its cause or returns it as its source, never both, so
/// each is said once.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut line = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        line.push_str(": ");
        line.push_str(&c.to_string());
        cause = c.source();
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_stay_short() {
        assert_eq!(num(1e-300), "1e-300");
        assert_eq!(num(0.05), "0.05");
        assert_eq!(num(8.0), "8");
        assert_eq!(num(1e300), "1e300");
        assert_eq!(num(-2.5e-7), "-2.5e-7");
        assert_eq!(num(f64::NAN), "NaN");
    }

    #[test]
    fn long_input_is_clipped_with_its_length() {
        let long = "x".repeat(40_000);
        let c = clip(&long);
        assert!(c.chars().count() < ECHO_LIMIT + 10, "{c}");
        assert!(c.ends_with("(40000 characters)"), "{c}");
        assert_eq!(clip("short"), "short");
        let m = clip_quoted(&format!("invalid type: string \"{long}\", expected f64"));
        assert!(m.len() < 200 && m.ends_with(", expected f64"), "{m}");
        // an unclosed quote is clipped too
        assert!(clip_quoted(&format!("bad `{long}")).len() < 200);
    }

    #[test]
    fn a_chain_says_each_cause_once_in_order() {
        #[derive(Debug, thiserror::Error)]
        #[error("cannot read run.mcap")]
        struct Outer(#[source] std::io::Error);
        let e = Outer(std::io::Error::other("disk on fire"));
        assert_eq!(error_chain(&e), "cannot read run.mcap: disk on fire");
    }

    #[test]
    fn plurals() {
        assert_eq!(plural(1, "run", "runs"), "1 run");
        assert_eq!(plural(8, "run", "runs"), "8 runs");
    }
}
