//! Files replaced atomically: the one writer every stage uses, so that a
//! kill at any moment leaves either the old file or the new one, never a
//! torn one.

use std::fs::File;
use std::io::{self, Write};
use std::path::Path;

/// The prefix of every temporary file qsd creates next to its target.
pub const TMP_PREFIX: &str = ".qsd-tmp";

/// Writes `bytes` to `path` through a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_atomic_with(path, "", |file, _| file.write_all(bytes))
}

/// Replaces `path` with what `write` puts into a temporary file beside it
/// (given both as an open file and as a path, for writers that take a path),
/// then syncs and renames it over `path`.
///
/// The result keeps the permissions of the file it replaces, or gets 0644 when
/// new, on Unix (temporary files are created 0600, which would make a plot or
/// archive unreadable to anyone else).
pub fn write_atomic_with(
    path: &Path,
    suffix: &str,
    write: impl FnOnce(&mut File, &Path) -> io::Result<()>,
) -> io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut builder = tempfile::Builder::new();
    builder.prefix(TMP_PREFIX).suffix(suffix);
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(match std::fs::metadata(path) {
            Ok(m) => m.permissions(),
            Err(_) => std::fs::Permissions::from_mode(0o644),
        });
    }
    let mut tmp = builder.tempfile_in(dir)?;
    let tmp_path = tmp.path().to_path_buf();
    write(tmp.as_file_mut(), &tmp_path)?;
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}
