//! The front end's size limits: what a real spec needs times a generous
//! factor, so that no small input can make the checker, the evaluator or
//! the encoder allocate without bound (docs/language.md, "Limits").
//!
//! Exceeding one is a `bd::limit` error at the construct that did.

use crate::diag::codes::Code;
use crate::diag::{Diagnostic, Span};

/// Largest spec file in bytes: the shipped specs are under 2 KB and
/// generated ones (one BD per observation entry) under 100 KB.
pub const MAX_SPEC_BYTES: usize = 1 << 20;

/// Widest `vector(n)` stream: the widest built-in stream is 376 entries
/// (MuJoCo Humanoid's observation), Atari RAM is 128.
pub const MAX_VECTOR_WIDTH: usize = 10_000;

/// Most BDs in one spec, families expanded: one BD per entry of the widest
/// built-in observation is 376.
pub const MAX_BDS: usize = 10_000;

/// Largest index an index family may reach: 2^53, the last integer that is
/// exact as a number (indices take part in arithmetic).
pub const MAX_INDEX: usize = 1 << 53;

/// Most values the program's non-constant nodes hold per step (the sum of
/// their widths): the checker's and the encoder's work per step. A Humanoid
/// spec with twenty vector expressions and a family over the observation
/// needs ~10,000. The evaluator's chunk buffers are bounded separately
/// (`compile::plan::CHUNK_VALUES`: shorter chunks for wide specs).
pub const MAX_CELLS: usize = 1 << 16;

/// The `bd::limit` diagnostic: `what` exceeded, by how much, where.
pub fn exceeded(span: Span, what: &str, got: usize, limit: usize, help: &str) -> Diagnostic {
    Diagnostic::new(
        Code::Limit,
        span,
        format!("{what} is {got}, past the limit of {limit}"),
    )
    .label("too large")
    .help(help.to_string())
}
