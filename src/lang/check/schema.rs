//! Resolving the spec's schema: `env NAME` or an inline `streams { }` block.

use crate::diag::codes::Code;
use crate::diag::{did_you_mean, Diagnostic};
use crate::lang::ast::{Item, Span, Spec, StreamTypeAst};
use crate::lang::limits;
use crate::schema::{self, DiscreteSet, Schema, Stream, StreamType};
use std::collections::HashMap;

/// Names the checker provides and a stream may not take.
pub const RESERVED: &[&str] = &["len", "t"];

pub fn resolve(spec: &Spec, diags: &mut Vec<Diagnostic>) -> Option<Schema> {
    let sources: Vec<(&Item, Span)> = spec
        .items
        .iter()
        .filter_map(|i| match i {
            Item::Env(id) => Some((i, id.span)),
            Item::Streams { span, .. } => Some((i, *span)),
            _ => None,
        })
        .collect();
    let Some(&(first, _)) = sources.first() else {
        let at = spec.items.first().map_or(Span::default(), |i| match i {
            Item::Bd(d) => d.name.span,
            Item::Const { name, .. } | Item::Let { name, .. } => name.span,
            _ => Span::default(),
        });
        diags.push(
            Diagnostic::new(
                Code::NoSchema,
                at,
                "the spec does not say which streams a trajectory carries",
            )
            .label("streams used here are unknown")
            .help(format!(
                "start with `env NAME` (built-in: {}) or declare `streams {{ name: type ... }}`",
                schema::builtin_names().join(", ")
            )),
        );
        return None;
    };
    if let Some(&(_, second)) = sources.get(1) {
        diags.push(
            Diagnostic::new(
                Code::NoSchema,
                second,
                "a spec takes exactly one `env` or `streams` declaration",
            )
            .label("a second source of streams")
            .related(sources[0].1, "the first one")
            .help("keep one: `env NAME` for a built-in schema, `streams { }` for your own"),
        );
        return None;
    }
    match first {
        Item::Env(name) => match schema::builtin(&name.name) {
            Some(s) => Some(s),
            None => {
                let names = schema::builtin_names();
                let help = match did_you_mean(&name.name, names.iter().copied()) {
                    Some(h) => format!("did you mean `{h}`?"),
                    None => format!("built-in schemas: {}", names.join(", ")),
                };
                diags.push(
                    Diagnostic::new(
                        Code::UnknownEnv,
                        name.span,
                        format!("no built-in schema is called `{}`", name.name),
                    )
                    .label("unknown environment")
                    .help(help),
                );
                None
            }
        },
        Item::Streams { decls, .. } => inline(decls, diags),
        _ => unreachable!("filtered to sources above"),
    }
}

fn inline(decls: &[crate::lang::ast::StreamDecl], diags: &mut Vec<Diagnostic>) -> Option<Schema> {
    let before = diags.len();
    let mut seen: HashMap<&str, Span> = HashMap::new();
    let mut streams = Vec::new();
    for d in decls {
        if let Some(first) = seen.get(d.name.name.as_str()) {
            diags.push(
                Diagnostic::new(
                    Code::DuplicateName,
                    d.name.span,
                    format!("stream `{}` is declared twice", d.name.name),
                )
                .label("second declaration")
                .related(*first, "first declared here")
                .help("every stream needs its own name"),
            );
            continue;
        }
        seen.insert(&d.name.name, d.name.span);
        if RESERVED.contains(&d.name.name.as_str()) {
            diags.push(invalid(
                d.name.span,
                format!(
                    "`{}` is a built-in name and cannot be a stream",
                    d.name.name
                ),
                "`len` is the episode length and `t` the step index; rename the stream",
            ));
            continue;
        }
        if let Some(ty) = stream_type(d, diags) {
            streams.push(Stream {
                name: d.name.name.clone(),
                ty,
                doc: String::new(),
            });
        }
    }
    (diags.len() == before).then(|| Schema {
        name: "<inline>".into(),
        streams,
    })
}

fn invalid(span: Span, msg: String, help: &str) -> Diagnostic {
    Diagnostic::new(Code::InvalidStream, span, msg)
        .label("here")
        .help(help.to_string())
}

/// A declaration's type, checked: bounds lo ≤ hi, vector widths within the
/// limits, discrete names distinct.
fn stream_type(
    d: &crate::lang::ast::StreamDecl,
    diags: &mut Vec<Diagnostic>,
) -> Option<StreamType> {
    let bounds_ok = |b: &Option<schema::Bounds>| b.is_none_or(|b| b.lo <= b.hi);
    let bad_bounds = || {
        invalid(
            d.span,
            "stream bounds have lo > hi".into(),
            "write `in [lo, hi]` with lo <= hi",
        )
    };
    let refused = match &d.ty {
        StreamTypeAst::Number(b) if !bounds_ok(b) => bad_bounds(),
        StreamTypeAst::Number(b) => return Some(StreamType::Number(*b)),
        StreamTypeAst::Bool => return Some(StreamType::Bool),
        StreamTypeAst::Vector { len: 0, .. } => invalid(
            d.span,
            "a vector stream needs at least one entry".into(),
            "write `vector(n)` with n >= 1",
        ),
        StreamTypeAst::Vector { len, .. } if *len > limits::MAX_VECTOR_WIDTH => limits::exceeded(
            d.span,
            "the vector width",
            *len,
            limits::MAX_VECTOR_WIDTH,
            "a wider stream is usually an image or a whole state: \
             declare the entries the BDs read",
        ),
        StreamTypeAst::Vector { bounds, .. } if !bounds_ok(bounds) => bad_bounds(),
        StreamTypeAst::Vector { len, bounds } => {
            return Some(StreamType::Vector {
                len: *len,
                bounds: *bounds,
            })
        }
        StreamTypeAst::Discrete(names) => return discrete(names, diags),
    };
    diags.push(refused);
    None
}

/// `discrete { A, B, ... }`, each name once.
fn discrete(names: &[crate::lang::ast::Ident], diags: &mut Vec<Diagnostic>) -> Option<StreamType> {
    let mut uniq: HashMap<&str, Span> = HashMap::new();
    let mut ok = true;
    for n in names {
        if let Some(first) = uniq.insert(&n.name, n.span) {
            diags.push(
                invalid(
                    n.span,
                    format!("`{}` appears twice in the discrete set", n.name),
                    "each name once",
                )
                .related(first, "first here"),
            );
            ok = false;
        }
    }
    ok.then(|| {
        StreamType::Discrete(DiscreteSet::new(
            names.iter().map(|n| n.name.clone()).collect(),
        ))
    })
}
