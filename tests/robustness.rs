//! Robustness: no input panics, hangs or overflows the stack.
//!
//! Arbitrary bytes and mutated copies of the shipped specs must come back
//! from the front end within a time bound, and pathologically deep nesting
//! must be refused with a diagnostic rather than crash the process.

use proptest::prelude::*;
use qsd::diag::codes::Code;
use std::time::{Duration, Instant};

/// A hang detector, not a speed claim: real specs take milliseconds, but a
/// 60 KB literal parses in ~2.5 s in a debug build on a machine loaded 5x
/// over its cores (pest's generated parser is unoptimized there).
const BOUND: Duration = Duration::from_secs(10);

fn check_in_time(bytes: &[u8]) -> qsd::lang::Checked {
    let start = Instant::now();
    let checked = qsd::lang::check_bytes(bytes);
    let took = start.elapsed();
    assert!(
        took < BOUND,
        "took {took:?} on {:?}",
        String::from_utf8_lossy(bytes)
    );
    checked
}

fn specs() -> Vec<Vec<u8>> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/bd_specs");
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .expect("bd_specs/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "bd"))
        .map(|p| std::fs::read(p).expect("readable spec"))
        .collect();
    out.sort();
    assert!(out.len() >= 5, "the shipped specs are there");
    out
}

#[path = "common/mutate.rs"]
mod mutate;

/// Tokens worth splicing into a spec: the fuzz harness's spec tokens.
use mutate::SPEC_TOKENS as TOKENS;

#[derive(Debug, Clone)]
enum Mutation {
    InsertByte(usize, u8),
    InsertToken(usize, usize),
    Delete(usize, usize),
    Swap(usize, usize),
}

fn apply(mut s: Vec<u8>, muts: &[Mutation]) -> Vec<u8> {
    for m in muts {
        let n = s.len().max(1);
        match *m {
            Mutation::InsertByte(at, b) => s.insert(at % (s.len() + 1), b),
            Mutation::InsertToken(at, t) => {
                let at = at % (s.len() + 1);
                let tok = TOKENS[t % TOKENS.len()].as_bytes();
                s.splice(at..at, tok.iter().copied());
            }
            Mutation::Delete(at, len) => {
                let at = at % n;
                let end = (at + len % 16).min(s.len());
                s.drain(at.min(s.len())..end);
            }
            Mutation::Swap(a, b) => {
                if !s.is_empty() {
                    let (a, b) = (a % s.len(), b % s.len());
                    s.swap(a, b);
                }
            }
        }
    }
    s
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(a, b)| Mutation::InsertByte(a, b)),
        (any::<usize>(), any::<usize>()).prop_map(|(a, t)| Mutation::InsertToken(a, t)),
        (any::<usize>(), any::<usize>()).prop_map(|(a, l)| Mutation::Delete(a, l)),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Swap(a, b)),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let c = check_in_time(&bytes);
        // Garbage is never silently accepted as a program without diagnostics... unless valid.
        prop_assert!(c.program.is_some() || c.has_errors());
    }

    #[test]
    fn mutated_specs_never_panic(
        which in 0usize..64,
        muts in proptest::collection::vec(mutation(), 1..8),
    ) {
        let all = specs();
        let spec = apply(all[which % all.len()].clone(), &muts);
        let c = check_in_time(&spec);
        prop_assert!(c.program.is_some() || c.has_errors());
    }
}

/// Checks a 100 000-deep spec: it must be refused with an error, not crash.
fn assert_refused(what: &str, body: String) {
    let src = format!("env mujoco/hopper\nbd deep = {body}\n");
    let c = check_in_time(src.as_bytes());
    let codes: Vec<_> = c.diagnostics.iter().map(|d| d.code).collect();
    assert!(c.program.is_none(), "{what}: accepted");
    assert!(
        codes
            .iter()
            .any(|c| matches!(c, Code::TooDeep | Code::Syntax)),
        "{what}: {codes:?}"
    );
}

const DEEP: usize = 100_000;

/// Chains whose terms are long: 40 000 of them stay under the 1 MiB spec
/// limit (`qsd::lang::limits::MAX_SPEC_BYTES`), so the depth guard is what refuses them.
const DEEP_CHAIN: usize = 40_000;

#[test]
fn deep_parentheses() {
    assert_refused(
        "parens",
        format!("{}len{}", "(".repeat(DEEP), ")".repeat(DEEP)),
    );
}

#[test]
fn deep_brackets() {
    assert_refused(
        "brackets",
        format!("mean({}1{})", "[".repeat(DEEP), "]".repeat(DEEP)),
    );
}

#[test]
fn deep_calls() {
    assert_refused(
        "calls",
        format!("{}len{}", "abs(".repeat(DEEP), ")".repeat(DEEP)),
    );
}

#[test]
fn deep_if_chain() {
    assert_refused(
        "if",
        format!("{}len{}", "if true then 1 else ".repeat(DEEP_CHAIN), ""),
    );
}

#[test]
fn deep_power_chain() {
    assert_refused("pow", format!("len{}", "^1".repeat(DEEP)));
}

#[test]
fn deep_negation_chain() {
    assert_refused("neg", format!("{}len", "- ".repeat(DEEP)));
}

#[test]
fn deep_not_chain() {
    assert_refused("not", format!("count({}true)", "not ".repeat(DEEP)));
}

#[test]
fn unterminated_deep_input() {
    assert_refused("open", "(".repeat(DEEP));
}

/// A long flat chain builds a tree as deep as the chain is long, so it is
/// refused too; the same chain of 200 terms is fine.
#[test]
fn long_flat_chains() {
    for op in ["+", "*", "-", "/", "and", "or", "<"] {
        let term = if matches!(op, "and" | "or") {
            "true"
        } else {
            "x_velocity"
        };
        let chain = |n: usize| vec![term; n].join(&format!(" {op} "));
        assert_refused(op, format!("mean({})", chain(DEEP_CHAIN)));
        if op != "<" {
            let src = format!("env mujoco/hopper\nbd flat = count({})\n", chain(200));
            let c = check_in_time(src.as_bytes());
            let codes: Vec<_> = c.diagnostics.iter().map(|d| d.code).collect();
            assert!(
                !codes.contains(&Code::TooDeep) && !codes.contains(&Code::Syntax),
                "{op}: {codes:?}"
            );
        }
    }
}

/// Many siblings are not deep: a 10 000-entry vector literal is checked.
#[test]
fn wide_vectors_are_not_deep() {
    let entries = vec!["-1"; 10_000].join(", ");
    let src = format!("env atari\nbd wide = dot(softmax([{entries}]), [{entries}])\n");
    let c = check_in_time(src.as_bytes());
    assert!(!c.has_errors(), "{:?}", c.diagnostics.first());
}
