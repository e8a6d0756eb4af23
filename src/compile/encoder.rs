//! The streaming sufficient-statistics encoder.
//!
//! Fed one step at a time from episode start, it keeps exactly the spec's
//! accumulators (the encoding of τ_{0:t-1} that the BD estimators read, paper
//! C.4) and can finalize them into the BD vector at any step.
//!
//! **Features.** [`Encoder::features`] maps the accumulator state to `f32`s
//! whose scale does not grow with the episode (each kind's
//! `Accumulator::feature`, in its file of [`crate::ir::acc`]):
//!
//! | feature | value |
//! |---|---|
//! | progress | `ln(1 + t) / ln(1 + horizon)` |
//! | `count`, `changes` | count / max(t, 1) — a rate in [0, 1] |
//! | `sum` | slog(sum / max(t, 1)) — the running mean |
//! | `discounted`, `min`, `max`, `first`, `last`, `var` | slog(value), 0 before the first selected step |
//!
//! where `slog(x) = sign(x) · ln(1 + |x|)` and t is the number of steps seen.

use super::kernel::{Fault, State};
use super::plan::Plan;
use super::unit::UnitProgram;
use super::EvalError;
use crate::diag::codes::Code;
use crate::ir::Program;
use std::sync::Arc;

/// An encoder's episode so far ([`Encoder::save_state`]).
#[derive(Debug, Clone, PartialEq)]
pub struct EncoderState {
    pub steps: usize,
    pub acc: Vec<f64>,
    pub arena: Vec<f64>,
}

#[derive(Debug, Clone)]
pub struct Encoder {
    plan: Arc<Plan>,
    /// The accumulators, the step count and the episode-level values (finalize).
    state: State,
    /// The per-step program and its value arena.
    unit: Arc<UnitProgram>,
    arena: Vec<f64>,
    row_width: usize,
    log_horizon: f64,
    bds: Vec<f64>,
}

impl Encoder {
    /// `horizon` is the typical episode length (it only scales the progress feature).
    pub fn new(program: Program, horizon: usize) -> Encoder {
        let mut offsets = Vec::new();
        let mut row = 0;
        for s in &program.schema.streams {
            offsets.push(row);
            row += s.ty.width();
        }
        let plan = Plan::new(program, 1);
        let unit = UnitProgram::new(&plan, &offsets);
        let state = State::new(&plan);
        let bds = vec![0.0; plan.bd_width()];
        Encoder {
            plan,
            state,
            arena: unit.arena(),
            unit: Arc::new(unit),
            row_width: row,
            log_horizon: (horizon.max(1) as f64).ln_1p(),
            bds,
        }
    }

    pub fn program(&self) -> &Program {
        &self.plan.program
    }

    /// Width of the step row [`Encoder::update`] takes: every schema stream in
    /// schema order, each its width (discrete values as ids, booleans 0/1).
    pub fn row_width(&self) -> usize {
        self.row_width
    }

    /// Steps seen since the last reset.
    pub fn steps(&self) -> usize {
        self.state.t
    }

    pub fn reset(&mut self) {
        self.state.reset(&self.plan);
        self.unit.reset(&mut self.arena);
    }

    /// Folds one step. Allocates nothing.
    pub fn update(&mut self, row: &[f64]) {
        assert_eq!(
            row.len(),
            self.row_width,
            "the step row must hold every schema stream"
        );
        self.unit
            .step(&mut self.arena, &mut self.state.acc, self.state.t, row);
        self.state.t += 1;
    }

    /// The episode so far: the step count, the accumulator states and the
    /// step program's arena (its `prev` carries), for an exact resume.
    pub fn save_state(&self) -> EncoderState {
        EncoderState {
            steps: self.state.t,
            acc: self.state.acc.clone(),
            arena: self.arena.clone(),
        }
    }

    /// Puts back [`Encoder::save_state`] of an encoder of the same spec;
    /// a state of another layout is an error and changes nothing.
    pub fn load_state(&mut self, s: &EncoderState) -> Result<(), String> {
        if s.acc.len() != self.state.acc.len() || s.arena.len() != self.arena.len() {
            return Err(format!(
                "an encoder state of {} accumulator words and {} step values, this spec's has {} and {}",
                s.acc.len(),
                s.arena.len(),
                self.state.acc.len(),
                self.arena.len()
            ));
        }
        self.state.t = s.steps;
        self.state.acc.clone_from(&s.acc);
        self.arena.clone_from(&s.arena);
        Ok(())
    }

    /// Takes `other`'s episode so far (an encoder of the same spec), in
    /// place: what [`Encoder::load_state`] of its [`Encoder::save_state`]
    /// does, without allocating, for measuring a step's alternatives
    /// (`train::sensitivity::step`).
    pub fn copy_episode_from(&mut self, other: &Encoder) {
        debug_assert!(Arc::ptr_eq(&self.plan, &other.plan), "encoders of one spec");
        self.state.t = other.state.t;
        self.state.acc.copy_from_slice(&other.state.acc);
        self.arena.copy_from_slice(&other.arena);
    }

    /// Number of features [`Encoder::features`] writes.
    pub fn num_features(&self) -> usize {
        1 + self.plan.accs.iter().map(|a| a.width).sum::<usize>()
    }

    /// The normalized accumulator features (see the module docs).
    pub fn features(&self, out: &mut [f32]) {
        let t = self.state.t as f64;
        out[0] = ((t.ln_1p()) / self.log_horizon) as f32;
        let mut j = 1;
        for a in &self.plan.accs {
            let st = &self.state.acc[a.state..];
            for k in 0..a.width {
                out[j] = a.kind.feature(st, a.width, k, t) as f32;
                j += 1;
            }
        }
    }

    /// The BD vector if the episode ended now.
    pub fn bd_so_far(&mut self) -> Result<&[f64], EvalError> {
        if self.state.t == 0 {
            return Err(EvalError::input(
                "no step has been folded since the reset".into(),
            ));
        }
        if let Err(Fault::NoSteps(id)) = self.state.finalize(&self.plan) {
            let node = self.plan.program.node(id);
            return Err(EvalError {
                code: Code::NoSteps,
                message: format!("`{}` selected no step", self.plan.program.display(id)),
                label: "no step selected".into(),
                span: Some(node.span),
                episode: None,
                bd: None,
            });
        }
        self.state.read_bds(&self.plan, &mut self.bds);
        if let Some(i) = self.bds.iter().position(|x| !x.is_finite()) {
            let name = self.plan.program.entry_names()[i].clone();
            return Err(EvalError {
                code: Code::NonFinite,
                message: format!("BD `{name}` is NaN or infinite"),
                label: "this BD".into(),
                span: self
                    .plan
                    .program
                    .bds
                    .iter()
                    .find(|b| name.starts_with(&b.name))
                    .map(|b| b.span),
                episode: None,
                bd: Some(name),
            });
        }
        Ok(&self.bds)
    }

    /// The episode's BD vector.
    pub fn finalize(&mut self) -> Result<Vec<f64>, EvalError> {
        self.bd_so_far().map(|b| b.to_vec())
    }
}
