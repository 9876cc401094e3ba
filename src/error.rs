//! The one error type of swarf: what went wrong, where (file, line, column or byte offset)
//! and what the user can do about it.

use std::fmt;
use std::path::{Path, PathBuf};

/// What class of failure an [`Error`] is; the command line maps it to an exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    /// Reading or writing a file or device failed.
    Io,
    /// The input is malformed (syntax, truncated data, wrong type).
    Parse,
    /// The input is well formed but not acceptable (out of range, inconsistent, missing).
    Invalid,
    /// A feature or combination that swarf does not support.
    Unsupported,
    /// The user cancelled the work.
    Cancelled,
    /// A controller or serial link misbehaved.
    Device,
}

/// Where in an input an error was found. Every field is optional.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Location {
    pub file: Option<PathBuf>,
    /// 1-based line.
    pub line: Option<usize>,
    /// 1-based column.
    pub column: Option<usize>,
    /// Byte offset from the start of the file (for binary formats).
    pub byte: Option<u64>,
}

impl Location {
    /// True when nothing is known about the location.
    pub fn is_empty(&self) -> bool {
        self.file.is_none() && self.line.is_none() && self.column.is_none() && self.byte.is_none()
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts: Vec<String> = Vec::new();
        if let Some(file) = &self.file {
            parts.push(file.display().to_string());
        }
        if let Some(line) = self.line {
            parts.push(format!("line {line}"));
        }
        if let Some(col) = self.column {
            parts.push(format!("column {col}"));
        }
        if let Some(byte) = self.byte {
            parts.push(format!("byte {byte}"));
        }
        write!(f, "{}", parts.join(", "))
    }
}

/// The contents of an [`Error`]; its fields are read through the error itself
/// (`err.message`, `err.location.line`).
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorData {
    pub kind: ErrorKind,
    pub location: Location,
    pub message: String,
    pub hint: Option<String>,
    /// The setting (dotted TOML key, `z.max_rate`, `chip_load[2]`) the error is about,
    /// for a caller holding the file's text to turn into its line ([`Error::locate_key`]).
    pub key: Option<String>,
}

/// An error with its location and an optional hint on how to fix it. Boxed, so that
/// `Result`s stay small on the happy path.
#[derive(Debug, Clone, PartialEq)]
pub struct Error(Box<ErrorData>);

impl std::ops::Deref for Error {
    type Target = ErrorData;
    fn deref(&self) -> &ErrorData {
        &self.0
    }
}

impl std::ops::DerefMut for Error {
    fn deref_mut(&mut self) -> &mut ErrorData {
        &mut self.0
    }
}

/// Result with swarf's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// A new error of `kind` with `message` and no location.
    pub fn new(kind: ErrorKind, message: impl Into<String>) -> Self {
        Error(Box::new(ErrorData {
            kind,
            location: Location::default(),
            message: message.into(),
            hint: None,
            key: None,
        }))
    }
    /// Malformed input.
    pub fn parse(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Parse, message)
    }
    /// Well-formed but unacceptable input.
    pub fn invalid(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Invalid, message)
    }
    /// Unsupported feature.
    pub fn unsupported(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Unsupported, message)
    }
    /// Device or link failure.
    pub fn device(message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Device, message)
    }
    /// The work was cancelled.
    pub fn cancelled() -> Self {
        Self::new(ErrorKind::Cancelled, "cancelled")
    }
    /// An I/O failure on `path`.
    pub fn io(path: &Path, err: &std::io::Error) -> Self {
        Self::new(ErrorKind::Io, format!("{err}")).in_file(path)
    }
    /// Sets the file, unless one is already set (the innermost file wins).
    pub fn in_file(mut self, path: impl AsRef<Path>) -> Self {
        if self.location.file.is_none() {
            self.location.file = Some(path.as_ref().to_path_buf());
        }
        self
    }
    /// Sets the 1-based line.
    /// Names the setting the error is about (see [`ErrorData::key`]).
    pub fn at_key(mut self, key: impl Into<String>) -> Self {
        self.key = Some(key.into());
        self
    }
    /// Gives the error the line of its setting in the TOML `text`, when it names one that
    /// is there and has no line yet.
    pub fn locate_key(mut self, text: &str) -> Self {
        if self.location.line.is_none() {
            if let Some(line) = self.key.as_deref().and_then(|k| toml_key_line(text, k)) {
                self.location.line = Some(line);
            }
        }
        self
    }
    pub fn at_line(mut self, line: usize) -> Self {
        self.location.line = Some(line);
        self
    }
    /// Sets the 1-based line and column.
    pub fn at(mut self, line: usize, column: usize) -> Self {
        self.location.line = Some(line);
        self.location.column = Some(column);
        self
    }
    /// Sets the byte offset.
    pub fn at_byte(mut self, byte: u64) -> Self {
        self.location.byte = Some(byte);
        self
    }
    /// Sets the location from a byte range into `text` (converted to line and column).
    pub fn at_span(self, text: &str, offset: usize) -> Self {
        let (line, column) = line_column(text, offset);
        self.at(line, column)
    }
    /// Adds a hint saying what to do.
    pub fn hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }
    /// Prefixes the message with context ("while loading the tool library: …").
    pub fn context(mut self, context: impl fmt::Display) -> Self {
        self.message = format!("{context}: {}", self.message);
        self
    }
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text.as_bytes()[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let column = String::from_utf8_lossy(&before[line_start..])
        .chars()
        .count()
        + 1;
    (line, column)
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if !self.location.is_empty() {
            write!(f, "{}: ", self.location)?;
        }
        write!(f, "{}", self.message)?;
        if let Some(hint) = &self.hint {
            write!(f, ". {hint}")?;
        }
        Ok(())
    }
}

impl std::error::Error for Error {}

/// Converts a TOML deserialisation error into an [`Error`] with line and column.
/// The error for a name that is neither one of the shipped `builtin` files of `kind`
/// (post, machine, material) nor a path, listing the shipped ones.
pub fn not_named(kind: &str, name: &str, builtin: &[(&str, &str)]) -> Error {
    let ids: Vec<&str> = builtin.iter().map(|(id, _)| *id).collect();
    Error::invalid(format!("no {kind} named `{name}`")).hint(format!(
        "use one of {} or the path of a {kind} TOML file",
        ids.join(", ")
    ))
}

pub fn from_toml(err: toml::de::Error, text: &str, path: Option<&Path>) -> Error {
    let mut message = err.message().trim().to_string();
    if let Some(span) = err.span() {
        // Name the key whose value is wrong: the `key =` before the span on its line.
        let start = span.start.min(text.len());
        let line_start = text[..start].rfind('\n').map_or(0, |p| p + 1);
        if let Some((key, _)) = text[line_start..start].split_once('=') {
            let key = key.trim();
            if !key.is_empty() && !message.contains(&format!("`{key}`")) {
                message = format!("`{key}`: {message}");
            }
        }
    }
    let mut e = Error::parse(message);
    if let Some(span) = err.span() {
        e = e.at_span(text, span.start);
    }
    if let Some(p) = path {
        e = e.in_file(p);
    }
    e
}

/// The 1-based line where the value of `key` (dotted, with `[i]` for an array element:
/// `x.max_rate`, `chip_load[2]`) starts in the TOML `text`, if the text parses and holds it.
pub fn toml_key_line(text: &str, key: &str) -> Option<usize> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut span = root.span();
    let mut value: Option<&DeValue> = None;
    let mut table = root.get_ref();
    for part in key.split('.') {
        let (name, index) = match part.split_once('[') {
            Some((n, i)) => (n, Some(i.trim_end_matches(']').parse::<usize>().ok()?)),
            None => (part, None),
        };
        if let Some(v) = value {
            table = match v {
                DeValue::Table(t) => t,
                _ => return None,
            };
        }
        let (_, v) = table.iter().find(|(k, _)| k.get_ref() == name)?;
        span = v.span();
        let mut v = v.get_ref();
        if let Some(i) = index {
            let DeValue::Array(a) = v else { return None };
            let e = a.get(i)?;
            span = e.span();
            v = e.get_ref();
        }
        value = Some(v);
    }
    Some(text.get(..span.start)?.matches('\n').count() + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_settings_key_gives_its_line() {
        let text = "name = \"m\"\ncurve = [\n  [1.0, 2.0],\n  [3.0, 0.0],\n]\n\n[x]\nmin = -1\nmax_rate = -5 # bad\n";
        assert_eq!(toml_key_line(text, "name"), Some(1));
        assert_eq!(toml_key_line(text, "x.max_rate"), Some(9));
        assert_eq!(toml_key_line(text, "curve[1]"), Some(4));
        assert_eq!(toml_key_line(text, "x.nothing"), None);
        assert_eq!(toml_key_line(text, "curve[7]"), None);
        assert_eq!(toml_key_line("not = [toml", "not"), None);
        let e = Error::invalid("bad").at_key("x.max_rate").locate_key(text);
        assert_eq!(e.location.line, Some(9));
    }

    #[test]
    fn line_column_counts_from_one() {
        let t = "ab\ncde\nf";
        assert_eq!(line_column(t, 0), (1, 1));
        assert_eq!(line_column(t, 4), (2, 2));
        assert_eq!(line_column(t, 7), (3, 1));
        assert_eq!(line_column(t, 100), (3, 2));
    }

    #[test]
    fn display_names_file_line_and_hint() {
        let e = Error::parse("unknown key `foo`")
            .in_file("job.toml")
            .at(3, 5)
            .hint("remove it");
        assert_eq!(
            e.to_string(),
            "job.toml, line 3, column 5: unknown key `foo`. remove it"
        );
    }
}
