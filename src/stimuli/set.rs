//! A generated stimulus set as its users see it: the folder, its manifest
//! (parsed from exactly the bytes that are hashed), and the layouts an
//! experiment takes from it.
//!
//! [`StimulusSet::open`] loads a set and checks it has every image asked
//! for; [`verify_file`] (and [`StimulusSet::verify`]) is the one check that
//! an image file is the one the manifest (or a session record) lists. The
//! presenter, the simulated observers and the BIDS export all go through
//! them.
//!
//! ```no_run
//! use texsearch::stimuli::set::StimulusSet;
//! let set = StimulusSet::open("stimuli/sets/default".as_ref(), None)?;
//! let bytes = set.verify(&set.manifest.images[0])?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::{Path, PathBuf};

use crate::provenance::sha256_hex;

use super::manifest::{FileEntry, ImageEntry, Manifest, ManifestError, MANIFEST_FILE};

/// Largest image file [`verify_file`] reads, bytes: far above any 8-bit
/// grey PNG of the largest stimulus size (16384² px).
pub const MAX_IMAGE_FILE_BYTES: u64 = 1 << 30;

/// A loaded stimulus set and the layouts taken from it.
#[derive(Debug, Clone, PartialEq)]
pub struct StimulusSet {
    /// The set's folder.
    pub dir: PathBuf,
    /// SHA-256 of `manifest.json`'s bytes, lower-case hex.
    pub manifest_sha256: String,
    /// The manifest.
    pub manifest: Manifest,
    /// The layouts used, in the order asked for (or the manifest's).
    pub layouts: Vec<String>,
}

/// Why a stimulus set could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum SetError {
    /// The folder has no manifest: the set has not been generated yet.
    #[error("stimulus set {} has no {MANIFEST_FILE}: generate it first (texsearch generate)", dir.display())]
    Missing {
        /// The set's folder.
        dir: PathBuf,
    },
    /// The manifest could not be read or is not valid.
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// The set lacks a layout, or an image of a layout in some condition.
    #[error("{message}")]
    Incomplete {
        /// The set's folder.
        dir: PathBuf,
        /// What is missing.
        message: String,
    },
}

/// The set has no target preview for a layout whose preview is to be
/// shown. Previews are made by `texsearch generate` (the manifest's
/// `target_preview`) and nowhere else, so the lab and the browser show the
/// same one or refuse alike.
#[derive(Debug, thiserror::Error)]
#[error(
    "stimulus set {}: layout {layout:?} has no target preview in its manifest, and the \
     experiment shows previews; regenerate the set (texsearch generate --force) or set \
     [preview] show = \"none\"",
    dir.display()
)]
pub struct MissingPreview {
    /// The layout.
    pub layout: String,
    /// The set's folder.
    pub dir: PathBuf,
}

/// Why an image file is not the one listed.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    /// The file could not be read (or is absurdly large).
    #[error("reading {path}: {error}")]
    Read {
        /// The image file.
        path: PathBuf,
        /// The OS error.
        error: std::io::Error,
    },
    /// The file's SHA-256 is not the one listed.
    #[error("{path}: SHA-256 is {found}, expected {expected}")]
    Changed {
        /// The image file.
        path: PathBuf,
        /// The SHA-256 listed.
        expected: String,
        /// The SHA-256 of the file.
        found: String,
    },
}

impl StimulusSet {
    /// The target preview file of `layout`, as the manifest lists it.
    ///
    /// # Errors
    /// [`MissingPreview`] when the manifest lists none for it.
    pub fn target_preview(&self, layout: &str) -> Result<&FileEntry, MissingPreview> {
        self.manifest
            .layouts
            .iter()
            .find(|l| l.id == layout)
            .and_then(|l| l.target_preview.as_ref())
            .ok_or_else(|| MissingPreview {
                layout: layout.to_string(),
                dir: self.dir.clone(),
            })
    }

    /// Reads the manifest of the set in `dir` and checks that it has every
    /// image of `layouts` (all its layouts when `None`) in every condition.
    ///
    /// # Errors
    /// [`SetError::Missing`] when the folder has no manifest (the caller may
    /// generate it); [`SetError::Manifest`] for an unreadable or invalid
    /// manifest; [`SetError::Incomplete`] naming what is missing.
    pub fn open(dir: &Path, layouts: Option<&[String]>) -> Result<StimulusSet, SetError> {
        let manifest_path = dir.join(MANIFEST_FILE);
        let bytes = match crate::bounded::read(&manifest_path, super::manifest::MAX_MANIFEST_BYTES)
        {
            Ok(bytes) => bytes,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(SetError::Missing {
                    dir: dir.to_path_buf(),
                })
            }
            Err(source) => {
                return Err(ManifestError::Io {
                    path: manifest_path,
                    source,
                }
                .into())
            }
        };
        // Parse the bytes that are hashed, so the two cannot disagree.
        let manifest = Manifest::parse(&manifest_path, &bytes)?;
        let layouts: Vec<String> = match layouts {
            Some(layouts) => layouts.to_vec(),
            None => manifest.layout_ids().map(str::to_string).collect(),
        };
        let incomplete = |message: String| SetError::Incomplete {
            dir: dir.to_path_buf(),
            message,
        };
        if layouts.is_empty() {
            return Err(incomplete(format!(
                "stimulus set {} has no layouts",
                dir.display()
            )));
        }
        let conditions = manifest.condition_set().conditions();
        for layout in &layouts {
            for &condition in &conditions {
                if manifest.image(layout, condition).is_none() {
                    return Err(incomplete(format!(
                        "stimulus set {} has no image of layout {layout:?} in condition {condition}",
                        dir.display()
                    )));
                }
            }
        }
        Ok(StimulusSet {
            dir: dir.to_path_buf(),
            manifest_sha256: sha256_hex(&bytes),
            manifest,
            layouts,
        })
    }

    /// Reads the image of `entry` and checks it is the one the manifest
    /// lists; returns its bytes.
    ///
    /// # Errors
    /// See [`verify_file`].
    pub fn verify(&self, entry: &ImageEntry) -> Result<Vec<u8>, VerifyError> {
        verify_file(&self.dir, &entry.file, &entry.sha256)
    }
}

/// Reads `dir/file` and checks that its SHA-256 is `sha256` (lower-case
/// hex): "this image file is the one listed". Returns its bytes.
///
/// # Errors
/// [`VerifyError::Read`] if it cannot be read or is larger than
/// [`MAX_IMAGE_FILE_BYTES`]; [`VerifyError::Changed`] if its hash differs.
pub fn verify_file(dir: &Path, file: &str, sha256: &str) -> Result<Vec<u8>, VerifyError> {
    let path = dir.join(file);
    let read_error = |error| VerifyError::Read {
        path: path.clone(),
        error,
    };
    let bytes = crate::bounded::read(&path, MAX_IMAGE_FILE_BYTES).map_err(read_error)?;
    let found = sha256_hex(&bytes);
    if found != sha256 {
        return Err(VerifyError::Changed {
            path,
            expected: sha256.to_string(),
            found,
        });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_verified_by_its_hash() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("a.png"), b"abc").unwrap();
        let abc = "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad";
        assert_eq!(verify_file(dir.path(), "a.png", abc).unwrap(), b"abc");
        std::fs::write(dir.path().join("a.png"), b"abd").unwrap();
        let err = verify_file(dir.path(), "a.png", abc).unwrap_err();
        assert!(matches!(err, VerifyError::Changed { .. }), "{err}");
        let err = verify_file(dir.path(), "gone.png", abc).unwrap_err();
        assert!(
            matches!(err, VerifyError::Read { .. }) && err.to_string().contains("gone.png"),
            "{err}"
        );
    }

    #[test]
    fn a_missing_set_is_reported_as_such() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(
            StimulusSet::open(&dir.path().join("nowhere"), None),
            Err(SetError::Missing { .. })
        ));
    }
}
