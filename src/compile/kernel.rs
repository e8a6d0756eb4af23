//! The chunked execution kernel: evaluate step-level nodes over a chunk of
//! `n` steps, fold the chunk into the accumulators, and finalize
//! episode-level nodes from the accumulators.
//!
//! The evaluator runs it with chunks of [`super::plan::CHUNK`] steps. The
//! encoder steps through its own single-step lowering ([`super::unit`]) but
//! folds with the same per-kind arithmetic ([`crate::ir::acc`]) and
//! finalizes here, with the same fold order (step by step, in episode
//! order), so the two agree bit for bit.
//!
//! Each node owns a buffer. Scalar nodes, the common case, run through
//! slice loops the compiler can vectorize; vectors take a strided path.

use super::plan::{member, AccPlan, Plan, Shape};
use crate::ir::acc::{Count, Rows, Selection};
use crate::ir::{Id, Op1, Op2, Term};

/// Why finalize could not produce a value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// An aggregate that needs a selected step (`mean`, `min`, `max`,
    /// `first`, `last`, `var`, `std`) selected none.
    NoSteps(Id),
}

/// Mutable evaluation state for one episode at a time.
#[derive(Debug, Clone)]
pub struct State {
    /// Per node (by id): its values, a chunk of rows for step nodes, one row otherwise.
    pub bufs: Vec<Vec<f64>>,
    /// Accumulator states and `prev` carries.
    pub acc: Vec<f64>,
    /// Steps folded since the episode began.
    pub t: usize,
    /// Scratch for the histogram counts.
    hist: Vec<u32>,
}

impl State {
    pub fn new(plan: &Plan) -> State {
        let mut bufs = vec![Vec::new(); plan.shapes.len()];
        for (i, shape) in plan.shapes.iter().enumerate() {
            let Some(shape) = shape else { continue };
            let id = Id(i as u32);
            bufs[i] = match &plan.program.node(id).term {
                Term::Const(v) => v.iter().map(|x| x.0).collect(),
                _ => vec![0.0; plan.rows(id) * shape.width],
            };
        }
        let bins = plan.hists.iter().map(|h| h.bins + 1).max().unwrap_or(0);
        let mut s = State {
            bufs,
            acc: vec![0.0; plan.state_len],
            t: 0,
            hist: vec![0; bins],
        };
        s.reset(plan);
        s
    }

    /// Starts a new episode.
    pub fn reset(&mut self, plan: &Plan) {
        self.t = 0;
        for a in &plan.accs {
            let st = &mut self.acc[a.state..a.state + a.kind.words(a.width)];
            a.kind.init(st, a.width);
        }
        for &(id, off) in &plan.prevs {
            let Term::Prev(_, d) = &plan.program.node(id).term else {
                unreachable!("prevs holds prev nodes")
            };
            for (k, x) in d.iter().enumerate() {
                self.acc[off + k] = x.0;
            }
        }
    }

    /// Evaluates the step nodes for the `n` steps whose streams the caller
    /// has loaded into the stream buffers, and folds them into the accumulators.
    ///
    /// `ids` holds the chunk of each integer-id stream as read (one column
    /// entry a step): a fused count bins those directly instead of their f64
    /// copies in the stream buffers, which is the same bin for every i64.
    pub fn run_chunk(&mut self, plan: &Plan, n: usize, ids: &[(Id, &[i64])]) {
        for &id in &plan.step_nodes {
            let mut out = std::mem::take(&mut self.bufs[id.index()]);
            self.step_node(plan, id, &mut out, n);
            self.bufs[id.index()] = out;
        }
        let batched = n > 1 && !plan.hists.is_empty();
        if batched {
            for h in &plan.hists {
                let raw = ids.iter().find(|(id, _)| *id == h.stream);
                self.histogram(plan, h, n, raw.map(|(_, xs)| &xs[..n]));
            }
        }
        for a in &plan.accs {
            if batched && a.fused.is_some() {
                continue;
            }
            fold(&self.bufs, &mut self.acc[a.state..], plan, a, n, self.t);
        }
        for &(id, off) in &plan.prevs {
            let Term::Prev(e, _) = &plan.program.node(id).term else {
                unreachable!()
            };
            let es = plan.shape(*e);
            for k in 0..es.width {
                self.acc[off + k] = self.bufs[e.index()][es.at(n - 1, k)];
            }
        }
        self.t += n;
    }

    /// Adds a chunk's fused counts of one column from a histogram of its ids,
    /// read from `raw` (the column's i64 ids) when given, else from the f64
    /// stream buffer. Both give id `x` its bin when `0 ≤ x < bins`, else the
    /// overflow bin: an i64 converts to an f64 of the same integer part.
    fn histogram(&mut self, plan: &Plan, h: &super::plan::HistPlan, n: usize, raw: Option<&[i64]>) {
        let hist = &mut self.hist[..h.bins + 1];
        hist.fill(0);
        let filter = h
            .filter
            .map(|f| (&self.bufs[f.index()], plan.shape(f).step_stride));
        match raw {
            Some(xs) => {
                let bins = h.bins as u64;
                let bin = |x: i64| {
                    if (x as u64) < bins {
                        x as usize
                    } else {
                        h.bins
                    }
                };
                count_into(hist, xs.iter().map(|&x| bin(x)), filter);
            }
            None => {
                let bin = |x: f64| {
                    if x >= 0.0 && (x as usize) < h.bins {
                        x as usize
                    } else {
                        h.bins
                    }
                };
                let xs = &self.bufs[h.stream.index()][..n];
                count_into(hist, xs.iter().map(|&x| bin(x)), filter);
            }
        }
        for (state, ids) in &h.members {
            self.acc[*state + Count::total(0)] +=
                ids.iter().map(|&i| hist[i] as u64).sum::<u64>() as f64;
        }
    }

    fn step_node(&self, plan: &Plan, id: Id, out: &mut [f64], n: usize) {
        match &plan.program.node(id).term {
            Term::StepIndex => {
                for (i, o) in out[..n].iter_mut().enumerate() {
                    *o = (self.t + i) as f64;
                }
            }
            Term::Prev(e, _) => {
                let (es, w) = (plan.shape(*e), plan.shape(id).width);
                let off = plan
                    .prevs
                    .iter()
                    .find(|p| p.0 == id)
                    .expect("planned prev")
                    .1;
                out[..w].copy_from_slice(&self.acc[off..off + w]);
                let src = &self.bufs[e.index()];
                for i in 1..n {
                    for k in 0..w {
                        out[i * w + k] = src[es.at(i - 1, k)];
                    }
                }
            }
            term => pointwise(plan, &self.bufs, id, term, out, n),
        }
    }

    /// Computes every episode-level node from the accumulators (the state is
    /// left as it is, so the episode can go on).
    pub fn finalize(&mut self, plan: &Plan) -> Result<(), Fault> {
        for a in &plan.accs {
            let st = &self.acc[a.state..];
            let w = a.width;
            if a.kind.selected_none(st, w) {
                return Err(Fault::NoSteps(a.id));
            }
            let out = &mut self.bufs[a.id.index()];
            for (k, o) in out.iter_mut().enumerate() {
                *o = a.kind.value(st, w, k);
            }
        }
        for &id in &plan.episode_nodes {
            let mut out = std::mem::take(&mut self.bufs[id.index()]);
            let r = match &plan.program.node(id).term {
                Term::Mean { sum, count } => {
                    let (s, c) = (&self.bufs[sum.index()], self.bufs[count.index()][0]);
                    for (o, x) in out.iter_mut().zip(s) {
                        *o = x / c;
                    }
                    if c == 0.0 {
                        Err(Fault::NoSteps(id))
                    } else {
                        Ok(())
                    }
                }
                term => {
                    pointwise(plan, &self.bufs, id, term, &mut out, 1);
                    Ok(())
                }
            };
            self.bufs[id.index()] = out;
            r?;
        }
        Ok(())
    }

    /// Copies the BD entries (vector BDs expanded) into `out`.
    pub fn read_bds(&self, plan: &Plan, out: &mut [f64]) {
        let mut j = 0;
        for bd in &plan.program.bds {
            let s = plan.shape(bd.value);
            for k in 0..s.width {
                out[j] = self.bufs[bd.value.index()][s.at(0, k)];
                j += 1;
            }
        }
    }

    /// A node's value at step `i` (0 for episode-level nodes), entry `k`.
    pub fn value(&self, plan: &Plan, id: Id, i: usize, k: usize) -> f64 {
        self.bufs[id.index()][plan.shape(id).at(i, k)]
    }
}

/// Adds one to each step's bin, or the step's filter value (0 or 1) when
/// there is a filter.
fn count_into(
    hist: &mut [u32],
    bins: impl Iterator<Item = usize>,
    filter: Option<(&Vec<f64>, usize)>,
) {
    match filter {
        None => bins.for_each(|b| hist[b] += 1),
        Some((fs, stride)) => {
            for (i, b) in bins.enumerate() {
                hist[b] += u32::from(fs[i * stride] != 0.0);
            }
        }
    }
}

/// Folds `n` steps into one accumulator's state: a fused count here (its
/// argument is read through the table), every other kind by its own
/// [`crate::ir::AccKind::fold_rows`].
fn fold(bufs: &[Vec<f64>], st: &mut [f64], plan: &Plan, a: &AccPlan, n: usize, t0: usize) {
    let sel = match a.filter {
        None => Selection::All,
        Some(f) if plan.shape(f).step_stride == 0 => {
            // A constant filter (`where true`): the same for every step.
            if bufs[f.index()][0] != 0.0 {
                Selection::All
            } else {
                Selection::Nothing
            }
        }
        Some(f) => Selection::Column(&bufs[f.index()][..n]),
    };
    if let Some((s, table)) = &a.fused {
        let xs = &bufs[s.index()][..n];
        let hits = match sel {
            Selection::All => xs.iter().filter(|&&x| member(table, x)).count(),
            Selection::Nothing => 0,
            Selection::Column(f) => xs
                .iter()
                .zip(f)
                .filter(|(&x, &p)| p != 0.0 && member(table, x))
                .count(),
        };
        st[Count::total(0)] += hits as f64;
        return;
    }
    let shape = plan.shape(a.arg);
    let rows = Rows {
        data: &bufs[a.arg.index()],
        step: shape.step_stride,
        entry: shape.entry_stride,
        n,
    };
    a.kind.fold_rows(st, a.width, sel, t0, rows);
}

/// A scalar operand over `n` steps: a column, or one value for every step.
#[derive(Clone, Copy)]
enum Operand<'a> {
    Column(&'a [f64]),
    Value(f64),
}

fn operand<'a>(plan: &Plan, bufs: &'a [Vec<f64>], id: Id, n: usize) -> Option<Operand<'a>> {
    let s = plan.shape(id);
    let b = &bufs[id.index()];
    if s.is_scalar_column() {
        Some(Operand::Column(&b[..n]))
    } else if s.is_scalar_constant() {
        Some(Operand::Value(b[0]))
    } else {
        None
    }
}

/// `out[i] = f(a[i], b[i])` for scalar operands, as tight slice loops.
#[inline(always)]
fn scalar_binary(out: &mut [f64], a: Operand, b: Operand, f: impl Fn(f64, f64) -> f64) {
    match (a, b) {
        (Operand::Column(a), Operand::Column(b)) => {
            for ((o, x), y) in out.iter_mut().zip(a).zip(b) {
                *o = f(*x, *y);
            }
        }
        (Operand::Column(a), Operand::Value(y)) => {
            out.iter_mut().zip(a).for_each(|(o, x)| *o = f(*x, y))
        }
        (Operand::Value(x), Operand::Column(b)) => {
            out.iter_mut().zip(b).for_each(|(o, y)| *o = f(x, *y))
        }
        (Operand::Value(x), Operand::Value(y)) => out.fill(f(x, y)),
    }
}

/// Calls `$f` with a closure for `$op` known at compile time, so the inner
/// loops are monomorphized per operator instead of matching per element.
macro_rules! with_op2 {
    ($op:expr, $f:ident($($arg:expr),*)) => {
        match $op {
            Op2::Add => $f($($arg,)* |x, y| Op2::Add.apply(x, y)),
            Op2::Sub => $f($($arg,)* |x, y| Op2::Sub.apply(x, y)),
            Op2::Mul => $f($($arg,)* |x, y| Op2::Mul.apply(x, y)),
            Op2::Div => $f($($arg,)* |x, y| Op2::Div.apply(x, y)),
            Op2::Pow => $f($($arg,)* |x, y| Op2::Pow.apply(x, y)),
            Op2::Min => $f($($arg,)* |x, y| Op2::Min.apply(x, y)),
            Op2::Max => $f($($arg,)* |x, y| Op2::Max.apply(x, y)),
            Op2::Eq => $f($($arg,)* |x, y| Op2::Eq.apply(x, y)),
            Op2::Ne => $f($($arg,)* |x, y| Op2::Ne.apply(x, y)),
            Op2::Lt => $f($($arg,)* |x, y| Op2::Lt.apply(x, y)),
            Op2::Le => $f($($arg,)* |x, y| Op2::Le.apply(x, y)),
            Op2::Gt => $f($($arg,)* |x, y| Op2::Gt.apply(x, y)),
            Op2::Ge => $f($($arg,)* |x, y| Op2::Ge.apply(x, y)),
            Op2::And => $f($($arg,)* |x, y| Op2::And.apply(x, y)),
            Op2::Or => $f($($arg,)* |x, y| Op2::Or.apply(x, y)),
            Op2::Dot => unreachable!("dot is not element-wise"),
        }
    };
}

#[inline(always)]
fn strided_binary(
    out: &mut [f64],
    os: Shape,
    (a, sa): (&[f64], Shape),
    (b, sb): (&[f64], Shape),
    n: usize,
    f: impl Fn(f64, f64) -> f64,
) {
    for i in 0..n {
        for k in 0..os.width {
            out[os.at(i, k)] = f(a[sa.at(i, k)], b[sb.at(i, k)]);
        }
    }
}

/// Element-wise and vector terms, the same for step rows and episode values.
fn pointwise(plan: &Plan, bufs: &[Vec<f64>], id: Id, term: &Term, out: &mut [f64], n: usize) {
    let os = plan.shape(id);
    let get = |x: &Id| (&bufs[x.index()][..], plan.shape(*x));
    match term {
        Term::Unary(op @ (Op1::Norm | Op1::Softmax), a) => {
            let (a, sa) = get(a);
            for i in 0..n {
                let xs = &a[sa.at(i, 0)..sa.at(i, 0) + sa.width];
                op.apply_vector(xs, &mut out[os.at(i, 0)..os.at(i, 0) + os.width]);
            }
        }
        Term::Unary(op, a) => match operand(plan, bufs, *a, n) {
            Some(Operand::Column(xs)) => out[..n]
                .iter_mut()
                .zip(xs)
                .for_each(|(o, x)| *o = op.apply(*x)),
            _ => {
                let (a, sa) = get(a);
                for i in 0..n {
                    for k in 0..os.width {
                        out[os.at(i, k)] = op.apply(a[sa.at(i, k)]);
                    }
                }
            }
        },
        Term::Binary(Op2::Dot, a, b) => {
            let ((a, sa), (b, sb)) = (get(a), get(b));
            let w = sa.width.max(sb.width);
            for i in 0..n {
                out[os.at(i, 0)] = (0..w).map(|k| a[sa.at(i, k)] * b[sb.at(i, k)]).sum();
            }
        }
        Term::Binary(op, x, y) => match (
            os.width,
            operand(plan, bufs, *x, n),
            operand(plan, bufs, *y, n),
        ) {
            (1, Some(a), Some(b)) => with_op2!(op, scalar_binary(&mut out[..n], a, b)),
            _ => with_op2!(op, strided_binary(out, os, get(x), get(y), n)),
        },
        Term::Select(c, a, b) => {
            let ((c, sc), (a, sa), (b, sb)) = (get(c), get(a), get(b));
            for i in 0..n {
                for k in 0..os.width {
                    out[os.at(i, k)] = if c[sc.at(i, k)] != 0.0 {
                        a[sa.at(i, k)]
                    } else {
                        b[sb.at(i, k)]
                    };
                }
            }
        }
        Term::InSet(a, ..) => {
            let table = plan.tables[id.index()]
                .as_ref()
                .expect("InSet nodes have a table");
            let (a, sa) = get(a);
            for i in 0..n {
                out[os.at(i, 0)] = f64::from(member(table, a[sa.at(i, 0)]));
            }
        }
        Term::Index(a, j) => {
            let (a, sa) = get(a);
            for i in 0..n {
                out[os.at(i, 0)] = a[sa.at(i, *j)];
            }
        }
        Term::Slice(a, lo, _) => {
            let (a, sa) = get(a);
            for i in 0..n {
                for k in 0..os.width {
                    out[os.at(i, k)] = a[sa.at(i, lo + k)];
                }
            }
        }
        Term::Pack(xs) => {
            for (k, x) in xs.iter().enumerate() {
                let (x, sx) = get(x);
                for i in 0..n {
                    out[os.at(i, k)] = x[sx.at(i, 0)];
                }
            }
        }
        t => unreachable!("not a pointwise term: {t:?}"),
    }
}
