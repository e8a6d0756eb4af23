//! NPZ trajectories: a zip of `.npy` entries, one per stream, plus
//! `episode_lengths`. Each requested entry is streamed from the archive
//! straight into its column (chunked byte conversion), so reading never holds
//! more than the requested columns, whatever else the archive carries.

use super::{check_lengths, locate, validate_values, Column, ColumnData, TrajError, TrajSet};
use crate::schema::StreamType;
use npyz::{DType, Endianness, NpyHeader, Order, TypeChar, TypeStr, WriterBuilder};
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::Path;

const FORMAT: &str = "NPZ";

fn corrupt(path: &Path, message: impl std::fmt::Display) -> TrajError {
    TrajError::Corrupt {
        path: path.into(),
        format: FORMAT,
        message: message.to_string(),
    }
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
    let h = header(path, &mut r, "the array")?;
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
            message: "episode_lengths overflow".into(),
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
            message: "no `episode_lengths` array".into(),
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
        .map_err(|e| corrupt(path, format!("member `{member}`: {e}")))
}

/// Reads what is left of a member to its end. The zip reader checks a
/// member's CRC-32 only when it reaches the end, so without this a flipped
/// byte in the data would go unnoticed (NumPy's `zipfile` refuses it).
fn finish_member(path: &Path, entry: &mut impl Read, member: &str) -> Result<(), TrajError> {
    match io::copy(entry, &mut io::sink()) {
        Ok(_) => Ok(()),
        Err(e) if e.to_string().contains("checksum") => Err(corrupt(
            path,
            format!(
                "member `{member}` fails its CRC-32 check: the file is damaged \
                 (NumPy refuses it too); write it again"
            ),
        )),
        Err(e) => Err(corrupt(path, format!("member `{member}`: {e}"))),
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
    what: &str,
    shape: &[u64],
    item: usize,
    bound: u64,
) -> Result<(), TrajError> {
    let claimed = shape
        .iter()
        .try_fold(item as u64, |acc, &d| acc.checked_mul(d));
    match claimed {
        Some(bytes) if bytes <= bound => Ok(()),
        Some(bytes) => Err(corrupt(
            path,
            format!(
                "`{what}`: array data is truncated: its header claims shape {shape:?} \
                 ({bytes} bytes), the member holds at most {bound}"
            ),
        )),
        None => Err(corrupt(
            path,
            format!("bad .npy header for `{what}`: absurd shape {shape:?}"),
        )),
    }
}

/// Parses an entry's `.npy` header. npyz computes the element count with an
/// unchecked product, which panics on absurd shapes in debug builds; a
/// corrupt file must be an error, so that panic is caught here.
fn header(path: &Path, r: &mut impl Read, what: &str) -> Result<NpyHeader, TrajError> {
    let parsed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        NpyHeader::from_reader(&mut *r)
    }));
    match parsed {
        Ok(Ok(h)) => Ok(h),
        Ok(Err(e)) => Err(corrupt(path, format!("bad .npy header for `{what}`: {e}"))),
        Err(_) => Err(corrupt(
            path,
            format!("bad .npy header for `{what}`: absurd shape"),
        )),
    }
}

fn read_lengths(path: &Path, zip: &mut Archive, file_len: u64) -> Result<Vec<usize>, TrajError> {
    let bad = |message: String| TrajError::BadEpisodeLengths {
        path: path.into(),
        message,
    };
    let mut entry = open_member(path, zip, LENGTHS)?;
    let size_hint = entry_bound(&entry, file_len);
    let h = header(path, &mut entry, "episode_lengths")?;
    if h.shape().len() != 1 {
        return Err(bad(format!(
            "`episode_lengths` has shape {:?}, expected (E,)",
            h.shape()
        )));
    }
    let ts = plain(&h.dtype()).filter(|t| matches!(t.type_char(), TypeChar::Int | TypeChar::Uint));
    let Some(ts) = ts else {
        return Err(bad(format!(
            "`episode_lengths` has dtype {}, expected an integer dtype",
            descr(&h.dtype())
        )));
    };
    check_claim(
        path,
        "episode_lengths",
        h.shape(),
        ts.size_field() as usize,
        size_hint,
    )?;
    let Raw::I64(v) =
        read_raw(&mut entry, &ts, h.len(), size_hint).map_err(|e| corrupt(path, e))?
    else {
        return Err(bad("`episode_lengths` is not integer".into()));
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
    let mut entry = open_member(path, zip, &member_name(name))?;
    let size_hint = entry_bound(&entry, file_len);
    let h = header(path, &mut entry, name)?;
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
    check_claim(path, name, shape, ts.size_field() as usize, size_hint)?;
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
    header(path, &mut entry, name)?;
    let width = ty.width();
    let total = lengths.iter().sum::<usize>();
    let fortran = head.fortran;
    let raw = read_raw(&mut entry, &head.ts, head.n, head.size_hint)
        .map_err(|e| corrupt(path, format!("`{name}`: {e}")))?;
    finish_member(path, &mut entry, &member)?;
    let data = match (ty, raw) {
        (StreamType::Discrete(_), Raw::I64(v)) => {
            ColumnData::I64(maybe_transpose(v, total, width, fortran))
        }
        (StreamType::Bool, Raw::I64(v)) => {
            if let Some(i) = v.iter().position(|&x| x != 0 && x != 1) {
                let (episode, step) = locate(lengths, i / width.max(1));
                return Err(TrajError::InvalidBool {
                    path: path.into(),
                    stream: name.into(),
                    episode,
                    step,
                    value: v[i].to_string(),
                    line: None,
                });
            }
            ColumnData::Bool(
                maybe_transpose(v, total, width, fortran)
                    .into_iter()
                    .map(|x| x == 1)
                    .collect(),
            )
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

/// Reads `n` elements of dtype `ts` in 64 KiB chunks, converting each to
/// f64 (floats) or i64 (integers and bools). `size_hint` (the entry's
/// uncompressed size) bounds the up-front allocation, so a header that lies
/// about its shape cannot make us allocate more than the entry holds.
fn read_raw(r: &mut impl Read, ts: &TypeStr, n: u64, size_hint: u64) -> io::Result<Raw> {
    let size = ts.size_field() as usize;
    let big = ts.endianness() == Endianness::Big && size > 1;
    let cap = n.min(size_hint / size.max(1) as u64) as usize;
    macro_rules! go {
        ($out:ident, $conv:expr) => {{
            let mut $out = Vec::with_capacity(cap);
            let conv = $conv;
            read_chunks(r, size, n, |b| $out.push(conv(b)))?;
            $out
        }};
    }
    fn arr<const N: usize>(b: &[u8], big: bool) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(b);
        if big {
            a.reverse();
        }
        a
    }
    Ok(match (ts.type_char(), size) {
        (TypeChar::Float, 4) => Raw::F64(go!(v, |b: &[u8]| f32::from_le_bytes(arr(b, big)) as f64)),
        (TypeChar::Float, 8) => Raw::F64(go!(v, |b: &[u8]| f64::from_le_bytes(arr(b, big)))),
        (TypeChar::Bool, 1) | (TypeChar::Uint, 1) => Raw::I64(go!(v, |b: &[u8]| b[0] as i64)),
        (TypeChar::Int, 1) => Raw::I64(go!(v, |b: &[u8]| b[0] as i8 as i64)),
        (TypeChar::Int, 2) => Raw::I64(go!(v, |b: &[u8]| i16::from_le_bytes(arr(b, big)) as i64)),
        (TypeChar::Uint, 2) => Raw::I64(go!(v, |b: &[u8]| u16::from_le_bytes(arr(b, big)) as i64)),
        (TypeChar::Int, 4) => Raw::I64(go!(v, |b: &[u8]| i32::from_le_bytes(arr(b, big)) as i64)),
        (TypeChar::Uint, 4) => Raw::I64(go!(v, |b: &[u8]| u32::from_le_bytes(arr(b, big)) as i64)),
        (TypeChar::Int, 8) => Raw::I64(go!(v, |b: &[u8]| i64::from_le_bytes(arr(b, big)))),
        // Ids past i64::MAX saturate; they are out of every schema's range anyway.
        (TypeChar::Uint, 8) => Raw::I64(go!(v, |b: &[u8]| i64::try_from(u64::from_le_bytes(arr(
            b, big
        )))
        .unwrap_or(i64::MAX))),
        _ => {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!("unsupported dtype {}", ts),
            ));
        }
    })
}

fn read_chunks(
    r: &mut impl Read,
    size: usize,
    n: u64,
    mut each: impl FnMut(&[u8]),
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
        bytes.chunks_exact(size).for_each(&mut each);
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
