//! Taking a run directory for a fresh run or a resume, without ever deleting
//! or overwriting what qsd did not write there itself.
//!
//! - A fresh run takes a new or empty directory. A directory that holds a
//!   qsd run is refused (resume it, or `--overwrite`, which renames the old
//!   run to `NAME.old-N/` and deletes nothing); any other non-empty
//!   directory is refused outright.
//! - A resume needs an existing run; it never creates the path it is given,
//!   and it compares the config and the spec's meaning (`spec.ir`).
//! - Either way: the lock is taken before anything is written, symbolic
//!   links among the run's files are refused, and temporary files a killed
//!   run left behind are removed.

use super::lock::{refuse_symlink, Lock};
use super::spec_id;
use crate::fsio::{write_atomic, TMP_PREFIX};
use crate::ir::Program;
use crate::train::config::Loaded;
use crate::train::TrainError;
use std::path::{Path, PathBuf};

/// The files and folders of a run directory, all written by qsd.
const RUN_ENTRIES: &[&str] = &[
    "config.yaml",
    "spec.bd",
    "spec.ir",
    "metrics.jsonl",
    "archive.jsonl",
    "ckpt",
    "state",
    "lock",
];

/// A run directory taken for writing.
#[derive(Debug)]
pub struct Prepared {
    pub dir: PathBuf,
    pub lock: Lock,
    /// Whether the run continues from `state/` (a resume with a resume point).
    pub resume_point: bool,
    /// Where `--overwrite` moved the previous run.
    pub moved_to: Option<PathBuf>,
}

fn io_err(p: &Path, e: std::io::Error) -> TrainError {
    TrainError::Io(format!("{}: {e}", p.display()))
}

/// `out_dir/name` for a fresh run, with a leading `~` expanded from `$HOME`
/// (a literal `./~` directory is never what was meant).
pub fn fresh_path(loaded: &Loaded) -> Result<PathBuf, TrainError> {
    let cfg = &loaded.config;
    let name = cfg.name.clone().unwrap_or_else(|| {
        Path::new(&loaded.file)
            .file_stem()
            .map_or("run".into(), |s| s.to_string_lossy().into_owned())
    });
    let out = expand_home(&cfg.out_dir, std::env::var_os("HOME"))
        .map_err(|m| TrainError::Config(loaded.error_at(&["out_dir"], m)))?;
    Ok(out.join(name))
}

/// Expands a leading `~` or `~/`; `~user` and an unset `$HOME` are errors.
pub fn expand_home(p: &Path, home: Option<std::ffi::OsString>) -> Result<PathBuf, String> {
    let mut parts = p.components();
    let first = parts
        .next()
        .map(|c| c.as_os_str().to_string_lossy().into_owned());
    match first.as_deref() {
        Some("~") => match home.filter(|h| !h.is_empty()) {
            Some(h) => Ok(PathBuf::from(h).join(parts.as_path())),
            None => Err(format!(
                "`{}` starts with `~` but $HOME is not set; write the directory out",
                p.display()
            )),
        },
        Some(f) if f.starts_with('~') => Err(format!(
            "`{}`: `{f}` is not expanded (only `~` and `~/...` are); write the directory out",
            p.display()
        )),
        _ => Ok(p.to_path_buf()),
    }
}

/// What a directory holds, as far as a fresh start cares.
enum Found {
    Missing,
    /// Empty, or only the debris of a start killed before it wrote the
    /// config (its lock, temporary files, empty `ckpt/`, `spec.ir` and the
    /// `spec.bd` written after it).
    Empty,
    Run,
    Foreign(Vec<String>),
}

fn survey(dir: &Path) -> Result<Found, TrainError> {
    let meta = match std::fs::metadata(dir) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Found::Missing),
        Err(e) => return Err(io_err(dir, e)),
    };
    if !meta.is_dir() {
        return Err(TrainError::Io(format!(
            "{} exists and is not a directory; set another `name:` or `out_dir:`",
            dir.display()
        )));
    }
    let is_file =
        |n: &str| std::fs::symlink_metadata(dir.join(n)).is_ok_and(|m| m.file_type().is_file());
    if is_file("config.yaml") && is_file("spec.bd") {
        return Ok(Found::Run);
    }
    let mut foreign = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| io_err(dir, e))? {
        let entry = entry.map_err(|e| io_err(dir, e))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        // `spec.ir` is written first and only by qsd, so with it `spec.bd`
        // is ours too (a start killed before it wrote `config.yaml`).
        let debris = name.starts_with(TMP_PREFIX)
            || name == "lock"
            || name == "spec.ir"
            || (name == "spec.bd" && is_file("spec.ir"))
            || (name == "ckpt" && is_empty_dir(&entry.path()));
        if !debris {
            foreign.push(name);
        }
    }
    foreign.sort();
    Ok(if foreign.is_empty() {
        Found::Empty
    } else {
        Found::Foreign(foreign)
    })
}

fn is_empty_dir(p: &Path) -> bool {
    std::fs::symlink_metadata(p).is_ok_and(|m| m.is_dir())
        && std::fs::read_dir(p).is_ok_and(|mut r| r.next().is_none())
}

/// Where the run stands, for messages: `state/state.json`'s step.
fn resume_step(dir: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(super::state_path(dir)).ok()?;
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()?
        .get("steps")?
        .as_u64()
}

fn foreign_error(dir: &Path, names: &[String]) -> TrainError {
    let shown: Vec<String> = names.iter().take(5).map(|n| format!("`{n}`")).collect();
    let more = names.len().saturating_sub(5);
    TrainError::Io(format!(
        "{} is not empty and does not hold a qsd run (it has {}{}): a fresh run writes only \
         into a new or empty directory, and qsd will not overwrite or delete those files; \
         set another `name:` or `out_dir:`, or move them away",
        dir.display(),
        shown.join(", "),
        if more > 0 {
            format!(" and {more} more")
        } else {
            String::new()
        }
    ))
}

/// Takes `dir` for a fresh run and writes its config, spec and `spec.ir`.
pub fn prepare_fresh(
    dir: &Path,
    overwrite: bool,
    loaded: &Loaded,
    spec: &[u8],
    program: &Program,
) -> Result<Prepared, TrainError> {
    // Surveyed before anything is written (a foreign directory is never
    // touched), and again under the lock, for a starter that raced us.
    let mut moved_to = None;
    match survey(dir)? {
        Found::Foreign(names) => return Err(foreign_error(dir, &names)),
        Found::Run if !overwrite => return Err(run_exists(dir)),
        Found::Run => {
            let to = move_aside(dir)?;
            eprintln!(
                "moved the previous run {} to {}",
                dir.display(),
                to.display()
            );
            moved_to = Some(to);
        }
        Found::Missing => std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?,
        Found::Empty => {}
    }
    let lock = Lock::acquire(dir).map_err(TrainError::Locked)?;
    match survey(dir)? {
        Found::Empty | Found::Missing => {}
        Found::Foreign(names) => return Err(foreign_error(dir, &names)),
        Found::Run => return Err(run_exists(dir)),
    }
    clean_temp_files(dir)?;
    let ckpt = dir.join("ckpt");
    refuse_symlink(&ckpt).map_err(TrainError::Io)?;
    if !ckpt.is_dir() {
        std::fs::create_dir(&ckpt).map_err(|e| io_err(&ckpt, e))?;
    }
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        write_atomic(&p, bytes).map_err(|e| io_err(&p, e))
    };
    write("spec.ir", spec_id::canonical(program).as_bytes())?;
    write("spec.bd", spec)?;
    // Last: `config.yaml` with `spec.bd` is what makes the directory a run.
    write("config.yaml", loaded.src.as_bytes())?;
    Ok(Prepared {
        dir: dir.to_path_buf(),
        lock,
        resume_point: false,
        moved_to,
    })
}

fn run_exists(dir: &Path) -> TrainError {
    let at = match resume_step(dir) {
        Some(s) => format!("its resume point is at step {s}"),
        None => "it has no resume point yet".into(),
    };
    TrainError::Io(format!(
        "{0} already holds a qsd run ({at}): continue it with `--resume {0}`, start over with \
         `--overwrite` (which moves the old run to {0}.old-N, deleting nothing), or set another \
         `name:`",
        dir.display()
    ))
}

/// Renames a run directory to the first free `NAME.old-N` (N = 1, 2, ...),
/// holding its lock so that no live run is moved.
fn move_aside(dir: &Path) -> Result<PathBuf, TrainError> {
    let lock = Lock::acquire(dir).map_err(TrainError::Locked)?;
    let name = dir
        .file_name()
        .map_or("run".into(), |n| n.to_string_lossy().into_owned());
    for n in 1..10_000 {
        let to = dir.with_file_name(format!("{name}.old-{n}"));
        if std::fs::symlink_metadata(&to).is_ok() {
            continue;
        }
        std::fs::rename(dir, &to).map_err(|e| io_err(dir, e))?;
        lock.release_moved(&to);
        std::fs::create_dir(dir).map_err(|e| io_err(dir, e))?;
        return Ok(to);
    }
    Err(TrainError::Io(format!(
        "{}: no free `{name}.old-N` name to move the old run to",
        dir.display()
    )))
}

/// Takes an existing run directory for `--resume`: the config must be the
/// run's and the spec must mean what the run's meant.
pub fn prepare_resume(
    dir: &Path,
    loaded: &Loaded,
    spec: &[u8],
    program: &Program,
) -> Result<Prepared, TrainError> {
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => {
            return Err(TrainError::Io(format!(
                "--resume {}: not a directory",
                dir.display()
            )))
        }
        Err(e) => {
            return Err(TrainError::Io(format!(
                "--resume {}: {e}; give the run directory of an existing run (for a new run, \
                 leave out --resume)",
                dir.display()
            )))
        }
    }
    match survey(dir)? {
        Found::Run => {}
        Found::Empty | Found::Missing => {
            return Err(TrainError::Io(format!(
                "--resume {}: the directory holds no qsd run yet (no `config.yaml`: empty, or a \
                 start killed before it wrote its config); start the run again without --resume",
                dir.display()
            )))
        }
        Found::Foreign(_) => {
            return Err(TrainError::Io(format!(
                "--resume {}: the directory holds no qsd run (no `config.yaml` and `spec.bd`)",
                dir.display()
            )))
        }
    }
    for name in RUN_ENTRIES {
        refuse_symlink(&dir.join(name)).map_err(TrainError::Io)?;
    }
    let lock = Lock::acquire(dir).map_err(TrainError::Locked)?;
    clean_temp_files(dir)?;
    same_config(dir, loaded)?;
    same_spec(dir, spec, program)?;
    let ckpt = dir.join("ckpt");
    if !ckpt.is_dir() {
        std::fs::create_dir(&ckpt).map_err(|e| io_err(&ckpt, e))?;
    }
    let resume_point = super::state_path(dir).exists();
    if !resume_point {
        // Killed before its first resume point: it starts over in place,
        // dropping its own records past step 0.
        for f in ["archive.jsonl", "metrics.jsonl"] {
            super::truncate_jsonl(&dir.join(f), 0).map_err(TrainError::Io)?;
        }
    }
    Ok(Prepared {
        dir: dir.to_path_buf(),
        lock,
        resume_point,
        moved_to: None,
    })
}

fn same_config(dir: &Path, loaded: &Loaded) -> Result<(), TrainError> {
    let path = dir.join("config.yaml");
    let old = std::fs::read_to_string(&path).map_err(|e| io_err(&path, e))?;
    let old = crate::train::config::parse(&old, &path.display().to_string(), loaded.dir.clone())
        .map_err(TrainError::Config)?;
    if old.config != loaded.config {
        return Err(TrainError::Io(format!(
            "{} differs from {}: resume with the run's own config",
            loaded.file,
            path.display()
        )));
    }
    Ok(())
}

/// Compares the spec's canonical form with the run's `spec.ir` (or, for a
/// run made before `spec.ir` existed, with its `spec.bd` checked again).
fn same_spec(dir: &Path, spec: &[u8], program: &Program) -> Result<(), TrainError> {
    let ir_path = dir.join("spec.ir");
    let old = match std::fs::read_to_string(&ir_path) {
        Ok(text) => Some(text),
        Err(_) => {
            let bd = dir.join("spec.bd");
            let bytes = std::fs::read(&bd).map_err(|e| io_err(&bd, e))?;
            match crate::lang::check_bytes(&bytes).program {
                Some(p) => Some(spec_id::canonical(&p)),
                None if bytes == spec => return Ok(()),
                None => None,
            }
        }
    };
    let new = spec_id::canonical(program);
    let diffs = match &old {
        Some(old) => spec_id::differences(old, &new),
        None => vec!["the run's spec.bd no longer checks".into()],
    };
    if diffs.is_empty() {
        return Ok(());
    }
    Err(TrainError::Spec(format!(
        "the spec differs from the one {} was trained with, so one archive would mix two \
         definitions:\n{}\nresume with the run's own spec ({}), or start a new run",
        dir.display(),
        diffs
            .iter()
            .map(|d| format!("  - {d}"))
            .collect::<Vec<_>>()
            .join("\n"),
        dir.join("spec.bd").display()
    )))
}

/// Removes the temporary files (`.qsd-tmp*`) that a run killed mid-write
/// left in the run directory, `ckpt/` and `state/`; called under the lock,
/// so no live writer owns them.
pub fn clean_temp_files(dir: &Path) -> Result<usize, TrainError> {
    let mut removed = 0;
    for sub in [dir.to_path_buf(), dir.join("ckpt"), dir.join("state")] {
        let Ok(entries) = std::fs::read_dir(&sub) else {
            continue;
        };
        for entry in entries.flatten() {
            let temp = entry.file_name().to_string_lossy().starts_with(TMP_PREFIX);
            let file = entry.file_type().is_ok_and(|t| !t.is_dir());
            if temp && file {
                std::fs::remove_file(entry.path()).map_err(|e| io_err(&entry.path(), e))?;
                removed += 1;
            }
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn home_is_expanded_and_tilde_user_refused() {
        let home = Some(std::ffi::OsString::from("/home/u"));
        assert_eq!(
            expand_home(Path::new("~"), home.clone()).unwrap(),
            PathBuf::from("/home/u")
        );
        assert_eq!(
            expand_home(Path::new("~/runs"), home.clone()).unwrap(),
            PathBuf::from("/home/u/runs")
        );
        assert_eq!(
            expand_home(Path::new("runs/~"), home.clone()).unwrap(),
            PathBuf::from("runs/~")
        );
        assert!(expand_home(Path::new("~bob/x"), home).is_err());
        let e = expand_home(Path::new("~/x"), None).unwrap_err();
        assert!(e.contains("HOME"), "{e}");
    }

    #[test]
    fn temp_files_are_removed_and_nothing_else() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("ckpt")).unwrap();
        std::fs::write(d.path().join(".qsd-tmpAbc.json"), "x").unwrap();
        std::fs::write(d.path().join("ckpt/.qsd-tmpX.safetensors"), "x").unwrap();
        std::fs::write(d.path().join("ckpt/a0_s1.safetensors"), "x").unwrap();
        std::fs::write(d.path().join("notes.txt"), "x").unwrap();
        assert_eq!(clean_temp_files(d.path()).unwrap(), 2);
        assert!(d.path().join("ckpt/a0_s1.safetensors").exists());
        assert!(d.path().join("notes.txt").exists());
    }
}
