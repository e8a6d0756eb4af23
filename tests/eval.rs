//! `qsd eval`: exact BD values on trajectory files, checked against an
//! independent NumPy computation of the paper's formulas, and its errors.

use qsd::traj::{Column, ColumnData, TrajSet};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

fn qsd(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(args)
        .output()
        .expect("qsd runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}
fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn atari_bds_match_table_8_computed_by_numpy() {
    let out = qsd(&[
        "eval",
        "bd_specs/atari.bd",
        "tests/data/atari_eval.npz",
        "--format",
        "json",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let got: serde_json::Value = serde_json::from_str(&stdout(&out)).unwrap();
    let want: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string("tests/data/atari_eval_expected.json").unwrap(),
    )
    .unwrap();
    assert_eq!(got["bds"], want["bds"]);
    let (g, w) = (
        got["episodes"].as_array().unwrap(),
        want["episodes"].as_array().unwrap(),
    );
    assert_eq!(g.len(), w.len());
    for (e, (gr, wr)) in g.iter().zip(w).enumerate() {
        for (j, (x, y)) in gr
            .as_array()
            .unwrap()
            .iter()
            .zip(wr.as_array().unwrap())
            .enumerate()
        {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-12 * y.abs().max(1.0),
                "episode {e} bd {j}: {x} vs {y}"
            );
        }
    }
    // The mean row is the mean of the episodes.
    let mean = got["mean"].as_array().unwrap();
    let first = mean[0].as_f64().unwrap();
    let avg = g.iter().map(|r| r[0].as_f64().unwrap()).sum::<f64>() / g.len() as f64;
    assert!((first - avg).abs() < 1e-15);
}

#[test]
fn table_and_csv_formats_expand_vector_bds() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("v.bd");
    std::fs::write(
        &spec,
        "streams { v: vector(2) }\nbd m = mean(v)\nbd n = len\n",
    )
    .unwrap();
    let traj = dir.path().join("t.npz");
    write(
        &traj,
        &[2, 1],
        vec![("v", 2, ColumnData::F64(vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))],
    );
    let out = qsd(&[
        "eval",
        spec.to_str().unwrap(),
        traj.to_str().unwrap(),
        "--format",
        "csv",
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(
        stdout(&out),
        "episode,m[0],m[1],n\n0,2,3,2\n1,5,6,1\nmean,3.5,4.5,1.5\n"
    );
    let out = qsd(&["eval", spec.to_str().unwrap(), traj.to_str().unwrap()]);
    let table = stdout(&out);
    assert!(table.lines().next().unwrap().contains("m[0]"), "{table}");
    assert!(table.contains("mean"), "{table}");
}

fn write(path: &Path, lengths: &[usize], streams: Vec<(&str, usize, ColumnData)>) {
    let mut columns = BTreeMap::new();
    for (name, width, data) in streams {
        columns.insert(name.to_string(), Column { width, data });
    }
    qsd::traj::write_npz(
        path,
        &TrajSet {
            episode_lengths: lengths.to_vec(),
            columns,
        },
    )
    .unwrap();
}

#[test]
fn a_non_finite_bd_names_the_bd_the_episode_and_the_sub_expression() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("t.npz");
    // Episode 1 never moves LEFT: left_right = log(0 / ...) = -inf.
    let actions = vec![4, 3, 1, 2, 5, 3, 3, 2, 5, 1];
    write(
        &traj,
        &[5, 5],
        vec![
            ("action", 1, ColumnData::I64(actions)),
            ("reward", 1, ColumnData::F64(vec![0.0; 10])),
        ],
    );
    let out = qsd(&["eval", "bd_specs/atari.bd", traj.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("bd::non-finite"), "{err}");
    assert!(
        err.contains("BD `left_right` is NaN or infinite on episode 1"),
        "{err}"
    );
    // The span is the `log(...)` call of `bd left_right` in the spec.
    let spec = std::fs::read_to_string("bd_specs/atari.bd").unwrap();
    let line = 1 + spec
        .lines()
        .position(|l| l.starts_with("bd left_right"))
        .unwrap();
    assert!(err.contains(&format!("atari.bd:{line}:17")), "{err}");
}

#[test]
fn a_filter_that_selects_nothing_is_a_located_error() {
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("s.bd");
    std::fs::write(
        &spec,
        "streams { r: number }\nbd late = mean(r where t >= 3)\n",
    )
    .unwrap();
    let traj = dir.path().join("t.npz");
    write(
        &traj,
        &[4, 2],
        vec![("r", 1, ColumnData::F64(vec![1.0; 6]))],
    );
    let out = qsd(&["eval", spec.to_str().unwrap(), traj.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("bd::no-steps"), "{err}");
    assert!(err.contains("on episode 1"), "{err}");
}

#[test]
fn bad_trajectories_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.npz");
    write(
        &missing,
        &[3],
        vec![("reward", 1, ColumnData::F64(vec![0.0; 3]))],
    );
    let out = qsd(&["eval", "bd_specs/atari.bd", missing.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("`action`"), "{}", stderr(&out));

    let bad_id = dir.path().join("bad_id.npz");
    write(
        &bad_id,
        &[2, 2],
        vec![
            ("action", 1, ColumnData::I64(vec![0, 1, 2, 18])),
            ("reward", 1, ColumnData::F64(vec![0.0; 4])),
        ],
    );
    let out = qsd(&["eval", "bd_specs/atari.bd", bad_id.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("18") && err.contains("episode 1"), "{err}");

    let out = qsd(&["eval", "bd_specs/atari.bd", "no/such/file.npz"]);
    assert_eq!(out.status.code(), Some(2));
    let out = qsd(&["eval", "no/such/spec.bd", "tests/data/atari_eval.npz"]);
    assert_eq!(out.status.code(), Some(2));
}
