//! The evaluator's load of each chunk into its stream buffers: the plain
//! copy ([`load`]) and the same copy with the input check fused in
//! ([`load_checked`], for
//! [`Evaluator::evaluate_checked`](super::Evaluator::evaluate_checked)).
//!
//! The evaluator already reads every value of every stream its plan uses
//! once, copying it into an f64 stream buffer; checking the copy in the same
//! loop costs a compare per value and no second pass over memory. The rules
//! are those of `traj::validate_stream` (the file readers' check), so a
//! failure found here is reported by running that function on the failing
//! stream alone, which locates the first bad value (episode, step, value).

use super::eval::{Column, ColumnRef};
use crate::schema::StreamType;

/// What one column must satisfy, by its storage and the stream's type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Check {
    /// Nothing the storage allows is refused (a bool array).
    None,
    /// Every number finite (f64 `number` / `vector` streams).
    Finite,
    /// Every value 0 or 1 (a `bool` stream given as integers).
    ZeroOne,
    /// Every id in `0..n` (a `discrete` stream of `n` names, as integers).
    Ids(usize),
}

impl Check {
    /// The check `traj::validate_stream` makes on such a column.
    pub fn of(data: ColumnRef, ty: &StreamType) -> Check {
        match (data, ty) {
            (ColumnRef::F64(_), StreamType::Number(_) | StreamType::Vector { .. }) => Check::Finite,
            (ColumnRef::I64(_), StreamType::Bool) => Check::ZeroOne,
            (ColumnRef::I64(_), StreamType::Discrete(d)) => Check::Ids(d.names.len()),
            _ => Check::None,
        }
    }
}

/// Copies rows `row .. row + n` of a column into a stream buffer as f64
/// (the evaluator's plain load).
#[inline]
pub fn load(dst: &mut [f64], col: Column, row: usize, n: usize) {
    let w = col.width;
    let dst = &mut dst[..n * w];
    let range = row * w..(row + n) * w;
    match col.data {
        ColumnRef::F64(xs) => dst.copy_from_slice(&xs[range]),
        ColumnRef::I64(xs) => dst
            .iter_mut()
            .zip(&xs[range])
            .for_each(|(d, x)| *d = *x as f64),
        ColumnRef::Bool(xs) => dst
            .iter_mut()
            .zip(&xs[range])
            .for_each(|(d, x)| *d = f64::from(u8::from(*x))),
    }
}

/// [`load`], also checking every value copied; returns whether one failed.
///
/// A bool given as integers is an id of `0..2`. Each loop ORs its flags
/// without branching, so the check adds compares to the copy, not a pass.
#[inline]
pub fn load_checked(dst: &mut [f64], col: Column, row: usize, n: usize, check: Check) -> bool {
    let w = col.width;
    let dst = &mut dst[..n * w];
    let range = row * w..(row + n) * w;
    match (col.data, check) {
        (_, Check::None) => {
            load(dst, col, row, n);
            false
        }
        (ColumnRef::F64(xs), _) => copy_with(dst, &xs[range], |d| !d.is_finite()),
        (ColumnRef::I64(xs), Check::ZeroOne) => convert_ids(dst, &xs[range], 2),
        (ColumnRef::I64(xs), Check::Ids(n)) => convert_ids(dst, &xs[range], n),
        // No check pairs with these storages (`Check::of`). Separate arms:
        // a build with them merged measured plain `evaluate` 6-8% slower
        // with its hot loops unchanged, a code-placement effect.
        (ColumnRef::I64(_), Check::Finite) => {
            load(dst, col, row, n);
            false
        }
        (ColumnRef::Bool(_), _) => {
            load(dst, col, row, n);
            false
        }
    }
}

fn copy_with(dst: &mut [f64], src: &[f64], bad: impl Fn(f64) -> bool) -> bool {
    let mut any = false;
    for (d, &x) in dst.iter_mut().zip(src) {
        *d = x;
        any |= bad(x);
    }
    any
}

/// Converts ids to f64, returning whether any is outside `0..n`.
///
/// Vectorizes where `x as f64` (one scalar instruction per value without
/// AVX-512) does not: an id below 2^32 is converted exactly by putting it
/// in the mantissa of 2^52 (`0x4330…` bits) and subtracting 2^52, and the
/// ids are in range when no value has a bit above 31 (a negative id has
/// them all) and every converted value is below `n`. Values copied from a
/// failing chunk may be wrong; its evaluation is discarded.
fn convert_ids(dst: &mut [f64], src: &[i64], n: usize) -> bool {
    const TWO_52: f64 = 4_503_599_627_370_496.0;
    let two_52_bits = TWO_52.to_bits();
    let limit = n as f64;
    let (mut high, mut over) = (0u64, false);
    for (d, &x) in dst.iter_mut().zip(src) {
        let u = x as u64;
        let v = f64::from_bits(u & 0xffff_ffff | two_52_bits) - TWO_52;
        *d = v;
        high |= u >> 32;
        over |= v >= limit;
    }
    high != 0 || over
}

#[cfg(test)]
mod tests {
    use super::*;

    fn i64_col(xs: &[i64]) -> Column<'_> {
        Column {
            data: ColumnRef::I64(xs),
            width: 1,
        }
    }

    #[test]
    fn ids_are_checked_against_the_range_exactly() {
        let mut dst = [0.0; 4];
        let ok = [0, 1, 2, 2];
        assert!(!load_checked(&mut dst, i64_col(&ok), 0, 4, Check::Ids(3)));
        assert_eq!(dst, [0.0, 1.0, 2.0, 2.0]);
        // Ids whose low 32 bits are in range too: only the high bits tell.
        for bad in [
            3,
            -1,
            i64::MAX,
            i64::MIN,
            1 << 32,
            (1 << 32) + 2,
            -(1 << 32),
            1 << 53,
        ] {
            let xs = [0, 1, bad, 0];
            assert!(
                load_checked(&mut dst, i64_col(&xs), 0, 4, Check::Ids(3)),
                "{bad}"
            );
            // Rows outside the window are not read.
            assert!(
                !load_checked(&mut dst, i64_col(&xs), 3, 1, Check::Ids(3)),
                "{bad}"
            );
        }
    }

    #[test]
    fn bools_given_as_integers_must_be_0_or_1() {
        let mut dst = [0.0; 3];
        assert!(!load_checked(
            &mut dst,
            i64_col(&[0, 1, 1]),
            0,
            3,
            Check::ZeroOne
        ));
        for bad in [2, -1, i64::MAX, i64::MIN, (1 << 32) + 1] {
            assert!(load_checked(
                &mut dst,
                i64_col(&[0, bad, 1]),
                0,
                3,
                Check::ZeroOne
            ));
        }
    }

    #[test]
    fn numbers_must_be_finite_in_every_entry_of_a_row() {
        let xs = [0.0, 1.5, -2.0, 1e308, 3.0, 4.0];
        fn col(xs: &[f64]) -> Column<'_> {
            Column {
                data: ColumnRef::F64(xs),
                width: 2,
            }
        }
        let mut dst = [0.0; 6];
        assert!(!load_checked(&mut dst, col(&xs), 0, 3, Check::Finite));
        assert_eq!(dst, xs);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut ys = xs;
            ys[3] = bad;
            assert!(load_checked(&mut dst, col(&ys), 1, 1, Check::Finite));
            assert!(!load_checked(&mut dst, col(&ys), 2, 1, Check::Finite));
        }
    }

    #[test]
    fn the_check_follows_the_column_storage_and_stream_type() {
        use crate::schema::StreamType;
        let f = [0.0];
        let i = [0i64];
        let b = [true];
        let number = StreamType::Number(None);
        assert_eq!(Check::of(ColumnRef::F64(&f), &number), Check::Finite);
        assert_eq!(
            Check::of(ColumnRef::I64(&i), &StreamType::Bool),
            Check::ZeroOne
        );
        assert_eq!(
            Check::of(ColumnRef::Bool(&b), &StreamType::Bool),
            Check::None
        );
    }
}
