//! Source-like text for IR nodes, for `qsd check`'s accumulator list.

use super::{AccKind, Elem, Id, Program, Term};
use crate::schema::StreamType;

fn number(v: f64) -> String {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v}")
    }
}

/// A constant entry in source form: `true`/`false`, the discrete value's
/// name (`UPLEFT`, not its id 7), or the number.
fn value(p: &Program, elem: Elem, v: f64) -> String {
    match elem {
        Elem::Bool => if v != 0.0 { "true" } else { "false" }.to_string(),
        Elem::Discrete(s) => match &p.schema.streams[s].ty {
            StreamType::Discrete(d) if v >= 0.0 && v.fract() == 0.0 => d
                .names
                .get(v as usize)
                .cloned()
                .unwrap_or_else(|| number(v)),
            _ => number(v),
        },
        Elem::Number => number(v),
    }
}

/// Entries of a constant vector in source form: `x` or `[x, y, ...]`.
fn values(p: &Program, elem: Elem, vs: &[super::F64]) -> String {
    let items: Vec<String> = vs.iter().map(|x| value(p, elem, x.0)).collect();
    match items.as_slice() {
        [one] => one.clone(),
        _ => format!("[{}]", items.join(", ")),
    }
}

/// Prints `id`; compound operands are parenthesized.
pub fn display(p: &Program, id: Id) -> String {
    let atom = |c: Id| {
        let s = display(p, c);
        match p.node(c).term {
            Term::Binary(op, ..) if op.is_infix() => format!("({s})"),
            Term::Select(..) | Term::InSet(..) => format!("({s})"),
            _ => s,
        }
    };
    match &p.node(id).term {
        Term::Const(v) => values(p, p.node(id).ty.elem, v),
        Term::Stream(i) => p.schema.streams[*i].name.clone(),
        Term::StepIndex => "t".into(),
        Term::Unary(op, a) => match op {
            super::Op1::Neg => format!("-{}", atom(*a)),
            super::Op1::Not => format!("not {}", atom(*a)),
            op => format!("{}({})", op.name(), display(p, *a)),
        },
        Term::Binary(op, a, b) if op.is_infix() => {
            format!("{} {} {}", atom(*a), op.name(), atom(*b))
        }
        Term::Binary(op, a, b) => format!("{}({}, {})", op.name(), display(p, *a), display(p, *b)),
        Term::Select(c, a, b) => {
            format!(
                "if {} then {} else {}",
                display(p, *c),
                display(p, *a),
                display(p, *b)
            )
        }
        Term::InSet(a, _, label) => format!("{} {label}", atom(*a)),
        Term::Index(a, i) => format!("{}[{i}]", atom(*a)),
        Term::Slice(a, lo, hi) => format!("{}[{lo}..{hi}]", atom(*a)),
        Term::Pack(xs) => format!(
            "[{}]",
            xs.iter()
                .map(|x| display(p, *x))
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Term::Prev(a, d) => {
            let d = values(p, p.node(*a).ty.elem, d);
            format!("prev({}, {d})", display(p, *a))
        }
        Term::Acc { kind, arg, filter } => {
            let is_len = matches!(kind, AccKind::Count(_))
                && filter.is_none()
                && matches!(&p.node(*arg).term, Term::Const(v) if v.len() == 1 && v[0].0 == 1.0);
            if is_len {
                return "len".into();
            }
            let mut s = format!("{}({}", kind.name(), display(p, *arg));
            if let Some(f) = filter {
                s.push_str(" where ");
                s.push_str(&display(p, *f));
            }
            for p in kind.params() {
                s.push_str(&format!(", {}", number(p)));
            }
            s.push(')');
            s
        }
        Term::Mean { sum, count } => match &p.node(*sum).term {
            // Printed as written: `mean(e where p)` is `sum(e where p) / count(p)`.
            Term::Acc {
                kind: AccKind::Sum(_),
                arg,
                filter,
            } => match filter {
                Some(f) => format!("mean({} where {})", display(p, *arg), display(p, *f)),
                None => format!("mean({})", display(p, *arg)),
            },
            _ => format!("{} / {}", atom(*sum), atom(*count)),
        },
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn discrete_constants_print_as_their_names() {
        let src = "env atari\nbd x = count(action == UPLEFT) / len\nbd y = count(prev(action, NOOP) == FIRE)\n";
        let program = crate::lang::check_source(src).program.expect("valid");
        let printed: Vec<String> = program
            .nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| matches!(n.term, super::Term::Acc { .. }))
            .map(|(i, _)| super::display(&program, super::Id(i as u32)))
            .collect();
        assert_eq!(
            printed,
            [
                "count(action == UPLEFT)",
                "len",
                "count(prev(action, NOOP) == FIRE)"
            ]
        );
    }
}
