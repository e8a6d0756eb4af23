//! The `.bd` language front end: source → AST → checked IR.
//!
//! | stage | module | output |
//! |---|---|---|
//! | parse | [`parse`] (pest, `grammar/bd.pest`) | [`ast::Spec`] with byte spans |
//! | resolve schema | `check::schema` | the [`crate::schema::Schema`] of `env` / `streams` |
//! | check + lower | `check` | [`crate::ir::Program`]: names resolved, types, levels, streamability, folded constants, ranges |
//! | diagnostics | [`diag`], [`codes`] | plain-data [`diag::Diagnostic`]s, rendered in one place |

pub mod ast;
pub mod check;
pub mod fmt;
pub mod parse;

use crate::diag::Diagnostic;
use crate::ir::Program;

/// The result of checking one spec: the program when it has no error, and
/// every diagnostic in source order.
#[derive(Debug)]
pub struct Checked {
    /// The source text (lossily decoded when it was not UTF-8).
    pub source: String,
    pub program: Option<Program>,
    pub diagnostics: Vec<Diagnostic>,
    /// The syntax tree, when the source parsed.
    pub spec: Option<ast::Spec>,
    /// What the checker resolved and inferred where (empty when the source
    /// did not parse or its schema did not resolve): for editors.
    pub index: check::Index,
}

impl Checked {
    pub fn has_errors(&self) -> bool {
        self.diagnostics.iter().any(|d| d.is_error())
    }
    pub fn has_warnings(&self) -> bool {
        self.diagnostics.iter().any(|d| !d.is_error())
    }
}

/// Stack for the front end's recursive descent: the depth guard bounds the
/// recursion, and this leaves it ample room whatever thread calls us (test
/// threads get 2 MiB by default).
const FRONT_END_STACK: usize = 64 << 20;

/// Checks a spec given as raw bytes (a file's contents).
pub fn check_bytes(bytes: &[u8]) -> Checked {
    match std::str::from_utf8(bytes) {
        Ok(s) => check_source(s),
        Err(e) => {
            let at = e.valid_up_to();
            let source = String::from_utf8_lossy(bytes).into_owned();
            // Map the byte offset into the lossy text: everything before it is unchanged.
            let d = Diagnostic::new(
                crate::diag::codes::Code::InvalidUtf8,
                ast::Span::new(at, at + 1),
                format!("invalid UTF-8 at byte {at}"),
            )
            .label("not UTF-8")
            .help("save the file as UTF-8");
            Checked {
                source,
                program: None,
                diagnostics: vec![d],
                spec: None,
                index: check::Index::default(),
            }
        }
    }
}

/// Checks a spec's source text.
pub fn check_source(source: &str) -> Checked {
    let run = || match parse::parse(source) {
        Err(d) => (None, vec![d], None, check::Index::default()),
        Ok(spec) => {
            let (program, diagnostics, index) = check::check_indexed(&spec);
            (program, diagnostics, Some(spec), index)
        }
    };
    let (program, diagnostics, spec, index) = std::thread::scope(|s| {
        std::thread::Builder::new()
            .name("bd-front-end".into())
            .stack_size(FRONT_END_STACK)
            .spawn_scoped(s, run)
            .map(|h| h.join())
    })
    .unwrap_or_else(|_| Ok(run()))
    .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
    Checked {
        source: source.to_string(),
        program,
        diagnostics,
        spec,
        index,
    }
}
