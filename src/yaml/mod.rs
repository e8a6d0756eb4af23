//! Reading YAML configs (the training config, the diversity config): the one
//! place that turns a file into text serde_yaml may parse, and serde_yaml's
//! errors into located, plain-data [`ConfigError`]s.
//!
//! Before serde_yaml sees a file it is bounded and checked here: at most
//! [`MAX_BYTES`] (read no further), UTF-8 (else the byte offset and line of
//! the first bad byte), one document, nesting at most [`MAX_DEPTH`] deep
//! (a linear pre-scan, `scan`; libyaml's own limit costs quadratic time
//! first), aliases adding at most [`MAX_ALIAS_NODES`] nodes (counted by the
//! same scan, `anchors`; serde_yaml would replay them first). Every error names the file and, where the text has one, the line
//! and column. Messages are data ([`Problem`]), worded in `Display`.

mod anchors;
mod scan;

use serde::de::DeserializeOwned;
use std::fmt;
use std::path::Path;

/// Largest config file: configs are under 2 KB; a `weights:` table for
/// 10,000 BDs (the spec limit) is about 300 KB.
pub const MAX_BYTES: usize = 1 << 20;

/// Deepest nesting of mappings and sequences: configs nest at most 4 deep
/// (`diversity.kernel.bandwidth` is 3).
pub const MAX_DEPTH: usize = 32;

/// Most nodes that aliases may add to a document: what serde_yaml replays
/// for them. Configs use a few aliases or none; this is 5 copies of a
/// `weights:` table for the spec limit of 10,000 BDs, about 10 MB of parsed
/// YAML, where a 17 KB alias bomb expanded to millions of nodes (505 MB).
pub const MAX_ALIAS_NODES: u64 = 100_000;

/// What the pre-scan enforces.
const LIMITS: scan::Limits = scan::Limits {
    max_depth: MAX_DEPTH,
    max_alias_nodes: MAX_ALIAS_NODES,
};

/// Most candidates an "unknown name" message lists; the rest are counted.
pub const MAX_LISTED: usize = 12;

/// A line and column, both from 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Location {
    pub line: usize,
    pub column: usize,
}

/// What is wrong, as data; see `Display` for the wording.
#[derive(Debug, Clone, PartialEq)]
pub enum Problem {
    UnknownKey {
        found: String,
        expected: Vec<String>,
        suggestion: Option<String>,
    },
    UnknownValue {
        found: String,
        expected: Vec<String>,
        suggestion: Option<String>,
    },
    UnknownBd {
        name: String,
        suggestion: Option<String>,
        known: Vec<String>,
    },
    Other {
        message: String,
    },
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (what, found, expected, suggestion) = match self {
            Problem::Other { message } => return f.write_str(message),
            Problem::UnknownKey {
                found,
                expected,
                suggestion,
            } => ("field", found, expected, suggestion),
            Problem::UnknownValue {
                found,
                expected,
                suggestion,
            } => ("value", found, expected, suggestion),
            Problem::UnknownBd {
                name,
                suggestion,
                known,
            } => ("BD", name, known, suggestion),
        };
        let found = crate::diag::clip(found, 200);
        write!(f, "unknown {what} `{found}`")?;
        if let Problem::UnknownBd { .. } = self {
            f.write_str(" in `weights`")?;
        }
        match suggestion {
            Some(s) if expected.len() > MAX_LISTED => {
                write!(
                    f,
                    ", did you mean `{s}`? ({} names are known)",
                    expected.len()
                )
            }
            Some(s) => write!(f, ", did you mean `{s}`?"),
            None if expected.is_empty() => Ok(()),
            None => write!(f, "; expected one of {}", list(expected)),
        }
    }
}

/// `a`, `b`, ... at most [`MAX_LISTED`] of them, then a count of the rest.
fn list(names: &[String]) -> String {
    let shown: Vec<String> = (names.iter().take(MAX_LISTED))
        .map(|s| format!("`{}`", crate::diag::clip(s, 100)))
        .collect();
    let mut out = shown.join(", ");
    if names.len() > MAX_LISTED {
        out.push_str(&format!(" and {} more", names.len() - MAX_LISTED));
    }
    out
}

/// A config that could not be read or is invalid.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read the file: {source}")]
    Io {
        file: String,
        source: std::io::Error,
    },
    #[error("{}: {problem}", render_at(.file, .at))]
    Invalid {
        file: String,
        at: Option<Location>,
        problem: Box<Problem>,
    },
}

fn render_at(file: &str, at: &Option<Location>) -> String {
    match at {
        Some(l) => format!("{file}:{}:{}", l.line, l.column),
        None => file.to_string(),
    }
}

impl ConfigError {
    /// An error with a message at a byte offset of `src`.
    pub fn at_offset(file: &str, src: &str, offset: usize, message: String) -> ConfigError {
        ConfigError::Invalid {
            file: file.to_string(),
            at: Some(locate(src, offset)),
            problem: Box::new(Problem::Other { message }),
        }
    }

    /// The problem, when the file was readable.
    pub fn problem(&self) -> Option<&Problem> {
        match self {
            ConfigError::Invalid { problem, .. } => Some(&**problem),
            ConfigError::Io { .. } => None,
        }
    }

    /// 2 for an unreadable file, 1 for invalid content (the CLI convention).
    pub fn exit_code(&self) -> u8 {
        match self {
            ConfigError::Io { .. } => 2,
            ConfigError::Invalid { .. } => 1,
        }
    }
}

/// Reads a config file as text: at most [`MAX_BYTES`] (a larger file is
/// refused without reading it all), UTF-8, checked by [`check_text`].
pub fn read(path: &Path) -> Result<String, ConfigError> {
    use std::io::Read;
    let file = path.display().to_string();
    let io = |source| ConfigError::Io {
        file: file.clone(),
        source,
    };
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .map_err(io)?
        .take(MAX_BYTES as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(io)?;
    let src = match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => return Err(not_utf8(&file, e.as_bytes(), e.utf8_error().valid_up_to())),
    };
    check_text(&src, &file)?;
    Ok(src)
}

/// The error for a file that is not UTF-8: the first bad byte's offset, line and column.
fn not_utf8(file: &str, bytes: &[u8], at: usize) -> ConfigError {
    let text = String::from_utf8_lossy(&bytes[..at]);
    let message = format!(
        "the file is not UTF-8: byte {at} (0x{:02x}) is invalid; save it as UTF-8",
        bytes[at]
    );
    ConfigError::at_offset(file, &text, text.len(), message)
}

/// The checks [`read`] makes on text that did not come from a file: its size,
/// one document, and the nesting depth (the pre-scan).
pub fn check_text(src: &str, file: &str) -> Result<(), ConfigError> {
    if src.len() > MAX_BYTES {
        return Err(ConfigError::Invalid {
            file: file.to_string(),
            at: None,
            problem: Box::new(Problem::Other {
                message: format!("the file is larger than the limit of {MAX_BYTES} bytes"),
            }),
        });
    }
    let found = scan::scan(src, LIMITS);
    if let Some(at) = found.too_deep {
        let message = format!(
            "YAML nested more than {MAX_DEPTH} levels deep here; configs nest a few levels"
        );
        return Err(ConfigError::at_offset(file, src, at, message));
    }
    if let Some(at) = found.second_document {
        let message = "a second YAML document starts here; a config is one document \
                       (remove the `---` or `...` line, or split the file)"
            .to_string();
        return Err(ConfigError::at_offset(file, src, at, message));
    }
    if let Some(at) = found.alias_expansion {
        let message = format!(
            "aliases expand the document past {MAX_ALIAS_NODES} nodes at this one (an alias \
             bomb?); configs need few aliases: write the values out, or alias smaller anchors"
        );
        return Err(ConfigError::at_offset(file, src, at, message));
    }
    Ok(())
}

/// Parses checked text with serde_yaml; errors located in `src`.
pub fn from_str<T: DeserializeOwned>(src: &str, file: &str) -> Result<T, ConfigError> {
    check_text(src, file)?;
    serde_yaml::from_str(src).map_err(|e| error_in(src, file, e))
}

/// [`yaml_error`], with a location found in `src` for the errors serde_yaml
/// reports without one (an alias expansion past its repetition limit).
pub fn error_in(src: &str, file: &str, e: serde_yaml::Error) -> ConfigError {
    let text = e.to_string();
    let limit = text.contains("limit exceeded");
    let mut err = yaml_error(file, e);
    if text.contains("more than one document") && e_has_no_location(&err) {
        // The pre-scan found one document, libyaml two: it closed the first
        // at malformed text (e.g. a stray `}` after a flow mapping) and
        // reports no position for where the second begins.
        if let ConfigError::Invalid { problem, .. } = &mut err {
            let message = "the text does not parse as one YAML document: the parser ended the \
                           first document early and gives no line for it; look for unbalanced \
                           `{` `}` `[` `]` or a stray `---`";
            **problem = Problem::Other {
                message: message.into(),
            };
        }
    }
    let alias = (limit.then(|| scan::scan(src, LIMITS).first_alias)).flatten();
    if let (Some(alias), ConfigError::Invalid { at, problem, .. }) = (alias, &mut err) {
        if at.is_none() {
            if let Problem::Other { message } = &mut **problem {
                message.push_str(" (aliases expand past serde_yaml's limit; the first is here)");
            }
            *at = Some(locate(src, alias));
        }
    }
    err
}

fn e_has_no_location(e: &ConfigError) -> bool {
    matches!(e, ConfigError::Invalid { at: None, .. })
}

/// Turns serde_yaml's message into a [`Problem`]. serde's wording for unknown
/// fields and variants is fixed by `serde::de::Error::unknown_field` /
/// `unknown_variant`; anything else is passed through.
pub fn yaml_error(file: &str, e: serde_yaml::Error) -> ConfigError {
    let at = e.location().map(|l| Location {
        line: l.line(),
        column: l.column(),
    });
    let mut msg = e.to_string();
    if let Some(l) = at {
        // serde_yaml writes the location into the message (at the end, or
        // before a context clause); it is shown in front instead.
        let at_text = format!(" at line {} column {}", l.line, l.column);
        msg = msg.replacen(&at_text, "", 1);
    }
    let known = |rest: &str| -> Vec<String> {
        rest.split('`')
            .skip(1)
            .step_by(2)
            .map(str::to_string)
            .collect()
    };
    let mut problem = Problem::Other {
        message: msg.clone(),
    };
    // serde_yaml puts the key path in front (`kernel.norm: unknown variant ...`);
    // the location already says where.
    for (prefix, is_key) in [("unknown field `", true), ("unknown variant `", false)] {
        if let Some(rest) = msg.find(prefix).map(|i| &msg[i + prefix.len()..]) {
            if let Some((found, rest)) = rest.split_once('`') {
                let expected = known(rest);
                let suggestion = did_you_mean(found, &expected);
                let found = found.to_string();
                problem = if is_key {
                    Problem::UnknownKey {
                        found,
                        expected,
                        suggestion,
                    }
                } else {
                    Problem::UnknownValue {
                        found,
                        expected,
                        suggestion,
                    }
                };
            }
        }
    }
    ConfigError::Invalid {
        file: file.to_string(),
        at,
        problem: Box::new(problem),
    }
}

/// The closest candidate, if it is close enough to be a typo (see [`crate::suggest::closest`]).
pub fn did_you_mean(found: &str, candidates: &[String]) -> Option<String> {
    crate::suggest::closest(found, candidates.iter().map(|c| c.as_str()))
}

/// Byte offset of the key path `path` (each key searched after the previous
/// one). A textual search, not a YAML parse: good enough to point at a key in
/// a small config, and only used for errors found after parsing.
pub fn find_key(src: &str, path: &[&str]) -> Option<usize> {
    path.iter()
        .try_fold(0, |from, key| find_key_from(src, from, key))
}

/// Byte offset of `key` (as a mapping key) at or after `from`.
pub fn find_key_from(src: &str, from: usize, key: &str) -> Option<usize> {
    let ident = |c: char| c.is_alphanumeric() || c == '_' || c == ']';
    let mut start = from;
    while let Some(i) = src.get(start..)?.find(key) {
        let at = start + i;
        let before = src[..at].chars().next_back();
        let after = src[at + key.len()..]
            .trim_start_matches(['"', '\''])
            .trim_start();
        if !before.is_some_and(ident) && after.starts_with(':') {
            // Point at an opening quote when the key is quoted.
            return Some(if matches!(before, Some('"' | '\'')) {
                at - 1
            } else {
                at
            });
        }
        start = at + key.len();
    }
    None
}

/// The line and column of the key path `path` in YAML text, when found (a
/// textual search, see `find_key`); for errors found after parsing.
pub fn locate_key(src: &str, path: &[&str]) -> Option<Location> {
    find_key(src, path).map(|o| locate(src, o))
}

/// The line and column (in characters) of a byte offset.
pub fn locate(src: &str, offset: usize) -> Location {
    let (line, column) = crate::diag::line_col(src, offset);
    Location { line, column }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lookup_finds_nested_keys() {
        let src = "diversity:\n  measure: dpp\n  weights: { \"torque[0]\": 2, fire: 1 }\n";
        let w = find_key(src, &["diversity", "weights"]).unwrap();
        assert_eq!(locate(src, w), Location { line: 3, column: 3 });
        let f = find_key_from(src, w, "fire").unwrap();
        assert_eq!(
            locate(src, f),
            Location {
                line: 3,
                column: 30
            }
        );
        let t = find_key_from(src, w, "torque[0]").unwrap();
        assert_eq!(
            locate(src, t),
            Location {
                line: 3,
                column: 14
            }
        );
    }

    #[test]
    fn long_candidate_lists_are_counted_not_listed() {
        let known: Vec<String> = (0..200_000).map(|i| format!("bd{i}")).collect();
        let p = Problem::UnknownBd {
            name: "zzz".into(),
            suggestion: None,
            known: known.clone(),
        };
        let text = p.to_string();
        assert!(text.ends_with("and 199988 more"), "{text}");
        assert!(text.len() < 300, "{} bytes", text.len());
        let p = Problem::UnknownBd {
            name: "bd1x".into(),
            suggestion: Some("bd1".into()),
            known,
        };
        assert_eq!(
            p.to_string(),
            "unknown BD `bd1x` in `weights`, did you mean `bd1`? (200000 names are known)"
        );
    }
}
