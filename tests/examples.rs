//! Every training config in examples/ parses, and every spec one names
//! passes `qsd check --deny-warnings` (a warning there is a training run that
//! can stop on `bd::non-finite`, or a BD whose range the spec misstates).
//! The guarded Atari spec agrees with Table 8 as written wherever that is
//! finite.

use std::path::{Path, PathBuf};
use std::process::Command;

fn examples() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("examples/")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "yaml"))
        .collect();
    v.sort();
    v
}

#[test]
fn every_example_parses_and_its_spec_passes_deny_warnings() {
    let all = examples();
    // The paper's tasks that have a config.
    for task in [
        "ms_pacman",
        "river_raid",
        "fishing_derby",
        "ice_hockey",
        "boxing",
        "hopper",
        "hopper_td3",
        "walker2d_td3",
        "humanoid_td3",
        "hopper_qd_pg",
        "hopper_edo_cs",
        "walker2d_qd_pg",
        "walker2d_edo_cs",
    ] {
        assert!(
            all.iter().any(|p| p.file_stem().is_some_and(|s| s == task)),
            "examples/{task}.yaml is missing"
        );
    }
    for cfg in &all {
        let loaded = qsd::train::load(cfg).unwrap_or_else(|e| panic!("{}: {e}", cfg.display()));
        let spec = loaded.bd_path();
        let out = Command::new(env!("CARGO_BIN_EXE_qsd"))
            .args(["check", "--deny-warnings"])
            .arg(&spec)
            .output()
            .expect("run qsd");
        assert!(
            out.status.success(),
            "{} trains with {}, which fails `qsd check --deny-warnings`:\n{}",
            cfg.display(),
            spec.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

fn eval(spec: &str, traj: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_qsd"))
        .arg("eval")
        .arg(
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("bd_specs")
                .join(spec),
        )
        .arg(traj)
        .args(["--format", "json"])
        .output()
        .expect("run qsd")
}

fn episodes(out: &std::process::Output) -> Vec<Vec<f64>> {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    v["episodes"]
        .as_array()
        .expect("episodes")
        .iter()
        .map(|e| {
            e.as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_f64().expect("number"))
                .collect()
        })
        .collect()
}

#[test]
fn the_guarded_atari_spec_equals_table_8_where_it_is_finite() {
    let d = tempfile::tempdir().expect("tempdir");
    // Every count of Table 8 is at least 1 in these episodes.
    let full = d.path().join("full.jsonl");
    std::fs::write(
        &full,
        concat!(
            r#"{"action": ["LEFT", "RIGHT", "UP", "DOWN", "FIRE", "FIRE", "UPLEFT", "NOOP"]}"#,
            "\n",
            r#"{"action": ["DOWNRIGHTFIRE", "LEFTFIRE", "LEFTFIRE", "UPRIGHT", "NOOP", "NOOP", "UP", "LEFT", "LEFT", "RIGHT"]}"#,
            "\n"
        ),
    )
    .expect("write");
    let paper = episodes(&eval("atari.bd", &full));
    let guarded = episodes(&eval("atari_train.bd", &full));
    assert_eq!(paper.len(), 2);
    for (p, g) in paper.iter().zip(&guarded) {
        for (a, b) in p.iter().zip(g) {
            assert!((a - b).abs() <= 1e-12, "{p:?} vs {g:?}");
        }
    }
    // No LEFT and no action change: Table 8 is -inf (an error), the guarded
    // spec counts one of each. By hand: 4 steps of UP, 0 DOWN, 0 RIGHT.
    let none = d.path().join("none.jsonl");
    std::fs::write(&none, r#"{"action": ["UP", "UP", "UP", "UP"]}"#).expect("write");
    let out = eval("atari.bd", &none);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("non-finite"));
    let g = &episodes(&eval("atari_train.bd", &none))[0];
    let want = [
        4.0 / 900.0 / 3.0,
        0.0,
        ((15.0f64).ln() - 4.0f64.ln()) / 15.0,
        0.0,
        4.0f64.ln() / 15.0,
    ];
    for (a, b) in g.iter().zip(want) {
        assert!((a - b).abs() <= 1e-12, "{g:?} vs {want:?}");
    }
}
