//! The language's table of functions: every name a call may use, its form
//! (how many arguments, what it lowers to) and its signature. The checker
//! (`check::calls`), the editor's completion (`lsp::complete`) and the
//! unknown-function help read it; the aggregates come from the list of
//! accumulator kinds ([`crate::ir::acc`]), so a new aggregate appears here
//! without an entry of its own.

use crate::ir::acc::AccSyntax;
use crate::ir::{AccKind, Op1};

/// What a call of a function lowers to.
#[derive(Debug, Clone, Copy)]
pub enum Form {
    /// An element-wise or vector function of `arity` step or episode values.
    Pointwise { arity: usize, op: Pointwise },
    /// `prev(e, default)`
    Prev,
    /// One accumulator kind.
    Aggregate(AccSyntax),
    /// An aggregate the checker builds from accumulators.
    Derived(Derived),
    /// Not offered: the checker reports `bd::not-streamable` with these words.
    Refused(Refusal),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pointwise {
    Unary(Op1),
    Min,
    Max,
    Dot,
    /// `clamp(x, lo, hi)` = `min(max(x, lo), hi)`
    Clamp,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Derived {
    /// `sum(e where p) / count(p)`
    Mean,
    /// `sqrt(var(e))`
    Std,
}

/// Why an aggregate is not offered, and what to write instead.
#[derive(Debug, Clone, Copy)]
pub struct Refusal {
    pub why: &'static str,
    pub instead: &'static str,
}

#[derive(Debug, Clone, Copy)]
pub struct Function {
    pub name: &'static str,
    pub signature: &'static str,
    pub form: Form,
}

impl Function {
    /// How many arguments a call takes (an aggregate's constants included).
    pub fn arity(&self) -> usize {
        match self.form {
            Form::Pointwise { arity, .. } => arity,
            Form::Prev => 2,
            Form::Aggregate(a) => 1 + a.params.len(),
            Form::Derived(_) | Form::Refused(_) => 1,
        }
    }
    /// Whether it folds steps: only its first argument may carry `where`.
    pub fn is_aggregate(&self) -> bool {
        matches!(
            self.form,
            Form::Aggregate(_) | Form::Derived(_) | Form::Refused(_)
        )
    }
}

const fn pointwise(
    name: &'static str,
    signature: &'static str,
    arity: usize,
    op: Pointwise,
) -> Function {
    Function {
        name,
        signature,
        form: Form::Pointwise { arity, op },
    }
}

const fn unary(name: &'static str, signature: &'static str, op: Op1) -> Function {
    pointwise(name, signature, 1, Pointwise::Unary(op))
}

/// The functions that are not accumulator kinds, in the order completion lists them.
const OTHERS: &[Function] = &[
    unary("log", "log(x): natural logarithm, per entry", Op1::Log),
    unary("exp", "exp(x)", Op1::Exp),
    unary("sqrt", "sqrt(x)", Op1::Sqrt),
    unary("abs", "abs(x)", Op1::Abs),
    unary("log1p", "log1p(x): log(1 + x)", Op1::Log1p),
    unary("sign", "sign(x): -1, 0 or 1", Op1::Sign),
    unary("norm", "norm(v): Euclidean norm of a vector", Op1::Norm),
    unary("softmax", "softmax(v)", Op1::Softmax),
    pointwise("clamp", "clamp(x, lo, hi)", 3, Pointwise::Clamp),
    pointwise("dot", "dot(u, v)", 2, Pointwise::Dot),
    Function {
        name: "prev",
        signature: "prev(e, default): e at the previous step, default at t = 0",
        form: Form::Prev,
    },
    pointwise(
        "min",
        "min(a, b): pointwise, the smaller entry",
        2,
        Pointwise::Min,
    ),
    pointwise(
        "max",
        "max(a, b): pointwise, the larger entry",
        2,
        Pointwise::Max,
    ),
    Function {
        name: "mean",
        signature: "mean(e [where p]): aggregate, sum / count",
        form: Form::Derived(Derived::Mean),
    },
    Function {
        name: "std",
        signature: "std(e [where p]): aggregate, sqrt(var)",
        form: Form::Derived(Derived::Std),
    },
];

/// Order statistics have no fixed-size state that folds exactly: the
/// encoder would have to keep every step's value.
const REFUSED: &[Function] = &[
    Function {
        name: "median",
        signature: "median(e): not offered (not streamable)",
        form: Form::Refused(Refusal {
            why: "a median needs every selected step's value",
            instead: "use `mean(e)`, or the fraction of steps above a threshold: `count(e > c) / len`",
        }),
    },
    Function {
        name: "quantile",
        signature: "quantile(e): not offered (not streamable)",
        form: Form::Refused(Refusal {
            why: "a quantile needs every selected step's value",
            instead: "use `min(e)`/`max(e)`, or the fraction of steps below a threshold: `count(e < c) / len`",
        }),
    },
];

/// Every function the language knows: the others, then the accumulator
/// kinds, then the refused ones. A name has two entries when it has two
/// forms (`min(e)` and `min(a, b)`).
pub fn all() -> impl Iterator<Item = Function> {
    let kinds = AccKind::NAMES.iter().map(|name| {
        let a = AccKind::lookup(name).expect("NAMES are kinds");
        Function {
            name: a.name,
            signature: a.signature,
            form: Form::Aggregate(a),
        }
    });
    OTHERS
        .iter()
        .copied()
        .chain(kinds)
        .chain(REFUSED.iter().copied())
}

/// The form of `name` called with `nargs` arguments: the entry taking that
/// many where a name has two, else its only (or aggregate) entry.
pub fn lookup(name: &str, nargs: usize) -> Option<Function> {
    let entries: Vec<Function> = all().filter(|f| f.name == name).collect();
    let fits = entries.iter().find(|f| f.arity() == nargs);
    let aggregate = entries.iter().find(|f| f.is_aggregate());
    fits.or(aggregate).or(entries.first()).copied()
}

/// The names offered (completion, did-you-mean), each once, refused ones left out.
pub fn names() -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    for f in all() {
        if !matches!(f.form, Form::Refused(_)) && !out.contains(&f.name) {
            out.push(f.name);
        }
    }
    out
}

/// The signature of `name`, for completion ("" when unknown); of the
/// aggregate where a name has two forms (it names both).
pub fn signature(name: &str) -> &'static str {
    lookup(name, 1).map_or("", |f| f.signature)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_function_has_a_signature_and_one_form_per_arity() {
        for f in all() {
            assert!(
                f.signature.starts_with(&format!("{}(", f.name)),
                "{}",
                f.name
            );
            let same = all().filter(|g| g.name == f.name && g.arity() == f.arity());
            assert_eq!(same.count(), 1, "{}", f.name);
        }
    }

    #[test]
    fn min_and_max_have_an_aggregate_and_a_pointwise_form() {
        for name in ["min", "max"] {
            assert!(lookup(name, 1).expect("known").is_aggregate());
            assert!(!lookup(name, 2).expect("known").is_aggregate());
            // A wrong count picks the aggregate, whose arity error names both forms.
            assert!(lookup(name, 3).expect("known").is_aggregate());
        }
        assert_eq!(lookup("discounted", 1).map(|f| f.arity()), Some(2));
    }
}
