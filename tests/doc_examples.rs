//! Every example in the language docs is run: fenced blocks tagged ```` ```bd ````
//! in docs/language.md and README.md must check cleanly (no diagnostic at
//! all); ```` ```bd warning=bd::CODE ```` must be valid and report CODE;
//! ```` ```bd error=bd::CODE ```` must be invalid and report CODE.

use qsd::diag::codes::{Code, Severity};

#[derive(Debug)]
struct Example {
    file: &'static str,
    line: usize,
    expect: Option<Code>,
    source: String,
}

fn examples(file: &'static str) -> Vec<Example> {
    let path = format!("{}/{file}", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut out = Vec::new();
    let mut open: Option<(usize, Option<Code>, String)> = None;
    for (n, line) in text.lines().enumerate() {
        let fence = line.trim_start().strip_prefix("```");
        match (&mut open, fence) {
            (None, Some(info)) => {
                let mut words = info.split_whitespace();
                if words.next() != Some("bd") {
                    // Not a `.bd` example: skip to its closing fence.
                    open = Some((n + 1, None, "\u{0}skip".into()));
                    continue;
                }
                let expect = words.next().map(|w| {
                    let (kind, id) = w
                        .split_once('=')
                        .unwrap_or_else(|| panic!("{file}:{}: bad attribute {w}", n + 1));
                    let code = Code::from_id(id)
                        .unwrap_or_else(|| panic!("{file}:{}: unknown code {id}", n + 1));
                    let want = match kind {
                        "error" => Severity::Error,
                        "warning" => Severity::Warning,
                        _ => panic!("{file}:{}: attribute must be error= or warning=", n + 1),
                    };
                    assert_eq!(
                        code.severity(),
                        want,
                        "{file}:{}: {id} is not an {kind}",
                        n + 1
                    );
                    code
                });
                open = Some((n + 1, expect, String::new()));
            }
            (Some((start, expect, src)), Some(_)) => {
                if !src.starts_with('\u{0}') {
                    out.push(Example {
                        file,
                        line: *start,
                        expect: *expect,
                        source: std::mem::take(src),
                    });
                }
                open = None;
            }
            (Some((_, _, src)), None) => {
                if !src.starts_with('\u{0}') {
                    src.push_str(line);
                    src.push('\n');
                }
            }
            (None, None) => {}
        }
    }
    assert!(open.is_none(), "{file}: unclosed code fence");
    out
}

fn run(file: &'static str) -> usize {
    let all = examples(file);
    let mut failures = Vec::new();
    for ex in &all {
        let c = qsd::lang::check_source(&ex.source);
        let codes: Vec<_> = c.diagnostics.iter().map(|d| d.code).collect();
        let ok = match ex.expect {
            None => codes.is_empty(),
            Some(code) if code.severity() == Severity::Warning => {
                !c.has_errors() && c.program.is_some() && codes.contains(&code)
            }
            Some(code) => c.has_errors() && codes.contains(&code),
        };
        if !ok {
            let rendered: String = c
                .diagnostics
                .iter()
                .map(|d| qsd::diag::render(d, "example", &c.source, qsd::diag::Style::PLAIN))
                .collect();
            failures.push(format!(
                "{}:{}: expected {:?}, got {:?}\n{}{rendered}",
                ex.file,
                ex.line,
                ex.expect.map(|c| c.id()),
                codes.iter().map(|c| c.id()).collect::<Vec<_>>(),
                ex.source
            ));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    all.len()
}

#[test]
fn language_reference_examples() {
    let n = run("docs/language.md");
    assert!(n >= 30, "only {n} examples in docs/language.md");
}

#[test]
fn readme_examples() {
    let n = run("README.md");
    assert!(n >= 1, "the README's tour has runnable examples");
}

/// Every diagnostic code is documented, and has at least one failing (or
/// warning) example in the reference.
#[test]
fn every_code_is_documented_with_an_example() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/language.md"))
        .expect("docs/language.md");
    let covered: Vec<Code> = examples("docs/language.md")
        .iter()
        .filter_map(|e| e.expect)
        .collect();
    for &code in Code::ALL {
        assert!(
            doc.contains(&format!("`{}`", code.id())),
            "{} is not in docs/language.md",
            code.id()
        );
        // Run-time codes need a trajectory: their fixtures are in tests/fixtures/diagnostics.
        let needs_example =
            !matches!(code, Code::InvalidUtf8 | Code::TooDeep) && !code.is_runtime();
        assert!(
            !needs_example || covered.contains(&code),
            "{} has no example in docs/language.md",
            code.id()
        );
    }
}

/// The reference lists every built-in schema.
#[test]
fn every_builtin_schema_is_documented() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/language.md"))
        .expect("docs/language.md");
    for name in qsd::schema::builtin_names() {
        assert!(
            doc.contains(&format!("`env {name}`")),
            "{name} is not documented"
        );
    }
}
