//! Quick fixes: the edit each diagnostic's help proposes, found from the
//! diagnostic and the syntax tree.
//!
//! - a did-you-mean name, or `action has X` for a bare discrete name:
//!   replace the diagnostic's span (the help spells the replacement);
//! - a divisor that may be 0 (`bd::maybe-undefined`): `a / max(b, 1)`;
//! - `sum(a - mean(a))` / `mean(a - mean(a))` (`bd::nested-aggregate`, not
//!   streamable): `var(a)`; squared, `sum((a - mean(a)) ^ 2)` is
//!   `var(a) * len` and `mean((a - mean(a)) ^ 2)` is `var(a)`.

use super::document::suggestion;
use crate::diag::codes::Code;
use crate::diag::{Diagnostic, Span};
use crate::lang::ast::{BinOp, Expr, ExprKind, Item, Normalization, Spec};
use crate::lang::fmt::format_expr;

/// A replacement of `span` by `text`, with a title for the editor's menu.
pub struct Fix {
    pub title: String,
    pub span: Span,
    pub text: String,
}

pub fn fix(d: &Diagnostic, spec: Option<&Spec>, source: &str) -> Option<Fix> {
    if let Some(new) = suggestion(d) {
        return Some(Fix {
            title: format!("Replace with `{new}`"),
            span: d.span,
            text: new,
        });
    }
    let spec = spec?;
    match d.code {
        Code::MaybeUndefined if d.message.starts_with("the divisor") => {
            guard_divisor(spec, d.span, source)
        }
        Code::NestedAggregate => variance(spec, d),
        _ => None,
    }
}

fn guard_divisor(spec: &Spec, span: Span, source: &str) -> Option<Fix> {
    let e = find(spec, &|e| {
        e.span == span && matches!(e.kind, ExprKind::Binary(BinOp::Div, ..))
    })?;
    let ExprKind::Binary(_, _, b) = &e.kind else {
        return None;
    };
    let text = format!("max({}, 1)", source.get(b.span.start..b.span.end)?);
    Some(Fix {
        title: format!("Guard the divisor: `{text}`"),
        span: b.span,
        text,
    })
}

fn variance(spec: &Spec, d: &Diagnostic) -> Option<Fix> {
    let (outer, _) = d.related.first()?;
    let call = find(
        spec,
        &|e| matches!(&e.kind, ExprKind::Call(f, _) if f.span == *outer),
    )?;
    let ExprKind::Call(f, args) = &call.kind else {
        return None;
    };
    let arg = args.first().filter(|a| a.filter.is_none())?;
    let (centred, squared) = match &arg.value.kind {
        ExprKind::Binary(BinOp::Pow, base, exp) if matches!(exp.kind, ExprKind::Number(v) if v == 2.0) => {
            (&**base, true)
        }
        _ => (&arg.value, false),
    };
    let ExprKind::Binary(BinOp::Sub, a, m) = &centred.kind else {
        return None;
    };
    let ExprKind::Call(mean, margs) = &m.kind else {
        return None;
    };
    let same = mean.name == "mean"
        && margs.len() == 1
        && margs[0].filter.is_none()
        && format_expr(&margs[0].value) == format_expr(a);
    if !same {
        return None;
    }
    let var = format!("var({})", format_expr(a));
    let text = match (f.name.as_str(), squared) {
        ("sum", true) => format!("{var} * len"),
        ("sum" | "mean", _) => var,
        _ => return None,
    };
    Some(Fix {
        title: format!("Use `{text}` (streamable)"),
        span: call.span,
        text,
    })
}

/// The first expression of the spec, outermost first, that `hit` accepts.
fn find<'a>(spec: &'a Spec, hit: &dyn Fn(&Expr) -> bool) -> Option<&'a Expr> {
    spec.items.iter().find_map(|item| match item {
        Item::Const { value, .. } | Item::Let { value, .. } => walk(value, hit),
        Item::Bd(b) => walk(&b.value, hit).or_else(|| match &b.normalization {
            Some(Normalization::Scale(e) | Normalization::Expr(e)) => walk(e, hit),
            Some(Normalization::Range(lo, hi)) => walk(lo, hit).or_else(|| walk(hi, hit)),
            None => None,
        }),
        Item::Env(_) | Item::Streams { .. } => None,
    })
}

fn walk<'a>(e: &'a Expr, hit: &dyn Fn(&Expr) -> bool) -> Option<&'a Expr> {
    if hit(e) {
        return Some(e);
    }
    let children: Vec<&Expr> = match &e.kind {
        ExprKind::Number(_) | ExprKind::Bool(_) | ExprKind::Name(_) => Vec::new(),
        ExprKind::Vector(xs) => xs.iter().collect(),
        ExprKind::Unary(_, a) | ExprKind::Has(a, _) | ExprKind::In(a, _) => vec![a],
        ExprKind::Binary(_, a, b) | ExprKind::Index(a, b) => vec![a, b],
        ExprKind::If(a, b, c) | ExprKind::Slice(a, b, c) => vec![a, b, c],
        ExprKind::Call(_, args) => args
            .iter()
            .flat_map(|a| std::iter::once(&a.value).chain(&a.filter))
            .collect(),
    };
    children.into_iter().find_map(|c| walk(c, hit))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixes(src: &str) -> Vec<String> {
        let c = crate::lang::check_source(src);
        c.diagnostics
            .iter()
            .filter_map(|d| fix(d, c.spec.as_ref(), src))
            .map(|f| {
                let mut out = src.to_string();
                out.replace_range(f.span.start..f.span.end, &f.text);
                out
            })
            .collect()
    }

    #[test]
    fn each_fix_gives_the_spec_its_help_proposes() {
        let env = "streams { x: number in [0, 1]  n: number in [0, 3] }\n";
        let src = format!("{env}bd a = mean(x) / (mean(n) - 1)\n");
        assert_eq!(
            fixes(&src),
            vec![format!("{env}bd a = mean(x) / (max(mean(n) - 1, 1))\n")]
        );
        let src = format!("{env}bd a = sum(x - mean(x))\n");
        assert_eq!(fixes(&src), vec![format!("{env}bd a = var(x)\n")]);
        let src = format!("{env}bd a = sum((x - mean(x)) ^ 2)\n");
        assert_eq!(fixes(&src), vec![format!("{env}bd a = var(x) * len\n")]);
        let src = format!("{env}bd a = mean(xx)\n");
        assert_eq!(fixes(&src), vec![format!("{env}bd a = mean(x)\n")]);
    }
}
