//! Atomic file output: a file is either complete or absent, never half-written.
//!
//! # Temporary files
//!
//! A file is first written to a temporary file beside its target, named after it:
//! `.NAME.regcloth-PID.tmp` for the target `NAME` written by process `PID` (a second one of
//! the same process gets a random suffix, `.NAME.regcloth-PID-XXXXXX.tmp`). Only the final rename makes the target appear. A
//! process that is killed (SIGKILL, a power cut) cannot remove its temporary file, so the name
//! says what it belongs to and who wrote it: the next write to the same target removes every
//! such file whose process no longer runs ([`remove_stale_temporaries`]; on systems without
//! `/proc` nothing is removed, as a live writer cannot be told from a dead one). Named files
//! were chosen over Linux's unnamed `O_TMPFILE` + `linkat` because they work on every file
//! system and platform, and because a staged set of files ([`Staging`]) must exist under some
//! name until it is committed.
//!
//! # Checking outputs before the work
//!
//! [`check_output`] and [`check_output_dir`] tell, before a command runs, whether a path can
//! be written: the target must be a regular file or absent, and the nearest existing folder
//! above it must accept a new file (checked by creating and removing a probe file, which also
//! catches read-only mounts, `/proc` and folders whose permissions refuse the user).

pub(crate) mod staging;

pub use staging::Staging;

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The marker between a target's name and the writer's process id in a temporary file's name.
const MARK: &str = ".regcloth-";
/// The ending of a temporary file's name.
const TEMP_END: &str = ".tmp";
/// The ending of the name of a backup kept while a [`Staging`] commits.
const BACKUP_END: &str = ".bak";
/// Longest part of a target's name kept in its temporary file's name, bytes (file names are
/// limited to 255 bytes on most file systems).
const NAME_KEPT: usize = 200;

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
    let dir = folder_of(path);
    if !dir.exists() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let mut tmp = temp_file_for(path)?;
    {
        let mut buffered = std::io::BufWriter::new(tmp.as_file_mut());
        write(&mut buffered).map_err(|e| Error::io(path, e))?;
        buffered.flush().map_err(|e| Error::io(path, e))?;
    }
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// The folder of `path` (`.` for a bare file name).
pub(crate) fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// The start of the names of `target`'s temporary files, in its folder.
fn temp_prefix(target: &Path) -> String {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let mut end = name.len().min(NAME_KEPT);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    format!(".{}{MARK}", &name[..end])
}

/// A new temporary file beside `target`, `.NAME.regcloth-PID.tmp`, with the permissions the
/// target will get; stale temporaries of the same target are removed first.
pub(crate) fn temp_file_for(target: &Path) -> Result<tempfile::NamedTempFile> {
    temp_ending(target, TEMP_END)
}

/// A new backup name beside `target` (a placeholder file), `.NAME.regcloth-PID.bak`.
pub(crate) fn backup_file_for(target: &Path) -> Result<tempfile::NamedTempFile> {
    temp_ending(target, BACKUP_END)
}

fn temp_ending(target: &Path, ending: &str) -> Result<tempfile::NamedTempFile> {
    let dir = folder_of(target);
    remove_stale_temporaries(target);
    let permissions = match std::fs::metadata(target) {
        Ok(m) if m.is_file() => Some(m.permissions()),
        _ => default_permissions(),
    };
    let own = format!("{}{}", temp_prefix(target), std::process::id());
    let make = |random: usize| {
        let mut builder = tempfile::Builder::new();
        let prefix = if random == 0 { own.clone() } else { format!("{own}-") };
        builder.prefix(&prefix).suffix(ending).rand_bytes(random);
        if let Some(p) = &permissions {
            builder.permissions(p.clone());
        }
        builder.tempfile_in(dir)
    };
    match make(0) {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => make(6),
        other => other,
    }
    .map_err(|e| Error::io(dir, e))
}

/// Removes the temporary and backup files of `target` (`.NAME.regcloth-PID….tmp`) left by a
/// process that no longer runs; returns how many were removed. Files of running processes,
/// and every file where process ids cannot be looked up (no `/proc`), are kept.
pub fn remove_stale_temporaries(target: &Path) -> usize {
    if !Path::new("/proc/self").exists() {
        return 0;
    }
    let Ok(entries) = std::fs::read_dir(folder_of(target)) else {
        return 0;
    };
    let prefix = temp_prefix(target);
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(rest) = name.strip_prefix(prefix.as_str()) else { continue };
        let Some(rest) = rest.strip_suffix(TEMP_END).or_else(|| rest.strip_suffix(BACKUP_END)) else { continue };
        let pid = rest.split('-').next().unwrap_or("");
        let Ok(pid) = pid.parse::<u32>() else { continue };
        if pid == std::process::id() || Path::new("/proc").join(pid.to_string()).exists() {
            continue;
        }
        if entry.file_type().is_ok_and(|t| t.is_file()) && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// The file that writing `path` atomically replaces: `path` itself where it is a regular file
/// or does not exist yet, the file a symbolic link points to (replacing the link itself would
/// leave its target stale). Anything else (a directory, a device, a FIFO, a dangling link) is an
/// error naming the path, so that a command can check its outputs before it runs.
pub fn output_target(path: &Path) -> Result<PathBuf> {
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

/// Checks, before any work, that the file `path` can be written: it is a regular file or
/// absent ([`output_target`]) and its folder (or, where that does not exist yet, the nearest
/// folder above it, in which the missing ones will be created) accepts a new file. Writes and
/// removes one probe file. Returns the file that will be written.
pub fn check_output(path: &Path) -> Result<PathBuf> {
    let target = output_target(path)?;
    check_folder(path, folder_of(&target))?;
    Ok(target)
}

/// Checks, before any work, that files can be written inside the folder `dir`: it is a folder
/// or absent, and the nearest existing folder accepts a new file (see [`check_output`]).
pub fn check_output_dir(dir: &Path) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(Error::io(dir, std::io::Error::other("not a folder: choose a folder to write the files in")));
    }
    check_folder(dir, dir)
}

/// The nearest existing folder at or above `dir` must accept a new file; errors name `path`.
fn check_folder(path: &Path, dir: &Path) -> Result<()> {
    let mut existing = dir;
    while !existing.exists() {
        match existing.parent() {
            Some(p) if !p.as_os_str().is_empty() => existing = p,
            _ => {
                existing = Path::new(".");
                break;
            }
        }
    }
    let refuse = |why: String| Error::io(path, std::io::Error::other(why));
    if !existing.is_dir() {
        return Err(refuse(format!("{} is not a folder, so nothing can be written below it", existing.display())));
    }
    let probe = existing.join(format!(".regcloth-probe-{}", std::process::id()));
    match std::fs::OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(refuse(format!(
            "cannot create a file in the folder {} ({e}): choose a writable folder",
            existing.display()
        ))),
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

/// Reads a whole text file, mapping the error to one that names the path; a file that is not
/// UTF-8 text is refused with the offset of its first bad byte.
pub fn read_to_string(path: &Path) -> Result<String> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    String::from_utf8(bytes).map_err(|e| {
        let offset = e.utf8_error().valid_up_to();
        let message = format!("not UTF-8 text: invalid byte at offset {offset}");
        Error::io(path, std::io::Error::new(std::io::ErrorKind::InvalidData, message))
    })
}
