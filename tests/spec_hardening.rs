//! Regression tests for the spec front end's reproducers in issue 10:
//! constant folding that overflowed inside a larger constant (a panic),
//! diagnostics past column 65,535 (a panic in miette), specs that asked for
//! gigabytes, and a spec whose diagnostics ran to a megabyte.

use qsd::diag::codes::Code;
use qsd::diag::{render, render_all, Style, MAX_REPORTED};
use qsd::lang::{check_bytes, check_source, limits};
use std::time::{Duration, Instant};

/// The codes a spec reports, in order.
fn codes(src: &str) -> Vec<Code> {
    check_source(src)
        .diagnostics
        .iter()
        .map(|d| d.code)
        .collect()
}

/// Checks `src` within a time bound generous for a debug build.
fn check_quickly(src: &[u8]) -> qsd::lang::Checked {
    let start = Instant::now();
    let checked = check_bytes(src);
    let took = start.elapsed();
    assert!(took < Duration::from_secs(5), "took {took:?}");
    checked
}

#[test]
fn an_overflow_inside_a_larger_constant_is_one_located_error() {
    for (src, inner) in [
        ("env cartpole\nbd b = len * -(2^1024)\n", "2^1024"),
        (
            "env cartpole\nbd b = 1e200 * 1e200 * 0 + len\n",
            "1e200 * 1e200",
        ),
        (
            "env cartpole\nconst k = -(1e308 * 10)\nbd b = len * k\n",
            "1e308 * 10",
        ),
        (
            "env cartpole\nbd b = len * max(1e308 * 10, 1)\n",
            "1e308 * 10",
        ),
        (
            "env cartpole\nbd b = mean(reward) in [-1e308, 1e308]\n",
            "1e308",
        ),
    ] {
        let checked = check_source(src);
        let errors: Vec<_> = checked
            .diagnostics
            .iter()
            .filter(|d| d.is_error())
            .collect();
        assert_eq!(errors.len(), 1, "{src}: {errors:?}");
        assert_eq!(errors[0].code, Code::ConstEval, "{src}");
        let span = errors[0].span;
        assert!(
            src[span.start..span.end].contains(inner),
            "{src}: points at {:?}",
            &src[span.start..span.end]
        );
        assert!(checked.program.is_none());
    }
}

#[test]
fn a_finite_constant_chain_still_folds() {
    let checked = check_source("env cartpole\nbd b = len * -(2^10) * 1e200 * 1e-200\n");
    assert!(checked.program.is_some(), "{:?}", checked.diagnostics);
}

#[test]
fn a_diagnostic_past_column_65535_renders_plainly_with_its_location() {
    let src = format!("env cartpole\nbd b = {}nope\n", " ".repeat(70_000));
    let checked = check_source(&src);
    assert_eq!(codes(&src), [Code::UnknownName]);
    let out = render(
        &checked.diagnostics[0],
        "wide.bd",
        &checked.source,
        Style::PLAIN,
    );
    assert!(out.contains("wide.bd:2:70008"), "{out}");
    assert!(out.contains("bd::unknown-name"), "{out}");
    assert!(
        out.len() < 2_000,
        "a bounded excerpt, not the line: {} bytes",
        out.len()
    );
}

#[test]
fn a_long_context_line_and_a_huge_span_render_plainly() {
    // The error is on a short line, but the line before is 100,000 wide.
    let src = format!("env cartpole\n# {}\nbd b = nope\n", "x".repeat(100_000));
    let checked = check_source(&src);
    let d = checked
        .diagnostics
        .iter()
        .find(|d| d.code == Code::UnknownName)
        .expect("unknown name");
    let out = render(d, "ctx.bd", &checked.source, Style::PLAIN);
    assert!(out.contains("ctx.bd:3:8"), "{out}");
    // A spec that is one huge multi-line expression: the level error spans it all.
    let body = "reward,\n".repeat(5_000);
    let src = format!("env cartpole\nbd b = [{body}reward]\n");
    let checked = check_source(&src);
    let d = &checked.diagnostics[0];
    let out = render(d, "tall.bd", &checked.source, Style::PLAIN);
    assert!(out.contains("tall.bd:2:8"), "{out}");
    assert!(out.len() < 2_000, "{} bytes", out.len());
}

#[test]
fn a_short_spec_still_renders_with_miette() {
    let src = "env cartpole\nbd b = nope\n";
    let checked = check_source(src);
    let out = render(&checked.diagnostics[0], "s.bd", src, Style::PLAIN);
    assert!(out.contains("╭─[s.bd:2:8]"), "{out}");
}

#[test]
fn a_name_as_long_as_the_file_is_clipped_in_the_message() {
    let name = "x".repeat(200_000);
    let src = format!("env cartpole\nbd b = {name}\n");
    let checked = check_source(&src);
    let out = render(
        &checked.diagnostics[0],
        "n.bd",
        &checked.source,
        Style::PLAIN,
    );
    assert!(out.len() < 3_000, "{} bytes", out.len());
    assert!(out.contains('…'), "{out}");
}

#[test]
fn diagnostics_per_file_are_capped_with_a_count() {
    let src: String = std::iter::once("env cartpole\n".to_string())
        .chain((0..300).map(|i| format!("bd b{i} = nope{i}\n")))
        .collect();
    let checked = check_source(&src);
    assert_eq!(checked.diagnostics.len(), 300);
    let out = render_all(&checked.diagnostics, "many.bd", &src, Style::PLAIN);
    assert_eq!(out.matches("bd::unknown-name").count(), MAX_REPORTED);
    assert!(
        out.contains("… and 250 more in many.bd (250 errors, 0 warnings)"),
        "{}",
        &out[out.len().saturating_sub(300)..]
    );
}

#[test]
fn a_billion_entry_vector_is_refused_at_its_declaration() {
    let src = "streams { v: vector(1000000000) }\nbd b = mean(norm(v))\n";
    let checked = check_quickly(src.as_bytes());
    assert_eq!(codes(src), [Code::Limit]);
    let d = &checked.diagnostics[0];
    assert_eq!(
        src[d.span.start..d.span.end].trim(),
        "v: vector(1000000000)"
    );
    assert!(d.message.contains(&limits::MAX_VECTOR_WIDTH.to_string()));
    // The limit itself is allowed.
    let ok = format!(
        "streams {{ v: vector({}) }}\nbd b = mean(norm(v))\n",
        limits::MAX_VECTOR_WIDTH
    );
    assert!(check_source(&ok).program.is_some());
}

#[test]
fn a_billion_member_family_is_refused_at_its_range() {
    let src = "env cartpole\nbd f[j in 0..1000000000] = len\n";
    let checked = check_quickly(src.as_bytes());
    assert_eq!(codes(src), [Code::Limit]);
    let d = &checked.diagnostics[0];
    assert_eq!(&src[d.span.start..d.span.end], "[j in 0..1000000000]");
    // Families add up: two of 6,000 pass one by one but not together.
    let two = "env cartpole\nbd f[j in 0..6000] = len * j\nbd g[j in 0..6000] = len + j\n";
    assert_eq!(codes(two), [Code::Limit]);
    let huge_index = "env cartpole\nbd f[j in 9007199254740993..9007199254740995] = len * j\n";
    assert_eq!(codes(huge_index), [Code::Limit]);
}

#[test]
fn wide_expressions_are_bounded_by_the_cell_limit() {
    let terms: Vec<String> = (1..=10).map(|k| format!("norm(v * {k})")).collect();
    let src = format!(
        "streams {{ v: vector(10000) }}\nbd b = mean({})\n",
        terms.join(" + ")
    );
    let checked = check_quickly(src.as_bytes());
    assert!(checked.program.is_none());
    let limit: Vec<_> = checked
        .diagnostics
        .iter()
        .filter(|d| d.code == Code::Limit)
        .collect();
    assert_eq!(limit.len(), 1, "{:?}", checked.diagnostics);
    assert!(limit[0].message.contains(&limits::MAX_CELLS.to_string()));
}

#[test]
fn a_spec_past_the_size_limit_is_refused_without_checking_it() {
    let mut src = b"env cartpole\nbd b = len\n".to_vec();
    src.resize(limits::MAX_SPEC_BYTES + 1, b' ');
    let checked = check_quickly(&src);
    let found: Vec<_> = checked.diagnostics.iter().map(|d| d.code).collect();
    assert_eq!(found, [Code::Limit]);
    assert!(checked.program.is_none());
    // One byte less is checked as usual.
    src.pop();
    assert!(check_quickly(&src).program.is_some());
}

#[test]
fn read_spec_stops_one_byte_past_the_limit() {
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("big.bd");
    std::fs::write(&path, vec![b' '; limits::MAX_SPEC_BYTES * 3]).expect("write");
    let bytes = qsd::lang::read_spec(&path).expect("read");
    assert_eq!(bytes.len(), limits::MAX_SPEC_BYTES + 1);
}

#[test]
fn a_wide_spec_evaluates_in_shorter_chunks_to_the_same_numbers() {
    use qsd::compile::plan::{chunk_for, CHUNK, CHUNK_VALUES};
    use qsd::compile::{Batch, Column, ColumnRef, Evaluator};
    let narrow = check_source("env cartpole\nbd b = mean(reward)\n").program;
    assert_eq!(chunk_for(&narrow.expect("valid")), CHUNK);
    // 60,000+ values per step (v and five products): 1,024 steps of them
    // would be 480 MiB per thread.
    let ks = [1.5, 2.5, 3.5, 4.5, 5.5];
    let terms: Vec<String> = ks.iter().map(|k| format!("norm(v * {k})")).collect();
    let src = format!(
        "streams {{ v: vector(10000) }}\nbd b = mean({})\nbd l = last(v[7])\n",
        terms.join(" + ")
    );
    let program = check_source(&src).program.expect("valid");
    let chunk = chunk_for(&program);
    assert!(chunk <= CHUNK_VALUES / 60_000, "{chunk}");
    let (steps, width) = (300, 10_000);
    let v: Vec<f64> = (0..steps * width)
        .map(|x| ((x / width) % 7 + x % 3) as f64 / 10.0)
        .collect();
    let batch = Batch {
        episode_lengths: &[steps],
        columns: vec![Some(Column {
            data: ColumnRef::F64(&v),
            width,
        })],
    };
    let rows = Evaluator::new(program).evaluate(&batch).expect("evaluates");
    let norm = |t: usize, k: f64| {
        let row = &v[t * width..(t + 1) * width];
        row.iter().map(|x| (x * k) * (x * k)).sum::<f64>().sqrt()
    };
    let mean = (0..steps)
        .map(|t| ks.iter().map(|&k| norm(t, k)).sum::<f64>())
        .sum::<f64>()
        / steps as f64;
    assert!(
        (rows[0][0] - mean).abs() <= 1e-9 * mean,
        "{} vs {mean}",
        rows[0][0]
    );
    assert_eq!(rows[0][1], v[(steps - 1) * width + 7]);
}
