//! The `.bd` language front end: source → AST → checked IR.
//!
//! | stage | module | output |
//! |---|---|---|
//! | parse | [`parse`] (pest, `grammar/bd.pest`) | [`ast::Spec`] with byte spans |
//! | resolve schema | `check::schema` | the [`crate::schema::Schema`] of `env` / `streams` |
//! | check + lower | `check` | [`crate::ir::Program`]: names resolved, types, levels, streamability, folded constants, ranges |
//! | diagnostics | [`crate::diag`], [`crate::diag::codes`] | plain-data [`crate::diag::Diagnostic`]s, rendered in one place |
//! | format | [`fmt`] | the canonical layout of a spec, comments kept (`qsd fmt`, `qsd lsp`) |

pub mod ast;
pub mod check;
pub mod fmt;
pub mod functions;
pub mod limits;
pub mod parse;
pub mod recover;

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

/// Reads a spec file, at most one byte past [`limits::MAX_SPEC_BYTES`]:
/// enough for [`check_bytes`] to refuse a larger one without reading it all.
pub fn read_spec(path: &std::path::Path) -> std::io::Result<Vec<u8>> {
    use std::io::Read;
    let mut bytes = Vec::new();
    std::fs::File::open(path)?
        .take(limits::MAX_SPEC_BYTES as u64 + 1)
        .read_to_end(&mut bytes)?;
    Ok(bytes)
}

/// Checks a spec given as raw bytes (a file's contents).
pub fn check_bytes(bytes: &[u8]) -> Checked {
    if bytes.len() > limits::MAX_SPEC_BYTES {
        return too_large(String::from_utf8_lossy(&bytes[..limits::MAX_SPEC_BYTES]).into_owned());
    }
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

/// A spec past the size limit: one `bd::limit` error at its start, and
/// (a prefix of) its text for rendering.
fn too_large(source: String) -> Checked {
    let d = Diagnostic::new(
        crate::diag::codes::Code::Limit,
        ast::Span::new(0, 0),
        format!(
            "the spec is larger than the limit of {} bytes",
            limits::MAX_SPEC_BYTES
        ),
    )
    .label("the file is larger than 1 MiB")
    .help("a spec this large is machine-written: split it, or use index families");
    Checked {
        source,
        program: None,
        diagnostics: vec![d],
        spec: None,
        index: check::Index::default(),
    }
}

/// Checks a spec's source text.
pub fn check_source(source: &str) -> Checked {
    if source.len() > limits::MAX_SPEC_BYTES {
        let mut end = limits::MAX_SPEC_BYTES;
        while !source.is_char_boundary(end) {
            end -= 1;
        }
        return too_large(source[..end].to_string());
    }
    let run = || match parse::parse(source) {
        Err(d) => (None, vec![d], None, check::Index::default()),
        Ok(spec) => {
            let (program, diagnostics, index) = check::check_indexed(&spec);
            (program, diagnostics, Some(spec), index)
        }
    };
    on_front_end_stack(source, run)
}

/// Checks a spec's source text as an editor needs it while it is typed: the
/// statements that parse are checked ([`recover`]); each broken one adds its
/// syntax error, and the checker's complaints that only reflect a statement
/// it could not read (a use of a name it defines) are dropped. There is no
/// program when any statement is broken.
pub fn check_recovering(source: &str) -> Checked {
    if source.len() > limits::MAX_SPEC_BYTES {
        return check_source(source);
    }
    let run = || {
        let r = recover::parse_recovering(source);
        let Some(spec) = r.spec else {
            return (None, r.errors, None, check::Index::default());
        };
        let (program, checked, index) = check::check_indexed(&spec);
        let mut diagnostics = r.errors;
        let whole = diagnostics.is_empty();
        let broken = recover::BrokenNames::new(source, &r.broken);
        diagnostics.extend(checked.into_iter().filter(|d| !broken.explain(d, source)));
        diagnostics.sort_by_key(|d| (d.span.start, d.code));
        (program.filter(|_| whole), diagnostics, Some(spec), index)
    };
    on_front_end_stack(source, run)
}

/// What a front end run gives: the program, the diagnostics, the tree, the side table.
type Run = (
    Option<Program>,
    Vec<Diagnostic>,
    Option<ast::Spec>,
    check::Index,
);

/// Runs `run` on a thread with [`FRONT_END_STACK`] (on this one when no
/// thread can be started); a panic is passed on.
fn on_front_end_stack(source: &str, run: impl FnOnce() -> Run + Send + Copy) -> Checked {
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
