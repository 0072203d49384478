//! `texsearch generate`: a stimulus set from a layouts file or the built-in
//! scenes.

use std::path::PathBuf;
use std::time::Instant;

use super::{CommandError, Event, Report};
use crate::condition::{ConditionSet, ConditionsFileError};
use crate::imageio::{self, ReadLimits, MEGAPIXELS_RANGE};
use crate::stimuli::generate::{
    self, GenerateOptions, LayoutSource, CLIPPED_FRACTION_RANGE, CLIPPED_WARNING_FRACTION,
};
use crate::stimuli::manifest::Manifest;
use crate::stimuli::scene::DEFAULT_SEED;

/// What `texsearch generate` was asked.
#[derive(Debug, Clone, PartialEq)]
pub struct GenerateRequest {
    /// The layouts file; the built-in scenes when absent.
    pub layouts: Option<PathBuf>,
    /// The set's folder; [`LayoutSource::default_out_dir`] when absent.
    pub out: Option<PathBuf>,
    /// Layouts generated at once; one per CPU when absent.
    pub jobs: Option<u16>,
    /// Replace an existing set this program wrote.
    pub force: bool,
    /// The built-in scenes' seed.
    pub seed: u64,
    /// Write a flat set.
    pub allow_flat: bool,
    /// Largest image read, megapixels ([`MEGAPIXELS_RANGE`]).
    pub max_megapixels: f64,
    /// Refuse a layout with more of its target clipped
    /// ([`CLIPPED_FRACTION_RANGE`]).
    pub max_clipped_fraction: Option<f64>,
    /// Compute saliency maps and the target's saliency per image.
    pub saliency: bool,
    /// The conditions file; the thesis's five conditions when absent.
    pub conditions: Option<PathBuf>,
}

impl Default for GenerateRequest {
    fn default() -> Self {
        GenerateRequest {
            layouts: None,
            out: None,
            jobs: None,
            force: false,
            seed: DEFAULT_SEED,
            allow_flat: false,
            max_megapixels: imageio::DEFAULT_MAX_MEGAPIXELS,
            max_clipped_fraction: None,
            saliency: false,
            conditions: None,
        }
    }
}

/// A resolved `generate`: where the layouts come from and every option.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratePlan {
    /// The layouts.
    pub source: LayoutSource,
    /// The options, the output folder resolved.
    pub options: GenerateOptions,
}

impl GenerateRequest {
    /// Resolves the defaults and checks the bounds.
    ///
    /// # Errors
    /// [`CommandError::Range`] for `--max-megapixels` or
    /// `--max-clipped-fraction` outside its range;
    /// [`CommandError::Conditions`] for a conditions file that cannot be used.
    pub fn plan(self) -> Result<GeneratePlan, CommandError> {
        let megapixels = MEGAPIXELS_RANGE.check("--max-megapixels", self.max_megapixels)?;
        if let Some(f) = self.max_clipped_fraction {
            CLIPPED_FRACTION_RANGE.check("--max-clipped-fraction", f)?;
        }
        let source = match self.layouts {
            None => LayoutSource::Builtin { seed: self.seed },
            Some(path) => LayoutSource::File(path),
        };
        let out = self.out.unwrap_or_else(|| source.default_out_dir());
        let options = GenerateOptions {
            out,
            jobs: self.jobs.map_or(0, usize::from),
            force: self.force,
            allow_flat: self.allow_flat,
            read_limits: ReadLimits::from_megapixels(megapixels),
            max_clipped_fraction: self.max_clipped_fraction,
            saliency: self.saliency,
            conditions: match &self.conditions {
                Some(path) => load_conditions(path)?,
                None => ConditionSet::thesis(),
            },
        };
        Ok(GeneratePlan { source, options })
    }
}

/// Reads and checks a conditions file (at most
/// [`crate::condition::spec::MAX_FILE_BYTES`]).
fn load_conditions(path: &std::path::Path) -> Result<ConditionSet, ConditionsFileError> {
    let text =
        crate::bounded::read_text(path, crate::condition::spec::MAX_FILE_BYTES).map_err(|e| {
            ConditionsFileError {
                file: path.to_path_buf(),
                line: None,
                message: format!("cannot read the conditions file: {e}"),
            }
        })?;
    ConditionSet::parse(&text, path)
}

/// What `generate` made: printed by [`std::fmt::Display`], with a warning
/// for the standard error.
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    /// The set's manifest.
    pub manifest: Manifest,
    /// The set's folder.
    pub out: PathBuf,
    /// How long it took, seconds.
    pub elapsed_s: f64,
    /// The layouts with more than [`CLIPPED_WARNING_FRACTION`] of their
    /// target clipped in some condition, in words; `None` if none.
    pub warning: Option<String>,
}

/// Generates the planned set.
///
/// # Errors
/// [`CommandError::Generate`] naming the set's folder.
pub fn generate(plan: &GeneratePlan, report: Report<'_>) -> Result<Generated, CommandError> {
    let started = Instant::now();
    let manifest = generate_set(&plan.source, &plan.options, report)?;
    let clipped = generate::clipped_layouts(&manifest, CLIPPED_WARNING_FRACTION);
    let warning = (!clipped.is_empty()).then(|| {
        let named: Vec<String> = clipped
            .iter()
            .map(|(layout, condition, f)| format!("{layout} ({condition} {:.1} %)", f * 100.0))
            .collect();
        format!(
            "more than {:.0} % of the target's pixels are clipped to 0 or 255 in: {} \
             (refuse such layouts with --max-clipped-fraction)",
            CLIPPED_WARNING_FRACTION * 100.0,
            named.join(", ")
        )
    });
    Ok(Generated {
        manifest,
        out: plan.options.out.clone(),
        elapsed_s: started.elapsed().as_secs_f64(),
        warning,
    })
}

/// [`generate::generate`] with its progress sent to `report`.
pub(super) fn generate_set(
    source: &LayoutSource,
    options: &GenerateOptions,
    report: Report<'_>,
) -> Result<Manifest, CommandError> {
    generate::generate(source, options, &|p| report(Event::Generate(p))).map_err(|source| {
        CommandError::Generate {
            dir: options.out.clone(),
            source,
        }
    })
}

impl std::fmt::Display for Generated {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "wrote {} images of {} layouts to {} in {:.1} s",
            self.manifest.images.len(),
            self.manifest.layouts.len(),
            self.out.display(),
            self.elapsed_s
        )?;
        f.write_str(&generate::contrast_table(&self.manifest))?;
        f.write_str(&generate::matched_table(&self.manifest).unwrap_or_default())?;
        f.write_str(&generate::saliency_table(&self.manifest).unwrap_or_default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn a_layouts_file_names_the_default_folder_and_jobs_default_to_every_cpu() {
        let plan = GenerateRequest {
            layouts: Some("lab/my-layouts.toml".into()),
            jobs: None,
            ..GenerateRequest::default()
        }
        .plan()
        .unwrap();
        assert_eq!(plan.options.out, Path::new("stimuli/sets/my-layouts"));
        assert_eq!(
            plan.source,
            LayoutSource::File("lab/my-layouts.toml".into())
        );
        assert_eq!(plan.options.jobs, 0);
        assert_eq!(plan.options.read_limits, ReadLimits::default());
        let plan = GenerateRequest {
            out: Some("elsewhere".into()),
            jobs: Some(3),
            seed: 7,
            ..GenerateRequest::default()
        }
        .plan()
        .unwrap();
        assert_eq!(plan.options.out, Path::new("elsewhere"));
        assert_eq!(plan.source, LayoutSource::Builtin { seed: 7 });
        assert_eq!(plan.options.jobs, 3);
    }

    #[test]
    fn a_fraction_outside_0_to_1_is_refused_naming_the_flag() {
        let err = GenerateRequest {
            max_clipped_fraction: Some(1.5),
            ..GenerateRequest::default()
        }
        .plan()
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            "--max-clipped-fraction 1.5: expected a fraction from 0 to 1"
        );
    }
}
