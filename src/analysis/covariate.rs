//! A stimulus covariate for the mixed model (`analyze --covariate`): per
//! analysed trial, a number the stimulus set's manifest records for the
//! image the trial showed (its layout in its condition), added to the
//! fixed part as `rt ~ condition + covariate + (random part)`.
//!
//! The values are read from the set the sessions used, found as the
//! per-layout figures find it (`layout_figures::find_stimulus_set`:
//! the folder the sidecars recorded, or `--stimuli DIR`, accepted only with
//! the manifest SHA-256 the sidecars recorded). What lives here is the
//! choice of value and its lookup; the model is [`super::lmm`].
//!
//! ```
//! use texsearch::analysis::covariate::Covariate;
//! let c: Covariate = "target-saliency".parse().unwrap();
//! assert_eq!(c.column(), "target_saliency");
//! assert_eq!(c.manifest_field(), "target_saliency_mean");
//! ```

use std::path::{Path, PathBuf};

use super::cursor::{read_sidecar, session_files, CursorError};
use super::data::Trials;
use super::layout_figures::{find_stimulus_set, RecordedSet};
use crate::condition::Condition;
use crate::stimuli::manifest::{Manifest, MANIFEST_FILE};

/// Which per-image value of the manifest enters the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Covariate {
    /// The target's mean saliency in the trial's image, weighted by its
    /// mask's coverage (0–1; `target_saliency_mean`, written by
    /// `generate --saliency`).
    #[serde(rename = "target-saliency")]
    TargetSaliency,
    /// The target's largest saliency in the trial's image (0–1;
    /// `target_saliency_peak`, written by `generate --saliency`).
    #[serde(rename = "target-peak-saliency")]
    TargetPeakSaliency,
    /// The target's texture contrast in the trial's condition (the
    /// layout's `texture_contrast`, written by every `generate`).
    #[serde(rename = "texture-contrast")]
    TextureContrast,
}

impl Covariate {
    /// Every covariate, in the order the command line lists them.
    pub const ALL: [Covariate; 3] = [
        Covariate::TargetSaliency,
        Covariate::TargetPeakSaliency,
        Covariate::TextureContrast,
    ];

    /// The name on the command line: `target-saliency`, …
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Covariate::TargetSaliency => "target-saliency",
            Covariate::TargetPeakSaliency => "target-peak-saliency",
            Covariate::TextureContrast => "texture-contrast",
        }
    }

    /// The model's column and coefficient name (as an R data frame would
    /// name it): `target_saliency`, `target_peak_saliency`,
    /// `texture_contrast`.
    #[must_use]
    pub fn column(self) -> &'static str {
        match self {
            Covariate::TargetSaliency => "target_saliency",
            Covariate::TargetPeakSaliency => "target_peak_saliency",
            Covariate::TextureContrast => "texture_contrast",
        }
    }

    /// The manifest field the value is read from.
    #[must_use]
    pub fn manifest_field(self) -> &'static str {
        match self {
            Covariate::TargetSaliency => "target_saliency_mean",
            Covariate::TargetPeakSaliency => "target_saliency_peak",
            Covariate::TextureContrast => "texture_contrast",
        }
    }

    /// The value for `layout` shown in `condition`, `None` when the
    /// manifest lacks the image, the layout or the field.
    #[must_use]
    pub fn value(self, manifest: &Manifest, layout: &str, condition: Condition) -> Option<f64> {
        match self {
            Covariate::TargetSaliency => manifest.image(layout, condition)?.target_saliency_mean,
            Covariate::TargetPeakSaliency => {
                manifest.image(layout, condition)?.target_saliency_peak
            }
            Covariate::TextureContrast => manifest
                .layouts
                .iter()
                .find(|l| l.id == layout)?
                .texture_contrast
                .get(&condition)
                .copied(),
        }
    }
}

impl std::fmt::Display for Covariate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Covariate {
    type Err = String;

    /// `target-saliency`, `target-peak-saliency` or `texture-contrast`.
    fn from_str(s: &str) -> Result<Covariate, String> {
        Covariate::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                format!(
                    "expected target-saliency, target-peak-saliency or texture-contrast, got {s:?}"
                )
            })
    }
}

/// Why the covariate's values could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CovariateError {
    /// A data file has no session sidecar, so its stimulus set is unknown.
    #[error("{file}: --covariate {covariate} needs the stimulus set the session used, which its sidecar records; this file has no texsearch sidecar beside it")]
    NoSidecar {
        /// The data file.
        file: PathBuf,
        /// The covariate asked for.
        covariate: Covariate,
    },
    /// The sessions' stimulus set was not found or not accepted.
    #[error("--covariate {covariate}: no stimulus set to read it from: {reason}")]
    NoSet {
        /// The covariate asked for.
        covariate: Covariate,
        /// Why (from the set lookup).
        reason: String,
    },
    /// The manifest has no value for an analysed trial's image.
    #[error("{manifest}: no {field} for layout {layout} in condition {condition} (an analysed trial, {location}){hint}")]
    Missing {
        /// The manifest read.
        manifest: PathBuf,
        /// The field looked for.
        field: &'static str,
        /// The trial's layout.
        layout: String,
        /// The trial's condition.
        condition: Condition,
        /// The trial's file and line.
        location: String,
        /// What to do about it.
        hint: &'static str,
    },
    /// Every analysed trial has the same value: nothing to estimate a
    /// slope from.
    #[error("{manifest}: --covariate {covariate}: every analysed trial has {field} = {value}, so its effect cannot be estimated")]
    Constant {
        /// The manifest read.
        manifest: PathBuf,
        /// The covariate.
        covariate: Covariate,
        /// Its field.
        field: &'static str,
        /// The one value.
        value: f64,
    },
    /// The value is the same for every trial of each condition, so the
    /// model cannot tell the covariate's effect from condition's.
    #[error("{manifest}: --covariate {covariate}: {field} takes one value per condition among the analysed trials ({values}), so its effect cannot be told apart from condition's")]
    ConfoundedWithCondition {
        /// The manifest read.
        manifest: PathBuf,
        /// The covariate.
        covariate: Covariate,
        /// Its field.
        field: &'static str,
        /// Each condition's value, `Original 0.5, …`.
        values: String,
    },
    /// A sidecar or the manifest could not be read.
    #[error(transparent)]
    Read(#[from] CursorError),
}

/// The part of a session's sidecar the lookup needs.
#[derive(serde::Deserialize)]
struct SessionStimuli {
    stimulus_set: RecordedSet,
}

/// The covariate's value for each of the `kept` trials of `trials`, from
/// the stimulus set their sessions used (`stimuli_dir` for a moved set).
///
/// # Errors
/// [`CovariateError`] naming the file, the manifest and the missing field
/// when a session has no sidecar, no set is found, the manifest lacks the
/// value of an analysed image (a set generated without `--saliency`), or
/// every value is the same.
pub fn values(
    trials: &Trials,
    kept: &[usize],
    covariate: Covariate,
    stimuli_dir: Option<&Path>,
) -> Result<Vec<f64>, CovariateError> {
    let mut used: Vec<u32> = kept.iter().map(|&i| trials.source[i].file).collect();
    used.sort_unstable();
    used.dedup();
    let mut recorded = Vec::with_capacity(used.len());
    for &f in &used {
        let file = &trials.files[f as usize];
        let sidecar = session_files(file)
            .map(|(_, sidecar)| sidecar)
            .filter(|s| s.exists())
            .ok_or_else(|| CovariateError::NoSidecar {
                file: file.clone(),
                covariate,
            })?;
        let s: SessionStimuli = read_sidecar(&sidecar).map_err(|message| CursorError::File {
            path: sidecar.clone(),
            message: format!("the session's sidecar (needed for --covariate): {message}"),
        })?;
        recorded.push(s.stimulus_set);
    }
    let (dir, manifest) = find_stimulus_set(&recorded, stimuli_dir)?
        .map_err(|reason| CovariateError::NoSet { covariate, reason })?;
    let manifest_path = dir.join(MANIFEST_FILE);
    let hint = match covariate {
        Covariate::TextureContrast => "",
        _ => "; saliency is recorded only in sets made with `texsearch generate --saliency`",
    };
    let mut out = Vec::with_capacity(kept.len());
    for &i in kept {
        let layout = &trials.layout_ids[trials.layout[i] as usize];
        let condition = trials.condition[i];
        let value = covariate
            .value(&manifest, layout, condition)
            .filter(|v| v.is_finite())
            .ok_or_else(|| CovariateError::Missing {
                manifest: manifest_path.clone(),
                field: covariate.manifest_field(),
                layout: layout.clone(),
                condition,
                location: trials.location(i).to_string(),
                hint,
            })?;
        out.push(value);
    }
    if let Some(&first) = out.first() {
        if out.iter().all(|&v| v == first) {
            return Err(CovariateError::Constant {
                manifest: manifest_path,
                covariate,
                field: covariate.manifest_field(),
                value: first,
            });
        }
    }
    if let Some(values) = one_value_per_condition(kept.iter().map(|&i| trials.condition[i]), &out) {
        return Err(CovariateError::ConfoundedWithCondition {
            manifest: manifest_path,
            covariate,
            field: covariate.manifest_field(),
            values,
        });
    }
    Ok(out)
}

/// `Some("Original 0.5, Sharp 0.7")` when every trial of each condition
/// has the same value (the covariate is then a recoding of condition).
fn one_value_per_condition(
    conditions: impl Iterator<Item = Condition>,
    values: &[f64],
) -> Option<String> {
    let mut seen: Vec<(Condition, f64)> = Vec::new();
    for (c, &v) in conditions.zip(values) {
        match seen.iter().find(|(d, _)| *d == c) {
            Some(&(_, w)) if w != v => return None,
            Some(_) => {}
            None => seen.push((c, v)),
        }
    }
    seen.sort_by_key(|&(c, _)| c);
    Some(
        seen.iter()
            .map(|(c, v)| format!("{c} {v}"))
            .collect::<Vec<_>>()
            .join(", "),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_per_condition_is_found_and_any_variation_within_one_clears_it() {
        let (sharp, original) = (Condition::SHARP, Condition::ORIGINAL);
        let c = [sharp, original, sharp, original];
        assert_eq!(
            one_value_per_condition(c.into_iter(), &[0.7, 0.5, 0.7, 0.5]).as_deref(),
            Some("Original 0.5, Sharp 0.7")
        );
        assert_eq!(
            one_value_per_condition(c.into_iter(), &[0.7, 0.5, 0.7, 0.6]),
            None
        );
    }

    #[test]
    fn names_parse_back_and_others_are_refused() {
        for c in Covariate::ALL {
            assert_eq!(c.name().parse::<Covariate>().unwrap(), c);
        }
        let err = "saliency".parse::<Covariate>().unwrap_err();
        assert!(err.contains("target-saliency"), "{err}");
    }
}
