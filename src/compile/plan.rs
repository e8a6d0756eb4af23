//! Lowering a checked program to an execution plan: which nodes run per step
//! and which once per episode, how each reads its operands, and the state
//! each accumulator folds into.
//!
//! What streams is decided from per-node properties, not case by case:
//! step-level nodes (the IR's `Level::Step`) are evaluated over chunks of
//! steps, accumulators fold those chunks, and episode-level nodes are
//! evaluated once from the accumulators (`finalize`). One fusion, also
//! decided from node properties: a `count` whose argument is a discrete
//! membership test (`count(action has FIRE)`) reads the discrete stream
//! through a lookup table, so the membership column is never materialized
//! unless something else needs it.

use crate::ir::{AccKind, Id, Level, Program, Term};
use std::sync::Arc;

/// How a node's values are laid out in its buffer: entry k of step i is at
/// `i * step_stride + k * entry_stride`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shape {
    /// `width` for step-level nodes; 0 for constants and episode values (the same for every step).
    pub step_stride: usize,
    /// 1 for vectors; 0 for scalars, so scalars broadcast against vectors.
    pub entry_stride: usize,
    pub width: usize,
}

impl Shape {
    #[inline(always)]
    pub fn at(&self, i: usize, k: usize) -> usize {
        i * self.step_stride + k * self.entry_stride
    }
    /// A scalar read as one value per step (a column).
    pub fn is_scalar_column(&self) -> bool {
        self.width == 1 && self.step_stride == 1
    }
    /// A scalar with one value for every step.
    pub fn is_scalar_constant(&self) -> bool {
        self.width == 1 && self.step_stride == 0
    }
}

/// Membership of discrete ids in a set, by id.
pub type Table = Box<[bool]>;

/// Whether `x` (an id stored as f64) is in `table`.
#[inline(always)]
pub fn member(table: &[bool], x: f64) -> bool {
    x >= 0.0 && (x as usize) < table.len() && table[x as usize]
}

/// One accumulator: what it folds and where its state lives.
#[derive(Debug, Clone)]
pub struct AccPlan {
    pub id: Id,
    pub kind: AccKind,
    pub arg: Id,
    pub filter: Option<Id>,
    pub width: usize,
    /// Offset of this accumulator's state: `kind.words(width)` words, laid
    /// out as the kind's file in [`crate::ir::acc`] names them.
    pub state: usize,
    /// `count(s has X)` / `count(s in {..})`: read stream node `s` through the table.
    pub fused: Option<(Id, Table)>,
}

/// Fused counts over one discrete column and filter, computed together in
/// chunk mode from a histogram of the column's ids: one pass over the column
/// however many `count(action has X)` the spec takes.
#[derive(Debug, Clone)]
pub struct HistPlan {
    pub stream: Id,
    pub filter: Option<Id>,
    /// The number of ids (values outside `0..bins` fall in an overflow bin no set holds).
    pub bins: usize,
    /// Per fused count: its state offset and the ids it counts.
    pub members: Vec<(usize, Vec<usize>)>,
}

/// Steps per chunk in the evaluator: small enough for a chunk's columns to
/// stay in cache, large enough to amortize the per-node dispatch.
pub const CHUNK: usize = 1024;

/// Most values a chunk's step-level buffers hold per worker thread (32 MiB):
/// a spec at the front end's limit of 65,536 values per step
/// (`lang::limits::MAX_CELLS`) would hold 512 MiB in chunks of [`CHUNK`].
pub const CHUNK_VALUES: usize = 1 << 22;

/// The evaluator's steps per chunk for `program`: [`CHUNK`], or fewer when
/// its step-level values per step would pass [`CHUNK_VALUES`]. Results do
/// not depend on it: accumulators fold step by step in episode order.
pub fn chunk_for(program: &Program) -> usize {
    let per_step: usize = program
        .nodes
        .iter()
        .filter(|n| n.level == Level::Step)
        .map(|n| n.ty.width())
        .sum();
    (CHUNK_VALUES / per_step.max(1)).clamp(1, CHUNK)
}

/// A compiled spec, shared by the evaluator and the encoder.
#[derive(Debug)]
pub struct Plan {
    pub program: Program,
    /// Step-level nodes to evaluate per chunk, in topological (id) order.
    pub step_nodes: Vec<Id>,
    /// Episode-level nodes other than accumulators, in topological order.
    pub episode_nodes: Vec<Id>,
    pub accs: Vec<AccPlan>,
    /// Per node (by id): its layout, when the plan keeps it.
    pub shapes: Vec<Option<Shape>>,
    /// Per node (by id): the membership table of an `InSet` node.
    pub tables: Vec<Option<Table>>,
    /// `prev` nodes and the offset of their carried value in the state buffer.
    pub prevs: Vec<(Id, usize)>,
    /// Histogram groups of fused counts (used when a chunk has more than one step).
    pub hists: Vec<HistPlan>,
    pub chunk: usize,
    pub state_len: usize,
    /// Schema stream indices the BDs read, and their nodes.
    pub streams: Vec<usize>,
    pub stream_nodes: Vec<Id>,
}

impl Plan {
    /// Plans `program` for chunks of `chunk` steps (1 for the encoder).
    pub fn new(program: Program, chunk: usize) -> Arc<Plan> {
        let n = program.nodes.len();
        let needed = needed(&program);
        let mut plan = Plan {
            program: Program {
                schema: program.schema.clone(),
                nodes: vec![],
                bds: vec![],
            },
            step_nodes: vec![],
            episode_nodes: vec![],
            accs: vec![],
            shapes: vec![None; n],
            tables: vec![None; n],
            prevs: vec![],
            hists: vec![],
            chunk,
            state_len: 0,
            streams: vec![],
            stream_nodes: vec![],
        };
        for i in (0..n).filter(|&i| needed[i]) {
            plan.place(&program, Id(i as u32));
        }
        plan.hists = histograms(&program, &plan.accs);
        plan.program = program;
        Arc::new(plan)
    }

    /// Gives a needed node its layout, and its state or its place in the
    /// step or episode order.
    fn place(&mut self, program: &Program, id: Id) {
        let node = program.node(id);
        let width = node.ty.width();
        let step = node.level == Level::Step;
        self.shapes[id.index()] = Some(Shape {
            step_stride: if step { width } else { 0 },
            entry_stride: usize::from(node.ty.vector.is_some()),
            width,
        });
        self.tables[id.index()] = table(program, id);
        match &node.term {
            Term::Acc { kind, arg, filter } => {
                let w = program.node(*arg).ty.width();
                let state = self.state_len;
                self.state_len += kind.words(w);
                self.accs.push(AccPlan {
                    id,
                    kind: *kind,
                    arg: *arg,
                    filter: *filter,
                    width: w,
                    state,
                    fused: fused(program, id),
                });
            }
            Term::Prev(..) => {
                self.prevs.push((id, self.state_len));
                self.state_len += width;
                self.step_nodes.push(id);
            }
            Term::Stream(s) => {
                self.streams.push(*s);
                self.stream_nodes.push(id);
            }
            Term::Const(_) => {}
            _ if step => self.step_nodes.push(id),
            _ => self.episode_nodes.push(id),
        }
    }

    pub fn shape(&self, id: Id) -> Shape {
        self.shapes[id.index()].expect("the plan keeps every node it evaluates")
    }

    /// Rows a node's buffer holds: a chunk for step nodes, one otherwise.
    pub fn rows(&self, id: Id) -> usize {
        if self.shape(id).step_stride > 0 {
            self.chunk
        } else {
            1
        }
    }

    /// Number of BD entries (vector BDs expanded).
    pub fn bd_width(&self) -> usize {
        self.program
            .bds
            .iter()
            .map(|b| self.program.node(b.value).ty.width())
            .sum()
    }
}

/// The membership table of an `InSet` node.
fn table(program: &Program, id: Id) -> Option<Table> {
    let Term::InSet(_, ids, _) = &program.node(id).term else {
        return None;
    };
    let len = ids.iter().map(|&i| i as usize + 1).max().unwrap_or(0);
    let mut t = vec![false; len];
    for &i in ids {
        t[i as usize] = true;
    }
    Some(t.into_boxed_slice())
}

/// `count(s has X)` of a step-level `s`: the stream node and the table it
/// is read through.
fn fused(program: &Program, id: Id) -> Option<(Id, Table)> {
    let Term::Acc {
        kind: AccKind::Count(_),
        arg,
        ..
    } = &program.node(id).term
    else {
        return None;
    };
    let Term::InSet(s, ..) = &program.node(*arg).term else {
        return None;
    };
    let step = program.node(*s).level == Level::Step;
    step.then(|| (*s, table(program, *arg).expect("an InSet node")))
}

/// The nodes the BDs need, by id. A fused count needs its stream and filter,
/// not its membership test. Children have smaller ids, so one backward
/// sweep marks them all.
fn needed(program: &Program) -> Vec<bool> {
    let n = program.nodes.len();
    let mut needed = vec![false; n];
    for bd in &program.bds {
        needed[bd.value.index()] = true;
    }
    for i in (0..n).rev() {
        if !needed[i] {
            continue;
        }
        let id = Id(i as u32);
        match (fused(program, id), &program.nodes[i].term) {
            (Some((s, _)), Term::Acc { filter, .. }) => {
                needed[s.index()] = true;
                if let Some(f) = filter {
                    needed[f.index()] = true;
                }
            }
            (_, term) => {
                for c in children(term) {
                    needed[c.index()] = true;
                }
            }
        }
    }
    needed
}

/// The operands of a term (see [`Term::children`]).
pub fn children(term: &Term) -> Vec<Id> {
    term.children()
}

/// Groups the fused counts by (discrete column, filter).
fn histograms(program: &Program, accs: &[AccPlan]) -> Vec<HistPlan> {
    let mut out: Vec<HistPlan> = Vec::new();
    for a in accs {
        let Some((s, table)) = &a.fused else { continue };
        let bins = match program.node(*s).ty.elem {
            crate::ir::Elem::Discrete(stream) => match &program.schema.streams[stream].ty {
                crate::schema::StreamType::Discrete(d) => d.names.len(),
                _ => continue,
            },
            _ => continue,
        };
        let ids = (0..table.len()).filter(|&i| table[i]).collect();
        match out
            .iter_mut()
            .find(|h| h.stream == *s && h.filter == a.filter)
        {
            Some(h) => h.members.push((a.state, ids)),
            None => out.push(HistPlan {
                stream: *s,
                filter: a.filter,
                bins,
                members: vec![(a.state, ids)],
            }),
        }
    }
    out
}
