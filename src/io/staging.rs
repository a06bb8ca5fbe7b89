//! All-or-nothing output of several files (a data set and its sidecar, or several data sets).
//!
//! [`crate::io::write_atomic`] makes one file complete or absent. A data set is two files (the
//! samples and their JSON sidecar), and `regcloth generate` writes one pair per stiffness: a
//! failure half-way must leave none of them, or `regcloth fit` would later meet a data file
//! without its sidecar (or an old sidecar beside new data). [`Staging`] does it in three
//! phases:
//!
//! 1. **check** ([`Staging::new`]): every target must be a regular file or absent, and listed
//!    once; nothing is written yet;
//! 2. **stage** ([`Staging::stage`]): each file is written completely to a temporary file in
//!    its target's folder (so that the final rename stays on one file system). A failure here
//!    (a full disk, an unwritable folder) removes the temporary files and any folder created
//!    for them: the targets were never touched;
//! 3. **commit** ([`Staging::commit`]): the temporary files are renamed onto their targets.
//!    A target that already exists is first hard-linked (or, where links are not supported,
//!    copied) to a backup name, so that if a later rename fails the files already renamed are
//!    rolled back: new files are removed and replaced ones get their old contents back. Renames
//!    in one folder do not fail in practice, so this is the rare path; it is there so that the
//!    promise "all or nothing" holds without exceptions a user could meet.
//!
//! Staging every file first (rather than writing the targets one by one and deleting them on
//! failure) is the robust choice: a failure while writing, the likely one, never touches a
//! target, existing files are never lost, and no reader ever sees a half-written file.

//!
//! A command whose outputs are only known as it goes (a trajectory, then pictures) starts from
//! [`Staging::empty`] and adds each target as it stages it ([`Staging::stage_file`]); dropping
//! a staging that was not committed (an error, an interruption) removes what it staged.

use super::folder_of;
use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use tempfile::NamedTempFile;

/// Files written all together or not at all. See the module documentation.
#[derive(Debug)]
pub struct Staging {
    targets: Vec<PathBuf>,
    staged: Vec<NamedTempFile>,
    /// Folders this staging created (deepest last), removed again if it fails.
    created_dirs: Vec<PathBuf>,
    committed: bool,
}

impl Staging {
    /// Checks the targets (phase 1): each must be absent or a regular file, and not listed
    /// twice. Writes nothing.
    pub fn new(targets: Vec<PathBuf>) -> Result<Self> {
        // A link's target is what gets written, as in `write_atomic`.
        let targets = targets.iter().map(|t| super::output_target(t)).collect::<Result<Vec<_>>>()?;
        for (n, t) in targets.iter().enumerate() {
            if targets[..n].contains(t) {
                return Err(Error::io(t, std::io::Error::other("would be written twice by this command")));
            }
        }
        Ok(Staging { targets, staged: Vec::new(), created_dirs: Vec::new(), committed: false })
    }

    /// A staging with no targets yet, for [`Staging::stage_file`].
    #[must_use]
    pub fn empty() -> Self {
        Staging { targets: Vec::new(), staged: Vec::new(), created_dirs: Vec::new(), committed: false }
    }

    /// How many files are staged.
    #[must_use]
    pub fn len(&self) -> usize {
        self.staged.len()
    }

    /// True when nothing is staged.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.staged.is_empty()
    }

    /// Adds the target `path` (checked as [`Staging::new`] checks its targets) after those
    /// staged so far, and stages its contents at once.
    pub fn stage_file(&mut self, path: &Path, write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
        assert_eq!(self.staged.len(), self.targets.len(), "stage_file after every listed target is staged");
        let target = super::output_target(path)?;
        if self.targets.contains(&target) {
            return Err(Error::io(&target, std::io::Error::other("would be written twice by this command")));
        }
        self.targets.push(target);
        let staged = self.stage(write);
        if staged.is_err() {
            self.targets.pop();
        }
        staged
    }

    /// Writes the next target's contents to a temporary file beside it (phase 2). Targets are
    /// staged in the order given to [`Staging::new`].
    pub fn stage(&mut self, write: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
        let path = self.targets.get(self.staged.len()).expect("one stage call per target").clone();
        let dir = folder_of(&path).to_path_buf();
        self.create_dir(&dir)?;
        let mut tmp = super::temp_file_for(&path)?;
        {
            let mut buffered = std::io::BufWriter::new(tmp.as_file_mut());
            write(&mut buffered).map_err(|e| Error::io(&path, e))?;
            buffered.flush().map_err(|e| Error::io(&path, e))?;
        }
        self.staged.push(tmp);
        Ok(())
    }

    /// Creates `dir` and its missing parents, remembering which it created.
    fn create_dir(&mut self, dir: &Path) -> Result<()> {
        let mut missing = Vec::new();
        let mut d = Some(dir);
        while let Some(p) = d.filter(|p| !p.as_os_str().is_empty() && !p.exists()) {
            missing.push(p.to_path_buf());
            d = p.parent();
        }
        for p in missing.into_iter().rev() {
            std::fs::create_dir(&p).map_err(|e| Error::io(&p, e))?;
            self.created_dirs.push(p);
        }
        Ok(())
    }

    /// Renames every staged file onto its target (phase 3); on a failure, undoes the renames
    /// already done and returns the error.
    pub fn commit(mut self) -> Result<()> {
        assert_eq!(self.staged.len(), self.targets.len(), "every target is staged before the commit");
        let staged = std::mem::take(&mut self.staged);
        // (target, backup of its old contents if it existed)
        let mut done: Vec<(PathBuf, Option<tempfile::TempPath>)> = Vec::new();
        let mut failure = None;
        for (tmp, target) in staged.into_iter().zip(self.targets.clone()) {
            let backup = match backup(&target) {
                Ok(b) => b,
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            };
            match tmp.persist(&target) {
                Ok(_) => done.push((target, backup)),
                Err(e) => {
                    failure = Some(Error::io(&target, e.error));
                    break;
                }
            }
        }
        let Some(err) = failure else {
            self.committed = true;
            return Ok(()); // the backups are deleted as they drop
        };
        for (target, backup) in done.into_iter().rev() {
            match backup {
                Some(b) => {
                    let _ = b.persist(&target);
                }
                None => {
                    let _ = std::fs::remove_file(&target);
                }
            }
        }
        Err(err)
    }
}

/// A temporary hard link (or copy) of `target`'s current contents, if it exists.
fn backup(target: &Path) -> Result<Option<tempfile::TempPath>> {
    if !target.is_file() {
        return Ok(None);
    }
    let path = super::backup_file_for(target)?.into_temp_path();
    // Replace the empty placeholder by a link to the old file (no copy), or by a copy.
    std::fs::remove_file(&path).map_err(|e| Error::io(&*path, e))?;
    if std::fs::hard_link(target, &path).is_err() {
        std::fs::copy(target, &path).map_err(|e| Error::io(target, e))?;
    }
    Ok(Some(path))
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            self.staged.clear(); // deletes the temporary files
            for d in self.created_dirs.iter().rev() {
                let _ = std::fs::remove_dir(d); // only if empty
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_commit_restores_every_target() {
        let dir = tempfile::tempdir().unwrap();
        let old = dir.path().join("old.txt");
        std::fs::write(&old, "old").unwrap();
        let new = dir.path().join("new.txt");
        let blocked = dir.path().join("blocked.txt");
        let mut s = Staging::new(vec![old.clone(), new.clone(), blocked.clone()]).unwrap();
        for text in ["a", "b", "c"] {
            s.stage(|w| w.write_all(text.as_bytes())).unwrap();
        }
        // a folder appears at the last target between the check and the commit
        std::fs::create_dir(&blocked).unwrap();
        assert!(s.commit().is_err());
        assert_eq!(std::fs::read_to_string(&old).unwrap(), "old");
        assert!(!new.exists());
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 2, "{names:?}");
    }

    #[test]
    fn a_failed_stage_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("sub/deeper/a.txt");
        let b = dir.path().join("sub/deeper/b.txt");
        let mut s = Staging::new(vec![a.clone(), b]).unwrap();
        s.stage(|w| w.write_all(b"a")).unwrap();
        assert!(s.stage(|_| Err(std::io::Error::other("disk full"))).is_err());
        drop(s);
        assert!(!dir.path().join("sub").exists());
        assert!(Staging::new(vec![a.clone(), a]).is_err());
        assert!(Staging::new(vec![dir.path().to_path_buf()]).is_err());
    }
}
