//! Stage 5: the two backends of a checked spec.
//!
//! | backend | input → output |
//! |---|---|
//! | [`Evaluator`] (exact) | whole trajectories, columnar → one BD vector per episode |
//! | [`Encoder`] (streaming) | one step at a time → accumulator features for the BD estimators, `bd_so_far`, `finalize` |
//!
//! Both run the same [`plan::Plan`]: the evaluator through the chunked
//! [`kernel`], the encoder through its single-step lowering ([`unit`](mod@unit)), with
//! the same arithmetic in the same order, so
//! `finalize(fold(encoder, τ)) == evaluate(τ)` holds bit for bit.

pub mod encoder;
pub mod eval;
pub mod kernel;
pub mod load;
pub mod plan;
pub mod unit;

pub use encoder::{Encoder, EncoderState};
pub use eval::{Batch, CheckedError, Column, ColumnRef, Evaluator};

use crate::diag::codes::Code;
use crate::diag::Span;
use crate::diag::{self, Diagnostic, Style};

/// A run-time failure: bad input, or a BD that could not be computed on an episode.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct EvalError {
    /// `None` for input errors (no spec location).
    pub code: Code,
    pub message: String,
    pub label: String,
    /// The spec sub-expression at fault, when there is one.
    pub span: Option<Span>,
    pub episode: Option<usize>,
    pub bd: Option<String>,
}

impl EvalError {
    /// An error in the trajectory input, not in the spec.
    pub fn input(message: String) -> EvalError {
        EvalError {
            code: Code::NonFinite,
            message,
            label: String::new(),
            span: None,
            episode: None,
            bd: None,
        }
    }
    pub fn episode(mut self, e: usize) -> EvalError {
        self.episode = Some(e);
        self
    }

    /// Renders the error: a miette report into the spec when it has a span,
    /// a plain line otherwise.
    pub fn render(&self, file: &str, source: &str, style: Style) -> String {
        match self.span {
            Some(span) => {
                let help = match self.code {
                    Code::NoSteps => {
                        "widen the `where` filter, or use `sum`/`count` (0 over no steps)"
                    }
                    _ => "guard the sub-expression (e.g. `max(x, 1)`) or check the trajectory",
                };
                let d = Diagnostic::new(self.code, span, self.message.clone())
                    .label(self.label.clone())
                    .help(help);
                diag::render(&d, file, source, style)
            }
            None if self.code == Code::NoEpisodes => format!(
                "error[{}]: {}\n  help: check that the file was written completely \
                 (`qsd explain {}`)\n",
                self.code.id(),
                self.message,
                self.code.id()
            ),
            None => format!("error: {}\n", self.message),
        }
    }
}
