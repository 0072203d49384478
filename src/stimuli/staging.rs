//! Writing a stimulus set all or nothing.
//!
//! A set is written into a hidden staging folder beside its destination and
//! renamed into place only when every file is there, so a failed or
//! interrupted run never leaves a half set where the presenter would look.
//! An existing set is replaced only when asked to (`--force`), and only if
//! it is a stimulus set (it has a `manifest.json`) or empty.

use std::path::{Path, PathBuf};

use super::manifest::MANIFEST_FILE;

/// Why a set folder could not be staged or put in place.
#[derive(Debug, thiserror::Error)]
pub enum StagingError {
    /// The destination exists and `force` was not given.
    #[error("{0} already exists; pass --force to replace it")]
    Exists(PathBuf),
    /// The destination exists but is not a stimulus set.
    #[error("{0} exists and is not a stimulus set (no {MANIFEST_FILE}); not replacing it")]
    NotASet(PathBuf),
    /// A file-system operation failed.
    #[error("{path}: {source}")]
    Io {
        /// The path operated on.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StagingError + '_ {
    move |source| StagingError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Checks that `out` may be written: it does not exist, or `force` is given
/// and it is a stimulus set or an empty folder.
pub fn check_destination(out: &Path, force: bool) -> Result<(), StagingError> {
    if !out.exists() {
        return Ok(());
    }
    if !force {
        return Err(StagingError::Exists(out.to_path_buf()));
    }
    let empty = out.is_dir() && std::fs::read_dir(out).map_err(io(out))?.next().is_none();
    if out.join(MANIFEST_FILE).is_file() || empty {
        Ok(())
    } else {
        Err(StagingError::NotASet(out.to_path_buf()))
    }
}

/// A staging folder for a set bound for `destination`; removed again on
/// drop unless [`StagedSet::commit`] put it in place.
#[derive(Debug)]
pub struct StagedSet {
    destination: PathBuf,
    staging: PathBuf,
    force: bool,
    done: bool,
}

fn sibling(path: &Path, tag: &str) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "set".into());
    path.with_file_name(format!(".{name}.{tag}-{}", std::process::id()))
}

impl StagedSet {
    /// Checks the destination and creates an empty staging folder beside it
    /// (creating the destination's parent folders).
    pub fn begin(destination: &Path, force: bool) -> Result<StagedSet, StagingError> {
        check_destination(destination, force)?;
        let parent = destination
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(io(parent))?;
        let staging = sibling(destination, "partial");
        if staging.exists() {
            std::fs::remove_dir_all(&staging).map_err(io(&staging))?;
        }
        std::fs::create_dir(&staging).map_err(io(&staging))?;
        Ok(StagedSet {
            destination: destination.to_path_buf(),
            staging,
            force,
            done: false,
        })
    }

    /// The staging folder to write the set's files into.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Puts the staged set in place of the destination: the old set (with
    /// `force`) is moved aside, the new one renamed in, the old one deleted.
    pub fn commit(mut self) -> Result<(), StagingError> {
        check_destination(&self.destination, self.force)?;
        let old = sibling(&self.destination, "old");
        let had_old = self.destination.exists();
        if had_old {
            std::fs::rename(&self.destination, &old).map_err(io(&self.destination))?;
        }
        if let Err(e) = std::fs::rename(&self.staging, &self.destination) {
            if had_old {
                // Put the old set back rather than leave nothing.
                let _ = std::fs::rename(&old, &self.destination);
            }
            return Err(io(&self.destination)(e));
        }
        self.done = true;
        if had_old {
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        Ok(())
    }
}

impl Drop for StagedSet {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_dropped_stage_leaves_nothing_behind() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("sets/default");
        {
            let stage = StagedSet::begin(&out, false).unwrap();
            std::fs::write(stage.path().join("a.png"), b"x").unwrap();
        }
        assert!(!out.exists());
        assert_eq!(
            std::fs::read_dir(dir.path().join("sets")).unwrap().count(),
            0
        );
    }

    #[test]
    fn an_existing_set_is_replaced_only_with_force() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("set");
        let stage = StagedSet::begin(&out, false).unwrap();
        std::fs::write(stage.path().join(MANIFEST_FILE), b"one").unwrap();
        stage.commit().unwrap();
        assert!(matches!(
            StagedSet::begin(&out, false),
            Err(StagingError::Exists(_))
        ));
        let stage = StagedSet::begin(&out, true).unwrap();
        std::fs::write(stage.path().join(MANIFEST_FILE), b"two").unwrap();
        stage.commit().unwrap();
        assert_eq!(std::fs::read(out.join(MANIFEST_FILE)).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_folder_that_is_not_a_set_is_never_replaced() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("thesis.tex"), b"precious").unwrap();
        let err = StagedSet::begin(dir.path(), true).unwrap_err();
        assert!(matches!(err, StagingError::NotASet(_)), "{err}");
    }
}
