//! The encoder's single-step program: the [`Plan`] lowered once more, for
//! chunks of exactly one step, to a flat list of instructions over one value
//! arena.
//!
//! The evaluator's kernel pays per node for chunk machinery (a buffer per
//! node, operand shapes, loops over rows); at one step per call that
//! overhead is the whole cost. Here every step-level and constant node owns
//! a fixed slot range of one `f64` arena, decided at compile time, and what
//! needs no work at run time gets none:
//!
//! | node | lowered to |
//! |---|---|
//! | `Stream` | a slot the step row is copied into (only streams the spec reads) |
//! | `Const` | a slot filled at reset |
//! | `e[i]`, `e[a..b]` | an alias into `e`'s slots — no instruction |
//! | `prev(e, d)` | a carry slot (reset to `d`, set from `e` after the step) — no instruction |
//! | other step terms | one `Instr` |
//! | accumulators | one fold; fused counts of one stream share a single id read |
//!
//! The arithmetic is the kernel's ([`crate::ir::Op1::apply`], [`crate::ir::Op2::apply`],
//! each kind's `fold` in [`crate::ir::acc`]) in the same order, so the
//! encoder still agrees with the evaluator bit for bit.

use super::plan::{member, Plan, Table};
use crate::ir::acc::{Changes, Count, Sum};
use crate::ir::{AccKind, Id, Level, Op1, Op2, Term};

/// One step-level term. Slots are arena offsets; a stride is 1 for a vector
/// operand and 0 for a scalar broadcast against a vector result.
#[derive(Debug, Clone)]
enum Instr {
    /// `t`
    StepIndex { o: usize },
    /// A scalar unary operator (`-x`, `not x`, `log(x)`, ...).
    Unary1 { op: Op1, a: usize, o: usize },
    /// An element-wise unary operator on a vector.
    Unary {
        op: Op1,
        a: usize,
        o: usize,
        w: usize,
    },
    /// `norm(v)`, `softmax(v)`: the whole vector at once.
    Vector {
        op: Op1,
        a: usize,
        wa: usize,
        o: usize,
        wo: usize,
    },
    /// A scalar binary operator.
    Binary1 {
        op: Op2,
        a: usize,
        b: usize,
        o: usize,
    },
    /// An element-wise binary operator with broadcasting.
    Binary {
        op: Op2,
        a: (usize, usize),
        b: (usize, usize),
        o: usize,
        w: usize,
    },
    /// `dot(u, v)`
    Dot {
        a: (usize, usize),
        b: (usize, usize),
        o: usize,
        w: usize,
    },
    /// `if c then a else b`, element-wise.
    Select {
        c: (usize, usize),
        a: (usize, usize),
        b: (usize, usize),
        o: usize,
        w: usize,
    },
    /// `e has X`, `e in {..}`
    InSet { a: usize, table: Table, o: usize },
    /// One entry of `[a, b, ...]`.
    Copy { a: usize, o: usize },
}

/// The unfiltered `count(s has X)`s over one stream: the id is read once
/// and picks a row of 0/1 increments, one per count (a table load, not a
/// test: a branch on the id would mispredict on varied actions).
#[derive(Debug, Clone)]
struct MemberCounts {
    x: usize,
    /// Ids `0..bins` have rows; any other value adds the zero row `bins`.
    bins: usize,
    states: Box<[usize]>,
    /// `(bins + 1) × states.len()` increments, row by id.
    inc: Box<[f64]>,
}

impl MemberCounts {
    /// The increment table of the counts `(state, table)` over slot `x`.
    fn new(x: usize, counts: &[(usize, &Table)]) -> MemberCounts {
        let bins = counts.iter().map(|(_, t)| t.len()).max().unwrap_or(0);
        let k = counts.len();
        let mut inc = vec![0.0; (bins + 1) * k];
        for (j, (_, table)) in counts.iter().enumerate() {
            for id in (0..table.len()).filter(|&id| table[id]) {
                inc[id * k + j] = 1.0;
            }
        }
        MemberCounts {
            x,
            bins,
            states: counts.iter().map(|c| c.0).collect(),
            inc: inc.into_boxed_slice(),
        }
    }
}

/// Whether `id` is a scalar constant true (`count(true)`, `len`, ticks).
fn is_true(plan: &Plan, id: Id) -> bool {
    matches!(&plan.program.node(id).term, Term::Const(v) if v.len() == 1 && v[0].0 != 0.0)
}

/// An accumulator's single-step fold that has no fast form.
#[derive(Debug, Clone)]
enum Fold {
    /// A fused `count(s has X where p)`, or one over a large id space.
    Member {
        x: usize,
        table: Table,
        filter: Option<usize>,
        st: usize,
    },
    /// Every other aggregate, through its kind's `fold`.
    General {
        kind: AccKind,
        x: (usize, usize),
        w: usize,
        filter: Option<usize>,
        st: usize,
    },
}

/// The folds of one step, grouped by form so the common ones run as tight
/// loops with no dispatch. Accumulators are independent of each other, so
/// their order does not matter.
#[derive(Debug, Clone, Default)]
struct Folds {
    /// `len`: unfiltered counts of a constant true (state offsets).
    ticks: Vec<usize>,
    members: Vec<MemberCounts>,
    /// Unfiltered `sum(x)` of a scalar: (slot, state).
    sums: Vec<(usize, usize)>,
    /// Unfiltered `changes(x)` of a scalar: (slot, state).
    changes: Vec<(usize, usize)>,
    rest: Vec<Fold>,
}

/// The compiled single-step program of a plan.
#[derive(Debug, Clone)]
pub struct UnitProgram {
    /// The arena at reset: constants and `prev` defaults; every other slot
    /// is written in a step before it is read.
    init: Vec<f64>,
    /// (row offset, slot, width) per stream the spec reads.
    loads: Vec<(usize, usize, usize)>,
    instrs: Vec<Instr>,
    folds: Folds,
    /// After the folds: (source slot, carry slot, width) per `prev`, in
    /// reverse id order so `prev(prev(x))` reads its operand before it moves.
    carries: Vec<(usize, usize, usize)>,
}

impl UnitProgram {
    /// Lowers `plan` (planned for any chunk size); `row_offsets[s]` is where
    /// schema stream `s` starts in the step row.
    pub fn new(plan: &Plan, row_offsets: &[usize]) -> UnitProgram {
        let prog = &plan.program;
        let mut slot: Vec<Option<usize>> = vec![None; prog.nodes.len()];
        let mut u = UnitProgram {
            init: vec![],
            loads: vec![],
            instrs: vec![],
            folds: Folds::default(),
            carries: vec![],
        };
        for (i, node) in prog.nodes.iter().enumerate() {
            let Some(shape) = plan.shapes[i] else {
                continue;
            };
            if node.level == Level::Episode {
                continue;
            }
            slot[i] = Some(u.lower_node(plan, &slot, Id(i as u32), shape.width, row_offsets));
        }
        u.carries.reverse();
        u.folds = Folds::new(plan, |id| {
            slot[id.index()].expect("accumulator operands have slots")
        });
        u
    }

    /// The slots of a step-level or constant node of width `w`: an alias, or
    /// new slots filled at reset, by a load, or by an instruction.
    fn lower_node(
        &mut self,
        plan: &Plan,
        slot: &[Option<usize>],
        id: Id,
        w: usize,
        row_offsets: &[usize],
    ) -> usize {
        let at = |id: &Id| slot[id.index()].expect("operands come first");
        match &plan.program.node(id).term {
            Term::Const(v) => {
                let o = alloc(&mut self.init, w);
                for (k, x) in v.iter().enumerate() {
                    self.init[o + k] = x.0;
                }
                o
            }
            Term::Stream(s) => {
                let o = alloc(&mut self.init, w);
                self.loads.push((row_offsets[*s], o, w));
                o
            }
            Term::Index(a, j) => at(a) + j * plan.shape(*a).entry_stride,
            Term::Slice(a, lo, _) => at(a) + lo * plan.shape(*a).entry_stride,
            Term::Prev(e, d) => {
                let o = alloc(&mut self.init, w);
                for (k, x) in d.iter().enumerate() {
                    self.init[o + k] = x.0;
                }
                self.carries.push((at(e), o, w));
                o
            }
            term => {
                let o = alloc(&mut self.init, w);
                let instr = self.instr(plan, &at, id, term, o, w);
                self.instrs.push(instr);
                o
            }
        }
    }

    /// The instruction computing `term` into slots `o..o + w`. (One arm per
    /// term, as the [`Instr`] variants; a pack's leading entries are pushed
    /// here as extra copies.)
    fn instr(
        &mut self,
        plan: &Plan,
        at: &dyn Fn(&Id) -> usize,
        id: Id,
        term: &Term,
        o: usize,
        w: usize,
    ) -> Instr {
        let with_stride = |id: &Id| (at(id), plan.shape(*id).entry_stride);
        match term {
            Term::StepIndex => Instr::StepIndex { o },
            Term::Unary(op @ (Op1::Norm | Op1::Softmax), a) => Instr::Vector {
                op: *op,
                a: at(a),
                wa: plan.shape(*a).width,
                o,
                wo: w,
            },
            Term::Unary(op, a) if w == 1 => Instr::Unary1 {
                op: *op,
                a: at(a),
                o,
            },
            Term::Unary(op, a) => Instr::Unary {
                op: *op,
                a: at(a),
                o,
                w,
            },
            Term::Binary(Op2::Dot, a, b) => Instr::Dot {
                a: with_stride(a),
                b: with_stride(b),
                o,
                w: plan.shape(*a).width.max(plan.shape(*b).width),
            },
            Term::Binary(op, a, b) if w == 1 => Instr::Binary1 {
                op: *op,
                a: at(a),
                b: at(b),
                o,
            },
            Term::Binary(op, a, b) => Instr::Binary {
                op: *op,
                a: with_stride(a),
                b: with_stride(b),
                o,
                w,
            },
            Term::Select(c, a, b) => Instr::Select {
                c: with_stride(c),
                a: with_stride(a),
                b: with_stride(b),
                o,
                w,
            },
            Term::InSet(a, ..) => Instr::InSet {
                a: at(a),
                table: plan.tables[id.index()]
                    .clone()
                    .expect("InSet nodes have a table"),
                o,
            },
            Term::Pack(xs) => {
                // All but the last entry as extra copies; the last is the returned one.
                let (last, rest) = xs.split_last().expect("a pack has entries");
                for (k, x) in rest.iter().enumerate() {
                    self.instrs.push(Instr::Copy { a: at(x), o: o + k });
                }
                Instr::Copy {
                    a: at(last),
                    o: o + rest.len(),
                }
            }
            t => unreachable!("not a step-level term: {t:?}"),
        }
    }

    /// A fresh arena, as at reset.
    pub fn arena(&self) -> Vec<f64> {
        self.init.clone()
    }

    /// Starts an episode: constants and `prev` defaults back in place.
    pub fn reset(&self, arena: &mut [f64]) {
        arena.copy_from_slice(&self.init);
    }

    /// Runs step `t` of an episode: loads the streams from `row`, evaluates
    /// the step terms, folds them into `acc` and moves the `prev` carries.
    #[inline]
    pub fn step(&self, arena: &mut [f64], acc: &mut [f64], t: usize, row: &[f64]) {
        for &(r, o, w) in &self.loads {
            if w == 1 {
                arena[o] = row[r];
            } else {
                arena[o..o + w].copy_from_slice(&row[r..r + w]);
            }
        }
        for i in &self.instrs {
            self.exec(i, arena, t);
        }
        self.folds.run(arena, acc, t);
        for &(src, o, w) in &self.carries {
            arena.copy_within(src..src + w, o);
        }
    }

    #[inline(always)]
    fn exec(&self, i: &Instr, v: &mut [f64], t: usize) {
        match *i {
            Instr::StepIndex { o } => v[o] = t as f64,
            Instr::Unary1 { op, a, o } => v[o] = op.apply(v[a]),
            Instr::Unary { op, a, o, w } => {
                for k in 0..w {
                    v[o + k] = op.apply(v[a + k]);
                }
            }
            Instr::Vector { op, a, wa, o, wo } => {
                // Results are allocated after their operands, so the split is clean.
                let (lo, hi) = v.split_at_mut(o);
                op.apply_vector(&lo[a..a + wa], &mut hi[..wo]);
            }
            Instr::Binary1 { op, a, b, o } => v[o] = op.apply(v[a], v[b]),
            Instr::Binary { op, a, b, o, w } => {
                for k in 0..w {
                    v[o + k] = op.apply(v[a.0 + k * a.1], v[b.0 + k * b.1]);
                }
            }
            Instr::Dot { a, b, o, w } => {
                v[o] = (0..w).map(|k| v[a.0 + k * a.1] * v[b.0 + k * b.1]).sum();
            }
            Instr::Select { c, a, b, o, w } => {
                for k in 0..w {
                    v[o + k] = if v[c.0 + k * c.1] != 0.0 {
                        v[a.0 + k * a.1]
                    } else {
                        v[b.0 + k * b.1]
                    };
                }
            }
            Instr::InSet { a, ref table, o } => v[o] = f64::from(member(table, v[a])),
            Instr::Copy { a, o } => v[o] = v[a],
        }
    }
}

/// Fused counts over ids up to this many share one increment table; sets
/// of larger id spaces are tested one by one.
const MAX_MEMBER_IDS: usize = 1024;

/// Reserves `w` zeroed slots at the end of the arena.
fn alloc(init: &mut Vec<f64>, w: usize) -> usize {
    init.resize(init.len() + w, 0.0);
    init.len() - w
}

impl Folds {
    /// Groups the plan's folds by form; `at(id)` is a node's first slot.
    fn new(plan: &Plan, at: impl Fn(Id) -> usize) -> Folds {
        let mut f = Folds::default();
        // Fused counts per stream slot: (slot, [(state, table)]).
        let mut members: Vec<(usize, Vec<(usize, &Table)>)> = Vec::new();
        for a in &plan.accs {
            // A fused count's argument is not planned: read it only when unfused.
            let scalar_step = a.fused.is_none() && plan.shape(a.arg).is_scalar_column();
            let filter = a.filter.map(&at);
            let fold = match (&a.fused, a.kind, filter) {
                (Some((s, table)), _, None) if table.len() <= MAX_MEMBER_IDS => {
                    let x = at(*s);
                    match members.iter_mut().find(|(y, _)| *y == x) {
                        Some((_, counts)) => counts.push((a.state, table)),
                        None => members.push((x, vec![(a.state, table)])),
                    }
                    continue;
                }
                (Some((s, table)), _, filter) => Fold::Member {
                    x: at(*s),
                    table: table.clone(),
                    filter,
                    st: a.state,
                },
                (None, AccKind::Count(_), None) if is_true(plan, a.arg) => {
                    f.ticks.push(a.state);
                    continue;
                }
                (None, AccKind::Sum(_), None) if scalar_step => {
                    f.sums.push((at(a.arg), a.state));
                    continue;
                }
                (None, AccKind::Changes(_), None) if scalar_step => {
                    f.changes.push((at(a.arg), a.state));
                    continue;
                }
                (None, kind, filter) => Fold::General {
                    kind,
                    x: (at(a.arg), plan.shape(a.arg).entry_stride),
                    w: a.width,
                    filter,
                    st: a.state,
                },
            };
            f.rest.push(fold);
        }
        f.members = members
            .into_iter()
            .map(|(x, counts)| MemberCounts::new(x, &counts))
            .collect();
        f
    }

    #[inline(always)]
    fn run(&self, v: &[f64], acc: &mut [f64], t: usize) {
        for &st in &self.ticks {
            acc[st + Count::total(0)] += 1.0;
        }
        for m in &self.members {
            let x = v[m.x];
            // Out-of-range ids match no set, as `member` has it.
            let id = if x >= 0.0 && x < m.bins as f64 {
                x as usize
            } else {
                m.bins
            };
            let k = m.states.len();
            for (&st, &d) in m.states.iter().zip(&m.inc[id * k..(id + 1) * k]) {
                acc[st + Count::total(0)] += d;
            }
        }
        for &(x, st) in &self.sums {
            Sum::fold_scalar_at(acc, st, v[x]);
        }
        for &(x, st) in &self.changes {
            Changes::fold_scalar_at(acc, st, v[x], t);
        }
        for f in &self.rest {
            match *f {
                Fold::Member {
                    x,
                    ref table,
                    filter,
                    st,
                } => {
                    let selected = filter.is_none_or(|p| v[p] != 0.0);
                    acc[st] += f64::from(selected && member(table, v[x]));
                }
                Fold::General {
                    kind,
                    x,
                    w,
                    filter,
                    st,
                } => {
                    let selected = filter.is_none_or(|p| v[p] != 0.0);
                    kind.fold(&mut acc[st..], w, selected, t, |k| v[x.0 + k * x.1]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lower(path: &str) -> UnitProgram {
        let src = std::fs::read_to_string(path).expect("a bd_specs file");
        let program = crate::lang::check_source(&src)
            .program
            .expect("a valid spec");
        let mut offsets = vec![];
        let mut row = 0;
        for s in &program.schema.streams {
            offsets.push(row);
            row += s.ty.width();
        }
        UnitProgram::new(&super::super::plan::Plan::new(program, 1), &offsets)
    }

    /// The paper's C.4 encoding: one id read for the five action counts, a
    /// tick for `len`, one `changes`; nothing to evaluate per step.
    #[test]
    fn atari_lowers_to_its_seven_accumulators_and_no_instructions() {
        let u = lower("bd_specs/atari.bd");
        assert_eq!(u.loads.len(), 1, "only `action` is read");
        assert!(u.instrs.is_empty() && u.carries.is_empty());
        assert_eq!(u.folds.ticks.len(), 1);
        assert_eq!(u.folds.members.len(), 1);
        assert_eq!(u.folds.members[0].states.len(), 5);
        assert_eq!(u.folds.changes.len(), 1);
        assert!(u.folds.sums.is_empty() && u.folds.rest.is_empty());
    }

    /// `action[j]` is an alias into the loaded vector, so `mean(action[j])`
    /// is a plain scalar sum: no index instruction, no general fold.
    #[test]
    fn hopper_indexes_are_aliases() {
        let u = lower("bd_specs/hopper.bd");
        assert_eq!(u.loads.len(), 2, "action and reward");
        assert!(u.instrs.is_empty());
        assert_eq!(
            u.folds.sums.len(),
            4,
            "sum(reward) and three sum(action[j])"
        );
        assert_eq!(u.folds.ticks.len(), 1);
        assert!(u.folds.rest.is_empty());
    }
}
