//! When a stimulus set may be written where another folder is.
//!
//! The set itself is staged and renamed into place by
//! [`crate::atomic::StagedDir`]; this module holds the rule that decides
//! whether an existing folder may be replaced, so that `--force` never
//! deletes a user's file. A folder is replaced only when `--force` is given
//! and it is empty, or it is a set this program wrote: its `manifest.json`
//! parses as a texsearch manifest and every entry of the folder is the
//! manifest itself or a file the manifest lists (an image, a target
//! preview, a contact sheet, or a saliency map in its `saliency/` folder)
//! whose content is still the one recorded (its SHA-256). A name alone
//! proves nothing: a crafted manifest can list any name, so a file whose
//! hash is not on record is never deleted.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::generate::contact_sheet_file_name;
use super::manifest::{Manifest, MANIFEST_FILE, SALIENCY_DIR};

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
    /// A file the manifest lists holds other content than it records.
    #[error(
        "{path} holds {file}, whose content is not the one its {MANIFEST_FILE} records \
         (SHA-256 {found}, recorded {expected}); not replacing the folder (move that file \
         away, or choose another --out)"
    )]
    ChangedFile {
        /// The destination.
        path: PathBuf,
        /// The file.
        file: PathBuf,
        /// SHA-256 recorded (empty when none is).
        expected: String,
        /// SHA-256 of the file.
        found: String,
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
    // Every file the manifest records, with its hash (none for the
    // contact sheets of sets written before their hashes were recorded).
    let mut known: BTreeMap<String, Option<String>> = manifest
        .images
        .iter()
        .map(|i| (i.file.clone(), Some(i.sha256.clone())))
        .chain(manifest.images.iter().filter_map(|i| {
            let map = i.saliency_map.as_ref()?;
            Some((map.file.clone(), Some(map.sha256.clone())))
        }))
        .collect();
    for layout in &manifest.layouts {
        let sheet = layout.contact_sheet.as_ref();
        known.insert(
            contact_sheet_file_name(&layout.id),
            sheet.map(|s| s.sha256.clone()),
        );
        if let Some(preview) = &layout.target_preview {
            known.insert(preview.file.clone(), Some(preview.sha256.clone()));
        }
    }
    // The saliency maps' folder holds nothing but maps the manifest lists.
    let saliency_dir = out.join(SALIENCY_DIR);
    if entries.contains(&saliency_dir)
        && std::fs::symlink_metadata(&saliency_dir).is_ok_and(|m| m.is_dir())
    {
        entries.retain(|e| *e != saliency_dir);
        let mut maps: Vec<PathBuf> = std::fs::read_dir(&saliency_dir)
            .map_err(io(&saliency_dir))?
            .map(|e| e.map(|e| e.path()))
            .collect::<Result<_, _>>()
            .map_err(io(&saliency_dir))?;
        maps.sort();
        entries.extend(maps);
    }
    for entry in entries {
        let in_saliency_dir = entry.parent() == Some(saliency_dir.as_path());
        let plain = entry.file_name().and_then(|n| n.to_str()).unwrap_or("");
        let name = if in_saliency_dir {
            format!("{SALIENCY_DIR}/{plain}")
        } else {
            plain.to_string()
        };
        let is_file = std::fs::symlink_metadata(&entry).is_ok_and(|m| m.is_file());
        if name == MANIFEST_FILE && is_file {
            continue;
        }
        let Some(recorded) = known.get(&name).filter(|_| is_file) else {
            return Err(StagingError::ForeignFile {
                path: out.to_path_buf(),
                unknown: entry,
            });
        };
        let found = crate::bounded::read_file(&entry, super::set::MAX_IMAGE_FILE_BYTES)
            .map(|bytes| crate::provenance::sha256_hex(&bytes))
            .map_err(|message| io(&entry)(std::io::Error::other(message)))?;
        if recorded.as_deref() != Some(found.as_str()) {
            return Err(StagingError::ChangedFile {
                path: out.to_path_buf(),
                file: entry,
                expected: recorded.clone().unwrap_or_default(),
                found,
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

    /// A folder whose manifest lists `file` with the hash of `recorded`.
    fn set_listing(dir: &Path, file: &str, recorded: &[u8]) {
        use crate::stimuli::manifest::{ImageEntry, Region};
        let manifest = Manifest {
            images: vec![ImageEntry {
                layout: "L1".into(),
                condition: crate::condition::Condition::ORIGINAL,
                file: file.into(),
                sha256: crate::provenance::sha256_hex(recorded),
                target: Region::from_polygon(vec![[1.0, 1.0], [5.0, 1.0], [5.0, 5.0]]),
                clipped: None,
                saliency_map: None,
                target_saliency_mean: None,
                target_saliency_peak: None,
                target_saliency_rank: None,
                matched: None,
            }],
            ..crate::stimuli::manifest::empty_manifest()
        };
        let mut manifest = manifest;
        let layout = serde_json::json!({
            "id": "L1", "source": "builtin:L1", "seed": 0,
            "target": manifest.images[0].target, "distractors": [],
            "transform": {"scale": 1.0, "offset_x_px": 0.0, "offset_y_px": 0.0},
            "parameters": {}, "texture_contrast": {}
        });
        manifest
            .layouts
            .push(serde_json::from_value(layout).unwrap());
        std::fs::write(
            dir.join(MANIFEST_FILE),
            serde_json::to_string(&manifest).unwrap(),
        )
        .unwrap();
    }

    #[test]
    fn a_listed_file_is_replaced_only_while_it_holds_what_the_manifest_records() {
        let dir = tempfile::tempdir().unwrap();
        set_listing(dir.path(), "L1_Original.png", b"the image");
        std::fs::write(dir.path().join("L1_Original.png"), b"the image").unwrap();
        assert!(check_destination(dir.path(), true).is_ok());
        // The user's own file under a listed name is not this program's.
        std::fs::write(dir.path().join("L1_Original.png"), b"my own work").unwrap();
        let err = check_destination(dir.path(), true).unwrap_err();
        assert!(
            matches!(err, StagingError::ChangedFile { .. })
                && err.to_string().contains("L1_Original.png"),
            "{err}"
        );
        // A contact sheet without a recorded hash is not deleted either.
        std::fs::write(dir.path().join("L1_Original.png"), b"the image").unwrap();
        std::fs::write(dir.path().join("L1_contact.png"), b"a sheet").unwrap();
        let err = check_destination(dir.path(), true).unwrap_err();
        assert!(err.to_string().contains("L1_contact.png"), "{err}");
    }

    #[test]
    fn a_manifest_naming_a_file_outside_the_set_or_not_a_png_is_not_a_set() {
        for name in ["my_model.R", "../../etc/passwd", "sub/L1_Original.png"] {
            let dir = tempfile::tempdir().unwrap();
            set_listing(dir.path(), name, b"x");
            let err = check_destination(dir.path(), true).unwrap_err();
            assert!(
                matches!(err, StagingError::NotASet { .. })
                    && err.to_string().contains("plain PNG file name"),
                "{name}: {err}"
            );
        }
    }
}
