//! `RUN/lock`: one writer per run directory, taken with an OS file lock.
//!
//! The lock is `flock` on the file (std's `File::try_lock`), so the kernel
//! releases it when its holder dies (`kill -9` included) and there is no
//! read-pid/check/unlink step in which two starters could both win. The pid
//! written into the file is for the error message only.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Holds `RUN/lock` for the life of the run.
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    /// Holds the OS lock; closed (unlocked) when the `Lock` drops.
    _file: File,
}

impl Lock {
    /// Takes the lock; one held by a live process is an error naming its
    /// pid. A lock file left by a dead writer holds no OS lock and is reused.
    pub fn acquire(dir: &Path) -> Result<Lock, String> {
        let path = dir.join("lock");
        let err = |e: std::io::Error| format!("{}: {e}", path.display());
        // A releasing writer unlinks the file while it still holds the OS
        // lock; whoever locked that unlinked file retries on the new one.
        for _ in 0..16 {
            refuse_symlink(&path)?;
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(err)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(std::fs::TryLockError::WouldBlock) => {
                    let mut text = String::new();
                    let _ = file.read_to_string(&mut text);
                    let pid = text.trim();
                    return Err(format!(
                        "{} is locked by another writer (pid {}): a run is active there; \
                         wait for it to finish or stop it",
                        dir.display(),
                        if pid.is_empty() { "?" } else { pid }
                    ));
                }
                Err(std::fs::TryLockError::Error(e)) => return Err(err(e)),
            }
            if !same_file(&file, &path) {
                continue;
            }
            file.set_len(0).map_err(err)?;
            file.rewind().map_err(err)?;
            writeln!(file, "{}", std::process::id()).map_err(err)?;
            return Ok(Lock { path, _file: file });
        }
        Err(format!("{}: could not take the lock", path.display()))
    }

    /// The directory moved (`--overwrite` moves an old run aside while
    /// holding its lock): releases the lock at its new place.
    pub(super) fn release_moved(mut self, new_dir: &Path) {
        self.path = new_dir.join("lock");
        // Drop unlinks the file at its new place, then unlocks.
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // Unlinked while still locked: see `acquire`.
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Refuses a symbolic link where qsd writes: it would write through it.
pub(super) fn refuse_symlink(path: &Path) -> Result<(), String> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(format!(
            "{} is a symbolic link: qsd does not write through links in a run directory \
             (replace it by a real file or directory)",
            path.display()
        )),
        _ => Ok(()),
    }
}

#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &File, path: &Path) -> bool {
    path.exists()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn a_live_lock_excludes_and_a_dead_ones_file_is_reused() {
        let d = tempfile::tempdir().unwrap();
        let a = Lock::acquire(d.path()).unwrap();
        let e = Lock::acquire(d.path()).unwrap_err();
        assert!(e.contains("locked by another writer"), "{e}");
        assert!(e.contains(&std::process::id().to_string()), "{e}");
        drop(a);
        assert!(!d.path().join("lock").exists());
        // A lock file left by a process killed with -9 holds no OS lock.
        std::fs::write(d.path().join("lock"), "4194000\n").unwrap();
        let b = Lock::acquire(d.path()).unwrap();
        let pid = std::fs::read_to_string(d.path().join("lock")).unwrap();
        assert_eq!(pid.trim(), std::process::id().to_string());
        drop(b);
    }

    /// Many starters racing on one directory (with a stale lock file to
    /// begin with, and every holder unlinking it on release): never two
    /// holders at once, and every round has a winner.
    #[test]
    fn racing_starters_never_share_the_lock() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join("lock"), "4194000\n").unwrap();
        let holders = AtomicUsize::new(0);
        let max = AtomicUsize::new(0);
        let wins = AtomicUsize::new(0);
        std::thread::scope(|s| {
            for _ in 0..8 {
                s.spawn(|| {
                    for _ in 0..200 {
                        if let Ok(lock) = Lock::acquire(d.path()) {
                            let now = holders.fetch_add(1, Ordering::SeqCst) + 1;
                            max.fetch_max(now, Ordering::SeqCst);
                            wins.fetch_add(1, Ordering::SeqCst);
                            std::thread::yield_now();
                            holders.fetch_sub(1, Ordering::SeqCst);
                            drop(lock);
                        }
                    }
                });
            }
        });
        assert_eq!(max.load(Ordering::SeqCst), 1);
        assert!(wins.load(Ordering::SeqCst) > 0);
    }

    #[cfg(unix)]
    #[test]
    fn a_symlinked_lock_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("elsewhere");
        std::fs::write(&target, "keep me").unwrap();
        std::os::unix::fs::symlink(&target, d.path().join("lock")).unwrap();
        let e = Lock::acquire(d.path()).unwrap_err();
        assert!(e.contains("symbolic link"), "{e}");
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep me");
    }
}
