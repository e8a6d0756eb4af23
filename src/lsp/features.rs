//! Hover, go to definition, references, the outline, formatting and quick
//! fixes: each reads the checker's side table ([`crate::lang::check::Index`])
//! or the syntax tree of one document.

use super::document::Document;
use crate::diag::Span;
use crate::ir::Level;
use crate::lang::ast::{Item, StreamDecl};
use crate::lang::check::{Def, DefKind, Facts};
use lsp_types::{
    CodeAction, CodeActionKind, CodeActionOrCommand, DocumentSymbol, Hover, HoverContents,
    Location, MarkupContent, MarkupKind, Range, SymbolKind, TextEdit, WorkspaceEdit,
};
use std::collections::HashMap;

fn level(l: Level) -> &'static str {
    match l {
        Level::Const => "constant",
        Level::Step => "per step",
        Level::Episode => "per episode",
    }
}

/// "a number · per episode · range [0, 2]", with the accumulators it reads.
pub fn describe(f: &Facts) -> String {
    let mut s = format!("{} · {} · range {}", f.ty, level(f.level), f.range);
    if !f.accumulators.is_empty() {
        let accs: Vec<String> = f
            .accumulators
            .iter()
            .map(|(n, kind)| format!("a{n} ({kind})"))
            .collect();
        s.push_str(&format!(
            " · accumulator{} {}",
            plural(accs.len()),
            accs.join(", ")
        ));
    }
    s
}

fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

/// The hover text of a definition.
fn describe_def(doc: &Document, d: &Def) -> String {
    let mut s = format!("```bd\n{} {}\n```\n", d.kind.keyword(), d.name);
    if d.kind == DefKind::Stream {
        if let Some(stream) = doc.schema.as_ref().and_then(|sc| sc.stream(&d.name)) {
            s.push_str(&format!(
                "stream of `{}`: {}",
                doc.schema.as_ref().map_or("", |sc| &sc.name),
                stream.ty.describe()
            ));
            if !stream.doc.is_empty() {
                s.push_str(&format!("\n\n{}", stream.doc));
            }
        }
    }
    if let Some(f) = &d.value {
        s.push_str(&describe(f));
    }
    if let Some(bd) = &d.bd {
        let norm = match (bd.normalized, normalization(doc, d.span)) {
            (true, Some(how)) => format!(" · normalized by `{how}` (raw range {})", bd.raw_range),
            (true, None) => format!(" · normalized (raw range {})", bd.raw_range),
            (false, _) => " · not normalized".to_string(),
        };
        s.push_str(&format!("\n\nBD of dimension {}{norm}", bd.dim));
    }
    if d.kind == DefKind::FamilyIndex {
        s.push_str("the index of a BD family");
    }
    s
}

/// The normalization of the BD whose name is at `name`, as written canonically.
fn normalization(doc: &Document, name: Option<Span>) -> Option<String> {
    use crate::lang::ast::Normalization as N;
    use crate::lang::fmt::format_expr as e;
    let name = name?;
    let bd = doc
        .checked
        .spec
        .as_ref()?
        .items
        .iter()
        .find_map(|i| match i {
            Item::Bd(b) if b.name.span == name => Some(b),
            _ => None,
        })?;
    Some(match bd.normalization.as_ref()? {
        N::Scale(k) => format!("scale {}", e(k)),
        N::Range(lo, hi) => format!("in [{}, {}]", e(lo), e(hi)),
        N::Expr(x) => format!("normalize {}", e(x)),
    })
}

pub fn hover(doc: &Document, offset: usize) -> Option<Hover> {
    let ix = &doc.checked.index;
    let mut parts = Vec::new();
    if let Some(def) = ix.def_at(offset) {
        parts.push(describe_def(doc, &ix.defs[def]));
    } else if let Some((_, f)) = ix.term_at(offset) {
        parts.push(describe(f));
    }
    for d in &doc.checked.diagnostics {
        if d.span.start <= offset && offset <= d.span.end {
            parts.push(format!(
                "**{}** ({}): {}",
                d.code.id(),
                d.code.title(),
                d.code.explanation()
            ));
        }
    }
    if parts.is_empty() {
        return None;
    }
    Some(Hover {
        contents: HoverContents::Markup(MarkupContent {
            kind: MarkupKind::Markdown,
            value: parts.join("\n\n---\n\n"),
        }),
        range: None,
    })
}

fn location(doc: &Document, span: Span) -> Location {
    Location::new(doc.uri.clone(), doc.lines.range(doc.text(), span))
}

/// Where the name at `offset` is defined; a stream of a built-in schema is
/// defined by the `env` line.
pub fn definition(doc: &Document, offset: usize) -> Option<Location> {
    let ix = &doc.checked.index;
    let def = &ix.defs[ix.def_at(offset)?];
    let span = def.span.or_else(|| env_span(doc))?;
    Some(location(doc, span))
}

fn env_span(doc: &Document) -> Option<Span> {
    doc.checked
        .spec
        .as_ref()?
        .items
        .iter()
        .find_map(|i| match i {
            Item::Env(name) => Some(name.span),
            _ => None,
        })
}

pub fn references(doc: &Document, offset: usize, declaration: bool) -> Vec<Location> {
    let ix = &doc.checked.index;
    let Some(def) = ix.def_at(offset) else {
        return Vec::new();
    };
    let decl = ix.defs[def].span.filter(|_| declaration);
    decl.into_iter()
        .chain(ix.uses(def))
        .map(|s| location(doc, s))
        .collect()
}

/// The outline: the env, the streams, and every const, let and BD.
pub fn symbols(doc: &Document) -> Vec<DocumentSymbol> {
    let Some(spec) = &doc.checked.spec else {
        return Vec::new();
    };
    let ix = &doc.checked.index;
    let detail = |name: &str, kind: DefKind| {
        ix.defs
            .iter()
            .find(|d| d.name == name && d.kind == kind)
            .and_then(|d| d.value.as_ref())
            .map(describe)
    };
    spec.items
        .iter()
        .zip(&spec.item_spans)
        .map(|(item, span)| match item {
            Item::Env(n) => symbol(doc, &n.name, None, SymbolKind::MODULE, *span, n.span, None),
            Item::Streams { decls, .. } => {
                let children = decls.iter().map(|d| stream_symbol(doc, d)).collect();
                let sel = Span::new(span.start, span.start + "streams".len());
                symbol(
                    doc,
                    "streams",
                    None,
                    SymbolKind::STRUCT,
                    *span,
                    sel,
                    Some(children),
                )
            }
            Item::Const { name, .. } => {
                let d = detail(&name.name, DefKind::Const);
                symbol(
                    doc,
                    &name.name,
                    d,
                    SymbolKind::CONSTANT,
                    *span,
                    name.span,
                    None,
                )
            }
            Item::Let { name, .. } => {
                let d = detail(&name.name, DefKind::Let);
                symbol(
                    doc,
                    &name.name,
                    d,
                    SymbolKind::VARIABLE,
                    *span,
                    name.span,
                    None,
                )
            }
            Item::Bd(b) => {
                let d = detail(&b.name.name, DefKind::Bd);
                symbol(
                    doc,
                    &b.name.name,
                    d,
                    SymbolKind::PROPERTY,
                    *span,
                    b.name.span,
                    None,
                )
            }
        })
        .collect()
}

fn stream_symbol(doc: &Document, d: &StreamDecl) -> DocumentSymbol {
    let span = crate::lang::parse::trim_trivia(doc.text(), d.span);
    let ty = crate::lang::fmt::stream_type(&d.ty);
    symbol(
        doc,
        &d.name.name,
        Some(ty),
        SymbolKind::FIELD,
        span,
        d.name.span,
        None,
    )
}

#[allow(deprecated)] // `DocumentSymbol::deprecated` must be written, though deprecated
fn symbol(
    doc: &Document,
    name: &str,
    detail: Option<String>,
    kind: SymbolKind,
    span: Span,
    selection: Span,
    children: Option<Vec<DocumentSymbol>>,
) -> DocumentSymbol {
    let text = doc.text();
    DocumentSymbol {
        name: name.to_string(),
        detail,
        kind,
        tags: None,
        deprecated: None,
        range: doc.lines.range(text, span),
        selection_range: doc.lines.range(text, selection),
        children,
    }
}

/// The whole document in the canonical layout, as one edit (none when it
/// already is). Fails with the parse error's message.
pub fn formatting(doc: &Document) -> Result<Vec<TextEdit>, String> {
    let text = doc.text();
    if doc.truncated {
        return Err(format!(
            "cannot format: the document is larger than the limit of {} bytes",
            crate::lang::limits::MAX_SPEC_BYTES
        ));
    }
    let formatted = crate::lang::fmt::format(text)
        .map_err(|d| format!("cannot format: {} ({})", d.message, d.code.id()))?;
    if formatted == text {
        return Ok(Vec::new());
    }
    let whole = doc.lines.range(text, Span::new(0, text.len()));
    Ok(vec![TextEdit::new(whole, formatted)])
}

/// Quick fixes ([`super::fixes`]) for the diagnostics that touch `range`.
pub fn code_actions(doc: &Document, range: Range) -> Vec<CodeActionOrCommand> {
    let text = doc.text();
    let (Ok(from), Ok(to)) = (
        doc.lines.offset(text, range.start),
        doc.lines.offset(text, range.end),
    ) else {
        return Vec::new();
    };
    let lsp_diags = doc.diagnostics();
    doc.checked
        .diagnostics
        .iter()
        .zip(lsp_diags)
        .filter(|(d, _)| d.span.start <= to && from <= d.span.end)
        .filter_map(|(d, lsp_d)| {
            let fix = super::fixes::fix(d, doc.checked.spec.as_ref(), text)?;
            let edit = TextEdit::new(doc.lines.range(text, fix.span), fix.text);
            let changes = HashMap::from([(doc.uri.clone(), vec![edit])]);
            let preferred = fix.preferred;
            Some(CodeActionOrCommand::CodeAction(CodeAction {
                title: fix.title,
                kind: Some(CodeActionKind::QUICKFIX),
                diagnostics: Some(vec![lsp_d]),
                edit: Some(WorkspaceEdit::new(changes)),
                is_preferred: Some(preferred),
                ..CodeAction::default()
            }))
        })
        .collect()
}
