//! What can go wrong reading a scenario, and where in the file it went wrong.
//!
//! Every error names the file; errors about a key name it as a dotted path
//! (`fleet.starts[2]`, `obstacles[3].radius`) and carry the 1-based line of that key
//! when the document has it, so messages read like a compiler's:
//! `orchard.toml:14: key fleet.swath_width_m: must be positive, got -2`.

use std::fmt;
use std::path::PathBuf;
use thiserror::Error;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// What can go wrong loading, parsing or validating a scenario.
#[derive(Debug, Error)]
pub enum ScenarioError {
    /// The scenario file could not be read.
    #[error("{file}: cannot read the scenario file: {source}")]
    Read {
        /// The file, as given.
        file: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML.
    #[error("{}: malformed TOML: {message}", Location { file, line: *line })]
    Syntax {
        /// The file.
        file: String,
        /// 1-based line of the fault, when known.
        line: Option<usize>,
        /// 1-based column of the fault, when known.
        column: Option<usize>,
        /// The TOML parser's description.
        message: String,
    },
    /// A key that no scenario table has (often a typo).
    #[error("{}: key {key}: unknown key; expected {expected}", Location { file, line: *line })]
    UnknownKey {
        /// The file.
        file: String,
        /// 1-based line of the key.
        line: Option<usize>,
        /// Dotted path of the unknown key.
        key: String,
        /// The keys allowed in that table.
        expected: String,
    },
    /// A required key is absent.
    #[error("{}: key {key}: missing; this key is required", Location { file, line: *line })]
    MissingKey {
        /// The file.
        file: String,
        /// 1-based line of the table that lacks it, when it exists.
        line: Option<usize>,
        /// Dotted path of the missing key.
        key: String,
    },
    /// A key has the wrong type or a value out of its valid range.
    #[error("{}: key {key}: {message}", Location { file, line: *line })]
    Invalid {
        /// The file.
        file: String,
        /// 1-based line of the key, when known.
        line: Option<usize>,
        /// Dotted path of the key.
        key: String,
        /// What is wrong, with the value found.
        message: String,
    },
    /// The occupancy picture named by `field.occupancy_png` could not be used.
    #[error("{}: key {key}: cannot use occupancy picture {}: {message}", Location { file, line: *line }, path.display())]
    Png {
        /// The scenario file.
        file: String,
        /// 1-based line of the key.
        line: Option<usize>,
        /// The key (`field.occupancy_png`).
        key: String,
        /// The picture's path, resolved against the scenario file's folder.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A GeoJSON field (named by `field.geojson`, or read on its own by
    /// `agrifleet import`) could not be used.
    #[error("{}", GeoJsonMessage { file, line: *line, key: key.as_deref(), fault })]
    GeoJson {
        /// The scenario file naming the GeoJSON file, or the GeoJSON file itself when
        /// it was read on its own.
        file: String,
        /// 1-based line in `file`: of `key`, or of the JSON fault when read on its own.
        line: Option<usize>,
        /// The scenario key naming the file (`field.geojson`); `None` when the GeoJSON
        /// file was read on its own.
        key: Option<String>,
        /// Where in the GeoJSON file, and what is wrong.
        fault: Box<GeoJsonFault>,
    },
}

impl ScenarioError {
    /// The scenario file the error is about.
    pub fn file(&self) -> &str {
        match self {
            ScenarioError::Read { file, .. }
            | ScenarioError::Syntax { file, .. }
            | ScenarioError::UnknownKey { file, .. }
            | ScenarioError::MissingKey { file, .. }
            | ScenarioError::Invalid { file, .. }
            | ScenarioError::Png { file, .. }
            | ScenarioError::GeoJson { file, .. } => file,
        }
    }

    /// The dotted key path the error is about, if it is about a key.
    pub fn key(&self) -> Option<&str> {
        match self {
            ScenarioError::Read { .. } | ScenarioError::Syntax { .. } => None,
            ScenarioError::UnknownKey { key, .. }
            | ScenarioError::MissingKey { key, .. }
            | ScenarioError::Invalid { key, .. }
            | ScenarioError::Png { key, .. } => Some(key),
            ScenarioError::GeoJson { key, .. } => key.as_deref(),
        }
    }

    /// The 1-based line in the file, when known.
    pub fn line(&self) -> Option<usize> {
        match self {
            ScenarioError::Read { .. } => None,
            ScenarioError::Syntax { line, .. }
            | ScenarioError::UnknownKey { line, .. }
            | ScenarioError::MissingKey { line, .. }
            | ScenarioError::Invalid { line, .. }
            | ScenarioError::Png { line, .. }
            | ScenarioError::GeoJson { line, .. } => *line,
        }
    }
}

/// `file:line` or `file` alone.
struct Location<'a> {
    file: &'a str,
    line: Option<usize>,
}

impl fmt::Display for Location<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}", self.file),
            None => write!(f, "{}", self.file),
        }
    }
}

/// What is wrong in a GeoJSON field, and where in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GeoJsonFault {
    /// The GeoJSON file, resolved against the scenario file's folder.
    pub path: PathBuf,
    /// 1-based line in the GeoJSON file, when the fault is in its JSON text.
    pub json_line: Option<usize>,
    /// 0-based index of the feature at fault in the FeatureCollection.
    pub feature: Option<usize>,
    /// That feature's `name` property, when it has one.
    pub feature_name: Option<String>,
    /// What is wrong.
    pub message: String,
}

/// `north.toml:3: key field.geojson: north.geojson: features[2] ('pond'): ...`, or
/// `north.geojson:14: ...` for a GeoJSON file read on its own.
struct GeoJsonMessage<'a> {
    file: &'a str,
    line: Option<usize>,
    key: Option<&'a str>,
    fault: &'a GeoJsonFault,
}

impl fmt::Display for GeoJsonMessage<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let g = self.fault;
        match self.key {
            Some(key) => write!(
                f,
                "{}: key {key}: {}: ",
                Location {
                    file: self.file,
                    line: self.line
                },
                Location {
                    file: &g.path.display().to_string(),
                    line: g.json_line
                }
            )?,
            None => write!(
                f,
                "{}: ",
                Location {
                    file: self.file,
                    line: self.line
                }
            )?,
        }
        match (g.feature, &g.feature_name) {
            (Some(i), Some(name)) => write!(f, "features[{i}] ('{name}'): ")?,
            (Some(i), None) => write!(f, "features[{i}]: ")?,
            (None, _) => {}
        }
        write!(f, "{}", g.message)
    }
}

/// The document being read: file name, text and its parsed spans. Turns a key path
/// into a line and builds errors that carry both.
pub(crate) struct Source<'a> {
    pub file: &'a str,
    text: &'a str,
    doc: &'a Spanned<DeTable<'a>>,
}

enum Seg<'k> {
    Key(&'k str),
    Index(usize),
}

/// Splits `a.b[2][0].c` into segments. Keys of this schema hold no dots or brackets.
fn segments(key: &str) -> Vec<Seg<'_>> {
    let mut out = Vec::new();
    for part in key.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !name.is_empty() {
            out.push(Seg::Key(name));
        }
        while let Some(stripped) = rest.strip_prefix('[') {
            let Some(end) = stripped.find(']') else { break };
            if let Ok(i) = stripped[..end].parse::<usize>() {
                out.push(Seg::Index(i));
            }
            rest = &stripped[end + 1..];
        }
    }
    out
}

impl<'a> Source<'a> {
    pub fn new(file: &'a str, text: &'a str, doc: &'a Spanned<DeTable<'a>>) -> Self {
        Self { file, text, doc }
    }

    /// 1-based line of a byte offset.
    pub fn line_of_offset(&self, offset: usize) -> usize {
        line_of_offset(self.text, offset)
    }

    /// The line of the deepest part of `key` that the document holds: the key itself
    /// when present, else the table it would belong to.
    pub fn line_of_key(&self, key: &str) -> Option<usize> {
        let mut span: Option<std::ops::Range<usize>> = None;
        let mut table: Option<&DeTable<'_>> = Some(self.doc.get_ref());
        let mut value: Option<&DeValue<'_>> = None;
        for seg in segments(key) {
            match seg {
                Seg::Key(k) => {
                    let t = match (table, value) {
                        (Some(t), _) => t,
                        (None, Some(v)) => match v.as_table() {
                            Some(t) => t,
                            None => break,
                        },
                        (None, None) => break,
                    };
                    let Some((kk, v)) = t.iter().find(|(kk, _)| kk.get_ref() == k) else {
                        break;
                    };
                    span = Some(kk.span());
                    table = None;
                    value = Some(v.get_ref());
                }
                Seg::Index(i) => {
                    let Some(arr) = value.and_then(|v| v.as_array()) else {
                        break;
                    };
                    let Some(e) = arr.get(i) else { break };
                    span = Some(e.span());
                    table = None;
                    value = Some(e.get_ref());
                }
            }
        }
        span.map(|s| self.line_of_offset(s.start))
    }

    /// An `Invalid` error at `key`, located in the document.
    pub fn invalid(&self, key: impl Into<String>, message: impl Into<String>) -> ScenarioError {
        let key = key.into();
        ScenarioError::Invalid {
            file: self.file.to_string(),
            line: self.line_of_key(&key),
            key,
            message: message.into(),
        }
    }

    /// A `Png` error at `field.occupancy_png`.
    pub fn png(&self, path: PathBuf, message: impl Into<String>) -> ScenarioError {
        let key = "field.occupancy_png".to_string();
        ScenarioError::Png {
            file: self.file.to_string(),
            line: self.line_of_key(&key),
            key,
            path,
            message: message.into(),
        }
    }

    /// Turns a serde error (with the path where it happened) into a scenario error.
    pub fn serde_error(&self, err: serde_path_to_error::Error<toml::de::Error>) -> ScenarioError {
        let mut key = path_string(err.path());
        let inner = err.into_inner();
        let message = inner.message().to_string();
        let span_line = inner.span().map(|s| self.line_of_offset(s.start));
        let file = self.file.to_string();
        if let Some(rest) = message.strip_prefix("unknown field `") {
            let (field, expected) = match rest.split_once('`') {
                Some((f, tail)) => (f, tail.trim_start_matches(", expected ").trim()),
                None => (rest, ""),
            };
            if !(key == field || key.ends_with(&format!(".{field}"))) {
                key = join(&key, field);
            }
            return ScenarioError::UnknownKey {
                line: span_line.or_else(|| self.line_of_key(&key)),
                file,
                key,
                expected: if expected.is_empty() {
                    "no keys here".to_string()
                } else {
                    expected.to_string()
                },
            };
        }
        if let Some(rest) = message.strip_prefix("missing field `") {
            let field = rest.split('`').next().unwrap_or(rest);
            let at_root = key.is_empty();
            let key = join(&key, field);
            return ScenarioError::MissingKey {
                // A top-level key has no table to point at.
                line: if at_root {
                    None
                } else {
                    self.line_of_key(&key).or(span_line)
                },
                file,
                key,
            };
        }
        let line = span_line.or_else(|| self.line_of_key(&key));
        ScenarioError::Invalid {
            file,
            line,
            key: if key.is_empty() {
                "(document)".to_string()
            } else {
                key
            },
            message,
        }
    }
}

/// 1-based line of a byte offset into `text`.
pub(crate) fn line_of_offset(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// 1-based column of a byte offset into `text`, counted in characters.
pub(crate) fn column_of_offset(text: &str, offset: usize) -> usize {
    let end = offset.min(text.len());
    let bytes = &text.as_bytes()[..end];
    let start = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    String::from_utf8_lossy(&bytes[start..]).chars().count() + 1
}

fn join(parent: &str, key: &str) -> String {
    if parent.is_empty() {
        key.to_string()
    } else {
        format!("{parent}.{key}")
    }
}

/// `fleet.starts[2]` from serde_path_to_error's path (its root `.` becomes empty).
fn path_string(path: &serde_path_to_error::Path) -> String {
    use serde_path_to_error::Segment;
    let mut s = String::new();
    for seg in path.iter() {
        match seg {
            Segment::Seq { index } => s.push_str(&format!("[{index}]")),
            Segment::Map { key } | Segment::Enum { variant: key } => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(key);
            }
            Segment::Unknown => {}
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_paths_split_into_segments() {
        let s = segments("fleet.starts[2][1]");
        assert_eq!(s.len(), 4);
        assert!(matches!(s[0], Seg::Key("fleet")));
        assert!(matches!(s[2], Seg::Index(2)));
        assert!(matches!(s[3], Seg::Index(1)));
    }

    #[test]
    fn lines_are_found_for_keys_tables_and_array_elements() -> Result<(), String> {
        let text = "name = 'x'\n\n[[obstacles]]\nradius = 1\n\n[[obstacles]]\nradius = 2\n[fleet]\nstarts = [\n [1, 2],\n [3, 4],\n]\n";
        let doc = DeTable::parse(text).map_err(|e| e.to_string())?;
        let src = Source::new("t.toml", text, &doc);
        assert_eq!(src.line_of_key("name"), Some(1));
        assert_eq!(src.line_of_key("obstacles[1].radius"), Some(7));
        assert_eq!(src.line_of_key("obstacles[1]"), Some(6));
        assert_eq!(src.line_of_key("fleet.starts[1]"), Some(11));
        assert_eq!(
            src.line_of_key("fleet.count"),
            Some(8),
            "falls back to the table"
        );
        assert_eq!(src.line_of_key("mission.kind"), None);
        Ok(())
    }

    #[test]
    fn columns_count_characters() {
        assert_eq!(column_of_offset("ab\ncdé", 6), 4);
        assert_eq!(column_of_offset("ab", 0), 1);
    }
}
