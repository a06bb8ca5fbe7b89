//! Atomic file output: a file is either complete or absent, never half-written.

pub(crate) mod staging;

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Writes a file through `write` into a temporary file beside `path`, then renames it into place.
///
/// If `write` fails, the temporary file is removed and `path` is left untouched. Missing
/// parent folders are created. The new file gets the permissions of the file it replaces, or
/// `rw-r--r--` for a new file (not the temporary file's owner-only mode).
/// A file at a symbolic link is written at the link's target (the link stays); a path that is
/// a directory, a device or a FIFO is refused ([`output_target`]), before `write` runs.
pub fn write_atomic(path: &Path, write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let target = output_target(path)?;
    let path = target.as_path();
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.exists() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let mut builder = tempfile::Builder::new();
    builder.prefix(".regcloth-").suffix(".tmp");
    let permissions = match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Some(m.permissions()),
        _ => default_permissions(),
    };
    if let Some(p) = permissions {
        builder.permissions(p);
    }
    let mut tmp = builder.tempfile_in(dir).map_err(|e| Error::io(dir, e))?;
    {
        let mut buffered = std::io::BufWriter::new(tmp.as_file_mut());
        write(&mut buffered).map_err(|e| Error::io(path, e))?;
        buffered.flush().map_err(|e| Error::io(path, e))?;
    }
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// The file that writing `path` atomically replaces: `path` itself where it is a regular file
/// or does not exist yet, the file a symbolic link points to (replacing the link itself would
/// leave its target stale). Anything else (a directory, a device, a FIFO, a dangling link) is an
/// error naming the path, so that a command can check its outputs before it runs.
pub fn output_target(path: &Path) -> Result<std::path::PathBuf> {
    let not_a_file = |what: &str| {
        Error::io(path, std::io::Error::other(format!("{what}, not a regular file: choose a file path to write")))
    };
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(path.to_path_buf()),
        Err(e) => Err(Error::io(path, e)),
        Ok(m) if m.file_type().is_symlink() => match std::fs::canonicalize(path) {
            Ok(real) if real.is_file() => Ok(real),
            Ok(real) if !real.exists() => Ok(real),
            Ok(_) => Err(not_a_file("a link to something")),
            Err(_) => Err(not_a_file("a dangling symbolic link")),
        },
        Ok(m) if m.is_file() => Ok(path.to_path_buf()),
        Ok(m) if m.is_dir() => Err(not_a_file("a directory")),
        Ok(_) => Err(not_a_file("a device, FIFO or socket")),
    }
}

#[cfg(unix)]
pub(crate) fn default_permissions() -> Option<std::fs::Permissions> {
    use std::os::unix::fs::PermissionsExt;
    Some(std::fs::Permissions::from_mode(0o644))
}

#[cfg(not(unix))]
pub(crate) fn default_permissions() -> Option<std::fs::Permissions> {
    None
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    write_atomic(path, |w| w.write_all(bytes))
}

/// Reads a whole text file, mapping the error to one that names the path.
pub fn read_to_string(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}
