//! Quick fixes: the edit each diagnostic's help proposes, found from the
//! diagnostic and the syntax tree.
//!
//! - a did-you-mean name, or `action has X` for a bare discrete name:
//!   replace the diagnostic's span (the help spells the replacement);
//! - a divisor that may be 0 (`bd::maybe-undefined`): `a / max(b, 1)`, which
//!   also changes the result where the divisor is in (0, 1): titled so, and
//!   not the preferred fix;
//! - `sum((a - mean(a)) ^ 2)` (`bd::nested-aggregate`, not streamable) is
//!   `var(a) * len` and `mean((a - mean(a)) ^ 2)` is `var(a)`: the same
//!   value. Unsquared, `sum(a - mean(a))` and `mean(a - mean(a))` are always
//!   0 and `var(a)` is only what was probably meant: titled as changing the
//!   meaning, and not preferred.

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
    /// Whether the edit keeps the spec's meaning where it is defined (an
    /// editor may apply a preferred fix without showing its title).
    pub preferred: bool,
}

pub fn fix(d: &Diagnostic, spec: Option<&Spec>, source: &str) -> Option<Fix> {
    if let Some(new) = suggestion(d) {
        return Some(Fix {
            title: format!("Replace with `{new}`"),
            span: d.span,
            text: new,
            preferred: true,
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
        title: format!(
            "Guard the divisor: `{text}` (changes the result where the divisor is between 0 and 1)"
        ),
        span: b.span,
        text,
        preferred: false,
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
    let title = if squared {
        format!("Use `{text}` (the same value, streamable)")
    } else {
        format!(
            "Use `{text}` (changes the meaning: `{}(a - mean(a))` is always 0)",
            f.name
        )
    };
    Some(Fix {
        title,
        span: call.span,
        text,
        preferred: squared,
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
                assert_eq!(f.preferred, !f.title.contains("change"), "{}", f.title);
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

    #[test]
    fn fixes_that_change_the_meaning_say_so_and_are_not_preferred() {
        let env = "streams { x: number in [0, 1]  n: number in [0, 3] }\n";
        let preferred = |body: &str| {
            let src = format!("{env}{body}");
            let c = crate::lang::check_source(&src);
            c.diagnostics
                .iter()
                .filter_map(|d| fix(d, c.spec.as_ref(), &src))
                .map(|f| (f.preferred, f.title.contains("changes")))
                .collect::<Vec<_>>()
        };
        assert_eq!(preferred("bd a = sum(x - mean(x))\n"), [(false, true)]);
        assert_eq!(preferred("bd a = mean(x - mean(x))\n"), [(false, true)]);
        assert_eq!(
            preferred("bd a = mean((x - mean(x)) ^ 2)\n"),
            [(true, false)]
        );
        assert_eq!(
            preferred("bd a = mean(x) / (mean(n) - 1)\n"),
            [(false, true)]
        );
        assert_eq!(preferred("bd a = mean(xx)\n"), [(true, false)]);
    }
}
