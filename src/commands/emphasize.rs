//! `texsearch emphasize`: one image's texture variation raised or lowered,
//! over the whole image or a masked region (Su 2005, chapters 3 and 4).

use std::path::{Path, PathBuf};

use super::CommandError;
use crate::imageio::{self, ReadLimits, MEGAPIXELS_RANGE};
use crate::texture::{
    self, EmphasisParams, Plane, PowerMapAnalysis, CLAMP_RANGE, KS_RANGE, SIGMA_PX_RANGE,
};

/// What `texsearch emphasize` was asked.
#[derive(Debug, Clone, PartialEq)]
pub struct EmphasizeRequest {
    /// `IN OUT`, or `OUT` alone with `example`.
    pub paths: Vec<PathBuf>,
    /// The texture scale factor ([`KS_RANGE`]).
    pub ks: f32,
    /// The mask: 255 applies `ks` fully, 0 not at all.
    pub mask: Option<PathBuf>,
    /// σ of the power-map low-pass, band pixels.
    pub sigma_low: f32,
    /// σ of the log-power high-pass, pixels.
    pub sigma_high: f32,
    /// The clamp factor.
    pub clamp: f32,
    /// The pyramid height; the largest the image allows when absent.
    pub height: Option<u32>,
    /// The built-in example image and its patch as the mask.
    pub example: bool,
    /// Largest input or mask read, megapixels.
    pub max_megapixels: f64,
}

/// Where the image to emphasise comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// The built-in example (two textures) with its patch as the mask.
    Example,
    /// An image file, with an optional mask file.
    File {
        /// The image.
        path: PathBuf,
        /// The mask.
        mask: Option<PathBuf>,
    },
}

/// A resolved `emphasize`.
#[derive(Debug, Clone, PartialEq)]
pub struct EmphasizePlan {
    /// The input.
    pub input: Input,
    /// The output PNG.
    pub output: PathBuf,
    /// The texture scale factor.
    pub ks: f32,
    /// The pipeline's parameters, checked.
    pub params: EmphasisParams,
    /// Bounds on the files read.
    pub read_limits: ReadLimits,
}

impl EmphasizeRequest {
    /// Checks the paths and bounds and resolves the input.
    ///
    /// # Errors
    /// [`CommandError::Range`] for a value outside its range,
    /// [`CommandError::Usage`] for paths that do not fit (`--example` with
    /// IN, OUT the input, OUT in a folder that does not exist).
    pub fn plan(self) -> Result<EmphasizePlan, CommandError> {
        let ks = KS_RANGE.check("--ks", self.ks)?;
        let params = EmphasisParams {
            sigma_low_px: SIGMA_PX_RANGE.check("--sigma-low", self.sigma_low)?,
            sigma_high_px: SIGMA_PX_RANGE.check("--sigma-high", self.sigma_high)?,
            clamp: CLAMP_RANGE.check("--clamp", self.clamp)?,
            height: self.height.map(|h| h as usize),
            ..EmphasisParams::default()
        };
        params.validate()?;
        let megapixels = MEGAPIXELS_RANGE.check("--max-megapixels", self.max_megapixels)?;
        let usage = |message: String| Err(CommandError::Usage(message));
        let (input, output) = match (self.example, <[PathBuf; 2]>::try_from(self.paths)) {
            (true, Err(paths)) if paths.len() == 1 && self.mask.is_none() => {
                (Input::Example, paths.into_iter().next().expect("one path"))
            }
            (true, _) if self.mask.is_some() => {
                return usage("--example comes with its own mask: leave out --mask".into())
            }
            (true, _) => {
                return usage("with --example give only OUT (the example is the input)".into())
            }
            (false, Ok([path, output])) => {
                if same_file(&path, &output) {
                    return usage(format!(
                        "OUT {} is the input: write the result to another file",
                        output.display()
                    ));
                }
                if let Some(folder) = output.parent().filter(|p| !p.as_os_str().is_empty()) {
                    if !folder.is_dir() {
                        return usage(format!(
                            "OUT {}: the folder {} does not exist",
                            output.display(),
                            folder.display()
                        ));
                    }
                }
                let mask = self.mask;
                (Input::File { path, mask }, output)
            }
            (false, _) => return usage("expected IN and OUT (or --example OUT)".into()),
        };
        Ok(EmphasizePlan {
            input,
            output,
            ks,
            params,
            read_limits: ReadLimits::from_megapixels(megapixels),
        })
    }
}

/// What `emphasize` wrote; printed by [`std::fmt::Display`].
#[derive(Debug, Clone, PartialEq)]
pub struct Emphasized {
    /// The output PNG.
    pub output: PathBuf,
    /// Its size, pixels.
    pub size: (usize, usize),
    /// The texture scale factor.
    pub ks: f32,
    /// Pixels clipped to 0–255.
    pub clipped: usize,
}

/// Emphasises the planned image and writes the PNG.
///
/// # Errors
/// The input or mask cannot be read (or the mask is of another size), the
/// pipeline fails, or the PNG cannot be written.
pub fn emphasize(plan: &EmphasizePlan) -> Result<Emphasized, CommandError> {
    let (image, weights, input_name) = match &plan.input {
        Input::Example => {
            let (image, mask) = texture::example::two_textures(1024, 768);
            (image, Some(mask), "the built-in example".to_string())
        }
        Input::File { path, mask } => {
            let image = imageio::read_luma(path, &plan.read_limits)?;
            let weights = mask
                .as_deref()
                .map(|m| read_mask(m, image.size(), &plan.read_limits))
                .transpose()?;
            (image, weights, path.display().to_string())
        }
    };
    let (w, h) = image.size();
    let analysis =
        PowerMapAnalysis::new(&image, &plan.params).map_err(|source| CommandError::Analyse {
            input: input_name,
            width: w,
            height: h,
            source,
        })?;
    let ks = match weights {
        Some(mut weights) => {
            weights.data_mut().iter_mut().for_each(|v| *v *= plan.ks);
            weights
        }
        None => Plane::filled(w, h, plan.ks),
    };
    let out = texture::quantize_u8(&analysis.synthesize(&ks)?);
    imageio::write_gray_png(&plan.output, w, h, &out.pixels)?;
    Ok(Emphasized {
        output: plan.output.clone(),
        size: (w, h),
        ks: plan.ks,
        clipped: out.clipped,
    })
}

impl std::fmt::Display for Emphasized {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (w, h) = self.size;
        let percent = 100.0 * self.clipped as f64 / (w * h) as f64;
        writeln!(
            f,
            "{}: {w}×{h}, ks {}, {} pixels clipped to 0–255 ({percent:.2}%)",
            self.output.display(),
            self.ks,
            self.clipped
        )
    }
}

/// Reads the mask at `path` as a ks weight map (0–1) of the given size.
fn read_mask(
    path: &Path,
    size: (usize, usize),
    limits: &ReadLimits,
) -> Result<Plane, CommandError> {
    let mut mask = imageio::read_luma(path, limits)?;
    if mask.size() != size {
        return Err(CommandError::Usage(format!(
            "--mask {}: the mask is {}×{}, expected the input's size {}×{}",
            path.display(),
            mask.width(),
            mask.height(),
            size.0,
            size.1
        )));
    }
    mask.data_mut().iter_mut().for_each(|v| *v /= 255.0);
    Ok(mask)
}

/// Whether `a` and `b` name the same file (`b` need not exist yet).
fn same_file(a: &Path, b: &Path) -> bool {
    let canonical = |p: &Path| {
        p.canonicalize().ok().or_else(|| {
            let parent = p.parent().filter(|d| !d.as_os_str().is_empty());
            let dir = parent.unwrap_or(Path::new(".")).canonicalize().ok()?;
            Some(dir.join(p.file_name()?))
        })
    };
    match (canonical(a), canonical(b)) {
        (Some(a), Some(b)) => a == b,
        _ => a == b,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(paths: &[&str]) -> EmphasizeRequest {
        EmphasizeRequest {
            paths: paths.iter().map(PathBuf::from).collect(),
            ks: 1.0,
            mask: None,
            sigma_low: texture::SIGMA_LOW_PX,
            sigma_high: texture::SIGMA_HIGH_PX,
            clamp: texture::CLAMP,
            height: None,
            example: false,
            max_megapixels: imageio::DEFAULT_MAX_MEGAPIXELS,
        }
    }

    #[test]
    fn values_outside_their_range_are_refused_naming_the_flag_and_range() {
        type Spoil = fn(&mut EmphasizeRequest);
        let cases: [(Spoil, &str); 4] = [
            (|r| r.ks = 8.5, "--ks 8.5: expected ks from -8 to 8"),
            (
                |r| r.sigma_high = -1.0,
                "--sigma-high -1: expected a σ in pixels ≥ 0",
            ),
            (|r| r.clamp = 0.0, "--clamp 0: expected a clamp factor > 0"),
            (
                |r| r.max_megapixels = 0.0,
                "--max-megapixels 0: expected megapixels from 0.01 to 1000",
            ),
        ];
        for (spoil, want) in cases {
            let mut r = request(&["in.png", "out.png"]);
            spoil(&mut r);
            assert_eq!(r.plan().unwrap_err().to_string(), want);
        }
    }

    #[test]
    fn the_example_takes_only_out_and_a_file_takes_in_and_out() {
        let mut r = request(&["out.png"]);
        r.example = true;
        let plan = r.plan().unwrap();
        assert_eq!(
            (plan.input, plan.output),
            (Input::Example, "out.png".into())
        );
        let mut r = request(&["in.png", "out.png"]);
        r.example = true;
        assert!(r.plan().unwrap_err().to_string().contains("give only OUT"));
        let r = request(&["out.png"]);
        assert_eq!(
            r.plan().unwrap_err().to_string(),
            "expected IN and OUT (or --example OUT)"
        );
        let mut r = request(&["in.png", "out.png"]);
        r.mask = Some("m.png".into());
        r.height = Some(3);
        let plan = r.plan().unwrap();
        assert_eq!(plan.params.height, Some(3));
        assert_eq!(
            plan.input,
            Input::File {
                path: "in.png".into(),
                mask: Some("m.png".into())
            }
        );
    }

    #[test]
    fn out_may_not_be_the_input_nor_in_a_missing_folder() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.png");
        std::fs::write(&input, b"x").unwrap();
        let same = dir.path().join(".").join("in.png");
        let r = request(&[input.to_str().unwrap(), same.to_str().unwrap()]);
        assert!(r.plan().unwrap_err().to_string().contains("is the input"));
        let missing = dir.path().join("no-such-folder/out.png");
        let r = request(&[input.to_str().unwrap(), missing.to_str().unwrap()]);
        assert!(r.plan().unwrap_err().to_string().contains("does not exist"));
    }
}
