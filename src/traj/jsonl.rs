//! JSON Lines trajectories: one episode per line, an object mapping stream
//! names to per-step arrays.
//!
//! Each line is deserialized straight into the requested columns (serde
//! seeds), and every other field is skipped without being built, so memory
//! is the requested columns and a read buffer, whatever the file or a line
//! holds. A line of up to [`SLICE_LINE`] bytes is read whole into a reused
//! buffer and parsed from the slice; a longer one is parsed from the
//! reader as it streams past (its first [`SLICE_LINE`] bytes, then the
//! rest of the line). serde_json's reader path pulls one byte at a time
//! through `Read`, which cost 2.2× the CPU of a slice parse on a file of
//! many 95 KB lines; the slice path bounds the buffer, and the streaming
//! one keeps a line of any length from being held whole.

use super::{check_lengths, closest, validate_values, Column, ColumnData, TrajError, TrajSet};
use crate::schema::StreamType;
use serde::de::{self, DeserializeSeed, IgnoredAny, MapAccess, SeqAccess, Visitor};
use std::cell::RefCell;
use std::fmt;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Read};
use std::path::Path;

const FORMAT: &str = "JSON Lines";

/// The longest line parsed from a buffer of its own (8 MiB: 500,000 numbers
/// or so); longer lines stream.
pub(super) const SLICE_LINE: usize = 8 << 20;

pub(super) fn read(path: &Path, wanted: &[(&str, &StreamType)]) -> Result<TrajSet, TrajError> {
    read_lines(path, wanted, SLICE_LINE)
}

/// [`read`], with lines longer than `slice_line` bytes streamed.
fn read_lines(
    path: &Path,
    wanted: &[(&str, &StreamType)],
    slice_line: usize,
) -> Result<TrajSet, TrajError> {
    let file = File::open(path).map_err(|e| TrajError::Io {
        path: path.into(),
        message: e.to_string(),
    })?;
    let mut reader = BufReader::with_capacity(256 * 1024, file);
    let mut cols: Vec<Column> = wanted
        .iter()
        .map(|(_, ty)| Column {
            width: ty.width(),
            data: match ty {
                StreamType::Discrete(_) => ColumnData::I64(Vec::new()),
                StreamType::Bool => ColumnData::Bool(Vec::new()),
                _ => ColumnData::F64(Vec::new()),
            },
        })
        .collect();
    let mut lengths = Vec::new();
    // lines[e] is the 1-based line number of episode e (blank lines are skipped).
    let mut lines = Vec::new();
    let mut lineno = 0;
    let mut buf = Vec::new();
    loop {
        lineno += 1;
        let io_err = |e: io::Error| TrajError::Io {
            path: path.into(),
            message: format!("line {lineno}: {e}"),
        };
        match skip_blank(&mut reader).map_err(io_err)? {
            Next::End => break,
            Next::Blank => continue,
            Next::Value => {}
        }
        let episode = lengths.len();
        let err = RefCell::new(None);
        let at = Line {
            path,
            wanted,
            episode,
            line: lineno,
            err: &err,
        };
        let whole = read_line_prefix(&mut reader, &mut buf, slice_line).map_err(io_err)?;
        let seed = EpisodeSeed {
            at: &at,
            cols: &mut cols,
        };
        let parsed = parse_line(whole, &buf, &mut reader, seed);
        let len = match parsed {
            Ok(len) => len,
            Err(e) => return Err(err.into_inner().unwrap_or_else(|| syntax(path, lineno, &e))),
        };
        lengths.push(len);
        lines.push(lineno);
    }
    let line_of = |e: usize| lines.get(e).copied();
    check_lengths(path, &lengths, &line_of)?;
    let mut set = TrajSet {
        episode_lengths: lengths,
        columns: Default::default(),
    };
    for ((name, ty), col) in wanted.iter().zip(cols) {
        validate_values(path, name, ty, &col, &set.episode_lengths, &line_of)?;
        set.columns.insert(name.to_string(), col);
    }
    Ok(set)
}

/// One line's episode: from `buf` when it holds the `whole` line, else
/// from `buf` and then the rest of the line in `reader`.
fn parse_line(
    whole: bool,
    buf: &[u8],
    reader: &mut impl BufRead,
    seed: EpisodeSeed,
) -> serde_json::Result<usize> {
    if whole {
        return parse(&mut serde_json::Deserializer::from_slice(buf), seed);
    }
    let rest = LineReader {
        inner: reader,
        done: false,
    };
    parse(
        &mut serde_json::Deserializer::from_reader(buf.chain(rest)),
        seed,
    )
}

/// One line's episode, and nothing after it but spaces.
fn parse<'de, R: serde_json::de::Read<'de>>(
    de: &mut serde_json::Deserializer<R>,
    seed: EpisodeSeed,
) -> serde_json::Result<usize> {
    let len = seed.deserialize(&mut *de)?;
    de.end()?;
    Ok(len)
}

/// Moves the line's bytes into `buf` (cleared first), at most `limit` of
/// them; `true` when that was the whole line, its newline consumed and not
/// kept. Past `limit` the rest of the line is left in `r`.
fn read_line_prefix(r: &mut impl BufRead, buf: &mut Vec<u8>, limit: usize) -> io::Result<bool> {
    buf.clear();
    loop {
        let chunk = r.fill_buf()?;
        if chunk.is_empty() {
            return Ok(true);
        }
        let room = limit - buf.len();
        let (n, newline) = match chunk.iter().take(room).position(|&b| b == b'\n') {
            Some(i) => (i, true),
            None => (chunk.len().min(room), false),
        };
        buf.extend_from_slice(&chunk[..n]);
        r.consume(n + usize::from(newline));
        if newline {
            return Ok(true);
        }
        if buf.len() == limit {
            return Ok(false);
        }
    }
}

/// A JSON syntax error, located by line and column (serde_json counts lines
/// within the one line it was given, so its own location is dropped).
fn syntax(path: &Path, line: usize, e: &serde_json::Error) -> TrajError {
    let text = e.to_string();
    let message = match text.rsplit_once(" at line ") {
        Some((m, _)) => m,
        None => &text,
    };
    TrajError::Corrupt {
        path: path.into(),
        format: FORMAT,
        message: format!("line {line}, column {}: {message}", e.column()),
    }
}

enum Next {
    End,
    Blank,
    Value,
}

/// Skips spaces up to the next value, or over a blank line.
fn skip_blank(r: &mut impl BufRead) -> io::Result<Next> {
    loop {
        let buf = r.fill_buf()?;
        if buf.is_empty() {
            return Ok(Next::End);
        }
        let spaces = buf
            .iter()
            .position(|b| !matches!(b, b' ' | b'\t' | b'\r'))
            .unwrap_or(buf.len());
        let newline = buf.get(spaces) == Some(&b'\n');
        let value = spaces < buf.len() && !newline;
        r.consume(spaces + usize::from(newline));
        if newline {
            return Ok(Next::Blank);
        }
        if value {
            return Ok(Next::Value);
        }
    }
}

/// The bytes of one line of `inner`: reads end (EOF) at the newline, which
/// is consumed.
struct LineReader<'a, R> {
    inner: &'a mut R,
    done: bool,
}

impl<R: BufRead> Read for LineReader<'_, R> {
    fn read(&mut self, out: &mut [u8]) -> io::Result<usize> {
        if self.done || out.is_empty() {
            return Ok(0);
        }
        let buf = self.inner.fill_buf()?;
        let n = buf.len().min(out.len());
        let (n, newline) = match buf[..n].iter().position(|&b| b == b'\n') {
            Some(i) => (i, true),
            None => (n, false),
        };
        out[..n].copy_from_slice(&buf[..n]);
        self.inner.consume(n + usize::from(newline));
        self.done = newline || n == 0;
        Ok(n)
    }
}

/// Where the reader is, and the first error found there (serde errors are
/// strings; the located error is kept here and wins over the string).
struct Line<'a> {
    path: &'a Path,
    wanted: &'a [(&'a str, &'a StreamType)],
    episode: usize,
    line: usize,
    err: &'a RefCell<Option<TrajError>>,
}

impl Line<'_> {
    fn fail<E: de::Error>(&self, e: TrajError) -> E {
        let mut slot = self.err.borrow_mut();
        let message = e.to_string();
        slot.get_or_insert(e);
        E::custom(message)
    }
}

/// One episode: the line's object. Returns its length.
struct EpisodeSeed<'a, 'b> {
    at: &'a Line<'b>,
    cols: &'a mut [Column],
}

impl<'de> DeserializeSeed<'de> for EpisodeSeed<'_, '_> {
    type Value = usize;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<usize, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de> Visitor<'de> for EpisodeSeed<'_, '_> {
    type Value = usize;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an object mapping stream names to arrays")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<usize, A::Error> {
        let at = self.at;
        let mut steps: Vec<Option<usize>> = vec![None; at.wanted.len()];
        // The length: that of the first requested stream read, or of the
        // first array in the object when no stream is requested.
        let mut len: Option<usize> = None;
        while let Some(key) = map.next_key::<String>()? {
            let Some(i) = at.wanted.iter().position(|(n, _)| *n == key) else {
                if at.wanted.is_empty() && len.is_none() {
                    len = map.next_value_seed(CountSteps)?;
                } else {
                    map.next_value::<IgnoredAny>()?;
                }
                continue;
            };
            let (name, ty) = at.wanted[i];
            let stream = Stream { at, name, ty };
            if steps[i].is_some() {
                return Err(at.fail(TrajError::Corrupt {
                    path: at.path.into(),
                    format: FORMAT,
                    message: format!("line {}: stream `{name}` appears twice", at.line),
                }));
            }
            let n = map.next_value_seed(StreamSeed {
                s: &stream,
                col: &mut self.cols[i],
            })?;
            if let Some(l) = len.filter(|&l| l != n) {
                return Err(at.fail(stream.shape(
                    format!("{l} steps (as the episode's other streams)"),
                    format!("{n} steps"),
                )));
            }
            steps[i] = Some(n);
            len = Some(n);
        }
        if let Some(i) = steps.iter().position(Option::is_none) {
            return Err(at.fail(TrajError::MissingStream {
                path: at.path.into(),
                stream: at.wanted[i].0.to_string(),
                line: Some(at.line),
            }));
        }
        match len {
            Some(0) => Err(at.fail(TrajError::EmptyEpisode {
                path: at.path.into(),
                episode: at.episode,
                line: Some(at.line),
            })),
            Some(n) => Ok(n),
            None => Err(at.fail(TrajError::BadEpisodeLengths {
                path: at.path.into(),
                message: format!(
                    "line {}: no per-step array to take the episode length from",
                    at.line
                ),
            })),
        }
    }
}

/// The length of an array value (`None` for any other value), without
/// building it.
struct CountSteps;

impl<'de> DeserializeSeed<'de> for CountSteps {
    type Value = Option<usize>;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<Option<usize>, D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for CountSteps {
    type Value = Option<usize>;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("any value")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Option<usize>, A::Error> {
        let mut n = 0;
        while seq.next_element::<IgnoredAny>()?.is_some() {
            n += 1;
        }
        Ok(Some(n))
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Option<usize>, A::Error> {
        while map.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
        Ok(None)
    }
    fn visit_bool<E>(self, _: bool) -> Result<Option<usize>, E> {
        Ok(None)
    }
    fn visit_i64<E>(self, _: i64) -> Result<Option<usize>, E> {
        Ok(None)
    }
    fn visit_u64<E>(self, _: u64) -> Result<Option<usize>, E> {
        Ok(None)
    }
    fn visit_f64<E>(self, _: f64) -> Result<Option<usize>, E> {
        Ok(None)
    }
    fn visit_str<E>(self, _: &str) -> Result<Option<usize>, E> {
        Ok(None)
    }
    fn visit_unit<E>(self) -> Result<Option<usize>, E> {
        Ok(None)
    }
}

/// A JSON scalar as read, before conversion to the stream's type.
#[derive(Clone, Copy)]
enum Scalar<'s> {
    Bool(bool),
    Int(i64),
    Uint(u64),
    Float(f64),
    Str(&'s str),
    Null,
}

/// The kind of a value, for error messages.
fn kind(s: Scalar) -> &'static str {
    match s {
        Scalar::Bool(_) => "bool",
        Scalar::Int(_) | Scalar::Uint(_) => "integer",
        Scalar::Float(_) => "float",
        Scalar::Str(_) => "string",
        Scalar::Null => "null",
    }
}

/// One requested stream on one line.
struct Stream<'a, 'b> {
    at: &'a Line<'b>,
    name: &'a str,
    ty: &'a StreamType,
}

impl Stream<'_, '_> {
    fn shape(&self, expected: String, found: String) -> TrajError {
        TrajError::WrongShape {
            path: self.at.path.into(),
            stream: self.name.into(),
            expected,
            found,
            line: Some(self.at.line),
        }
    }

    fn dtype(&self, step: usize, expected: &str, found: &str) -> TrajError {
        TrajError::WrongDtype {
            path: self.at.path.into(),
            stream: self.name.into(),
            expected: expected.into(),
            found: format!("{found} at step {step}"),
            line: Some(self.at.line),
        }
    }

    /// Converts one value of step `step` into the column.
    fn push(&self, step: usize, v: Scalar, data: &mut ColumnData) -> Result<(), TrajError> {
        match (self.ty, data) {
            (StreamType::Discrete(d), ColumnData::I64(out)) => match v {
                Scalar::Int(i) => out.push(i),
                // Ids past i64::MAX are out of every schema's range anyway.
                Scalar::Uint(u) => out.push(i64::try_from(u).unwrap_or(i64::MAX)),
                Scalar::Str(s) => match d.id(s) {
                    Some(id) => out.push(id as i64),
                    None => {
                        return Err(TrajError::UnknownName {
                            path: self.at.path.into(),
                            stream: self.name.into(),
                            episode: self.at.episode,
                            line: self.at.line,
                            step,
                            name: s.into(),
                            suggestion: closest(s, d.names.iter().map(|n| n.as_str())),
                        })
                    }
                },
                other => {
                    return Err(self.dtype(step, "an integer id or an action name", kind(other)))
                }
            },
            (StreamType::Bool, ColumnData::Bool(out)) => match v {
                Scalar::Bool(b) => out.push(b),
                Scalar::Int(0) | Scalar::Uint(0) => out.push(false),
                Scalar::Int(1) | Scalar::Uint(1) => out.push(true),
                Scalar::Int(_) | Scalar::Uint(_) | Scalar::Float(_) => {
                    return Err(TrajError::InvalidBool {
                        path: self.at.path.into(),
                        stream: self.name.into(),
                        episode: self.at.episode,
                        step,
                        value: match v {
                            Scalar::Int(i) => i.to_string(),
                            Scalar::Uint(u) => u.to_string(),
                            Scalar::Float(x) => format!("{x:?}"),
                            _ => String::new(),
                        },
                        line: Some(self.at.line),
                    })
                }
                other => return Err(self.dtype(step, "true/false or 0/1", kind(other))),
            },
            (_, ColumnData::F64(out)) => match v {
                Scalar::Int(i) => out.push(i as f64),
                Scalar::Uint(u) => out.push(u as f64),
                Scalar::Float(x) => out.push(x),
                other => return Err(self.dtype(step, "a number", kind(other))),
            },
            // Columns are created from the same type the reader converts to.
            (_, _) => return Err(self.dtype(step, "a value of the stream's type", kind(v))),
        }
        Ok(())
    }
}

/// A stream's per-step array, pushed into its column. Returns the steps.
struct StreamSeed<'a, 'b, 'c> {
    s: &'a Stream<'b, 'c>,
    col: &'a mut Column,
}

impl<'de> DeserializeSeed<'de> for StreamSeed<'_, '_, '_> {
    type Value = usize;
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<usize, D::Error> {
        d.deserialize_any(self)
    }
}

macro_rules! not_an_array {
    ($($f:ident($t:ty) => $kind:literal;)*) => {
        $(fn $f<E: de::Error>(self, _: $t) -> Result<Self::Value, E> {
            Err(self.not_array($kind))
        })*
        fn visit_unit<E: de::Error>(self) -> Result<Self::Value, E> {
            Err(self.not_array("null"))
        }
        fn visit_map<A: MapAccess<'de>>(self, _: A) -> Result<Self::Value, A::Error> {
            Err(self.not_array("object"))
        }
    };
}

impl StreamSeed<'_, '_, '_> {
    fn not_array<E: de::Error>(&self, found: &str) -> E {
        self.s.at.fail(
            self.s
                .shape("an array of per-step values".into(), found.into()),
        )
    }
}

impl<'de> Visitor<'de> for StreamSeed<'_, '_, '_> {
    type Value = usize;
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("an array of per-step values")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<usize, A::Error> {
        let mut step = 0;
        while seq
            .next_element_seed(StepSeed {
                s: self.s,
                step,
                col: &mut *self.col,
            })?
            .is_some()
        {
            step += 1;
        }
        Ok(step)
    }
    not_an_array! {
        visit_bool(bool) => "bool";
        visit_i64(i64) => "integer";
        visit_u64(u64) => "integer";
        visit_f64(f64) => "float";
        visit_str(&str) => "string";
    }
}

/// One step of a stream: a scalar (width 1) or an array of `width` values.
struct StepSeed<'a, 'b, 'c> {
    s: &'a Stream<'b, 'c>,
    step: usize,
    col: &'a mut Column,
}

impl<'de> DeserializeSeed<'de> for StepSeed<'_, '_, '_> {
    type Value = ();
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl StepSeed<'_, '_, '_> {
    fn scalar<E: de::Error>(self, v: Scalar) -> Result<(), E> {
        let width = self.col.width;
        if width != 1 {
            let e = self.s.shape(
                format!("arrays of {width} per step"),
                format!("{} at step {}", kind(v), self.step),
            );
            return Err(self.s.at.fail(e));
        }
        self.s
            .push(self.step, v, &mut self.col.data)
            .map_err(|e| self.s.at.fail(e))
    }
}

impl<'de> Visitor<'de> for StepSeed<'_, '_, '_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a step's value or array of values")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let width = self.col.width;
        let mut n = 0;
        while n < width {
            let item = ItemSeed {
                s: self.s,
                step: self.step,
                data: &mut self.col.data,
            };
            if seq.next_element_seed(item)?.is_none() {
                break;
            }
            n += 1;
        }
        while seq.next_element::<IgnoredAny>()?.is_some() {
            n += 1;
        }
        if n != width {
            let e = self.s.shape(
                format!("{width} values per step"),
                format!("{n} at step {}", self.step),
            );
            return Err(self.s.at.fail(e));
        }
        Ok(())
    }
    fn visit_map<A: MapAccess<'de>>(self, _: A) -> Result<(), A::Error> {
        let width = self.col.width;
        let e = self.s.shape(
            format!("arrays of {width} per step"),
            format!("object at step {}", self.step),
        );
        Err(self.s.at.fail(e))
    }
    fn visit_bool<E: de::Error>(self, v: bool) -> Result<(), E> {
        self.scalar(Scalar::Bool(v))
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<(), E> {
        self.scalar(Scalar::Int(v))
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<(), E> {
        self.scalar(Scalar::Uint(v))
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<(), E> {
        self.scalar(Scalar::Float(v))
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<(), E> {
        self.scalar(Scalar::Str(v))
    }
    fn visit_unit<E: de::Error>(self) -> Result<(), E> {
        self.scalar(Scalar::Null)
    }
}

/// One value inside a step's array.
struct ItemSeed<'a, 'b, 'c> {
    s: &'a Stream<'b, 'c>,
    step: usize,
    data: &'a mut ColumnData,
}

impl<'de> DeserializeSeed<'de> for ItemSeed<'_, '_, '_> {
    type Value = ();
    fn deserialize<D: de::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl ItemSeed<'_, '_, '_> {
    fn value<E: de::Error>(self, v: Scalar) -> Result<(), E> {
        self.s
            .push(self.step, v, self.data)
            .map_err(|e| self.s.at.fail(e))
    }
    fn nested<E: de::Error>(self, found: &str) -> E {
        let expected = match self.s.ty {
            StreamType::Discrete(_) => "an integer id or an action name",
            StreamType::Bool => "true/false or 0/1",
            _ => "a number",
        };
        self.s.at.fail(self.s.dtype(self.step, expected, found))
    }
}

impl<'de> Visitor<'de> for ItemSeed<'_, '_, '_> {
    type Value = ();
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str("a value")
    }
    fn visit_seq<A: SeqAccess<'de>>(self, _: A) -> Result<(), A::Error> {
        Err(self.nested("array"))
    }
    fn visit_map<A: MapAccess<'de>>(self, _: A) -> Result<(), A::Error> {
        Err(self.nested("object"))
    }
    fn visit_bool<E: de::Error>(self, v: bool) -> Result<(), E> {
        self.value(Scalar::Bool(v))
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<(), E> {
        self.value(Scalar::Int(v))
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<(), E> {
        self.value(Scalar::Uint(v))
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<(), E> {
        self.value(Scalar::Float(v))
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<(), E> {
        self.value(Scalar::Str(v))
    }
    fn visit_unit<E: de::Error>(self) -> Result<(), E> {
        self.value(Scalar::Null)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schema::builtin;

    /// Lines parsed from the slice and streamed give the same set and the
    /// same errors, columns included.
    #[test]
    fn streamed_and_sliced_lines_read_alike() {
        let schema = builtin("cartpole").expect("cartpole");
        let obs = schema.stream("obs").expect("obs");
        let action = schema.stream("action").expect("action");
        let wanted = [("obs", &obs.ty), ("action", &action.ty)];
        let dir = tempfile::tempdir().expect("tempdir");
        let step = "[0.1, 0.2, 0.3, 0.4]";
        let good = format!(
            "{{\"obs\": [{step}, {step}], \"big\": [[1, 2], {{\"a\": 3}}], \"action\": [0, 1]}}\r\n\n  \
             {{\"action\": [1], \"obs\": [{step}]}}"
        );
        let cases = [
            good.clone(),
            format!("{good}\n{{\"obs\": [{step}], \"action\": [2.5]}}\n"),
            format!("{good}\n{{\"obs\": [{step}], \"action\": [1]}} x\n"),
            format!("{good}\n{{\"obs\": [{step}], \"action\": [1]\n"),
        ];
        for (k, text) in cases.iter().enumerate() {
            let path = dir.path().join(format!("t{k}.jsonl"));
            std::fs::write(&path, text).expect("write");
            let sliced = read_lines(&path, &wanted, SLICE_LINE);
            for limit in [1, 7, 40, 64] {
                let streamed = read_lines(&path, &wanted, limit);
                match (&sliced, &streamed) {
                    (Ok(a), Ok(b)) => assert_eq!(a, b, "case {k}, limit {limit}"),
                    (Err(a), Err(b)) => {
                        assert_eq!(a.to_string(), b.to_string(), "case {k}, limit {limit}")
                    }
                    _ => panic!("case {k}, limit {limit}: {sliced:?} vs {streamed:?}"),
                }
            }
            if k == 0 {
                let set = sliced.expect("the good file reads");
                assert_eq!(set.episode_lengths, vec![2, 1]);
            }
        }
    }
}
