//! `qsd score` through the binary: exact sums on a hand-built archive,
//! malformed archives and configs, the JSON shape, the SVG plot.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn qsd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .arg("score")
        .args(args)
        .output()
        .expect("run qsd")
}

fn json_of(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON output")
}

/// The BD vectors of tests/data/hand_built.jsonl, per interval of [0, 100]
/// split in 4: each interval holds exactly one candidate per agent (the
/// candidate at quality -5 is outside [rmin, rmax] and ignored).
const INTERVALS: [[[f64; 3]; 3]; 4] = [
    [[0.10, 0.20, 0.30], [0.40, 0.10, 0.90], [0.70, 0.60, 0.20]],
    [[0.15, 0.25, 0.35], [0.50, 0.05, 0.80], [0.55, 0.65, 0.30]],
    [[0.20, 0.20, 0.20], [0.20, 0.20, 0.20], [0.80, 0.30, 0.10]],
    [[0.33, 0.44, 0.55], [0.66, 0.11, 0.22], [0.05, 0.95, 0.50]],
];
/// `weights: { torque: 2 }`: speed weighs 1, torque[0] and torque[1] weigh 2.
const W: [f64; 3] = [1.0, 2.0, 2.0];

/// Eq. 26 written out for N = 3.
fn mean_pairwise_l2(p: &[[f64; 3]; 3]) -> f64 {
    let d = |a: &[f64; 3], b: &[f64; 3]| {
        (0..3)
            .map(|k| (W[k] * (a[k] - b[k])).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    (d(&p[0], &p[1]) + d(&p[0], &p[2]) + d(&p[1], &p[2])) / 3.0
}

/// Eq. 27 for N = 3: det [[1, a, b], [a, 1, c], [b, c, 1]] = 1 + 2abc - a² - b² - c².
fn dpp_laplacian_l1(p: &[[f64; 3]; 3]) -> f64 {
    let k = |x: &[f64; 3], y: &[f64; 3]| {
        (-(0..3).map(|i| W[i] * (x[i] - y[i]).abs()).sum::<f64>() / 2.0).exp()
    };
    let (a, b, c) = (k(&p[0], &p[1]), k(&p[0], &p[2]), k(&p[1], &p[2]));
    1.0 + 2.0 * a * b * c - a * a - b * b - c * c
}

fn check_exact(config: &str, div: fn(&[[f64; 3]; 3]) -> f64) {
    let archive = data("hand_built.jsonl");
    let (archive, config) = (archive.to_str().unwrap(), data(config));
    let config = config.to_str().unwrap();
    let table = qsd(&[archive, "--diversity", config, "--intervals", "4"]);
    assert!(table.status.success());
    assert!(String::from_utf8_lossy(&table.stdout).contains("[75, 100]"));
    let v = json_of(&qsd(&[
        archive,
        "--diversity",
        config,
        "--intervals",
        "4",
        "--format",
        "json",
    ]));
    let intervals = v["intervals"].as_array().unwrap();
    assert_eq!(intervals.len(), 4);
    let mut total = 0.0;
    for (m, iv) in intervals.iter().enumerate() {
        let expected = div(&INTERVALS[m]);
        total += expected;
        assert_eq!(iv["lo"].as_f64(), Some(25.0 * m as f64));
        assert_eq!(iv["hi"].as_f64(), Some(25.0 * (m + 1) as f64));
        assert_eq!(iv["n"].as_u64(), Some(3));
        let got = iv["div"].as_f64().unwrap();
        // Equal up to the summation order of the two computations.
        assert!(
            (got - expected).abs() <= 1e-12,
            "interval {m}: {got} vs {expected}"
        );
    }
    let score = v["qsd_score"].as_f64().unwrap();
    assert!((score - total).abs() <= 1e-12, "{score} vs {total}");
    // lo >= 0.6 * 100: only [75, 100].
    let top = v["qsd_score_above_60"].as_f64().unwrap();
    assert!((top - div(&INTERVALS[3])).abs() <= 1e-12);
}

#[test]
fn hand_built_archive_gives_the_exact_sum_mean_pairwise() {
    check_exact("div_pairwise.yaml", mean_pairwise_l2);
}

#[test]
fn hand_built_archive_gives_the_exact_sum_dpp_from_a_training_config() {
    check_exact("div_dpp.yaml", dpp_laplacian_l1);
    // The interval with two identical policies has DPP 0.
    assert!(dpp_laplacian_l1(&INTERVALS[2]).abs() < 1e-15);
}

#[test]
fn bd_selection_on_archives_scores_the_named_bds_and_refuses_empty_names() {
    let dir = tempfile::tempdir().unwrap();
    // No `weights:` (one for torque would name a BD the selection drops).
    let config = write(dir.path(), "d.yaml", "measure: mean_pairwise\nnorm: l2\n");
    let archive = data("hand_built.jsonl");
    let (archive, config) = (archive.to_str().unwrap(), config.to_str().unwrap());
    let base = [archive, "--diversity", config, "--intervals", "4"];
    let run = |extra: &[&str]| qsd(&[&base[..], extra].concat());
    // `speed` alone (weight 1): the mean of the three pairwise |a - b|.
    let v = json_of(&run(&["--bd", " speed", "--format", "json"]));
    assert_eq!(v[0]["bds"], serde_json::json!(["speed"]));
    for (m, iv) in v[0]["score"]["intervals"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
    {
        let p = &INTERVALS[m];
        let d = |i: usize, j: usize| (p[i][0] - p[j][0]).abs();
        let expected = (d(0, 1) + d(0, 2) + d(1, 2)) / 3.0;
        let got = iv["div"].as_f64().unwrap();
        assert!(
            (got - expected).abs() <= 1e-12,
            "interval {m}: {got} vs {expected}"
        );
    }
    for (list, at) in [("speed,", 2), (",speed", 1), ("speed,,torque[0]", 2)] {
        let out = run(&["--bd", list]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{list}: {err}");
        let says = format!("error: empty BD name in --bd at position {at} (`--bd {list}`)");
        assert!(err.contains(&says), "{list}: {err}");
    }
    let out = run(&["--bd", "speed,nope"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no BD named `nope`"));
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const HEADER: &str = "{\"bd_names\": [\"a\", \"b\"]}\n";
const GOOD: &str = "{\"agent\": 0, \"step\": 1, \"quality\": 1.0, \"bd\": [0.1, 0.2]}\n";

fn failure(archive_text: &str) -> (i32, String) {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "bad.jsonl", archive_text);
    let out = qsd(&[
        a.to_str().unwrap(),
        "--diversity",
        data("div_pairwise.yaml").to_str().unwrap(),
    ]);
    let msg = String::from_utf8_lossy(&out.stderr).replace(&a.display().to_string(), "ARCHIVE");
    (out.status.code().unwrap_or(-1), msg)
}

#[test]
fn malformed_archives_are_errors_with_the_line_number() {
    let cases = [
        (
            format!("{HEADER}{GOOD}{{\"agent\": 1, \"step\": \n"),
            "ARCHIVE:3: bad JSON",
        ),
        (
            format!("{HEADER}{{\"agent\": 1, \"step\": 1, \"quality\": 2, \"bd\": [0.1]}}\n"),
            "ARCHIVE:2: bd has 1 entries, expected 2",
        ),
        (
            format!("{HEADER}{GOOD}{GOOD}{{\"agent\": 1, \"quality\": 2, \"bd\": [0.1, 0.2]}}\n"),
            "ARCHIVE:4: missing field `step`",
        ),
        (
            format!(
                "{HEADER}{{\"agent\": 1, \"step\": 1, \"quality\": NaN, \"bd\": [0.1, 0.2]}}\n"
            ),
            "ARCHIVE:2: bad JSON",
        ),
        (
            format!(
                "{HEADER}{{\"agent\": 1, \"step\": 1, \"quality\": null, \"bd\": [0.1, 0.2]}}\n"
            ),
            "ARCHIVE:2: quality is null",
        ),
        (
            format!(
                "{HEADER}{{\"agent\": 1, \"step\": 1, \"quality\": 1e999, \"bd\": [0.1, 0.2]}}\n"
            ),
            "ARCHIVE:2: bad JSON",
        ),
        (GOOD.to_string(), "ARCHIVE:1: no bd_names yet"),
        (
            format!("{HEADER}{GOOD}{{\"agent\": 2, \"step\": 1, \"quality\": 1"),
            "the last line is incomplete",
        ),
    ];
    for (text, expected) in cases {
        let (code, msg) = failure(&text);
        assert_eq!(code, 1, "{expected}: {msg}");
        assert!(msg.contains(expected), "expected `{expected}` in: {msg}");
    }
    let (code, msg) = failure(&format!(
        "{HEADER}{{\"agent\": -1, \"step\": 1, \"quality\": 1, \"bd\": [0.1, 0.2]}}\n"
    ));
    assert_eq!(code, 1);
    assert!(
        msg.contains("ARCHIVE:2: invalid record (column 12)"),
        "{msg}"
    );
    // A complete (newline-terminated) bad last line is not called torn.
    let (_, msg) = failure(&format!("{HEADER}{{\"agent\": 2, \"step\": 1\n"));
    assert!(
        msg.contains("ARCHIVE:2: bad JSON") && !msg.contains("incomplete"),
        "{msg}"
    );
    let (_, msg) = failure(&format!(
        "{HEADER}{{\"agent\": 1, \"step\": 1, \"quality\": NaN, \"bd\": [0.1, 0.2]}}\n"
    ));
    assert!(msg.contains("JSON has no NaN"), "{msg}");
}

#[test]
fn unreadable_files_and_bad_usage_exit_2_bad_yaml_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let a = write(dir.path(), "a.jsonl", &format!("{HEADER}{GOOD}"));
    let missing = dir.path().join("missing.jsonl");
    let out = qsd(&[
        missing.to_str().unwrap(),
        "--diversity",
        data("div_pairwise.yaml").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = qsd(&[a.to_str().unwrap()]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "missing --diversity is a usage error"
    );
    let y = write(dir.path(), "div.yaml", "measure: mean_pairwise\nnrom: l2\n");
    let out = qsd(&[a.to_str().unwrap(), "--diversity", y.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!(
            "{}:2:1: unknown field `nrom`, did you mean `norm`?",
            y.display()
        )),
        "{err}"
    );
    let y = write(
        dir.path(),
        "w.yaml",
        "measure: mean_pairwise\nweights: { c: 1 }\n",
    );
    let out = qsd(&[a.to_str().unwrap(), "--diversity", y.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown BD `c` in `weights`"));
}

/// Two agents with many candidates in one interval: real sampling. Fixed seed
/// gives identical output, `max` is at least `mean`, and an interval with a
/// single candidate scores 0.
#[test]
fn sampling_is_seeded_and_max_dominates_mean() {
    let dir = tempfile::tempdir().unwrap();
    let mut text = HEADER.to_string();
    for i in 0..20 {
        let x = (i as f64 * 0.37).sin().abs();
        text.push_str(&format!(
            "{{\"agent\": {}, \"step\": {i}, \"quality\": {}, \"bd\": [{x}, {}]}}\n",
            i % 2,
            1.0 + (i % 5) as f64 * 0.1,
            1.0 - x
        ));
    }
    text.push_str("{\"agent\": 0, \"step\": 99, \"quality\": 10.0, \"bd\": [0.5, 0.5]}\n");
    let a = write(dir.path(), "s.jsonl", &text);
    let y = write(dir.path(), "div.yaml", "measure: mean_pairwise\n");
    let run = |extra: &[&str]| {
        let mut args = vec![
            a.to_str().unwrap(),
            "--diversity",
            y.to_str().unwrap(),
            "--format",
            "json",
        ];
        args.extend_from_slice(extra);
        json_of(&qsd(&args))
    };
    let first = run(&["--seed", "3"]);
    assert_eq!(first, run(&["--seed", "3"]));
    let mean = first["intervals"][1]["div"].as_f64().unwrap();
    let max = run(&["--seed", "3", "--reduce", "max"])["intervals"][1]["div"]
        .as_f64()
        .unwrap();
    assert!(max >= mean && mean > 0.0, "{max} {mean}");
    assert_eq!(first["intervals"][1]["n"].as_u64(), Some(20));
    assert_eq!(first["intervals"].as_array().unwrap().len(), 10);
    assert_eq!(first["intervals"][9]["n"].as_u64(), Some(1));
    assert_eq!(first["intervals"][9]["div"].as_f64(), Some(0.0));
}

#[test]
fn svg_plot_of_two_archives() {
    let dir = tempfile::tempdir().unwrap();
    let other = write(
        dir.path(),
        "baseline_run.jsonl",
        &std::fs::read_to_string(data("hand_built.jsonl")).unwrap(),
    );
    let svg = dir.path().join("qsd.svg");
    let out = qsd(&[
        data("hand_built.jsonl").to_str().unwrap(),
        other.to_str().unwrap(),
        "--diversity",
        data("div_pairwise.yaml").to_str().unwrap(),
        "--format",
        "json",
        "--plot",
        svg.to_str().unwrap(),
    ]);
    let v = json_of(&out);
    assert_eq!(v.as_array().map(|a| a.len()), Some(2));
    assert!(v[1]["archive"]
        .as_str()
        .unwrap()
        .ends_with("baseline_run.jsonl"));
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"), "{}", &text[..80.min(text.len())]);
    assert!(text.trim_end().ends_with("</svg>"));
    assert!(
        text.contains(">\nhand_built\n<") || text.contains(">hand_built<"),
        "legend"
    );
    assert!(text.contains("baseline_run"));
    assert!(text.contains("<polyline"));
    // Nothing but the plot is left in the directory (the temp file was renamed).
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

/// A real archive whose returns are all negative (a Pendulum-v1 TD3 run of
/// `qsd.train(env_fn=…)`, the issue-24 config): by default it is scored over
/// [lowest, best] quality, every record counts, "above 60 %" is measured from
/// the lowest, and a range that cannot hold is an error naming the flags.
#[test]
fn negative_returns_are_scored_over_lowest_to_best() {
    let archive = data("pendulum_archive.jsonl");
    let text = std::fs::read_to_string(&archive).unwrap();
    let qualities: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["quality"]
                .as_f64()
                .unwrap()
        })
        .collect();
    let lowest = qualities.iter().copied().fold(f64::INFINITY, f64::min);
    let best = qualities.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    assert!(best < 0.0 && lowest < best, "{qualities:?}");
    let (a, div) = (archive.to_str().unwrap(), data("div_bare.yaml"));
    let div = div.to_str().unwrap();
    let v = json_of(&qsd(&[a, "--diversity", div, "--format", "json"]));
    let intervals = v["intervals"].as_array().unwrap();
    assert_eq!(intervals.len(), 10);
    assert_eq!(intervals[0]["lo"].as_f64().unwrap(), lowest);
    assert_eq!(intervals[9]["hi"].as_f64().unwrap(), best);
    let n: u64 = intervals.iter().map(|i| i["n"].as_u64().unwrap()).sum();
    assert_eq!(n as usize, qualities.len(), "every record is in range");
    let threshold = lowest + 0.6 * (best - lowest) - 1e-9 * (best - lowest);
    let above: f64 = intervals
        .iter()
        .filter(|i| i["lo"].as_f64().unwrap() >= threshold)
        .map(|i| i["div"].as_f64().unwrap())
        .sum();
    assert_eq!(v["qsd_score_above_60"].as_f64().unwrap(), above);
    // The paper's [0, best] is empty here: said with the flags that set it.
    let out = qsd(&[a, "--diversity", div, "--rmin", "0"]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!(
            "need rmin < rmax, got rmin 0 (given) and rmax {best} (the best quality)"
        )) && err.contains("set the range with --rmin and --rmax (qsd.score: rmin=, rmax=)"),
        "{err}"
    );
    // An explicit range scores as given.
    let v = json_of(&qsd(&[
        a,
        "--diversity",
        div,
        "--rmin",
        "-2000",
        "--rmax",
        "0",
        "--format",
        "json",
    ]));
    assert_eq!(v["intervals"][0]["lo"].as_f64().unwrap(), -2000.0);
}
