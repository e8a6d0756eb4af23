//! The archive of evaluated checkpoints: JSON Lines, one record per line.
//!
//! ```text
//! {"bd_names": ["game_time", "torque[0]", "torque[1]"]}
//! {"agent": 0, "step": 500, "quality": 812.5, "bd": [0.3, 0.1, 0.7], "checkpoint": "ckpt/a0_500.safetensors"}
//! ```
//!
//! `bd_names` comes in a header line (a line with `bd_names` and no `agent`)
//! or on every record; repeated headers must agree. Blank lines are skipped;
//! unknown fields are ignored, so the trainer can add metadata.

use serde::{Deserialize, Serialize};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// One evaluated checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Record {
    /// The training index: which agent of the population it comes from.
    pub agent: u64,
    pub step: u64,
    /// Mean return over its evaluation episodes. Always finite.
    pub quality: f64,
    /// Its BD vector, in `bd_names` order. Always finite.
    pub bd: Vec<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<String>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Archive {
    pub bd_names: Vec<String>,
    pub records: Vec<Record>,
}

/// An archive that cannot be read or is malformed.
#[derive(Debug, thiserror::Error)]
pub enum ArchiveError {
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// `line` counts from 1.
    #[error("{}:{line}: {message}", .path.display())]
    Invalid {
        path: PathBuf,
        line: usize,
        message: String,
    },
    #[error("{}: {message}", .path.display())]
    Inconsistent { path: PathBuf, message: String },
}

impl ArchiveError {
    /// 2 for an unreadable or unwritable file, 1 for bad content.
    pub fn exit_code(&self) -> u8 {
        match self {
            ArchiveError::Io { .. } => 2,
            _ => 1,
        }
    }
}

/// A line as written: every field optional so that a missing one is reported
/// by name. Numbers are kept as JSON values to tell `null` (what JSON encoders
/// write for NaN and inf) from a missing field.
#[derive(Deserialize)]
struct Line {
    bd_names: Option<Vec<String>>,
    agent: Option<u64>,
    step: Option<u64>,
    #[serde(default, deserialize_with = "present")]
    quality: Option<serde_json::Value>,
    bd: Option<Vec<serde_json::Value>>,
    checkpoint: Option<String>,
}

/// `Some` even for `null`, which plain `Option` would turn into `None`.
fn present<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<serde_json::Value>, D::Error> {
    serde_json::Value::deserialize(d).map(Some)
}

fn finite(v: &serde_json::Value, what: &str) -> Result<f64, String> {
    match v {
        serde_json::Value::Number(n) => match n.as_f64() {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(format!("{what} must be a finite number, got {n}")),
        },
        serde_json::Value::Null => Err(format!(
            "{what} is null; it must be a finite number (a JSON encoder writes NaN and inf as null)"
        )),
        other => Err(format!("{what} must be a finite number, got {other}")),
    }
}

/// Reads and validates an archive.
pub fn read(path: &Path) -> Result<Archive, ArchiveError> {
    let io = |source| ArchiveError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut reader = std::io::BufReader::new(file);
    let mut bd_names: Option<Vec<String>> = None;
    let mut records = Vec::new();
    let mut no = 0;
    let mut raw = Vec::new();
    loop {
        raw.clear();
        if reader.read_until(b'\n', &mut raw).map_err(io)? == 0 {
            break;
        }
        no += 1;
        let record = read_line(&raw, &mut bd_names).map_err(|message| ArchiveError::Invalid {
            path: path.to_path_buf(),
            line: no,
            message,
        })?;
        records.extend(record);
    }
    let bd_names = bd_names.ok_or_else(|| ArchiveError::Inconsistent {
        path: path.to_path_buf(),
        message: "no bd_names: the archive is empty or lacks its {\"bd_names\": [...]} header"
            .into(),
    })?;
    Ok(Archive { bd_names, records })
}

/// One line as read (its newline included, if any): a record, or `None`
/// for a blank or header line; the header's names go to `bd_names`.
fn read_line(raw: &[u8], bd_names: &mut Option<Vec<String>>) -> Result<Option<Record>, String> {
    // Only the last line can lack its newline: a writer interrupted mid-line.
    let torn = raw.last() != Some(&b'\n');
    let text = std::str::from_utf8(raw).map_err(|e| format!("not UTF-8: {e}"))?;
    let text = text.trim_end_matches(['\n', '\r']);
    if text.trim().is_empty() {
        return Ok(None);
    }
    let mut line: Line = serde_json::from_str(text).map_err(|e| json_error(&e, text, torn))?;
    if let Some(names) = line.bd_names.take() {
        match bd_names {
            Some(prev) if *prev != names => {
                return Err(format!(
                    "bd_names {names:?} differ from the earlier {prev:?}"
                ));
            }
            _ => *bd_names = Some(names),
        }
        if line.agent.is_none()
            && line.step.is_none()
            && line.quality.is_none()
            && line.bd.is_none()
        {
            return Ok(None); // a header line
        }
    }
    record(line, bd_names.as_deref()).map(Some)
}

/// serde_json's error on one line, worded for the archive: its column, and
/// a hint for NaN / Infinity and for a torn last line.
fn json_error(e: &serde_json::Error, text: &str, torn: bool) -> String {
    // serde_json's own "at line 1 column C" is about this one line.
    let what = e.to_string().replacen(
        &format!(" at line {} column {}", e.line(), e.column()),
        "",
        1,
    );
    let mut m = match e.classify() {
        serde_json::error::Category::Data => {
            format!("invalid record (column {}): {what}", e.column())
        }
        _ => format!("bad JSON (column {}): {what}", e.column()),
    };
    if ["NaN", "Infinity"].iter().any(|t| text.contains(t)) {
        m.push_str(" (JSON has no NaN or Infinity: quality and bd must be finite numbers)");
    } else if torn && e.is_eof() {
        m.push_str(" (the last line is incomplete: was the writer interrupted? remove the line)");
    }
    m
}

/// A record line's fields, checked against the archive's `names` (none
/// before the header).
fn record(line: Line, names: Option<&[String]>) -> Result<Record, String> {
    let missing =
        |f: &str| format!("missing field `{f}` (a record needs agent, step, quality, bd)");
    let agent = line.agent.ok_or_else(|| missing("agent"))?;
    let step = line.step.ok_or_else(|| missing("step"))?;
    let quality = finite(&line.quality.ok_or_else(|| missing("quality"))?, "quality")?;
    let bd_raw = line.bd.ok_or_else(|| missing("bd"))?;
    let names = names.ok_or_else(|| {
        "no bd_names yet: add a header line {\"bd_names\": [...]} before the first record"
            .to_string()
    })?;
    if bd_raw.len() != names.len() {
        return Err(format!(
            "bd has {} entries, expected {} (bd_names {names:?})",
            bd_raw.len(),
            names.len()
        ));
    }
    let bd = bd_raw
        .iter()
        .enumerate()
        .map(|(k, v)| finite(v, &format!("bd[{k}] ({})", names[k])))
        .collect::<Result<Vec<f64>, String>>()?;
    Ok(Record {
        agent,
        step,
        quality,
        bd,
        checkpoint: line.checkpoint,
    })
}

/// Checks a record before it is written, so that what the writer writes the
/// reader accepts.
fn check(bd_names: &[String], r: &Record) -> Result<(), String> {
    if !r.quality.is_finite() {
        return Err(format!("quality must be finite, got {}", r.quality));
    }
    if r.bd.len() != bd_names.len() {
        return Err(format!(
            "bd has {} entries, expected {}",
            r.bd.len(),
            bd_names.len()
        ));
    }
    if let Some(k) = r.bd.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "bd[{k}] ({}) must be finite, got {}",
            bd_names[k], r.bd[k]
        ));
    }
    Ok(())
}

fn header(bd_names: &[String]) -> String {
    let mut s = serde_json::json!({ "bd_names": bd_names }).to_string();
    s.push('\n');
    s
}

fn line(r: &Record) -> String {
    // Serialising plain numbers, strings and vectors cannot fail.
    let mut s = serde_json::to_string(r).unwrap_or_default();
    s.push('\n');
    s
}

/// Appends records to an archive, one `write` and flush per record.
///
/// The file is opened with `O_APPEND` and every record goes out in a single
/// `write_all` of one complete line, so concurrent appenders do not interleave
/// within a line and a crash can at worst leave a torn last line (which
/// [`read`] reports as such).
pub struct ArchiveWriter {
    path: PathBuf,
    file: std::fs::File,
    bd_names: Vec<String>,
}

impl ArchiveWriter {
    /// Opens `path` for appending, writing the header if the file is new or
    /// empty; an existing archive must have the same `bd_names`.
    pub fn open(path: &Path, bd_names: &[String]) -> Result<ArchiveWriter, ArchiveError> {
        let io = |source| ArchiveError::Io {
            path: path.to_path_buf(),
            source,
        };
        let existing = match std::fs::metadata(path) {
            Ok(m) => m.len() > 0,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
            Err(e) => return Err(io(e)),
        };
        if existing {
            let a = read(path)?;
            if a.bd_names != bd_names {
                return Err(ArchiveError::Inconsistent {
                    path: path.to_path_buf(),
                    message: format!("has bd_names {:?}, the writer has {bd_names:?}", a.bd_names),
                });
            }
        }
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(io)?;
        if !existing {
            file.write_all(header(bd_names).as_bytes()).map_err(io)?;
            file.flush().map_err(io)?;
        }
        Ok(ArchiveWriter {
            path: path.to_path_buf(),
            file,
            bd_names: bd_names.to_vec(),
        })
    }

    /// Appends one record and flushes it to the OS. A non-finite quality or
    /// BD entry, or a BD of the wrong length, is refused (nothing is written).
    pub fn append(&mut self, r: &Record) -> Result<(), ArchiveError> {
        check(&self.bd_names, r).map_err(|message| ArchiveError::Inconsistent {
            path: self.path.clone(),
            message,
        })?;
        let io = |source| ArchiveError::Io {
            path: self.path.clone(),
            source,
        };
        self.file.write_all(line(r).as_bytes()).map_err(io)?;
        self.file.flush().map_err(io)
    }

    /// Also asks the OS to put the data on disk (`fsync`), e.g. at a checkpoint.
    pub fn sync(&self) -> Result<(), ArchiveError> {
        self.file.sync_data().map_err(|source| ArchiveError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

/// Replaces `path` with `archive` atomically: written to a temporary file in
/// the same directory, synced, then renamed over `path`, so a reader sees the
/// old archive or the new one, never a mix.
pub fn rewrite(path: &Path, archive: &Archive) -> Result<(), ArchiveError> {
    for r in &archive.records {
        check(&archive.bd_names, r).map_err(|message| ArchiveError::Inconsistent {
            path: path.to_path_buf(),
            message,
        })?;
    }
    let mut text = header(&archive.bd_names);
    for r in &archive.records {
        text.push_str(&line(r));
    }
    write_atomic(path, text.as_bytes())
}

/// Writes `bytes` to `path` atomically ([`crate::fsio::write_atomic`]).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ArchiveError> {
    crate::fsio::write_atomic(path, bytes).map_err(|source| ArchiveError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writer_round_trips_and_refuses_nan() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.jsonl");
        let names = vec!["x".to_string(), "y".to_string()];
        let mut w = ArchiveWriter::open(&path, &names).unwrap();
        let r = Record {
            agent: 1,
            step: 10,
            quality: 2.5,
            bd: vec![0.1, 0.2],
            checkpoint: None,
        };
        w.append(&r).unwrap();
        let nan = Record {
            quality: f64::NAN,
            ..r.clone()
        };
        assert!(w.append(&nan).is_err());
        drop(w);
        // Reopening appends after the existing header.
        let mut w = ArchiveWriter::open(&path, &names).unwrap();
        w.append(&Record {
            checkpoint: Some("c".into()),
            ..r.clone()
        })
        .unwrap();
        let a = read(&path).unwrap();
        assert_eq!(a.bd_names, names);
        assert_eq!(a.records.len(), 2);
        assert_eq!(a.records[0], r);
        assert!(ArchiveWriter::open(&path, &["z".to_string()]).is_err());
        rewrite(
            &path,
            &Archive {
                bd_names: names.clone(),
                records: vec![r.clone()],
            },
        )
        .unwrap();
        assert_eq!(read(&path).unwrap().records, vec![r]);
    }
}
