//! Stage 1: source text → [`super::ast::Spec`], through the pest grammar in
//! `grammar/bd.pest`.

use super::ast::*;
use crate::diag::codes::Code;
use crate::diag::Diagnostic;
use crate::schema::Bounds;
use pest::iterators::Pair;
use pest::Parser as _;

#[derive(pest_derive::Parser)]
#[grammar = "../grammar/bd.pest"]
struct BdParser;

/// The deepest nesting the front end accepts; see [`Code::TooDeep`].
pub const MAX_DEPTH: usize = 256;

/// Parses a spec. Fails with one diagnostic (a syntax error stops the parse).
pub fn parse(source: &str) -> Result<Spec, Diagnostic> {
    check_depth(source)?;
    // Keep the literal tokens each failed attempt expected (`)`, `,`, `=`) for the report.
    pest::set_error_detail(true);
    let mut pairs = BdParser::parse(Rule::spec, source).map_err(|e| syntax_error(e, source))?;
    let spec = pairs.next().expect("the spec rule always yields one pair");
    let pairs: Vec<Pair<Rule>> = spec
        .into_inner()
        .filter(|p| p.as_rule() != Rule::EOI)
        .collect();
    let item_spans = pairs
        .iter()
        .map(|p| trim_trivia(source, span_of(p)))
        .collect();
    let items = pairs.into_iter().map(item).collect::<Result<_, _>>()?;
    Ok(Spec { items, item_spans })
}

/// Refuses input that nests deeper than [`MAX_DEPTH`] before the recursive
/// descent parser sees it, so no input can overflow the stack.
///
/// The measure bounds the depth of the expression tree that later stages
/// recurse on: every open bracket counts one level, and so does every
/// operator (`+ - * / ^`, comparisons, `and or not has in`) and `if` within
/// the innermost bracket — a chain `a + b + c` or `- - x` builds a tree as
/// deep as it is long, even though the grammar reads it as a repetition. A
/// `,` starts a sibling (an argument, a vector entry) and an item keyword
/// (`bd`, `let`, `const`, ...) a new tree, so both reset the bracket's count.
fn check_depth(source: &str) -> Result<(), Diagnostic> {
    let bytes = source.as_bytes();
    let mut stack: Vec<usize> = vec![0]; // per open bracket: the operators inside it
    let word_at = |i: usize, w: &str| {
        source.as_bytes()[i..].starts_with(w.as_bytes())
            && (i == 0 || !is_ident_byte(bytes[i - 1]))
            && !bytes.get(i + w.len()).copied().is_some_and(is_ident_byte)
    };
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        match b {
            b'#' => {
                while i < bytes.len() && bytes[i] != b'\n' && bytes[i] != b'\r' {
                    i += 1;
                }
                continue;
            }
            b'(' | b'[' | b'{' => stack.push(0),
            b')' | b']' | b'}' if stack.len() > 1 => {
                stack.pop();
            }
            b',' => *top(&mut stack) = 0,
            b'+' | b'-' | b'*' | b'/' | b'^' | b'<' | b'>' | b'!' => *top(&mut stack) += 1,
            // `==` is an operator; a lone `=` binds a name.
            b'=' if bytes.get(i + 1) == Some(&b'=') => *top(&mut stack) += 1,
            _ if is_ident_byte(b) && (i == 0 || !is_ident_byte(bytes[i - 1])) => {
                if ["if", "and", "or", "not", "has", "in"]
                    .iter()
                    .any(|w| word_at(i, w))
                {
                    *top(&mut stack) += 1;
                } else if ["bd", "let", "const", "env", "streams"]
                    .iter()
                    .any(|w| word_at(i, w))
                {
                    *top(&mut stack) = 0;
                }
            }
            _ => {}
        }
        let depth = stack.len() - 1 + stack.iter().sum::<usize>();
        if depth > MAX_DEPTH {
            return Err(Diagnostic::new(
                Code::TooDeep,
                Span::new(i, i + 1),
                format!("expressions nest more than {MAX_DEPTH} levels deep"),
            )
            .label("too deep here")
            .help("split the expression into smaller pieces with `let`"));
        }
        i += 1;
    }
    Ok(())
}

/// The count of the innermost open bracket.
fn top(stack: &mut [usize]) -> &mut usize {
    stack.last_mut().expect("stack never empties")
}

fn is_ident_byte(b: u8) -> bool {
    b.is_ascii_alphanumeric() || b == b'_'
}

fn syntax_error(e: pest::error::Error<Rule>, source: &str) -> Diagnostic {
    use pest::error::{ErrorVariant, InputLocation};
    let mut span = match e.location {
        InputLocation::Pos(p) => Span::new(p, p),
        InputLocation::Span((a, b)) => Span::new(a, b),
    };
    // At the end of the input, point just after the last token: a position
    // past the final newline has no line to draw its label on.
    let at_end = span.start >= source.trim_end().len();
    if at_end {
        let end = source.trim_end().len();
        span = Span::new(end, end);
    }
    let (message, label) = match &e.variant {
        ErrorVariant::ParsingError { positives, .. } => {
            let mut names: Vec<String> = positives
                .iter()
                .filter_map(|r| describe(*r))
                .map(str::to_string)
                .collect();
            // Punctuation the grammar spells inline (`)`, `,`, `=`) is not a rule:
            // pest records it among the expected tokens.
            if let Some(attempts) = e.parse_attempts() {
                names.extend(
                    attempts
                        .expected_tokens()
                        .into_iter()
                        .map(|t| t.to_string())
                        // Closers and separators; operators are summarized by rule.
                        .filter(|t| matches!(t.as_str(), ")" | "]" | "}" | "," | "=" | ":"))
                        .map(|t| format!("`{t}`")),
                );
            }
            names.sort();
            names.dedup();
            let expected = match names.as_slice() {
                [] => "something else".to_string(),
                [one] => one.clone(),
                [init @ .., last] => format!("{} or {}", init.join(", "), last),
            };
            let label = if at_end {
                "the input ends here"
            } else {
                "unexpected input here"
            };
            (format!("expected {expected}"), label.to_string())
        }
        ErrorVariant::CustomError { message } => (message.clone(), String::new()),
    };
    Diagnostic::new(Code::Syntax, span, message).label(label).help(
        "items are `env NAME`, `streams { ... }`, `const N = e`, `let N = e` and `bd N = e [scale k | in [lo, hi] | normalize e]`",
    )
}

/// A reader's name for a grammar rule, or `None` for rules that only add noise.
fn describe(rule: Rule) -> Option<&'static str> {
    Some(match rule {
        Rule::EOI => "end of input",
        Rule::env_decl => "`env`",
        Rule::streams_block => "`streams`",
        Rule::const_decl => "`const`",
        Rule::let_decl => "`let`",
        Rule::bd_decl => "`bd`",
        Rule::ident | Rule::env_name => "a name",
        Rule::stream_decl => "a stream declaration `name: type`",
        Rule::number_type | Rule::bool_type | Rule::vector_type | Rule::discrete_type => {
            "a stream type (`number`, `bool`, `vector(n)`, `discrete { ... }`)"
        }
        Rule::bounds => "bounds `in [lo, hi]`",
        Rule::integer => "an integer",
        Rule::signed_number | Rule::number => "a number",
        Rule::expr | Rule::if_expr | Rule::arg => "an expression",
        Rule::not_expr | Rule::cmp_expr | Rule::unary | Rule::power | Rule::postfix => {
            "an expression"
        }
        Rule::boolean | Rule::vector_lit | Rule::call => "an expression",
        Rule::family => "an index family `[j in a..b]`",
        Rule::norm_scale | Rule::norm_range | Rule::norm_expr => {
            "a normalization (`scale`, `in [lo, hi]`, `normalize`)"
        }
        Rule::or_op | Rule::and_op | Rule::cmp_op | Rule::add_op | Rule::mul_op | Rule::pow_op => {
            "an operator"
        }
        Rule::has_test => "`has`",
        Rule::in_test => "`in { ... }`",
        Rule::index => "an index `[i]`",
        Rule::range_op => "`..`",
        _ => return None,
    })
}

/// `span` without the whitespace and comments at its end: pest's span of a
/// rule that ends in an optional or repeated part runs over the trivia it
/// skipped looking for it.
pub fn trim_trivia(source: &str, span: Span) -> Span {
    let mut end = span.end.min(source.len());
    loop {
        let text = &source[span.start..end];
        let trimmed = text.trim_end();
        let line_start = trimmed.rfind(['\n', '\r']).map_or(0, |n| n + 1);
        let cut = match trimmed[line_start..].find('#') {
            Some(hash) => line_start + hash,
            None => trimmed.len(),
        };
        if cut == text.len() {
            return Span::new(span.start, span.start + cut);
        }
        end = span.start + cut;
    }
}

fn span_of(p: &Pair<Rule>) -> Span {
    let s = p.as_span();
    Span::new(s.start(), s.end())
}

fn ident(p: Pair<Rule>) -> Ident {
    Ident {
        span: span_of(&p),
        name: p.as_str().to_string(),
    }
}

fn custom(span: Span, message: String) -> Diagnostic {
    Diagnostic::new(Code::Syntax, span, message).label("here")
}

fn integer(p: Pair<Rule>) -> Result<usize, Diagnostic> {
    p.as_str().parse().map_err(|_| {
        custom(
            span_of(&p),
            format!("integer `{}` is too large", p.as_str()),
        )
    })
}

fn float(p: &Pair<Rule>) -> Result<f64, Diagnostic> {
    match p.as_str().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(custom(
            span_of(p),
            format!("number `{}` is out of range", p.as_str()),
        )),
    }
}

fn item(p: Pair<Rule>) -> Result<Item, Diagnostic> {
    let span = span_of(&p);
    let rule = p.as_rule();
    let mut inner = p.into_inner();
    let mut next = || inner.next().expect("grammar guarantees the child");
    Ok(match rule {
        Rule::env_decl => Item::Env(ident(next())),
        Rule::streams_block => Item::Streams {
            decls: inner.map(stream_decl).collect::<Result<_, _>>()?,
            span,
        },
        Rule::const_decl => Item::Const {
            name: ident(next()),
            value: expr(next())?,
        },
        Rule::let_decl => Item::Let {
            name: ident(next()),
            value: expr(next())?,
        },
        Rule::bd_decl => {
            let name = ident(inner.next().expect("bd name"));
            let mut family = None;
            let mut value = None;
            let mut normalization = None;
            for c in inner {
                match c.as_rule() {
                    Rule::family => {
                        let fspan = span_of(&c);
                        let mut f = c.into_inner();
                        let var = ident(f.next().expect("family var"));
                        let lo = integer(f.next().expect("family lo"))?;
                        let hi = integer(f.next().expect("family hi"))?;
                        family = Some(Family {
                            var,
                            lo,
                            hi,
                            span: fspan,
                        });
                    }
                    Rule::expr => value = Some(expr(c)?),
                    Rule::norm_scale => normalization = Some(Normalization::Scale(expr(first(c))?)),
                    Rule::norm_expr => normalization = Some(Normalization::Expr(expr(first(c))?)),
                    Rule::norm_range => {
                        let mut r = c.into_inner();
                        let lo = expr(r.next().expect("lo"))?;
                        let hi = expr(r.next().expect("hi"))?;
                        normalization = Some(Normalization::Range(lo, hi));
                    }
                    _ => unreachable!("bd_decl children are fixed by the grammar"),
                }
            }
            Item::Bd(Box::new(BdDecl {
                name,
                family,
                value: value.expect("bd value"),
                normalization,
                span,
            }))
        }
        r => unreachable!("not an item rule: {r:?}"),
    })
}

fn first(p: Pair<Rule>) -> Pair<Rule> {
    p.into_inner().next().expect("grammar guarantees a child")
}

fn stream_decl(p: Pair<Rule>) -> Result<StreamDecl, Diagnostic> {
    let span = span_of(&p);
    let mut inner = p.into_inner();
    let name = ident(inner.next().expect("stream name"));
    let t = inner.next().expect("stream type");
    let ty = match t.as_rule() {
        Rule::number_type => StreamTypeAst::Number(t.into_inner().next().map(bounds).transpose()?),
        Rule::bool_type => StreamTypeAst::Bool,
        Rule::vector_type => {
            let mut v = t.into_inner();
            let len = integer(v.next().expect("vector len"))?;
            StreamTypeAst::Vector {
                len,
                bounds: v.next().map(bounds).transpose()?,
            }
        }
        Rule::discrete_type => StreamTypeAst::Discrete(t.into_inner().map(ident).collect()),
        r => unreachable!("not a stream type: {r:?}"),
    };
    Ok(StreamDecl { name, ty, span })
}

fn bounds(p: Pair<Rule>) -> Result<Bounds, Diagnostic> {
    let mut b = p.into_inner();
    let lo = float(&b.next().expect("lo"))?;
    let hi = float(&b.next().expect("hi"))?;
    Ok(Bounds::new(lo, hi))
}

fn boxed(e: Expr) -> Box<Expr> {
    Box::new(e)
}

/// One expression rule to its AST; chains and postfixes build their trees
/// in the functions below.
fn expr(p: Pair<Rule>) -> Result<Expr, Diagnostic> {
    let span = span_of(&p);
    let kind = match p.as_rule() {
        Rule::expr => return expr(first(p)),
        Rule::if_expr => {
            let mut i = p.into_inner();
            let c = expr(i.next().expect("cond"))?;
            let a = expr(i.next().expect("then"))?;
            let b = expr(i.next().expect("else"))?;
            ExprKind::If(boxed(c), boxed(a), boxed(b))
        }
        Rule::or_expr | Rule::and_expr | Rule::add_expr | Rule::mul_expr => return binary_chain(p),
        Rule::not_expr | Rule::unary => return prefixed(p),
        Rule::cmp_expr => {
            let mut i = p.into_inner();
            let lhs = expr(i.next().expect("operand"))?;
            let Some(op) = i.next() else { return Ok(lhs) };
            comparison(lhs, op, &mut i)?
        }
        Rule::power => {
            let mut i = p.into_inner();
            let base = expr(i.next().expect("base"))?;
            match i.next() {
                None => return Ok(base),
                Some(_pow) => {
                    let exp = expr(i.next().expect("exponent"))?;
                    ExprKind::Binary(BinOp::Pow, boxed(base), boxed(exp))
                }
            }
        }
        Rule::postfix => return postfix(p),
        Rule::number => ExprKind::Number(float(&p)?),
        Rule::boolean => ExprKind::Bool(p.as_str() == "true"),
        Rule::ident => ExprKind::Name(ident(p)),
        Rule::vector_lit => ExprKind::Vector(p.into_inner().map(expr).collect::<Result<_, _>>()?),
        Rule::call => call(p)?,
        r => unreachable!("not an expression rule: {r:?}"),
    };
    Ok(Expr { kind, span })
}

/// The binary operator a chain or comparison rule matched (the grammar
/// admits no other spelling).
fn binop(op: &str) -> BinOp {
    match op {
        "or" => BinOp::Or,
        "and" => BinOp::And,
        "+" => BinOp::Add,
        "-" => BinOp::Sub,
        "*" => BinOp::Mul,
        "/" => BinOp::Div,
        "==" => BinOp::Eq,
        "!=" => BinOp::Ne,
        "<" => BinOp::Lt,
        "<=" => BinOp::Le,
        ">" => BinOp::Gt,
        ">=" => BinOp::Ge,
        other => unreachable!("the grammar has no operator `{other}`"),
    }
}

/// `a op b op c ...`, left-associative.
fn binary_chain(p: Pair<Rule>) -> Result<Expr, Diagnostic> {
    let mut i = p.into_inner();
    let mut acc = expr(i.next().expect("operand"))?;
    while let Some(op) = i.next() {
        let rhs = expr(i.next().expect("rhs"))?;
        let op = binop(op.as_str());
        let s = acc.span.to(rhs.span);
        acc = Expr {
            kind: ExprKind::Binary(op, boxed(acc), boxed(rhs)),
            span: s,
        };
    }
    Ok(acc)
}

/// `not ... x`, `- ... x`: the operators apply innermost first.
fn prefixed(p: Pair<Rule>) -> Result<Expr, Diagnostic> {
    let mut ops = Vec::new();
    let mut operand = None;
    for c in p.into_inner() {
        match c.as_rule() {
            Rule::not_op => ops.push((UnOp::Not, span_of(&c))),
            Rule::neg_op => ops.push((UnOp::Neg, span_of(&c))),
            _ => operand = Some(expr(c)?),
        }
    }
    let mut acc = operand.expect("operand");
    for (op, s) in ops.into_iter().rev() {
        let s = s.to(acc.span);
        acc = Expr {
            kind: ExprKind::Unary(op, boxed(acc)),
            span: s,
        };
    }
    Ok(acc)
}

/// `lhs has X`, `lhs in { .. }`, `lhs == rhs`, ...
fn comparison(
    lhs: Expr,
    op: Pair<Rule>,
    rest: &mut pest::iterators::Pairs<Rule>,
) -> Result<ExprKind, Diagnostic> {
    Ok(match op.as_rule() {
        Rule::has_test => ExprKind::Has(boxed(lhs), ident(first(op))),
        Rule::in_test => ExprKind::In(boxed(lhs), op.into_inner().map(ident).collect()),
        _ => {
            let rhs = expr(rest.next().expect("rhs"))?;
            ExprKind::Binary(binop(op.as_str()), boxed(lhs), boxed(rhs))
        }
    })
}

/// `e[i]`, `e[a..b]`, chained.
fn postfix(p: Pair<Rule>) -> Result<Expr, Diagnostic> {
    let mut i = p.into_inner();
    let mut acc = expr(i.next().expect("primary"))?;
    for ix in i {
        let s = acc.span.to(span_of(&ix));
        let mut parts = ix.into_inner();
        let a = expr(parts.next().expect("index"))?;
        let kind = match parts.next() {
            None => ExprKind::Index(boxed(acc), boxed(a)),
            Some(_range) => {
                let b = expr(parts.next().expect("slice end"))?;
                ExprKind::Slice(boxed(acc), boxed(a), boxed(b))
            }
        };
        acc = Expr { kind, span: s };
    }
    Ok(acc)
}

/// `f(a where p, b, ...)`
fn call(p: Pair<Rule>) -> Result<ExprKind, Diagnostic> {
    let mut i = p.into_inner();
    let name = ident(i.next().expect("function name"));
    let args = i
        .map(|a| {
            let mut parts = a.into_inner();
            let value = expr(parts.next().expect("argument"))?;
            let filter = parts.next().map(expr).transpose()?;
            Ok(Arg { value, filter })
        })
        .collect::<Result<_, Diagnostic>>()?;
    Ok(ExprKind::Call(name, args))
}
