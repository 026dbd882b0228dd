//! Why a scenario could not be read or does not hold: every variant names
//! the path and what would fit.

/// Why a scenario could not be built. Every variant names where the problem is.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file is not JSON.
    #[error("{source_name}: not valid JSON at line {line}, column {column}: {message}")]
    Syntax {
        source_name: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// The JSON is well formed but a field does not fit the scenario.
    #[error("{source_name}: `{path}`: {message}")]
    Shape {
        source_name: String,
        path: String,
        message: String,
    },
    /// A value of the wrong kind at a known path, in the path's own words.
    #[error("{prefix}{path} expects {expects}, got '{got}'")]
    Type {
        /// "FILE: " for a scenario file, "" for --set (the user typed the path).
        prefix: String,
        path: String,
        expects: String,
        got: String,
    },
    /// A file or an override names a key the scenario does not have.
    #[error("{prefix}unknown key `{path}`{hint}")]
    UnknownKey {
        /// "FILE: " for a scenario file, "" for --set.
        prefix: String,
        path: String,
        hint: String,
    },
    /// A section of the scenario given as something other than an object.
    #[error("{prefix}{section} must be an object of {{{keys}}}, got '{got}'")]
    NotASection {
        prefix: String,
        /// "the scenario" or "`car`".
        section: String,
        keys: String,
        got: String,
    },
    /// An override is not of the form `path=value`.
    #[error("override `{0}` is not of the form path=value (e.g. --set random.l1.cv=0.005)")]
    OverrideSyntax(String),
    /// A value is outside its physical or numerical range.
    #[error("`{path}` = {value}: {requirement}")]
    Range {
        path: String,
        value: String,
        requirement: String,
    },
}
