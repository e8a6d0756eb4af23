//! NPZ trajectories: a zip of `.npy` entries, one per stream, plus
//! `episode_lengths`. Each requested entry is streamed from the archive
//! straight into its column (chunked byte conversion), so reading never holds
//! more than the requested columns, whatever else the archive carries.

use super::{check_lengths, locate, validate_values, Column, ColumnData, TrajError, TrajSet};
use crate::schema::StreamType;
use npyz::{DType, Endianness, NpyHeader, Order, TypeChar, TypeStr, WriterBuilder};
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::ops::ControlFlow;
use std::path::Path;

const FORMAT: &str = "NPZ";

fn corrupt(path: &Path, message: impl std::fmt::Display) -> TrajError {
    TrajError::Corrupt {
        path: path.into(),
        format: FORMAT,
        message: message.to_string(),
    }
}

/// A damaged member, named as it is in the archive (`member `obs.npy`: ...`),
/// so the user knows which array to write again. Only a container whose zip
/// directory cannot be read has no member to name.
fn corrupt_member(path: &Path, member: &str, message: impl std::fmt::Display) -> TrajError {
    corrupt(path, format!("member `{member}`: {message}"))
}

/// Integers or floats, as read before conversion to the column type.
enum Raw {
    F64(Vec<f64>),
    I64(Vec<i64>),
}

/// One plain `.npy` file (e.g. `qsd rollout --actions`): its shape and its
/// values as integers or floats, C order. Numeric dtypes only.
pub fn read_npy(path: &Path) -> Result<(Vec<usize>, NpyValues), TrajError> {
    let io_err = |e: io::Error| TrajError::Io {
        path: path.into(),
        message: e.to_string(),
    };
    let file = File::open(path).map_err(io_err)?;
    let size_hint = file.metadata().map_err(io_err)?.len();
    let mut r = BufReader::new(file);
    let h = header(path, &mut r, None)?;
    let ts = plain(&h.dtype()).filter(|t| {
        matches!(
            t.type_char(),
            TypeChar::Int | TypeChar::Uint | TypeChar::Float | TypeChar::Bool
        )
    });
    let Some(ts) = ts else {
        return Err(TrajError::WrongDtype {
            path: path.into(),
            stream: "the array".into(),
            expected: "a numeric dtype".into(),
            found: descr(&h.dtype()),
            line: None,
        });
    };
    let shape: Vec<usize> = h
        .shape()
        .iter()
        .map(|&d| usize::try_from(d).unwrap_or(usize::MAX))
        .collect();
    let raw = read_raw(&mut r, &ts, h.len(), size_hint).map_err(|e| corrupt(path, e))?;
    let fortran = h.order() == Order::Fortran && shape.len() == 2;
    let (rows, width) = (
        shape.first().copied().unwrap_or(1),
        shape.get(1).copied().unwrap_or(1),
    );
    Ok((
        shape,
        match raw {
            Raw::F64(v) => NpyValues::F64(maybe_transpose(v, rows, width, fortran)),
            Raw::I64(v) => NpyValues::I64(maybe_transpose(v, rows, width, fortran)),
        },
    ))
}

/// The values of a `.npy` read by [`read_npy`].
#[derive(Debug, Clone, PartialEq)]
pub enum NpyValues {
    F64(Vec<f64>),
    I64(Vec<i64>),
}

pub(super) fn read(path: &Path, wanted: &[(&str, &StreamType)]) -> Result<TrajSet, TrajError> {
    let file = File::open(path).map_err(|e| TrajError::Io {
        path: path.into(),
        message: e.to_string(),
    })?;
    let file_len = file.metadata().map(|m| m.len()).unwrap_or(u64::MAX);
    let mut zip = zip::ZipArchive::new(BufReader::new(file)).map_err(|e| corrupt(path, e))?;
    // Every member the spec needs must exist before any data is inflated: a
    // missing stream is reported from the zip's directory alone.
    check_members(path, &zip, wanted)?;

    let lengths = read_lengths(path, &mut zip, file_len)?;
    let no_line = |_| None;
    check_lengths(path, &lengths, &no_line)?;
    let total = lengths
        .iter()
        .try_fold(0usize, |a, &l| a.checked_add(l))
        .ok_or_else(|| TrajError::BadEpisodeLengths {
            path: path.into(),
            message: format!("member `{LENGTHS}`: the episode lengths overflow when summed"),
        })?;

    // Then every header (shape, dtype, the size it claims), still before
    // any bulk read, so a bad last column does not cost reading the others.
    let heads = wanted
        .iter()
        .map(|&(name, ty)| column_head(path, &mut zip, file_len, name, ty, total))
        .collect::<Result<Vec<_>, _>>()?;
    let mut set = TrajSet {
        episode_lengths: lengths,
        columns: Default::default(),
    };
    for (&(name, ty), head) in wanted.iter().zip(&heads) {
        let col = read_column(path, &mut zip, name, ty, head, &set.episode_lengths)?;
        validate_values(path, name, ty, &col, &set.episode_lengths, &no_line)?;
        set.columns.insert(name.to_string(), col);
    }
    Ok(set)
}

type Archive = zip::ZipArchive<BufReader<File>>;

const LENGTHS: &str = "episode_lengths.npy";

fn member_name(stream: &str) -> String {
    npyz::npz::file_name_from_array_name(stream)
}

/// Checks, from the zip's central directory only, that `episode_lengths`
/// and every wanted stream are present.
fn check_members(
    path: &Path,
    zip: &Archive,
    wanted: &[(&str, &StreamType)],
) -> Result<(), TrajError> {
    let names: std::collections::HashSet<&str> = zip.file_names().collect();
    if !names.contains(LENGTHS) {
        return Err(TrajError::BadEpisodeLengths {
            path: path.into(),
            message: format!("no `episode_lengths` array (no member `{LENGTHS}`)"),
        });
    }
    match wanted
        .iter()
        .find(|(name, _)| !names.contains(member_name(name).as_str()))
    {
        Some((name, _)) => Err(TrajError::MissingStream {
            path: path.into(),
            stream: name.to_string(),
            line: None,
        }),
        None => Ok(()),
    }
}

fn open_member<'a>(
    path: &Path,
    zip: &'a mut Archive,
    member: &str,
) -> Result<zip::read::ZipFile<'a>, TrajError> {
    zip.by_name(member)
        .map_err(|e| corrupt_member(path, member, e))
}

/// Reads what is left of a member to its end. The zip reader checks a
/// member's CRC-32 only when it reaches the end, so without this a flipped
/// byte in the data would go unnoticed (NumPy's `zipfile` refuses it).
fn finish_member(path: &Path, entry: &mut impl Read, member: &str) -> Result<(), TrajError> {
    match io::copy(entry, &mut io::sink()) {
        Ok(_) => Ok(()),
        Err(e) if e.to_string().contains("checksum") => Err(corrupt_member(
            path,
            member,
            "fails its CRC-32 check: the file is damaged (NumPy refuses it too); \
             write it again",
        )),
        Err(e) => Err(corrupt_member(path, member, e)),
    }
}

/// An upper bound on an entry's real data size, for the up-front allocation:
/// the sizes in a zip's directory are claims, but deflate expands at most
/// ~1032:1, so the compressed size (itself at most the file) bounds them.
fn entry_bound(entry: &zip::read::ZipFile<'_>, file_len: u64) -> u64 {
    entry
        .size()
        .min(entry.compressed_size().min(file_len).saturating_mul(1032))
}

/// Refuses a header whose shape claims more data than its member can hold
/// (checked arithmetic: the shape's product may overflow), before anything
/// is allocated from it.
fn check_claim(
    path: &Path,
    member: &str,
    shape: &[u64],
    item: usize,
    bound: u64,
) -> Result<(), TrajError> {
    let claimed = shape
        .iter()
        .try_fold(item as u64, |acc, &d| acc.checked_mul(d));
    match claimed {
        Some(bytes) if bytes <= bound => Ok(()),
        Some(bytes) => Err(corrupt_member(
            path,
            member,
            format!(
                "array data is truncated: its header claims shape {shape:?} \
                 ({bytes} bytes), the member holds at most {bound}"
            ),
        )),
        None => Err(corrupt_member(
            path,
            member,
            format!("bad .npy header: absurd shape {shape:?}"),
        )),
    }
}

/// Parses a `.npy` header: an NPZ `member`'s, or (`None`) that of a plain
/// `.npy` file. npyz computes the element count with an unchecked product,
/// which panics on absurd shapes in debug builds; a corrupt file must be an
/// error, so that panic is caught here.
fn header(path: &Path, r: &mut impl Read, member: Option<&str>) -> Result<NpyHeader, TrajError> {
    let parsed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        NpyHeader::from_reader(&mut *r)
    }));
    let message = match parsed {
        Ok(Ok(h)) => return Ok(h),
        Ok(Err(e)) => format!("bad .npy header: {e}"),
        Err(_) => "bad .npy header: absurd shape".to_string(),
    };
    Err(match member {
        Some(m) => corrupt_member(path, m, message),
        None => corrupt(path, message),
    })
}

fn read_lengths(path: &Path, zip: &mut Archive, file_len: u64) -> Result<Vec<usize>, TrajError> {
    let bad = |message: String| TrajError::BadEpisodeLengths {
        path: path.into(),
        message: format!("member `{LENGTHS}`: {message}"),
    };
    let mut entry = open_member(path, zip, LENGTHS)?;
    let size_hint = entry_bound(&entry, file_len);
    let h = header(path, &mut entry, Some(LENGTHS))?;
    if h.shape().len() != 1 {
        return Err(bad(format!("has shape {:?}, expected (E,)", h.shape())));
    }
    let ts = plain(&h.dtype()).filter(|t| matches!(t.type_char(), TypeChar::Int | TypeChar::Uint));
    let Some(ts) = ts else {
        return Err(bad(format!(
            "has dtype {}, expected an integer dtype",
            descr(&h.dtype())
        )));
    };
    check_claim(
        path,
        LENGTHS,
        h.shape(),
        ts.size_field() as usize,
        size_hint,
    )?;
    let Raw::I64(v) = read_raw(&mut entry, &ts, h.len(), size_hint)
        .map_err(|e| corrupt_member(path, LENGTHS, e))?
    else {
        return Err(bad("not an integer array".into()));
    };
    finish_member(path, &mut entry, LENGTHS)?;
    v.iter()
        .enumerate()
        .map(|(e, &l)| {
            usize::try_from(l).map_err(|_| bad(format!("episode {e} has negative length {l}")))
        })
        .collect()
}

/// A dtype as NumPy spells it (`<f8`), without the Python quotes of `descr()`.
fn descr(d: &DType) -> String {
    match d {
        DType::Plain(t) => t.to_string(),
        other => other.descr(),
    }
}

fn plain(d: &DType) -> Option<TypeStr> {
    match d {
        DType::Plain(t) => Some(t.clone()),
        _ => None,
    }
}

/// What a column's header says, checked against the stream's type, the
/// episode lengths and the member's size.
struct Head {
    ts: TypeStr,
    fortran: bool,
    size_hint: u64,
    n: u64,
}

fn column_head(
    path: &Path,
    zip: &mut Archive,
    file_len: u64,
    name: &str,
    ty: &StreamType,
    total: usize,
) -> Result<Head, TrajError> {
    let member = member_name(name);
    let mut entry = open_member(path, zip, &member)?;
    let size_hint = entry_bound(&entry, file_len);
    let h = header(path, &mut entry, Some(&member))?;
    let width = ty.width();
    let shape = h.shape();
    let shape_str = format!(
        "({})",
        shape
            .iter()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    let expected = if matches!(ty, StreamType::Vector { .. }) {
        format!("(T, {width})")
    } else {
        "(T,)".into()
    };
    let ok_shape = match shape {
        [_] => width == 1,
        [_, n] => *n == width as u64,
        _ => false,
    };
    if !ok_shape {
        return Err(TrajError::WrongShape {
            path: path.into(),
            stream: name.into(),
            expected,
            found: shape_str,
            line: None,
        });
    }
    if shape[0] != total as u64 {
        return Err(TrajError::LengthMismatch {
            path: path.into(),
            stream: name.into(),
            expected: total,
            found: usize::try_from(shape[0]).unwrap_or(usize::MAX),
        });
    }
    let wrong_dtype = |expected: &str| TrajError::WrongDtype {
        path: path.into(),
        stream: name.into(),
        expected: expected.into(),
        found: descr(&h.dtype()),
        line: None,
    };
    let expected_kinds = match ty {
        StreamType::Discrete(_) => "an integer dtype (discrete ids)",
        StreamType::Bool => "bool or integer 0/1",
        _ => "a float or integer dtype",
    };
    let Some(ts) = plain(&h.dtype()) else {
        return Err(wrong_dtype(expected_kinds));
    };
    let kind_ok = match (ty, ts.type_char()) {
        (StreamType::Discrete(_), TypeChar::Int | TypeChar::Uint) => true,
        (StreamType::Bool, TypeChar::Bool | TypeChar::Int | TypeChar::Uint) => true,
        (StreamType::Number(_) | StreamType::Vector { .. }, TypeChar::Int | TypeChar::Uint) => true,
        (StreamType::Number(_) | StreamType::Vector { .. }, TypeChar::Float) => {
            matches!(ts.size_field(), 4 | 8)
        }
        _ => false,
    };
    if !kind_ok {
        return Err(wrong_dtype(expected_kinds));
    }
    check_claim(path, &member, shape, ts.size_field() as usize, size_hint)?;
    Ok(Head {
        ts,
        // Fortran order only differs from C order for 2-D arrays of width > 1.
        fortran: h.order() == Order::Fortran && width > 1,
        size_hint,
        n: h.len(),
    })
}

/// Reads a column whose header [`column_head`] has checked: its data, then
/// the rest of the member (for the CRC).
fn read_column(
    path: &Path,
    zip: &mut Archive,
    name: &str,
    ty: &StreamType,
    head: &Head,
    lengths: &[usize],
) -> Result<Column, TrajError> {
    let member = member_name(name);
    let mut entry = open_member(path, zip, &member)?;
    header(path, &mut entry, Some(&member))?;
    let width = ty.width();
    if matches!(ty, StreamType::Bool) {
        let data = read_bool_column(path, &mut entry, name, &member, head, lengths)?;
        return Ok(Column { width, data });
    }
    let total = lengths.iter().sum::<usize>();
    let fortran = head.fortran;
    let raw = read_raw(&mut entry, &head.ts, head.n, head.size_hint)
        .map_err(|e| corrupt_member(path, &member, e))?;
    finish_member(path, &mut entry, &member)?;
    let data = match (ty, raw) {
        (StreamType::Discrete(_), Raw::I64(v)) => {
            ColumnData::I64(maybe_transpose(v, total, width, fortran))
        }
        (_, Raw::I64(v)) => ColumnData::F64(
            maybe_transpose(v, total, width, fortran)
                .into_iter()
                .map(|x| x as f64)
                .collect(),
        ),
        (_, Raw::F64(v)) => ColumnData::F64(maybe_transpose(v, total, width, fortran)),
    };
    Ok(Column { width, data })
}

/// Reads a bool stream (`|b1` or an integer dtype holding 0/1) straight into
/// its `Vec<bool>`: one byte per step, never a wider buffer. Bool streams
/// are scalars (width 1), so the storage order does not matter. The first
/// value other than 0 or 1 stops the read; the rest of the member is still
/// checked against its CRC first, since a damaged byte is the likelier cause.
fn read_bool_column(
    path: &Path,
    entry: &mut impl Read,
    name: &str,
    member: &str,
    head: &Head,
    lengths: &[usize],
) -> Result<ColumnData, TrajError> {
    let size = head.ts.size_field() as usize;
    let mut out = Vec::with_capacity(capacity(head.n, head.size_hint, size));
    let mut bad = None;
    decode_ints(entry, &head.ts, head.n, |x| match x {
        0 | 1 => {
            out.push(x == 1);
            ControlFlow::Continue(())
        }
        _ => {
            bad = Some((out.len(), x));
            ControlFlow::Break(())
        }
    })
    .map_err(|e| corrupt_member(path, member, e))?;
    finish_member(path, entry, member)?;
    if let Some((i, value)) = bad {
        let (episode, step) = locate(lengths, i);
        return Err(TrajError::InvalidBool {
            path: path.into(),
            stream: name.into(),
            episode,
            step,
            value: value.to_string(),
            line: None,
        });
    }
    Ok(ColumnData::Bool(out))
}

fn maybe_transpose<T: Copy>(v: Vec<T>, rows: usize, width: usize, fortran: bool) -> Vec<T> {
    if !fortran {
        return v;
    }
    let mut out = Vec::with_capacity(v.len());
    for r in 0..rows {
        for c in 0..width {
            out.push(v[c * rows + r]);
        }
    }
    out
}

/// The up-front allocation for `n` elements of `size` bytes: `size_hint`
/// (the entry's uncompressed size) bounds it, so a header that lies about
/// its shape cannot make us allocate more than the entry holds.
fn capacity(n: u64, size_hint: u64, size: usize) -> usize {
    n.min(size_hint / size.max(1) as u64) as usize
}

/// Reads `n` elements of dtype `ts` in 64 KiB chunks, converting each to
/// f64 (floats) or i64 (integers and bools).
fn read_raw(r: &mut impl Read, ts: &TypeStr, n: u64, size_hint: u64) -> io::Result<Raw> {
    let size = ts.size_field() as usize;
    if ts.type_char() == TypeChar::Float {
        let big = ts.endianness() == Endianness::Big;
        let mut v = Vec::with_capacity(capacity(n, size_hint, size));
        let mut push = |x| {
            v.push(x);
            ControlFlow::Continue(())
        };
        match size {
            4 => read_chunks(r, 4, n, |b| push(f32::from_le_bytes(arr(b, big)) as f64))?,
            8 => read_chunks(r, 8, n, |b| push(f64::from_le_bytes(arr(b, big))))?,
            _ => return Err(unsupported(ts)),
        }
        return Ok(Raw::F64(v));
    }
    let mut v = Vec::with_capacity(capacity(n, size_hint, size));
    decode_ints(r, ts, n, |x| {
        v.push(x);
        ControlFlow::Continue(())
    })?;
    Ok(Raw::I64(v))
}

fn unsupported(ts: &TypeStr) -> io::Error {
    io::Error::new(
        io::ErrorKind::InvalidData,
        format!("unsupported dtype {ts}"),
    )
}

/// The `N` bytes of one element in little-endian order.
fn arr<const N: usize>(b: &[u8], big: bool) -> [u8; N] {
    let mut a = [0u8; N];
    a.copy_from_slice(b);
    if big {
        a.reverse();
    }
    a
}

/// Decodes `n` elements of an integer or bool dtype, handing each to `each`
/// as an i64 until it breaks.
fn decode_ints(
    r: &mut impl Read,
    ts: &TypeStr,
    n: u64,
    mut each: impl FnMut(i64) -> ControlFlow<()>,
) -> io::Result<()> {
    let big = ts.endianness() == Endianness::Big;
    // A macro, not a closure taking a `fn`: each arm gets its own loop with
    // the conversion inlined, instead of an indirect call per element.
    macro_rules! go {
        ($size:expr, $conv:expr) => {
            read_chunks(r, $size, n, |b| each(($conv)(b, big)))
        };
    }
    match (ts.type_char(), ts.size_field()) {
        (TypeChar::Bool, 1) | (TypeChar::Uint, 1) => go!(1, |b: &[u8], _| b[0] as i64),
        (TypeChar::Int, 1) => go!(1, |b: &[u8], _| b[0] as i8 as i64),
        (TypeChar::Int, 2) => go!(2, |b, big| i16::from_le_bytes(arr(b, big)) as i64),
        (TypeChar::Uint, 2) => go!(2, |b, big| u16::from_le_bytes(arr(b, big)) as i64),
        (TypeChar::Int, 4) => go!(4, |b, big| i32::from_le_bytes(arr(b, big)) as i64),
        (TypeChar::Uint, 4) => go!(4, |b, big| u32::from_le_bytes(arr(b, big)) as i64),
        (TypeChar::Int, 8) => go!(8, |b, big| i64::from_le_bytes(arr(b, big))),
        // Ids past i64::MAX saturate; they are out of every schema's range anyway.
        (TypeChar::Uint, 8) => go!(8, |b, big| {
            i64::try_from(u64::from_le_bytes(arr(b, big))).unwrap_or(i64::MAX)
        }),
        _ => Err(unsupported(ts)),
    }
}

/// Hands `n` elements of `size` bytes to `each`, read in 64 KiB chunks,
/// until `each` breaks (the rest is left unread).
fn read_chunks(
    r: &mut impl Read,
    size: usize,
    n: u64,
    mut each: impl FnMut(&[u8]) -> ControlFlow<()>,
) -> io::Result<()> {
    const CHUNK: usize = 64 * 1024;
    let per = (CHUNK / size).max(1);
    let mut buf = vec![0u8; per * size];
    let mut left = n;
    while left > 0 {
        let k = (left.min(per as u64)) as usize;
        let bytes = &mut buf[..k * size];
        r.read_exact(bytes).map_err(|e| {
            if e.kind() == io::ErrorKind::UnexpectedEof {
                io::Error::new(io::ErrorKind::UnexpectedEof, "array data is truncated")
            } else {
                e
            }
        })?;
        for b in bytes.chunks_exact(size) {
            if each(b).is_break() {
                return Ok(());
            }
        }
        left -= k as u64;
    }
    Ok(())
}

/// Writes `set` as an NPZ (uncompressed entries, like `numpy.savez`):
/// F64 as `<f8`, I64 as `<i8`, Bool as `|b1`, width-1 columns as `(T,)`.
/// Written to a temporary file in the same folder and renamed into place, so
/// a reader never sees a half-written file.
pub fn write_npz(path: &Path, set: &TrajSet) -> Result<(), TrajError> {
    let total = set.total_steps();
    for (name, col) in &set.columns {
        if col.data.len() != total * col.width.max(1) || col.width == 0 {
            return Err(TrajError::Write {
                path: path.into(),
                message: format!(
                    "column `{name}` has {} values, expected {} steps x width {}",
                    col.data.len(),
                    total,
                    col.width
                ),
            });
        }
    }
    crate::fsio::write_atomic_with(path, ".npz", |_, tmp| {
        write_to(tmp, set, total).map_err(std::io::Error::other)
    })
    .map_err(|e| TrajError::Write {
        path: path.into(),
        message: e.to_string(),
    })
}

fn write_to(tmp: &Path, set: &TrajSet, total: usize) -> Result<(), String> {
    let file = File::create(tmp).map_err(|e| e.to_string())?;
    let mut zip = zip::ZipWriter::new(BufWriter::new(file));
    let lengths: Vec<i64> = set.episode_lengths.iter().map(|&l| l as i64).collect();
    entry(
        &mut zip,
        "episode_lengths",
        &[lengths.len() as u64],
        8,
        |w, s| write_all(w, s, &lengths, "<i8"),
    )?;
    for (name, col) in &set.columns {
        let shape: Vec<u64> = if col.width == 1 {
            vec![total as u64]
        } else {
            vec![total as u64, col.width as u64]
        };
        match &col.data {
            ColumnData::F64(v) => {
                entry(&mut zip, name, &shape, 8, |w, s| write_all(w, s, v, "<f8"))?
            }
            ColumnData::I64(v) => {
                entry(&mut zip, name, &shape, 8, |w, s| write_all(w, s, v, "<i8"))?
            }
            ColumnData::Bool(v) => {
                entry(&mut zip, name, &shape, 1, |w, s| write_all(w, s, v, "|b1"))?
            }
        }
    }
    let mut inner = zip.finish().map_err(|e| e.to_string())?;
    inner.flush().map_err(|e| e.to_string())?;
    inner.get_ref().sync_all().map_err(|e| e.to_string())
}

type Zw = zip::ZipWriter<BufWriter<File>>;

fn entry(
    zip: &mut Zw,
    name: &str,
    shape: &[u64],
    item: u64,
    body: impl FnOnce(&mut (dyn Write + '_), &[u64]) -> io::Result<()>,
) -> Result<(), String> {
    let bytes = shape.iter().product::<u64>() * item;
    let opts = zip::write::FileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .large_file(bytes >= u32::MAX as u64 / 2);
    zip.start_file(npyz::npz::file_name_from_array_name(name), opts)
        .map_err(|e| e.to_string())?;
    body(zip, shape).map_err(|e| format!("`{name}`: {e}"))
}

fn write_all<T: npyz::Serialize + Copy>(
    w: &mut (dyn Write + '_),
    shape: &[u64],
    v: &[T],
    descr: &str,
) -> io::Result<()> {
    let dtype = DType::parse(&format!("'{descr}'"))?;
    let mut writer = npyz::WriteOptions::<T>::new()
        .dtype(dtype)
        .shape(shape)
        .writer(w)
        .begin_nd()?;
    for x in v {
        writer.push(x)?;
    }
    writer.finish()
}
