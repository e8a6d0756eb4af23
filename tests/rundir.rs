//! Issue 10's run-directory reproducers: a fresh run never deletes or
//! overwrites what it did not write, `--overwrite` moves instead of deleting,
//! `--resume` compares the spec's meaning and never creates a path, links
//! are not written through, a killed run's temporary files are cleaned, and
//! `out_dir: ~` is the home directory.

use qsd::train::{self, rundir, Options, TrainError};
use std::path::{Path, PathBuf};

const SPEC: &str =
    "env testbed/tunnel\nbd direction = count(action has RIGHT) / len\nbd row = mean(y) / 4\n";

fn config(out: &Path) -> String {
    format!(
        "env: {{ id: testbed/tunnel, num_envs: 2 }}
bd: t.bd
diversity: {{ measure: mean_pairwise }}
population: 2
total_steps: 256
seed: 3
threads: 1
out_dir: {}
name: r
ppo: {{ rollout_steps: 64, minibatch_size: 64, update_epochs: 1 }}
network: {{ hidden: [8] }}
archive: {{ every: 128, eval_episodes: 1 }}
",
        out.display()
    )
}

struct Setup {
    _tmp: tempfile::TempDir,
    root: PathBuf,
    cfg: PathBuf,
    run: PathBuf,
}

fn setup() -> Setup {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().to_path_buf();
    std::fs::write(root.join("t.bd"), SPEC).unwrap();
    let cfg = root.join("c.yaml");
    std::fs::write(&cfg, config(&root.join("runs"))).unwrap();
    let run = root.join("runs/r");
    Setup {
        _tmp: tmp,
        root,
        cfg,
        run,
    }
}

fn train_with(s: &Setup, opts: &Options) -> Result<train::Summary, TrainError> {
    train::train(&train::load(&s.cfg).unwrap(), opts)
}

fn program(src: &str) -> qsd::ir::Program {
    qsd::lang::check_source(src).program.expect("valid spec")
}

/// A run directory as `qsd train` leaves it before its first resume point.
fn fresh(s: &Setup) {
    let loaded = train::load(&s.cfg).unwrap();
    let p = rundir::prepare_fresh(&s.run, false, &loaded, SPEC.as_bytes(), &program(SPEC));
    drop(p.unwrap());
}

fn listing(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let bytes = std::fs::read(e.path()).unwrap_or_default();
            (e.file_name().to_string_lossy().into_owned(), bytes)
        })
        .collect();
    out.sort();
    out
}

#[test]
fn a_directory_of_unrelated_files_is_refused_and_left_as_it_was() {
    let s = setup();
    std::fs::create_dir_all(&s.run).unwrap();
    for (name, text) in [
        ("archive.jsonl", "my own archive\n"),
        ("metrics.jsonl", "my metrics\n"),
        ("config.yaml", "mine: true\n"),
        ("notes.txt", "keep\n"),
    ] {
        std::fs::write(s.run.join(name), text).unwrap();
    }
    let before = listing(&s.run);
    for overwrite in [false, true] {
        let e = train_with(
            &s,
            &Options {
                overwrite,
                ..Options::default()
            },
        )
        .unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("does not hold a qsd run"), "{msg}");
        assert!(msg.contains("`notes.txt`"), "{msg}");
        assert_eq!(e.exit_code(), 2);
        // Not a byte changed, not a file added (no lock, no ckpt/).
        assert_eq!(listing(&s.run), before);
    }
}

#[test]
fn a_run_is_refused_without_resume_and_overwrite_moves_it_aside() {
    let s = setup();
    let first = train_with(&s, &Options::default()).unwrap();
    assert!(first.finished);
    let archive = std::fs::read(s.run.join("archive.jsonl")).unwrap();
    let e = train_with(&s, &Options::default()).unwrap_err().to_string();
    assert!(
        e.contains("already holds a qsd run")
            && e.contains("--resume")
            && e.contains("--overwrite"),
        "{e}"
    );
    assert_eq!(std::fs::read(s.run.join("archive.jsonl")).unwrap(), archive);
    let again = train_with(
        &s,
        &Options {
            overwrite: true,
            ..Options::default()
        },
    )
    .unwrap();
    assert!(again.finished);
    let old = s.root.join("runs/r.old-1");
    assert_eq!(std::fs::read(old.join("archive.jsonl")).unwrap(), archive);
    assert!(old.join("state/state.json").exists());
    assert!(!old.join("lock").exists());
    // Same config and seed: the new run's archive is the old one's again.
    assert_eq!(std::fs::read(s.run.join("archive.jsonl")).unwrap(), archive);
}

#[test]
fn resume_refuses_a_spec_whose_formulas_changed_and_names_the_bd() {
    let s = setup();
    fresh(&s);
    let loaded = train::load(&s.cfg).unwrap();
    let changed = SPEC.replace("mean(y) / 4", "mean(y) / 5");
    let e = rundir::prepare_resume(&s.run, &loaded, changed.as_bytes(), &program(&changed))
        .unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, TrainError::Spec(_)), "{msg}");
    assert!(
        msg.contains("BD `row` changed") && msg.contains("/ 5"),
        "{msg}"
    );
    assert!(!msg.contains("`direction`"), "{msg}");
    // A comment and a `let` mean the same spec: accepted.
    let same = "env testbed/tunnel\n# edited\nlet right = count(action has RIGHT)\n\
                bd direction = right / len\nbd row = mean(y) / 4\n";
    rundir::prepare_resume(&s.run, &loaded, same.as_bytes(), &program(same)).unwrap();
    // A run made before spec.ir existed is compared through its spec.bd.
    std::fs::remove_file(s.run.join("spec.ir")).unwrap();
    let e = rundir::prepare_resume(&s.run, &loaded, changed.as_bytes(), &program(&changed))
        .unwrap_err();
    assert!(e.to_string().contains("BD `row` changed"), "{e}");
}

#[test]
fn resume_through_train_sees_an_edited_spec_file() {
    let s = setup();
    fresh(&s);
    std::fs::write(s.root.join("t.bd"), SPEC.replace("/ len", "/ (len + 1)")).unwrap();
    let e = train_with(
        &s,
        &Options {
            resume: Some(s.run.clone()),
            ..Options::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("BD `direction` changed"), "{e}");
}

#[test]
fn a_mistyped_resume_path_is_not_created() {
    let s = setup();
    let typo = s.root.join("runz/r");
    let e = train_with(
        &s,
        &Options {
            resume: Some(typo.clone()),
            ..Options::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--resume") && e.contains("runz"), "{e}");
    assert!(!s.root.join("runz").exists());
    // An existing directory that holds no run is refused too, untouched.
    std::fs::create_dir_all(s.root.join("empty")).unwrap();
    let e = train_with(
        &s,
        &Options {
            resume: Some(s.root.join("empty")),
            ..Options::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("holds no qsd run"), "{e}");
    assert!(listing(&s.root.join("empty")).is_empty());
}

#[cfg(unix)]
#[test]
fn a_symlinked_ckpt_is_refused_and_its_target_untouched() {
    let s = setup();
    fresh(&s);
    let elsewhere = s.root.join("elsewhere");
    std::fs::create_dir(&elsewhere).unwrap();
    std::fs::remove_dir(s.run.join("ckpt")).unwrap();
    std::os::unix::fs::symlink(&elsewhere, s.run.join("ckpt")).unwrap();
    let e = train_with(
        &s,
        &Options {
            resume: Some(s.run.clone()),
            ..Options::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("symbolic link") && e.contains("ckpt"), "{e}");
    assert!(listing(&elsewhere).is_empty());
}

#[test]
fn a_killed_runs_temp_files_are_cleaned_at_the_next_start() {
    let s = setup();
    fresh(&s);
    std::fs::create_dir_all(s.run.join("state")).unwrap();
    let orphans = [
        s.run.join(".qsd-tmpA1b2.jsonl"),
        s.run.join("ckpt/.qsd-tmpC3.safetensors"),
        s.run.join("state/.qsd-tmpD4.safetensors"),
    ];
    for p in &orphans {
        std::fs::write(p, "half written").unwrap();
    }
    let resumed = train_with(
        &s,
        &Options {
            resume: Some(s.run.clone()),
            ..Options::default()
        },
    )
    .unwrap();
    assert!(resumed.finished);
    for p in &orphans {
        assert!(!p.exists(), "{} was left", p.display());
    }
}

#[test]
fn a_live_lock_stops_a_second_writer() {
    let s = setup();
    fresh(&s);
    let held = rundir::Lock::acquire(&s.run).unwrap();
    let e = train_with(
        &s,
        &Options {
            resume: Some(s.run.clone()),
            ..Options::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, TrainError::Locked(_)), "{e}");
    drop(held);
}

#[test]
fn out_dir_tilde_is_the_home_directory_not_a_literal_tilde() {
    let s = setup();
    let home = s.root.join("home");
    std::fs::create_dir(&home).unwrap();
    let cwd = s.root.join("cwd");
    std::fs::create_dir(&cwd).unwrap();
    let src = config(Path::new("~/qsd-runs")).replace(
        "bd: t.bd",
        &format!("bd: {}", s.root.join("t.bd").display()),
    );
    std::fs::write(&s.cfg, src).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_qsd"))
        .args(["train", "--quiet"])
        .arg(&s.cfg)
        .env("HOME", &home)
        .current_dir(&cwd)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(home.join("qsd-runs/r/archive.jsonl").exists());
    assert!(!cwd.join("~").exists());
}

/// A fresh start killed before it wrote `config.yaml` leaves only its own
/// files (`lock`, `spec.ir`, `spec.bd`, temporary files, an empty `ckpt/`):
/// the next fresh start takes the directory. A `spec.bd` without `spec.ir`
/// is someone else's file and is refused.
#[test]
fn a_start_killed_before_its_config_can_start_again() {
    let s = setup();
    std::fs::create_dir_all(s.run.join("ckpt")).unwrap();
    std::fs::write(s.run.join("lock"), "4194000\n").unwrap();
    std::fs::write(s.run.join(".qsd-tmpZ9.bd"), "half").unwrap();
    std::fs::write(s.run.join("spec.bd"), "not mine to lose").unwrap();
    let e = train_with(&s, &Options::default()).unwrap_err().to_string();
    assert!(e.contains("`spec.bd`"), "{e}");
    assert_eq!(
        std::fs::read_to_string(s.run.join("spec.bd")).unwrap(),
        "not mine to lose"
    );
    std::fs::write(s.run.join("spec.ir"), "# qsd spec identity\n").unwrap();
    let run = train_with(&s, &Options::default()).unwrap();
    assert!(run.finished);
    assert_eq!(
        std::fs::read_to_string(s.run.join("spec.bd")).unwrap(),
        SPEC
    );
    assert!(!s.run.join(".qsd-tmpZ9.bd").exists());
}
