//! Trajectory files, columnar: one array per stream, episodes concatenated.
//!
//! Two formats (see `docs/trajectories.md`): NPZ (one `.npy` entry per
//! stream plus `episode_lengths`) and JSON Lines (one episode per line).
//! [`read`] loads only the streams asked for, checks every value against the
//! [`Schema`], and reports malformed input as a [`TrajError`] naming the file
//! and the episode (and line, for JSON Lines) — it never panics on bad files.

mod jsonl;
mod npz;

use crate::schema::{Schema, StreamType};
pub(crate) use crate::suggest::closest;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use npz::{read_npy, write_npz, NpyValues};

/// The values of one stream, row-major.
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    /// `number` and `vector` streams.
    F64(Vec<f64>),
    /// `discrete` streams: the schema's ids.
    I64(Vec<i64>),
    /// `bool` streams.
    Bool(Vec<bool>),
}

impl ColumnData {
    pub fn len(&self) -> usize {
        match self {
            ColumnData::F64(v) => v.len(),
            ColumnData::I64(v) => v.len(),
            ColumnData::Bool(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One stream over all steps: `T * width` values, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    pub width: usize,
    pub data: ColumnData,
}

/// A set of episodes, columnar.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrajSet {
    pub episode_lengths: Vec<usize>,
    pub columns: BTreeMap<String, Column>,
}

impl TrajSet {
    /// The first step of every episode, plus `total_steps()` at the end
    /// (so episode `e` is `offsets[e]..offsets[e + 1]`).
    pub fn episode_offsets(&self) -> Vec<usize> {
        let mut out = Vec::with_capacity(self.episode_lengths.len() + 1);
        let mut acc = 0usize;
        out.push(0);
        for &l in &self.episode_lengths {
            acc += l;
            out.push(acc);
        }
        out
    }
    pub fn total_steps(&self) -> usize {
        self.episode_lengths.iter().sum()
    }
}

/// Everything that can be wrong with a trajectory file. Plain data, so the
/// CLI can render it and tests can match on it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrajError {
    #[error("{}: {message}", path.display())]
    Io { path: PathBuf, message: String },
    #[error("{}: not a valid {format} file: {message}", path.display())]
    Corrupt {
        path: PathBuf,
        format: &'static str,
        message: String,
    },
    #[error("{}: unknown trajectory format (expected a .npz or .jsonl file)", path.display())]
    UnknownFormat { path: PathBuf },
    #[error("{}: stream `{stream}` is not in schema `{schema}`", path.display())]
    NotInSchema {
        path: PathBuf,
        stream: String,
        schema: String,
    },
    #[error("{}: {}missing stream `{stream}`", path.display(), at_line(*line))]
    MissingStream {
        path: PathBuf,
        stream: String,
        line: Option<usize>,
    },
    #[error("{}: {message}", path.display())]
    BadEpisodeLengths { path: PathBuf, message: String },
    #[error("{}: episode {episode}{} is empty (length 0)", path.display(), on_line(*line))]
    EmptyEpisode {
        path: PathBuf,
        episode: usize,
        line: Option<usize>,
    },
    #[error("{}: episode_lengths sum to {expected} steps but stream `{stream}` has {found}", path.display())]
    LengthMismatch {
        path: PathBuf,
        stream: String,
        expected: usize,
        found: usize,
    },
    #[error("{}: {}stream `{stream}` has shape {found}, expected {expected}", path.display(), at_line(*line))]
    WrongShape {
        path: PathBuf,
        stream: String,
        expected: String,
        found: String,
        line: Option<usize>,
    },
    #[error("{}: {}stream `{stream}` has dtype {found}, expected {expected}", path.display(), at_line(*line))]
    WrongDtype {
        path: PathBuf,
        stream: String,
        expected: String,
        found: String,
        line: Option<usize>,
    },
    #[error("{}: episode {episode}{}, step {step}: `{stream}` id {id} is outside the schema's {n} ids (0..{n})",
        path.display(), on_line(*line))]
    IdOutOfRange {
        path: PathBuf,
        stream: String,
        episode: usize,
        step: usize,
        id: i64,
        n: usize,
        line: Option<usize>,
    },
    #[error("{}: episode {episode} (line {line}), step {step}: `{stream}` has no name `{name}`{}",
        path.display(), did_you_mean(suggestion))]
    UnknownName {
        path: PathBuf,
        stream: String,
        episode: usize,
        line: usize,
        step: usize,
        name: String,
        suggestion: Option<String>,
    },
    #[error("{}: episode {episode}{}, step {step}: `{stream}`{} is {value}, a number is required to be finite",
        path.display(), on_line(*line), entry(*index))]
    NonFinite {
        path: PathBuf,
        stream: String,
        episode: usize,
        step: usize,
        index: Option<usize>,
        value: f64,
        line: Option<usize>,
    },
    #[error("{}: episode {episode}{}, step {step}: bool stream `{stream}` has value {value} (expected 0 or 1)",
        path.display(), on_line(*line))]
    InvalidBool {
        path: PathBuf,
        stream: String,
        episode: usize,
        step: usize,
        value: String,
        line: Option<usize>,
    },
    #[error("{}: cannot write: {message}", path.display())]
    Write { path: PathBuf, message: String },
}

fn at_line(line: Option<usize>) -> String {
    line.map(|l| format!("line {l}: ")).unwrap_or_default()
}
fn on_line(line: Option<usize>) -> String {
    line.map(|l| format!(" (line {l})")).unwrap_or_default()
}
fn entry(index: Option<usize>) -> String {
    index.map(|i| format!("[{i}]")).unwrap_or_default()
}
fn did_you_mean(s: &Option<String>) -> String {
    s.as_ref()
        .map(|s| format!(" (did you mean `{s}`?)"))
        .unwrap_or_default()
}

/// Reads the named streams (and the episode lengths) of a `.npz` or `.jsonl`
/// trajectory file, checked against `schema`. Other streams in the file are
/// never loaded.
pub fn read(path: &Path, schema: &Schema, streams: &[&str]) -> Result<TrajSet, TrajError> {
    let mut wanted = Vec::with_capacity(streams.len());
    for &name in streams {
        let Some(s) = schema.stream(name) else {
            return Err(TrajError::NotInSchema {
                path: path.into(),
                stream: name.into(),
                schema: schema.name.clone(),
            });
        };
        if !wanted.iter().any(|(n, _): &(&str, &StreamType)| *n == name) {
            wanted.push((name, &s.ty));
        }
    }
    match path.extension().and_then(|e| e.to_str()) {
        Some("npz") => npz::read(path, &wanted),
        Some("jsonl") => jsonl::read(path, &wanted),
        _ => Err(TrajError::UnknownFormat { path: path.into() }),
    }
}

/// One stream's values borrowed, row-major: what [`validate_stream`] reads
/// (a file's [`ColumnData`], or arrays handed over by the Python binding).
#[derive(Debug, Clone, Copy)]
pub enum Values<'a> {
    F64(&'a [f64]),
    I64(&'a [i64]),
    Bool(&'a [bool]),
}

impl<'a> From<&'a ColumnData> for Values<'a> {
    fn from(d: &'a ColumnData) -> Values<'a> {
        match d {
            ColumnData::F64(v) => Values::F64(v),
            ColumnData::I64(v) => Values::I64(v),
            ColumnData::Bool(v) => Values::Bool(v),
        }
    }
}

fn validate_values(
    path: &Path,
    name: &str,
    ty: &StreamType,
    col: &Column,
    lengths: &[usize],
    line_of: &dyn Fn(usize) -> Option<usize>,
) -> Result<(), TrajError> {
    let values = Values::from(&col.data);
    validate_stream(path, name, ty, values, col.width, lengths, line_of)
}

/// Checks values the storage format cannot rule out: finiteness of numbers
/// and the range of discrete ids, naming the episode and step of the first
/// offender. `line_of` maps an episode to its JSON Lines line, if any.
pub fn validate_stream(
    path: &Path,
    name: &str,
    ty: &StreamType,
    values: Values,
    width: usize,
    lengths: &[usize],
    line_of: &dyn Fn(usize) -> Option<usize>,
) -> Result<(), TrajError> {
    let w = width.max(1);
    // Episode/step of a flat value index, found by walking the offsets once
    // (only on the error path, so the happy path stays a plain scan).
    let locate = |flat: usize| locate(lengths, flat / w);
    match (values, ty) {
        (Values::F64(v), StreamType::Number(_) | StreamType::Vector { .. }) => {
            if let Some(i) = v.iter().position(|x| !x.is_finite()) {
                let (episode, step) = locate(i);
                return Err(TrajError::NonFinite {
                    path: path.into(),
                    stream: name.into(),
                    episode,
                    step,
                    index: matches!(ty, StreamType::Vector { .. }).then_some(i % w),
                    value: v[i],
                    line: line_of(episode),
                });
            }
        }
        // Integer 0/1 for a bool stream, as the NPZ reader takes them.
        (Values::I64(v), StreamType::Bool) => {
            if let Some(i) = v.iter().position(|&x| x != 0 && x != 1) {
                let (episode, step) = locate(i);
                return Err(TrajError::InvalidBool {
                    path: path.into(),
                    stream: name.into(),
                    episode,
                    step,
                    value: v[i].to_string(),
                    line: line_of(episode),
                });
            }
        }
        (Values::I64(v), StreamType::Discrete(d)) => {
            let n = d.names.len();
            if let Some(i) = v.iter().position(|&x| x < 0 || x as u64 >= n as u64) {
                let (episode, step) = locate(i);
                return Err(TrajError::IdOutOfRange {
                    path: path.into(),
                    stream: name.into(),
                    episode,
                    step,
                    id: v[i],
                    n,
                    line: line_of(episode),
                });
            }
        }
        _ => {}
    }
    Ok(())
}

/// Checks the episode lengths themselves: none may be empty.
pub fn check_lengths(
    path: &Path,
    lengths: &[usize],
    line_of: &dyn Fn(usize) -> Option<usize>,
) -> Result<(), TrajError> {
    match lengths.iter().position(|&l| l == 0) {
        Some(episode) => Err(TrajError::EmptyEpisode {
            path: path.into(),
            episode,
            line: line_of(episode),
        }),
        None => Ok(()),
    }
}

/// The (episode, step) of a row of the concatenated episodes.
pub(crate) fn locate(lengths: &[usize], row: usize) -> (usize, usize) {
    let mut start = 0;
    for (e, &l) in lengths.iter().enumerate() {
        if row < start + l {
            return (e, row - start);
        }
        start += l;
    }
    (lengths.len(), 0)
}
