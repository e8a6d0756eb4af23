//! The exact evaluator: whole trajectories in (columnar), BD vectors out,
//! episodes in parallel.

use super::kernel::{Fault, State};
use super::load::{load, load_checked, Check};
use super::plan::{chunk_for, Plan};
use super::EvalError;
use crate::diag::codes::Code;
use crate::ir::{Id, Level, Program, Term};
use rayon::prelude::*;
use std::sync::Arc;

/// One stream's values over all steps, row-major (`steps × width`).
#[derive(Debug, Clone, Copy)]
pub enum ColumnRef<'a> {
    F64(&'a [f64]),
    I64(&'a [i64]),
    Bool(&'a [bool]),
}

#[derive(Debug, Clone, Copy)]
pub struct Column<'a> {
    pub data: ColumnRef<'a>,
    pub width: usize,
}

/// Episodes laid end to end: `columns[s]` is schema stream `s` (only the
/// streams the spec reads need be present).
#[derive(Debug, Clone)]
pub struct Batch<'a> {
    pub episode_lengths: &'a [usize],
    pub columns: Vec<Option<Column<'a>>>,
}

/// A compiled spec's exact evaluator.
#[derive(Debug, Clone)]
pub struct Evaluator {
    plan: Arc<Plan>,
}

impl Evaluator {
    pub fn new(program: Program) -> Evaluator {
        let chunk = chunk_for(&program);
        Evaluator {
            plan: Plan::new(program, chunk),
        }
    }

    pub fn program(&self) -> &Program {
        &self.plan.program
    }

    /// Schema stream indices the spec reads.
    pub fn streams(&self) -> &[usize] {
        &self.plan.streams
    }

    /// Number of BD entries per episode (vector BDs expanded).
    pub fn width(&self) -> usize {
        self.plan.bd_width()
    }

    /// Evaluates every episode; row `e` of the result is episode `e`'s BD
    /// vector. On failure, the error is the lowest-index failing episode's.
    /// The values are trusted: see [`Evaluator::evaluate_checked`].
    pub fn evaluate(&self, batch: &Batch) -> Result<Vec<Vec<f64>>, EvalError> {
        let starts = self.starts(batch)?;
        let results: Vec<Result<Vec<f64>, EvalError>> = (0..starts.len())
            .into_par_iter()
            .map_init(
                || State::new(&self.plan),
                |state, e| self.episode(state, batch, e, starts[e], batch.episode_lengths[e]),
            )
            .collect();
        results.into_iter().collect()
    }

    /// [`Evaluator::evaluate`] on untrusted values: every value of the
    /// streams the plan reads is checked as `traj::validate_stream` checks a
    /// file's (finite numbers, ids in range, integer bools 0/1) while it is
    /// loaded, in the same pass. A failed check wins over any BD error, and
    /// names the first failing stream in the order of [`Evaluator::streams`]
    /// (where `validate_stream` locates the value).
    pub fn evaluate_checked(&self, batch: &Batch) -> Result<Vec<Vec<f64>>, CheckedError> {
        let starts = self.starts(batch).map_err(CheckedError::Eval)?;
        let checks = self.checks(batch);
        let results: Vec<Result<Vec<f64>, Stop>> = (0..starts.len())
            .into_par_iter()
            .map_init(
                || State::new(&self.plan),
                |state, e| {
                    let (start, len) = (starts[e], batch.episode_lengths[e]);
                    self.episode_checked(state, batch, e, start, len, &checks)
                },
            )
            .collect();
        let invalid = results.iter().filter_map(|r| match r {
            Err(Stop::Invalid(at)) => Some(*at),
            _ => None,
        });
        if let Some(at) = invalid.min() {
            return Err(CheckedError::Invalid {
                stream: self.plan.streams[at],
            });
        }
        let rows = results.into_iter().map(|r| {
            r.map_err(|stop| match stop {
                Stop::Eval(e) => CheckedError::Eval(e),
                Stop::Invalid(at) => CheckedError::Invalid {
                    stream: self.plan.streams[at],
                },
            })
        });
        rows.collect()
    }

    /// Checks the batch's shape against the plan; the first row of every episode.
    fn starts(&self, batch: &Batch) -> Result<Vec<usize>, EvalError> {
        if batch.episode_lengths.is_empty() {
            // No BD values, and no mean of them (it would print as -0).
            return Err(EvalError {
                code: Code::NoEpisodes,
                message: "the trajectory holds no episode: there is no BD value to report".into(),
                label: String::new(),
                span: None,
                episode: None,
                bd: None,
            });
        }
        let total: usize = batch.episode_lengths.iter().sum();
        for &s in &self.plan.streams {
            let stream = &self.plan.program.schema.streams[s];
            let Some(col) = batch.columns.get(s).and_then(|c| c.as_ref()) else {
                return Err(EvalError::input(format!(
                    "the trajectory has no stream `{}`",
                    stream.name
                )));
            };
            let len = match col.data {
                ColumnRef::F64(v) => v.len(),
                ColumnRef::I64(v) => v.len(),
                ColumnRef::Bool(v) => v.len(),
            };
            if col.width != stream.ty.width() || len != total * col.width {
                return Err(EvalError::input(format!(
                    "stream `{}` has {len} values of width {}, expected {total} steps of width {}",
                    stream.name,
                    col.width,
                    stream.ty.width()
                )));
            }
        }
        let mut starts = Vec::with_capacity(batch.episode_lengths.len());
        let mut at = 0;
        for &len in batch.episode_lengths {
            starts.push(at);
            at += len;
        }
        Ok(starts)
    }

    /// The check of each plan stream's column (present: see `starts`).
    fn checks(&self, batch: &Batch) -> Vec<Check> {
        let schema = &self.plan.program.schema;
        self.plan
            .streams
            .iter()
            .map(|&s| match &batch.columns[s] {
                Some(col) => Check::of(col.data, &schema.streams[s].ty),
                None => Check::None,
            })
            .collect()
    }

    /// Evaluates one episode: rows `start .. start + len` of the batch.
    pub fn episode(
        &self,
        state: &mut State,
        batch: &Batch,
        e: usize,
        start: usize,
        len: usize,
    ) -> Result<Vec<f64>, EvalError> {
        if len == 0 {
            return Err(empty(e));
        }
        run::<false>(&self.plan, state, batch, start, len, &[]);
        self.finish(state, batch, e, start, len)
    }

    /// [`Evaluator::episode`] checking the values as they load.
    fn episode_checked(
        &self,
        state: &mut State,
        batch: &Batch,
        e: usize,
        start: usize,
        len: usize,
        checks: &[Check],
    ) -> Result<Vec<f64>, Stop> {
        if len == 0 {
            return Err(Stop::Eval(empty(e)));
        }
        if let Some(at) = run::<true>(&self.plan, state, batch, start, len, checks) {
            return Err(Stop::Invalid(at));
        }
        self.finish(state, batch, e, start, len).map_err(Stop::Eval)
    }

    /// The BD vector of an episode whose steps have all been run.
    fn finish(
        &self,
        state: &mut State,
        batch: &Batch,
        e: usize,
        start: usize,
        len: usize,
    ) -> Result<Vec<f64>, EvalError> {
        if let Err(Fault::NoSteps(id)) = state.finalize(&self.plan) {
            return Err(no_steps(&self.plan.program, id, e));
        }
        let mut out = vec![0.0; self.plan.bd_width()];
        state.read_bds(&self.plan, &mut out);
        if out.iter().all(|x| x.is_finite()) {
            return Ok(out);
        }
        Err(self.locate_non_finite(batch, e, start, len))
    }

    /// The error path only: re-runs the episode as one chunk, keeping every
    /// step's values, and walks down from the failing BD to the
    /// sub-expression where the non-finite value first appears.
    fn locate_non_finite(&self, batch: &Batch, e: usize, start: usize, len: usize) -> EvalError {
        let program = &self.plan.program;
        let plan = Plan::new(program.clone(), len);
        let mut state = State::new(&plan);
        run::<false>(&plan, &mut state, batch, start, len, &[]);
        // Any fault was already reported by the chunked run.
        let _ = state.finalize(&plan);
        let bad_at = |id: Id, step: Option<usize>| -> Option<usize> {
            let width = plan.shape(id).width;
            let steps: Vec<usize> = match (program.node(id).level, step) {
                (Level::Step, Some(i)) => vec![i],
                (Level::Step, None) => (0..len).collect(),
                _ => vec![0],
            };
            steps
                .into_iter()
                .find(|&i| (0..width).any(|k| !state.value(&plan, id, i, k).is_finite()))
        };
        let bd = program
            .bds
            .iter()
            .find(|b| bad_at(b.value, None).is_some())
            .expect("some BD is non-finite");
        let (mut id, mut step) = (bd.value, None);
        'descend: loop {
            for c in super::plan::children(&program.node(id).term) {
                if let Some(i) = bad_at(c, step) {
                    if program.node(c).level == Level::Step {
                        step = Some(i);
                    }
                    id = c;
                    continue 'descend;
                }
            }
            break;
        }
        let node = program.node(id);
        let at_step = step.map(|i| format!(" at step {i}")).unwrap_or_default();
        let what = if matches!(node.term, Term::Acc { .. }) {
            "this aggregate overflowed"
        } else {
            "went non-finite here"
        };
        EvalError {
            code: Code::NonFinite,
            message: format!("BD `{}` is NaN or infinite on episode {e}", bd.name),
            label: format!("{what}{at_step}"),
            span: Some(node.span),
            episode: Some(e),
            bd: Some(bd.name.clone()),
        }
    }
}

/// Why [`Evaluator::evaluate_checked`] failed.
#[derive(Debug, Clone, PartialEq)]
pub enum CheckedError {
    /// Schema stream `stream` holds a value the trajectory readers refuse;
    /// `traj::validate_stream` on that stream says which and where.
    Invalid { stream: usize },
    /// The batch's shape, or a BD on an episode (as [`Evaluator::evaluate`]).
    Eval(EvalError),
}

/// Why one episode of a checked evaluation stopped.
enum Stop {
    /// The plan stream at this position failed its check.
    Invalid(usize),
    Eval(EvalError),
}

fn empty(e: usize) -> EvalError {
    EvalError::input(format!("episode {e} is empty (length 0)")).episode(e)
}

fn no_steps(program: &Program, id: Id, e: usize) -> EvalError {
    let node = program.node(id);
    let bd = program
        .bds
        .iter()
        .find(|b| depends_on(program, b.value, id))
        .map(|b| b.name.clone());
    EvalError {
        code: Code::NoSteps,
        message: format!(
            "{}on episode {e}, `{}` selected no step",
            bd.as_ref()
                .map(|b| format!("BD `{b}`: "))
                .unwrap_or_default(),
            program.display(id)
        ),
        label: "no step selected".into(),
        span: Some(node.span),
        episode: Some(e),
        bd,
    }
}

fn depends_on(program: &Program, root: Id, target: Id) -> bool {
    root == target
        || super::plan::children(&program.node(root).term)
            .into_iter()
            .any(|c| c >= target && depends_on(program, c, target))
}

/// Runs the kernel over rows `start .. start + len`, chunk by chunk. With
/// `CHECK`, also checks every value loaded (`checks`: one per plan stream)
/// and returns the lowest plan-stream position that failed, if one did;
/// a const parameter, so the trusted path compiles to the plain load alone.
fn run<const CHECK: bool>(
    plan: &Plan,
    state: &mut State,
    batch: &Batch,
    start: usize,
    len: usize,
    checks: &[Check],
) -> Option<usize> {
    state.reset(plan);
    let mut done = 0;
    let mut failed: Option<usize> = None;
    let mut ids: Vec<(Id, &[i64])> = Vec::with_capacity(plan.streams.len());
    while done < len {
        let n = plan.chunk.min(len - done);
        ids.clear();
        for (at, (&s, &id)) in plan.streams.iter().zip(&plan.stream_nodes).enumerate() {
            let col = batch.columns[s].expect("checked before evaluation");
            let dst = &mut state.bufs[id.index()];
            if !CHECK {
                load(dst, col, start + done, n);
            } else if load_checked(dst, col, start + done, n, checks[at]) {
                failed = Some(failed.map_or(at, |f| f.min(at)));
            }
            if let (ColumnRef::I64(xs), 1) = (col.data, col.width) {
                ids.push((id, &xs[start + done..start + done + n]));
            }
        }
        state.run_chunk(plan, n, &ids);
        done += n;
    }
    failed
}

impl<'a> Batch<'a> {
    /// Borrows the columns of a trajectory file, placed by schema stream index.
    pub fn from_traj(set: &'a crate::traj::TrajSet, schema: &crate::schema::Schema) -> Batch<'a> {
        let columns = schema
            .streams
            .iter()
            .map(|s| {
                set.columns.get(&s.name).map(|c| Column {
                    width: c.width,
                    data: match &c.data {
                        crate::traj::ColumnData::F64(v) => ColumnRef::F64(v),
                        crate::traj::ColumnData::I64(v) => ColumnRef::I64(v),
                        crate::traj::ColumnData::Bool(v) => ColumnRef::Bool(v),
                    },
                })
            })
            .collect();
        Batch {
            episode_lengths: &set.episode_lengths,
            columns,
        }
    }
}
