//! When a stimulus set may be written where another folder is.
//!
//! The set itself is staged and renamed into place by
//! [`crate::atomic::StagedDir`]; this module holds the rule that decides
//! whether an existing folder may be replaced, so that `--force` never
//! deletes a user's file. A folder is replaced only when `--force` is given
//! and it is empty, or it is a set this program wrote: its `manifest.json`
//! parses as a texsearch manifest and every entry of the folder is a file
//! the manifest lists (an image or a target preview), a layout's contact
//! sheet, or the manifest itself.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use super::generate::contact_sheet_file_name;
use super::manifest::{Manifest, MANIFEST_FILE};

/// Why a set folder may not be written.
#[derive(Debug, thiserror::Error)]
pub enum StagingError {
    /// The destination exists and `force` was not given.
    #[error("{0} already exists; pass --force to replace it")]
    Exists(PathBuf),
    /// The destination exists but is not a stimulus set.
    #[error("{path} is not a stimulus set this program wrote ({reason}); not replacing it")]
    NotASet {
        /// The destination.
        path: PathBuf,
        /// Why not.
        reason: String,
    },
    /// The destination holds something its manifest does not list.
    #[error(
        "{path} holds {unknown}, which its {MANIFEST_FILE} does not list; not replacing the \
         folder (move that file away, or choose another --out)"
    )]
    ForeignFile {
        /// The destination.
        path: PathBuf,
        /// The first entry (in name order) that is not the set's.
        unknown: PathBuf,
    },
    /// The destination could not be inspected.
    #[error("{path}: {error}")]
    Io {
        /// The path inspected.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
}

/// Checks that a set may be written to `out`: it does not exist, or `force`
/// is given and it is an empty folder or a set this program wrote (see the
/// module documentation).
///
/// # Errors
/// [`StagingError::Exists`] without `force`; [`StagingError::NotASet`] or
/// [`StagingError::ForeignFile`] naming the first unknown entry otherwise.
pub fn check_destination(out: &Path, force: bool) -> Result<(), StagingError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |error| StagingError::Io { path, error }
    };
    match std::fs::symlink_metadata(out) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(out)(e)),
        Ok(_) if !force => return Err(StagingError::Exists(out.to_path_buf())),
        Ok(meta) if !meta.is_dir() => {
            return Err(StagingError::NotASet {
                path: out.to_path_buf(),
                reason: "it is not a folder".into(),
            })
        }
        Ok(_) => {}
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(out)
        .map_err(io(out))?
        .map(|e| e.map(|e| e.path()))
        .collect::<Result<_, _>>()
        .map_err(io(out))?;
    if entries.is_empty() {
        return Ok(());
    }
    entries.sort();
    let manifest_path = out.join(MANIFEST_FILE);
    if !manifest_path.is_file() {
        return Err(StagingError::NotASet {
            path: out.to_path_buf(),
            reason: format!("it has no {MANIFEST_FILE}"),
        });
    }
    let manifest = Manifest::read(&manifest_path).map_err(|e| StagingError::NotASet {
        path: out.to_path_buf(),
        reason: format!("its {MANIFEST_FILE} is not a texsearch manifest: {e}"),
    })?;
    let mut known: BTreeSet<String> = manifest.images.iter().map(|i| i.file.clone()).collect();
    known.insert(MANIFEST_FILE.to_string());
    for layout in &manifest.layouts {
        known.insert(contact_sheet_file_name(&layout.id));
        if let Some(preview) = &layout.target_preview {
            known.insert(preview.file.clone());
        }
    }
    for entry in entries {
        let is_known = entry
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| known.contains(n))
            && std::fs::symlink_metadata(&entry).is_ok_and(|m| m.is_file());
        if !is_known {
            return Err(StagingError::ForeignFile {
                path: out.to_path_buf(),
                unknown: entry,
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_destination_is_free_and_an_existing_one_needs_force() {
        let dir = tempfile::tempdir().unwrap();
        assert!(check_destination(&dir.path().join("new"), false).is_ok());
        assert!(matches!(
            check_destination(dir.path(), false),
            Err(StagingError::Exists(_))
        ));
        // An empty folder holds nothing to lose.
        assert!(check_destination(dir.path(), true).is_ok());
    }

    #[test]
    fn a_folder_that_is_not_a_set_is_never_replaced() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("thesis.tex"), b"precious").unwrap();
        let err = check_destination(dir.path(), true).unwrap_err();
        assert!(matches!(err, StagingError::NotASet { .. }), "{err}");
        // A manifest.json that is not a texsearch manifest does not make it one.
        std::fs::write(dir.path().join(MANIFEST_FILE), b"{}").unwrap();
        let err = check_destination(dir.path(), true).unwrap_err();
        assert!(
            err.to_string().contains("not a texsearch manifest"),
            "{err}"
        );
    }

    #[test]
    fn a_set_with_a_foreign_file_is_refused_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let manifest = crate::stimuli::manifest::empty_manifest();
        std::fs::write(
            dir.path().join(MANIFEST_FILE),
            serde_json::to_string(&manifest).unwrap(),
        )
        .unwrap();
        assert!(check_destination(dir.path(), true).is_ok());
        std::fs::write(dir.path().join("notes.txt"), b"mine").unwrap();
        let err = check_destination(dir.path(), true).unwrap_err();
        assert!(err.to_string().contains("notes.txt"), "{err}");
        std::fs::remove_file(dir.path().join("notes.txt")).unwrap();
        std::fs::create_dir(dir.path().join("extra")).unwrap();
        let err = check_destination(dir.path(), true).unwrap_err();
        assert!(err.to_string().contains("extra"), "{err}");
    }
}
