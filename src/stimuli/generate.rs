//! Generating a stimulus set: every layout in each of the set's conditions
//! (the thesis's five unless a conditions file names others,
//! [`ConditionSet`]), with its manifest and contact sheets.
//!
//! Per layout, one [`PowerMapAnalysis`] of the image serves every texture
//! condition: each is a ks map (for the five, the table in docs/design.md,
//! [`Condition::thesis_region_scales`]) built from the feathered target and
//! distractor masks, synthesised and quantised to 8 bits; a Gaussian blur
//! or unsharp mask is blended in through the same masks
//! ([`super::traditional`]), its strength given or matched to a target
//! contrast. The target's
//! texture contrast ([`super::contrast`]) is measured on every condition's
//! final 8-bit image. Layouts run in parallel on a pool of `jobs` threads,
//! each holding one layout's analysis at a time, which bounds the memory.
//!
//! A set can never be silently useless: a modified condition whose image
//! equals the Original, or a target contrast that does not rise strictly
//! Blurrier < Blurry < Original < Sharp < Sharper, stops generation with
//! the layout and the numbers (unless [`GenerateOptions::allow_flat`]).
//!
//! Everything is checked before anything is written, and the set is
//! written into a staging folder ([`crate::atomic::StagedDir`]) renamed
//! into place at the end; an existing folder is replaced only under the
//! ownership rule of [`super::staging`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use rayon::prelude::*;

use crate::atomic::{self, AtomicError, StagedDir};
use crate::condition::spec::{MAX_AMOUNT, MAX_SIGMA_PX};
use crate::condition::{
    Condition, ConditionSet, ConditionSpec, Method, RegionScales, Regions, Strength,
};
use crate::imageio::{encode_gray_png, ReadLimits};
use crate::provenance::{sha256_hex, software_version};
use crate::texture::{
    max_height, quantize_u8, EmphasisParams, Plane, PowerMapAnalysis, TextureError,
};

use super::builtin::builtin_layout;
use super::contrast::{ContrastProbe, CONTRAST_LEVELS, RING_INNER_PX, RING_OUTER_PX};
use super::layouts::{
    self, LayoutError, LayoutsFile, PipelineSettings, PreparedLayout, CANVAS_GREY,
    DEFAULT_FEATHER_PX,
};
use super::manifest::{
    ClippedCount, ClippedPixels, FileEntry, ImageEntry, LayoutEntry, Manifest, MatchedParameter,
    MatchedStrength, PhotoArea, MANIFEST_FILE, SALIENCY_DIR,
};
use super::region::{feather, SoftMask};
use super::saliency::{rank_by_mean, region_saliency, saliency_map};
use super::scene::{self, DEFAULT_LAYOUT_COUNT, DEFAULT_SEED, PRACTICE_LAYOUT_COUNT};
use super::sheet::contact_sheet;
use super::staging::{check_destination, StagingError};
use super::traditional::{
    blend, gaussian_blurred, match_strength, region_weights, unsharp_masked, Unmatched,
    MATCH_TOLERANCE_NEPERS,
};

/// Where the default set goes when no `--out` is given.
pub const DEFAULT_SET_DIR: &str = "stimuli/sets/default";

/// Where a set's layouts come from.
#[derive(Debug, Clone, PartialEq)]
pub enum LayoutSource {
    /// The 20 built-in scenes and the 2 built-in practice scenes, drawn
    /// from `seed`.
    Builtin {
        /// The set's seed.
        seed: u64,
    },
    /// A layouts file (TOML), or a LabelMe annotation given on its own.
    File(PathBuf),
}

impl Default for LayoutSource {
    fn default() -> Self {
        LayoutSource::Builtin { seed: DEFAULT_SEED }
    }
}

impl LayoutSource {
    /// Where the set goes when no folder is given: [`DEFAULT_SET_DIR`] for
    /// the built-in scenes, `stimuli/sets/<file stem>` for a layouts file.
    #[must_use]
    pub fn default_out_dir(&self) -> PathBuf {
        match self {
            LayoutSource::Builtin { .. } => PathBuf::from(DEFAULT_SET_DIR),
            LayoutSource::File(path) => {
                let stem = path
                    .file_stem()
                    .map_or("layouts".into(), |s| s.to_string_lossy());
                Path::new("stimuli/sets").join(stem.as_ref())
            }
        }
    }
}

/// How to write a set.
#[derive(Debug, Clone, PartialEq)]
pub struct GenerateOptions {
    /// The set's folder.
    pub out: PathBuf,
    /// Layouts processed at once; 0 = one per CPU.
    pub jobs: usize,
    /// Replace an existing set (only one this program wrote; see
    /// [`super::staging::check_destination`]).
    pub force: bool,
    /// Write the set even when a condition equals the Original or the
    /// target contrast does not rise over the five conditions.
    pub allow_flat: bool,
    /// Bounds on the photographs and masks read.
    pub read_limits: ReadLimits,
    /// Refuse a layout when, in any condition, more than this fraction of
    /// its target's pixels are clipped (`None`: only warn, see
    /// [`CLIPPED_WARNING_FRACTION`]).
    pub max_clipped_fraction: Option<f64>,
    /// Compute each image's saliency map ([`super::saliency`]): write it
    /// as `saliency/{image}` and record the target's mean and peak
    /// saliency and its rank among the layout's regions in the manifest.
    pub saliency: bool,
    /// The set's conditions (the thesis's five by default).
    pub conditions: ConditionSet,
}

impl GenerateOptions {
    /// Options writing into `out` with every default: one job per CPU, no
    /// replacing, no flat sets, the default read limits.
    #[must_use]
    pub fn new(out: impl Into<PathBuf>) -> GenerateOptions {
        GenerateOptions {
            out: out.into(),
            jobs: 0,
            force: false,
            allow_flat: false,
            read_limits: ReadLimits::default(),
            max_clipped_fraction: None,
            saliency: false,
            conditions: ConditionSet::thesis(),
        }
    }
}

/// What the caller is told as generation goes on.
#[derive(Debug, Clone, Copy)]
pub enum Progress<'a> {
    /// A staging folder left beside the destination by a run that was
    /// killed was removed.
    RemovedStale {
        /// The folder removed.
        path: &'a Path,
    },
    /// Every layout checked; generation starts.
    Started {
        /// Number of layouts.
        layouts: usize,
    },
    /// One layout's images are written.
    LayoutDone {
        /// Its id.
        id: &'a str,
        /// Layouts done so far, this one included.
        done: usize,
        /// Layouts in all.
        total: usize,
    },
}

/// Why a set could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum GenerateError {
    /// A layout is bad (file, line and layout named).
    #[error(transparent)]
    Layout(#[from] LayoutError),
    /// The destination cannot be written or replaced.
    #[error(transparent)]
    Staging(#[from] StagingError),
    /// The staging folder could not be made or put in place.
    #[error(transparent)]
    Atomic(#[from] AtomicError),
    /// A layout's conditions do not differ as they must.
    #[error("layout {layout:?}: {message} (pass --allow-flat to write it anyway)")]
    Flat {
        /// The layout.
        layout: String,
        /// What is flat, with the numbers.
        message: String,
    },
    /// Too much of a layout's target is clipped in some condition.
    #[error(
        "layout {layout:?}: {percent:.1} % of the target's pixels are clipped to 0 or 255 in \
         {condition}, more than --max-clipped-fraction {limit} allows; try a smaller clamp or \
         larger sigma_high_px for the set, or a target region of less extreme contrast"
    , percent = fraction * 100.0)]
    Clipped {
        /// The layout.
        layout: String,
        /// The condition with the most clipping.
        condition: Condition,
        /// Fraction of the target's pixels clipped there.
        fraction: f64,
        /// The limit given.
        limit: f64,
    },
    /// No strength in range gives a matched condition its wanted contrast.
    #[error("layout {layout:?}, condition {condition}: {message}")]
    Unmatched {
        /// The layout.
        layout: String,
        /// The matched condition.
        condition: Condition,
        /// Wanted, reachable, found.
        message: String,
    },
    /// The texture pipeline refused a layout.
    #[error("layout {layout:?}: {source}")]
    Texture {
        /// The layout.
        layout: String,
        /// What the pipeline said.
        source: TextureError,
    },
    /// A file of the set could not be written.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The thread pool could not be built.
    #[error("cannot start {jobs} worker threads: {message}")]
    Threads {
        /// Threads asked for.
        jobs: usize,
        /// What went wrong.
        message: String,
    },
}

/// The pipeline and region settings of a set.
#[derive(Debug, Clone)]
struct Settings {
    /// The set's parameters, every default resolved.
    params: EmphasisParams,
    feather_px: f64,
}

/// The pipeline parameters of `settings` (thesis defaults where not given)
/// for a stimulus of `size`, checked.
fn pipeline_params(
    settings: PipelineSettings,
    size: (usize, usize),
) -> Result<EmphasisParams, String> {
    let mut params = EmphasisParams::default();
    params.sigma_low_px = settings.sigma_low_px.unwrap_or(params.sigma_low_px);
    params.sigma_high_px = settings.sigma_high_px.unwrap_or(params.sigma_high_px);
    params.clamp = settings.clamp.unwrap_or(params.clamp);
    params.height = settings.height.or(params.height);
    params.validate().map_err(|e| e.to_string())?;
    if let Some(levels) = params.height {
        let max = max_height(size.0, size.1);
        if levels > max {
            return Err(format!(
                "height = {levels}, but a {}×{} stimulus allows at most {max}",
                size.0, size.1
            ));
        }
    }
    Ok(params)
}

/// File name of a layout's image in a condition.
#[must_use]
pub fn image_file_name(layout: &str, condition: Condition) -> String {
    format!("{layout}_{condition}.png")
}

/// File name of a layout's contact sheet.
#[must_use]
pub fn contact_sheet_file_name(layout: &str) -> String {
    format!("{layout}_contact.png")
}

/// File name of a layout's target preview.
#[must_use]
pub fn target_preview_file_name(layout: &str) -> String {
    format!("{layout}_target.png")
}

/// Margin around the target's bounding box in its preview, pixels.
pub const PREVIEW_MARGIN_PX: f64 = 8.0;

/// Generates the set of `source` into `options.out` and returns its
/// manifest (also written there as `manifest.json`).
pub fn generate(
    source: &LayoutSource,
    options: &GenerateOptions,
    progress: &(dyn Fn(Progress<'_>) + Sync),
) -> Result<Manifest, GenerateError> {
    check_destination(&options.out, options.force)?;
    let (tasks, settings, seed, (width, height), layouts_file) = match source {
        LayoutSource::Builtin { seed } => {
            let tasks: Vec<Task> = (0..DEFAULT_LAYOUT_COUNT + PRACTICE_LAYOUT_COUNT)
                .map(Task::Builtin)
                .collect();
            let settings = Settings {
                params: EmphasisParams::default(),
                feather_px: DEFAULT_FEATHER_PX,
            };
            let size = (scene::SCENE_WIDTH_PX, scene::SCENE_HEIGHT_PX);
            (tasks, settings, *seed, size, None)
        }
        LayoutSource::File(path) => {
            let file = LayoutsFile::load(path)?;
            let prepared = layouts::prepare(&file, &options.read_limits)?;
            let size = (file.width_px as usize, file.height_px as usize);
            let params = pipeline_params(file.pipeline, size).map_err(|message| LayoutError {
                file: path.clone(),
                line: None,
                layout: None,
                message: format!("[pipeline]: {message}"),
            })?;
            let tasks = prepared
                .into_iter()
                .map(|layout| {
                    let own = pipeline_params(layout.pipeline.over(file.pipeline), size).map_err(
                        |message| LayoutError {
                            file: path.clone(),
                            line: None,
                            layout: Some(layout.id.clone()),
                            message: format!("pipeline: {message}"),
                        },
                    )?;
                    Ok(Task::Prepared(Box::new(layout), own))
                })
                .collect::<Result<Vec<Task>, LayoutError>>()?;
            let settings = Settings {
                params,
                feather_px: file.feather_px,
            };
            (tasks, settings, file.seed, size, Some(file.source_file()))
        }
    };
    let (stage, removed) = StagedDir::begin(&options.out)?;
    for path in &removed {
        progress(Progress::RemovedStale { path });
    }
    let jobs = if options.jobs == 0 {
        std::thread::available_parallelism().map_or(1, usize::from)
    } else {
        options.jobs
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| GenerateError::Threads {
            jobs,
            message: e.to_string(),
        })?;
    progress(Progress::Started {
        layouts: tasks.len(),
    });
    let done = AtomicUsize::new(0);
    let total = tasks.len();
    let dir = stage.path().to_path_buf();
    let results: Vec<(LayoutEntry, Vec<ImageEntry>)> = pool.install(|| {
        tasks
            .into_par_iter()
            .with_max_len(1)
            .map(|task| {
                let (layout, params, analysis) = match task {
                    Task::Builtin(index) => {
                        let (built, analysis) =
                            builtin_layout(index, seed, &settings.params, settings.feather_px)
                                .map_err(|source| GenerateError::Texture {
                                    layout: scene::layout_id(index),
                                    source,
                                })?;
                        (built.layout, settings.params.clone(), Some(analysis))
                    }
                    Task::Prepared(layout, params) => (*layout, params, None),
                };
                let result = generate_layout(&layout, &params, analysis, &settings, &dir, options)?;
                let n = done.fetch_add(1, Ordering::SeqCst) + 1;
                progress(Progress::LayoutDone {
                    id: &layout.id,
                    done: n,
                    total,
                });
                Ok(result)
            })
            .collect::<Result<Vec<_>, GenerateError>>()
    })?;
    let mut manifest = Manifest {
        generator: software_version(),
        width_px: width as u32,
        height_px: height as u32,
        seed,
        layouts: Vec::with_capacity(results.len()),
        images: Vec::with_capacity(results.len() * options.conditions.len()),
        layouts_file,
        conditions: options.conditions.records(),
    };
    for (layout, images) in results {
        manifest.layouts.push(layout);
        manifest.images.extend(images);
    }
    let manifest_path = stage.path().join(MANIFEST_FILE);
    let json = serde_json::to_string_pretty(&manifest).map_err(|e| GenerateError::Write {
        path: manifest_path.clone(),
        message: e.to_string(),
    })?;
    atomic::write_file(&manifest_path, (json + "\n").as_bytes())?;
    // The destination may have changed while the set was made.
    check_destination(&options.out, options.force)?;
    stage.commit()?;
    Ok(manifest)
}

enum Task {
    Builtin(usize),
    /// A layout of a layouts file, with its own parameters resolved.
    Prepared(Box<PreparedLayout>, EmphasisParams),
}

/// The per-pixel ks map of `scales`: `rest` everywhere, blended towards
/// `distractors` under the distractor masks (their maximum where they
/// overlap) and then towards `target` under the target's mask.
#[must_use]
pub fn ks_map(
    width: usize,
    height: usize,
    target: &SoftMask,
    distractors: &[SoftMask],
    scales: RegionScales,
) -> Plane {
    let mut distractor = vec![0.0_f32; width * height];
    for mask in distractors {
        mask.for_each(|x, y, v| {
            let d = &mut distractor[y * width + x];
            *d = d.max(v);
        });
    }
    let mut ks: Vec<f32> = distractor
        .iter()
        .map(|&m| scales.rest + (scales.distractors - scales.rest) * m)
        .collect();
    target.for_each(|x, y, m| {
        let k = &mut ks[y * width + x];
        *k += (scales.target - *k) * m;
    });
    Plane::new(width, height, ks)
}

/// Writes one layout's five images, contact sheet and target preview into
/// `dir`, with `analysis` of its image if it was already made. Unless
/// `options.allow_flat`, refuses a layout whose conditions do not differ as
/// they must ([`check_not_flat`]); refuses one clipped beyond
/// `options.max_clipped_fraction`.
fn generate_layout(
    layout: &PreparedLayout,
    layout_params: &EmphasisParams,
    analysis: Option<PowerMapAnalysis>,
    settings: &Settings,
    dir: &Path,
    options: &GenerateOptions,
) -> Result<(LayoutEntry, Vec<ImageEntry>), GenerateError> {
    let (w, h) = layout.image.size();
    let texture_err = |source| GenerateError::Texture {
        layout: layout.id.clone(),
        source,
    };
    let write_err = |file: &str, message: String| GenerateError::Write {
        path: dir.join(file),
        message,
    };
    let image = &layout.image;
    let frame = AnalysisFrame::of(layout);
    let params = frame.params(layout_params, (w, h));
    let analysis = match analysis {
        Some(a) => a,
        None => PowerMapAnalysis::new(&frame.input(image), &params).map_err(texture_err)?,
    };
    let feather_px = settings.feather_px as f32;
    let target_mask = feather(&layout.target.mask, feather_px);
    let distractor_masks: Vec<SoftMask> = layout
        .distractors
        .iter()
        .map(|d| feather(&d.mask, feather_px))
        .collect();
    let probe = ContrastProbe::new(&layout.target.region.polygon);
    let parts = ClippingParts::new(layout);
    let weights_of = |regions| region_weights(w, h, &target_mask, &distractor_masks, regions);
    // A traditional filter's image at its strength, given or found.
    let filtered = |filter: &Filter,
                    strength: Strength,
                    parameter: MatchedParameter,
                    apply_to: Regions,
                    made: &BTreeMap<Condition, f64>|
     -> Result<(Plane, Option<MatchedStrength>), StrengthError> {
        let weights = weights_of(apply_to);
        let (value, matched) = resolve_strength(
            strength,
            parameter,
            made,
            |s| filter.apply(image, &frame, &weights, s),
            |shown| probe.measure(shown, params.sigma_low_px, params.power_floor_rel),
        )?;
        Ok((filter.apply(image, &frame, &weights, value), matched))
    };
    // One condition's image, with the measured contrasts of the conditions
    // already made (a matched condition needs the one it matches).
    let make =
        |spec: &ConditionSpec, made: &BTreeMap<Condition, f64>| -> Result<Made, GenerateError> {
            let condition = spec.condition;
            let mut matched = None;
            let output = match spec.method {
                Method::Original => image.clone(),
                Method::Texture(scales) => {
                    let ks = ks_map(w, h, &target_mask, &distractor_masks, scales);
                    let synthesized = analysis
                        .synthesize(&frame.input(&ks))
                        .map_err(texture_err)?;
                    frame.composite(image, synthesized)
                }
                Method::GaussianBlur { sigma_px, apply_to } => {
                    let out;
                    (out, matched) = filtered(
                        &Filter::Blur,
                        sigma_px,
                        MatchedParameter::SigmaPx,
                        apply_to,
                        made,
                    )
                    .map_err(|e| e.at(&layout.id, condition))?;
                    out
                }
                Method::UnsharpMask {
                    radius_px,
                    amount,
                    threshold,
                    apply_to,
                } => {
                    let filter = Filter::Unsharp {
                        blurred: frame.filtered(image, |p| gaussian_blurred(p, radius_px)),
                        threshold,
                    };
                    let out;
                    (out, matched) =
                        filtered(&filter, amount, MatchedParameter::Amount, apply_to, made)
                            .map_err(|e| e.at(&layout.id, condition))?;
                    out
                }
            };
            let quantized = quantize_u8(&output);
            let clipped = parts.count(&output, quantized.clipped);
            let shown = shown_plane(w, h, &quantized.pixels);
            let c = probe
                .measure(&shown, params.sigma_low_px, params.power_floor_rel)
                .map_err(texture_err)?;
            let salience = options.saliency.then(|| ImageSaliency::of(&shown, layout));
            if let Some(m) = &mut matched {
                m.achieved_contrast = c;
            }
            Ok(Made {
                condition,
                pixels: quantized.pixels,
                contrast: c,
                clipped,
                salience,
                matched,
            })
        };
    // The conditions are independent but for matched strengths, made after
    // the conditions they match; made in parallel they also keep both
    // workers busy while the last layouts of a set finish.
    let specs = options.conditions.specs();
    let mut made: Vec<Option<Made>> = (0..specs.len()).map(|_| None).collect();
    let mut contrasts = BTreeMap::new();
    for matched_stage in [false, true] {
        let stage: Vec<(usize, Made)> = specs
            .par_iter()
            .enumerate()
            .filter(|(_, spec)| spec.method.is_matched() == matched_stage)
            .map(|(k, spec)| Ok((k, make(spec, &contrasts)?)))
            .collect::<Result<_, GenerateError>>()?;
        for (k, m) in stage {
            contrasts.insert(m.condition, m.contrast);
            made[k] = Some(m);
        }
    }
    let made: Vec<Made> = made.into_iter().flatten().collect();
    let matched: BTreeMap<Condition, MatchedStrength> = made
        .iter()
        .filter_map(|m| Some((m.condition, m.matched?)))
        .collect();
    let contrast: BTreeMap<Condition, f64> =
        made.iter().map(|m| (m.condition, m.contrast)).collect();
    let clipped: BTreeMap<Condition, ClippedPixels> =
        made.iter().map(|m| (m.condition, m.clipped)).collect();
    let mut salience: BTreeMap<Condition, ImageSaliency> = BTreeMap::new();
    let pixels: Vec<(Condition, Vec<u8>)> = made
        .into_iter()
        .map(|m| {
            if let Some(sal) = m.salience {
                salience.insert(m.condition, sal);
            }
            (m.condition, m.pixels)
        })
        .collect();
    if !options.allow_flat {
        check_not_flat(&pixels, &contrast, &options.conditions).map_err(|message| {
            GenerateError::Flat {
                layout: layout.id.clone(),
                message,
            }
        })?;
    }
    if let Some(limit) = options.max_clipped_fraction {
        let (condition, worst) = most_clipped_target(&clipped);
        if worst > limit {
            return Err(GenerateError::Clipped {
                layout: layout.id.clone(),
                condition,
                fraction: worst,
                limit,
            });
        }
    }
    let distractor_regions: Vec<_> = layout
        .distractors
        .iter()
        .map(|d| d.region.clone())
        .collect();
    let encoded: Vec<(String, Vec<u8>)> = pixels
        .par_iter()
        .map(|(condition, p)| {
            let file = image_file_name(&layout.id, *condition);
            let bytes = encode_gray_png(w, h, p).map_err(|m| write_err(&file, m))?;
            Ok((file, bytes))
        })
        .collect::<Result<_, GenerateError>>()?;
    let saliency_maps = write_saliency_maps(&salience, &layout.id, (w, h), dir)?;
    let images: Vec<ImageEntry> = pixels
        .iter()
        .zip(&encoded)
        .map(|((condition, _), (file, bytes))| {
            let sal = salience.get(condition);
            ImageEntry {
                layout: layout.id.clone(),
                condition: *condition,
                file: file.clone(),
                sha256: sha256_hex(bytes),
                target: layout.target.region.clone(),
                clipped: clipped.get(condition).copied(),
                saliency_map: saliency_maps.get(condition).cloned(),
                target_saliency_mean: sal.map(|s| nine_decimals(s.target_mean)),
                target_saliency_peak: sal.map(|s| nine_decimals(s.target_peak)),
                target_saliency_rank: sal.map(|s| s.target_rank),
                matched: matched.get(condition).copied(),
            }
        })
        .collect();
    let mut files = encoded;
    let views: Vec<(Condition, &[u8])> = pixels.iter().map(|(c, p)| (*c, p.as_slice())).collect();
    let order = options.conditions.display_order();
    let (sw, sh, sheet) = contact_sheet(
        &views,
        &order,
        w,
        h,
        &layout.target.region,
        &distractor_regions,
    );
    let sheet_file = contact_sheet_file_name(&layout.id);
    let sheet_bytes = encode_gray_png(sw, sh, &sheet).map_err(|m| write_err(&sheet_file, m))?;
    let sheet_entry = FileEntry {
        file: sheet_file.clone(),
        sha256: sha256_hex(&sheet_bytes),
    };
    files.push((sheet_file, sheet_bytes));
    let (pw, ph, preview) = target_preview(image, layout, PREVIEW_MARGIN_PX, CANVAS_GREY);
    let preview_file = target_preview_file_name(&layout.id);
    let preview_bytes =
        encode_gray_png(pw, ph, &preview).map_err(|m| write_err(&preview_file, m))?;
    let preview_entry = FileEntry {
        file: preview_file.clone(),
        sha256: sha256_hex(&preview_bytes),
    };
    files.push((preview_file, preview_bytes));
    let named: Vec<(&str, &[u8])> = files
        .iter()
        .map(|(n, b)| (n.as_str(), b.as_slice()))
        .collect();
    atomic::write_files(dir, &named)?;
    let p = &params;
    let mut parameters = BTreeMap::new();
    parameters.insert("sigma_low_px".to_string(), f64::from(p.sigma_low_px));
    parameters.insert("sigma_high_px".to_string(), f64::from(p.sigma_high_px));
    parameters.insert("clamp".to_string(), f64::from(p.clamp));
    parameters.insert("power_floor_rel".to_string(), f64::from(p.power_floor_rel));
    parameters.insert(
        "pyramid_height".to_string(),
        analysis.pyramid().levels() as f64,
    );
    parameters.insert("feather_px".to_string(), settings.feather_px);
    parameters.insert("contrast_levels".to_string(), CONTRAST_LEVELS as f64);
    parameters.insert("ring_inner_px".to_string(), RING_INNER_PX);
    parameters.insert("ring_outer_px".to_string(), RING_OUTER_PX);
    let entry = LayoutEntry {
        id: layout.id.clone(),
        source: layout.source.clone(),
        source_sha256: layout.source_sha256.clone(),
        photo_area: layout.photo_area,
        practice: layout.practice,
        seed: layout.seed,
        target: layout.target.region.clone(),
        distractors: distractor_regions,
        transform: layout.transform,
        parameters,
        texture_contrast: contrast,
        target_preview: Some(preview_entry),
        contact_sheet: Some(sheet_entry),
    };
    Ok((entry, images))
}

/// One condition's image of a layout, made and measured.
struct Made {
    condition: Condition,
    pixels: Vec<u8>,
    contrast: f64,
    clipped: ClippedPixels,
    salience: Option<ImageSaliency>,
    matched: Option<MatchedStrength>,
}

/// An 8-bit image as the plane the contrast and saliency are measured on.
fn shown_plane(w: usize, h: usize, pixels: &[u8]) -> Plane {
    Plane::new(w, h, pixels.iter().map(|&v| f32::from(v)).collect())
}

/// A traditional filter of a condition, ready to apply at any strength.
enum Filter {
    /// A Gaussian blur; the strength is σ, pixels.
    Blur,
    /// An unsharp mask with its blur made; the strength is the amount.
    Unsharp {
        /// `G_r ∗ image` inside the photograph's frame.
        blurred: Plane,
        /// Grey levels.
        threshold: f64,
    },
}

impl Filter {
    /// The stimulus with the filter at `strength` blended in through
    /// `weights`; the canvas around a photograph stays as it is.
    fn apply(&self, image: &Plane, frame: &AnalysisFrame, weights: &Plane, strength: f64) -> Plane {
        let filtered = match self {
            Filter::Blur => frame.filtered(image, |p| gaussian_blurred(p, strength)),
            Filter::Unsharp { blurred, threshold } => {
                unsharp_masked(image, blurred, strength, *threshold)
            }
        };
        blend(image, &filtered, weights)
    }
}

/// Why a matched strength could not be found (the layout and condition
/// are added by [`StrengthError::at`]).
enum StrengthError {
    Texture(TextureError),
    Unmatched(String),
}

impl StrengthError {
    fn at(self, layout: &str, condition: Condition) -> GenerateError {
        match self {
            StrengthError::Texture(source) => GenerateError::Texture {
                layout: layout.to_string(),
                source,
            },
            StrengthError::Unmatched(message) => GenerateError::Unmatched {
                layout: layout.to_string(),
                condition,
                message,
            },
        }
    }
}

/// The strength to apply: the given value, or the one whose 8-bit image
/// (`image_at(strength)`, quantised) has the wanted target contrast
/// (`measure`), found by [`match_strength`] over `(0, max]` to
/// [`MATCH_TOLERANCE_NEPERS`]; with the record of a found one (its
/// achieved contrast filled in by the caller's final measure).
fn resolve_strength(
    strength: Strength,
    parameter: MatchedParameter,
    made: &BTreeMap<Condition, f64>,
    image_at: impl Fn(f64) -> Plane,
    measure: impl Fn(&Plane) -> Result<f64, TextureError>,
) -> Result<(f64, Option<MatchedStrength>), StrengthError> {
    let (wanted, whose) = match strength {
        Strength::Value(v) => return Ok((v, None)),
        Strength::MatchContrastOf(c) => {
            let wanted = made.get(&c).copied().ok_or_else(|| {
                StrengthError::Unmatched(format!("condition {c} to match was not made"))
            })?;
            (wanted, format!("{c}'s"))
        }
        Strength::TargetContrast(v) => (v, "the set's".to_string()),
    };
    let max = match parameter {
        MatchedParameter::SigmaPx => MAX_SIGMA_PX,
        MatchedParameter::Amount => MAX_AMOUNT,
    };
    let name = parameter.name();
    let contrast_at = |s: f64| {
        let out = image_at(s);
        let shown = shown_plane(out.width(), out.height(), &quantize_u8(&out).pixels);
        measure(&shown)
    };
    let found = match_strength(max, wanted, MATCH_TOLERANCE_NEPERS, contrast_at)
        .map_err(StrengthError::Texture)?;
    match found {
        Ok(m) => Ok((
            m.value,
            Some(MatchedStrength {
                parameter,
                value: m.value,
                wanted_contrast: wanted,
                achieved_contrast: m.contrast,
            }),
        )),
        Err(Unmatched::OutOfReach { at_zero, at_max }) => Err(StrengthError::Unmatched(format!(
            "the wanted target contrast {wanted:.3} ({whose}) is out of reach: {name} in \
             (0, {max}] gives {lo:.3} to {hi:.3} (within {MATCH_TOLERANCE_NEPERS})",
            lo = at_zero.min(at_max),
            hi = at_zero.max(at_max),
        ))),
        Err(Unmatched::NotConverged {
            best_value,
            best_contrast,
        }) => Err(StrengthError::Unmatched(format!(
            "no {name} in (0, {max}] gives the wanted target contrast {wanted:.3} ({whose}) \
             within {MATCH_TOLERANCE_NEPERS}: the closest, {name} = {best_value:.4}, gives \
             {best_contrast:.3} (the contrast does not change smoothly with {name} here)"
        ))),
    }
}

/// One image's saliency ([`super::saliency`]): its map at the stimulus
/// size and the target's statistics.
struct ImageSaliency {
    /// The map as 8-bit grey, its largest value 255 (the model's values
    /// are the manifest's; an image's largest `S` is often a tenth of `M`).
    map_pixels: Vec<u8>,
    target_mean: f64,
    target_peak: f64,
    /// By mean, among the target and the distractors.
    target_rank: usize,
}

impl ImageSaliency {
    /// The saliency of `shown` (an image of `layout` as the subject sees
    /// it) and of the layout's target in it.
    fn of(shown: &Plane, layout: &PreparedLayout) -> ImageSaliency {
        let (w, h) = shown.size();
        let map = saliency_map(shown).at_size(w, h);
        let target = region_saliency(&map, &layout.target.mask);
        let distractors: Vec<f64> = layout
            .distractors
            .iter()
            .map(|d| region_saliency(&map, &d.mask).mean)
            .collect();
        let largest = map.data().iter().copied().fold(0.0, f32::max);
        let gain = if largest > 0.0 { 255.0 / largest } else { 0.0 };
        let map_pixels = map
            .data()
            .iter()
            .map(|&v| (v * gain).round().clamp(0.0, 255.0) as u8)
            .collect();
        ImageSaliency {
            map_pixels,
            target_mean: target.mean,
            target_peak: target.peak,
            target_rank: rank_by_mean(target.mean, &distractors),
        }
    }
}

/// Writes the saliency maps of a layout's images into `dir/saliency/`
/// (`saliency/{image file}`) and returns their manifest entries.
fn write_saliency_maps(
    salience: &BTreeMap<Condition, ImageSaliency>,
    layout: &str,
    (w, h): (usize, usize),
    dir: &Path,
) -> Result<BTreeMap<Condition, FileEntry>, GenerateError> {
    if salience.is_empty() {
        return Ok(BTreeMap::new());
    }
    let folder = dir.join(SALIENCY_DIR);
    let encoded: Vec<(Condition, String, Vec<u8>)> = salience
        .par_iter()
        .map(|(&condition, sal)| {
            let file = image_file_name(layout, condition);
            let bytes =
                encode_gray_png(w, h, &sal.map_pixels).map_err(|message| GenerateError::Write {
                    path: folder.join(&file),
                    message,
                })?;
            Ok((condition, file, bytes))
        })
        .collect::<Result<_, GenerateError>>()?;
    let named: Vec<(&str, &[u8])> = encoded
        .iter()
        .map(|(_, n, b)| (n.as_str(), b.as_slice()))
        .collect();
    atomic::write_files(&folder, &named)?;
    Ok(encoded
        .iter()
        .map(|(c, file, bytes)| {
            let entry = FileEntry {
                file: format!("{SALIENCY_DIR}/{file}"),
                sha256: sha256_hex(bytes),
            };
            (*c, entry)
        })
        .collect())
}

/// `v` to nine decimals: it then reads back from manifest.json as the very
/// number written.
fn nine_decimals(v: f64) -> f64 {
    (v * 1e9).round() / 1e9
}

/// Why a layout's conditions would make a useless experiment, if they
/// would: a modified condition whose 8-bit image is the photograph's
/// (the set's `original` condition), or, over the thesis's conditions the
/// set has (two or more), a target contrast that does not rise strictly
/// along [`Condition::THESIS_EMPHASIS_ORDER`].
fn check_not_flat(
    pixels: &[(Condition, Vec<u8>)],
    contrast: &BTreeMap<Condition, f64>,
    conditions: &ConditionSet,
) -> Result<(), String> {
    let original_condition = conditions
        .specs()
        .iter()
        .find(|s| s.method == Method::Original)
        .map(|s| s.condition);
    let original = pixels
        .iter()
        .find(|(c, _)| Some(*c) == original_condition)
        .map(|(_, p)| p.as_slice());
    for (condition, p) in pixels {
        if Some(*condition) != original_condition && Some(p.as_slice()) == original {
            return Err(format!(
                "the {condition} image is identical to the Original (the pipeline changed nothing)"
            ));
        }
    }
    let thesis: Vec<Condition> = Condition::THESIS_EMPHASIS_ORDER
        .into_iter()
        .filter(|&c| {
            conditions
                .get(c)
                .is_some_and(|s| Some(s.method) == thesis_method(c))
        })
        .collect();
    if thesis.len() < 2 {
        return Ok(());
    }
    let values: Vec<f64> = thesis
        .iter()
        .map(|c| contrast.get(c).copied().unwrap_or(f64::NAN))
        .collect();
    if !values.windows(2).all(|pair| pair[1] > pair[0]) {
        let listed: Vec<String> = thesis
            .iter()
            .zip(&values)
            .map(|(c, v)| format!("{c} {v:.3}"))
            .collect();
        return Err(format!(
            "the target's texture contrast does not rise strictly from {} to {}: {}; \
             to make it rise, try a larger target region (the contrast compares the target with \
             a ring around it), or other clamp, sigma_low_px or sigma_high_px values for this \
             layout (its pipeline = {{ ... }} in the layouts file)",
            thesis[0],
            thesis[thesis.len() - 1],
            listed.join(", ")
        ));
    }
    Ok(())
}

/// The target cut out of `image` (the Original): its bounding box grown by
/// `margin_px` (clipped to the image), every pixel outside the target
/// blended to `background` by the target's anti-aliased coverage, as the
/// thesis shows the search target (Figure 5-1a). Returns `(width, height,
/// pixels)`.
#[must_use]
pub fn target_preview(
    image: &Plane,
    layout: &PreparedLayout,
    margin_px: f64,
    background: f32,
) -> (usize, usize, Vec<u8>) {
    let (w, h) = image.size();
    let b = layout.target.region.bbox;
    let clip = |v: f64, n: usize| (v.max(0.0) as usize).min(n);
    let (x0, y0) = (
        clip((b.x0 - margin_px).floor(), w),
        clip((b.y0 - margin_px).floor(), h),
    );
    let (x1, y1) = (
        clip((b.x1 + margin_px).ceil(), w).max(x0 + 1).min(w),
        clip((b.y1 + margin_px).ceil(), h).max(y0 + 1).min(h),
    );
    let (pw, ph) = (x1 - x0, y1 - y0);
    let mask = &layout.target.mask;
    let mut out = Vec::with_capacity(pw * ph);
    for y in y0..y0 + ph {
        for x in x0..x0 + pw {
            let m = mask.get(x, y);
            let v = background + m * (image.get(x, y) - background);
            out.push(v.round().clamp(0.0, 255.0) as u8);
        }
    }
    (pw, ph, out)
}

/// The thesis's method for one of its conditions (`None` for others).
fn thesis_method(c: Condition) -> Option<Method> {
    let scales = c.thesis_region_scales()?;
    Some(if c == Condition::ORIGINAL {
        Method::Original
    } else {
        Method::Texture(scales)
    })
}

/// Narrowest layout column of [`contrast_table`], characters.
const ID_COLUMN: usize = 12;

/// The table `texsearch generate` prints: per layout, the target's texture
/// contrast in each condition, in the set's display order ([`ConditionSet::display_order`]); then the
/// share of the target's pixels clipped in each condition, with the most
/// clipped share of the distractors and of the whole image. Columns stay
/// aligned whatever the length of the layout ids.
#[must_use]
pub fn contrast_table(manifest: &Manifest) -> String {
    use std::fmt::Write;
    let id_width = manifest
        .layouts
        .iter()
        .map(|l| l.id.chars().count())
        .max()
        .map_or(ID_COLUMN, |longest| (longest + 2).max(ID_COLUMN));
    let order = manifest.condition_set().display_order();
    let mut out = String::from("target texture contrast (nepers, target minus ring):\n");
    let _ = write!(out, "{:<id_width$}", "layout");
    for &c in &order {
        let _ = write!(out, "{:>width$}", c.name(), width = column_width(c));
    }
    out.push('\n');
    for layout in &manifest.layouts {
        let _ = write!(out, "{:<id_width$}", layout.id);
        for &c in &order {
            let v = layout.texture_contrast.get(&c);
            let _ = write!(
                out,
                "{:>width$}",
                v.map_or("-".to_string(), |v| format!("{v:.3}")),
                width = column_width(c)
            );
        }
        out.push('\n');
    }
    out.push_str("\nclipped pixels (% of the target's pixels; distractors and image: the most over conditions):\n");
    let _ = write!(out, "{:<id_width$}", "layout");
    for &c in &order {
        let _ = write!(out, "{:>width$}", c.name(), width = column_width(c));
    }
    let _ = writeln!(out, "{:>13}{:>8}", "distractors", "image");
    let percent = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.2}", v * 100.0));
    for layout in &manifest.layouts {
        let images: Vec<_> = manifest
            .images
            .iter()
            .filter(|i| i.layout == layout.id)
            .collect();
        let clipped = |c: Condition| {
            images
                .iter()
                .find(|i| i.condition == c)
                .and_then(|i| i.clipped)
        };
        let most = |part: fn(&ClippedPixels) -> f64| {
            images
                .iter()
                .filter_map(|i| i.clipped.as_ref().map(part))
                .reduce(f64::max)
        };
        let _ = write!(out, "{:<id_width$}", layout.id);
        for &c in &order {
            let _ = write!(
                out,
                "{:>width$}",
                percent(clipped(c).map(|k| k.target.fraction)),
                width = column_width(c)
            );
        }
        let _ = writeln!(
            out,
            "{:>13}{:>8}",
            percent(most(|k| k.distractors.fraction)),
            percent(most(|k| k.image.fraction))
        );
    }
    out
}

/// Width of a condition's column in the tables: 10 characters, or the
/// name and two spaces for a longer name.
fn column_width(c: Condition) -> usize {
    (c.name().len() + 2).max(10)
}

/// The table `texsearch generate` prints after the contrast table when the
/// set has matched conditions: per layout and matched condition, the
/// parameter found and the contrast wanted and reached; `None` otherwise.
#[must_use]
pub fn matched_table(manifest: &Manifest) -> Option<String> {
    use std::fmt::Write;
    let matched: Vec<Condition> = manifest
        .condition_set()
        .display_order()
        .into_iter()
        .filter(|&c| {
            manifest
                .images
                .iter()
                .any(|i| i.condition == c && i.matched.is_some())
        })
        .collect();
    if matched.is_empty() {
        return None;
    }
    let id_width = manifest
        .layouts
        .iter()
        .map(|l| l.id.chars().count() + 2)
        .fold(ID_COLUMN, usize::max);
    let name_width = matched
        .iter()
        .map(|c| c.name().len() + 2)
        .fold(ID_COLUMN, usize::max);
    let mut out = format!(
        "\nmatched strength (the parameter found; target contrast wanted and reached, nepers, \
         within {MATCH_TOLERANCE_NEPERS}):\n"
    );
    let _ = writeln!(
        out,
        "{:<id_width$}{:<name_width$}{:>10}{:>10}{:>10}{:>10}",
        "layout", "condition", "parameter", "value", "wanted", "reached"
    );
    for layout in &manifest.layouts {
        for &c in &matched {
            let Some(m) = manifest.image(&layout.id, c).and_then(|i| i.matched) else {
                continue;
            };
            let _ = writeln!(
                out,
                "{:<id_width$}{:<name_width$}{:>10}{:>10.4}{:>10.3}{:>10.3}",
                layout.id,
                c.name(),
                m.parameter.name(),
                m.value,
                m.wanted_contrast,
                m.achieved_contrast
            );
        }
    }
    Some(out)
}

/// The table `texsearch generate --saliency` prints after the others: per
/// layout, the target's rank by mean saliency among its annotated regions
/// in each condition (the set's display order) and how many regions
/// it has; `None` when the set has no saliency.
#[must_use]
pub fn saliency_table(manifest: &Manifest) -> Option<String> {
    use std::fmt::Write;
    if manifest
        .images
        .iter()
        .all(|i| i.target_saliency_rank.is_none())
    {
        return None;
    }
    let id_width = manifest
        .layouts
        .iter()
        .map(|l| l.id.chars().count() + 2)
        .fold(ID_COLUMN, usize::max);
    let order = manifest.condition_set().display_order();
    let mut out = String::from(
        "\ntarget saliency rank (by mean, 1 = most salient of the layout's regions):\n",
    );
    let _ = write!(out, "{:<id_width$}", "layout");
    for &c in &order {
        let _ = write!(out, "{:>width$}", c.name(), width = column_width(c));
    }
    let _ = writeln!(out, "{:>9}", "regions");
    for layout in &manifest.layouts {
        let _ = write!(out, "{:<id_width$}", layout.id);
        for &c in &order {
            let rank = manifest
                .image(&layout.id, c)
                .and_then(|i| i.target_saliency_rank);
            let _ = write!(
                out,
                "{:>width$}",
                rank.map_or("-".into(), |r| r.to_string()),
                width = column_width(c)
            );
        }
        let _ = writeln!(out, "{:>9}", layout.distractors.len() + 1);
    }
    Some(out)
}

/// How a layout's image meets the steerable pyramid, whose filters are
/// periodic (they are masks on the image's Fourier transform).
///
/// A built-in scene fills the stimulus and is analysed as it is. A
/// photograph is analysed alone: its rectangle is cut out of the stimulus
/// (leaving the letterbox bars of a photograph of another aspect ratio
/// behind) and extended by its mirror images to twice its width and height
/// ([`Plane::mirrored_twice`]), so that every edge of the photograph meets
/// its own reflection, never the canvas grey or the opposite edge. The ks
/// maps take the same path, and the synthesised photograph is put back on
/// the canvas, which stays [`CANVAS_GREY`] in every condition.
enum AnalysisFrame {
    /// The whole stimulus, as it is.
    Whole,
    /// The photograph's rectangle, mirrored.
    Photo(PhotoArea),
}

impl AnalysisFrame {
    fn of(layout: &PreparedLayout) -> AnalysisFrame {
        layout
            .photo_area
            .map_or(AnalysisFrame::Whole, AnalysisFrame::Photo)
    }

    /// The plane the pyramid analyses (or the ks map it synthesises with)
    /// for a stimulus-sized `plane`.
    fn input<'a>(&self, plane: &'a Plane) -> std::borrow::Cow<'a, Plane> {
        match self {
            AnalysisFrame::Whole => std::borrow::Cow::Borrowed(plane),
            AnalysisFrame::Photo(a) => std::borrow::Cow::Owned(
                plane
                    .crop(a.x_px, a.y_px, a.width_px, a.height_px)
                    .mirrored_twice(),
            ),
        }
    }

    /// The stimulus-sized image of a synthesis: the synthesised photograph
    /// on `original`'s canvas.
    fn composite(&self, original: &Plane, synthesized: Plane) -> Plane {
        match self {
            AnalysisFrame::Whole => synthesized,
            AnalysisFrame::Photo(a) => {
                let mut out = original.clone();
                out.paste(
                    &synthesized.crop(0, 0, a.width_px, a.height_px),
                    a.x_px,
                    a.y_px,
                );
                out
            }
        }
    }

    /// `filter` applied to the photograph alone (a filter reflecting at
    /// the plane's borders then reflects at the photograph's edges), the
    /// canvas around it left as it is in `image`.
    fn filtered(&self, image: &Plane, filter: impl Fn(&Plane) -> Plane) -> Plane {
        match self {
            AnalysisFrame::Whole => filter(image),
            AnalysisFrame::Photo(a) => {
                let photo = image.crop(a.x_px, a.y_px, a.width_px, a.height_px);
                let mut out = image.clone();
                out.paste(&filter(&photo), a.x_px, a.y_px);
                out
            }
        }
    }

    /// The pipeline parameters for a `(w, h)` stimulus: the set's, with
    /// the pyramid height the stimulus frame allows (so that a band has
    /// the same size in stimulus pixels whatever the photograph's shape),
    /// or the mirrored photograph's largest if that is less.
    fn params(&self, params: &EmphasisParams, (w, h): (usize, usize)) -> EmphasisParams {
        let frame_height = params.height.unwrap_or_else(|| max_height(w, h));
        let height = match self {
            AnalysisFrame::Whole => frame_height,
            AnalysisFrame::Photo(a) => {
                frame_height.min(max_height(2 * a.width_px, 2 * a.height_px))
            }
        };
        EmphasisParams {
            height: Some(height),
            ..params.clone()
        }
    }
}

/// The parts of a layout's stimulus whose clipped pixels the manifest
/// counts: the target (its unfeathered mask at one half or more) and the
/// distractors (any of theirs, outside the target), as pixel indices.
struct ClippingParts {
    target: Vec<usize>,
    distractors: Vec<usize>,
    image_px: usize,
}

impl ClippingParts {
    fn new(layout: &PreparedLayout) -> ClippingParts {
        let (w, h) = layout.image.size();
        let mut target = Vec::new();
        layout.target.mask.for_each(|x, y, v| {
            if v >= 0.5 {
                target.push(y * w + x);
            }
        });
        target.sort_unstable();
        let mut distractors = Vec::new();
        for d in &layout.distractors {
            d.mask.for_each(|x, y, v| {
                if v >= 0.5 {
                    distractors.push(y * w + x);
                }
            });
        }
        distractors.sort_unstable();
        distractors.dedup();
        distractors.retain(|i| target.binary_search(i).is_err());
        ClippingParts {
            target,
            distractors,
            image_px: w * h,
        }
    }

    /// The clipped pixels of `output` (before rounding to 8 bits) by part:
    /// those that round outside 0–255, or are not finite, as
    /// [`quantize_u8`] counts them; `image_clipped` is its count for the
    /// whole image.
    fn count(&self, output: &Plane, image_clipped: usize) -> ClippedPixels {
        let values = output.data();
        let clipped_in = |part: &[usize]| {
            part.iter()
                .filter(|&&i| !(0.0..=255.0).contains(&values[i].round()))
                .count()
        };
        // Nine decimals: a fraction then reads back from manifest.json as
        // the very number written.
        let count = |pixels: usize, of: usize| ClippedCount {
            pixels,
            fraction: if of == 0 {
                0.0
            } else {
                (pixels as f64 / of as f64 * 1e9).round() / 1e9
            },
        };
        ClippedPixels {
            target: count(clipped_in(&self.target), self.target.len()),
            distractors: count(clipped_in(&self.distractors), self.distractors.len()),
            image: count(image_clipped, self.image_px),
        }
    }
}

/// The condition whose target is clipped most, and that fraction.
fn most_clipped_target(clipped: &BTreeMap<Condition, ClippedPixels>) -> (Condition, f64) {
    clipped.iter().map(|(&c, k)| (c, k.target.fraction)).fold(
        (Condition::ORIGINAL, 0.0),
        |best, next| {
            if next.1 > best.1 {
                next
            } else {
                best
            }
        },
    )
}

/// The share of a target's pixels clipped in some condition above which
/// `texsearch generate` names the layout in a warning.
pub const CLIPPED_WARNING_FRACTION: f64 = 0.01;

/// The `max_clipped_fraction` a user may set (`--max-clipped-fraction`).
pub const CLIPPED_FRACTION_RANGE: crate::range::InRange<f64> =
    crate::range::InRange::from_to(0.0, 1.0, "a fraction");

/// The layouts of `manifest` whose target is clipped in some condition by
/// more than `threshold` of its pixels: `(layout, condition, fraction)`,
/// the condition with the most clipping, in manifest order.
#[must_use]
pub fn clipped_layouts(manifest: &Manifest, threshold: f64) -> Vec<(String, Condition, f64)> {
    manifest
        .layouts
        .iter()
        .filter_map(|layout| {
            let by_condition: BTreeMap<Condition, ClippedPixels> = manifest
                .images
                .iter()
                .filter(|i| i.layout == layout.id)
                .filter_map(|i| Some((i.condition, i.clipped?)))
                .collect();
            let (condition, worst) = most_clipped_target(&by_condition);
            (worst > threshold).then(|| (layout.id.clone(), condition, worst))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stimuli::region::{rasterize_polygon, rectangle_polygon};

    #[test]
    fn default_folders_are_the_default_set_or_the_layouts_files_name() {
        assert_eq!(
            LayoutSource::Builtin { seed: 7 }.default_out_dir(),
            Path::new(DEFAULT_SET_DIR)
        );
        assert_eq!(
            LayoutSource::File("my/photos.toml".into()).default_out_dir(),
            Path::new("stimuli/sets/photos")
        );
    }

    #[test]
    fn flat_layouts_are_named_with_their_numbers() {
        let px = |v: u8| vec![v; 4];
        let rising: BTreeMap<Condition, f64> = Condition::THESIS_EMPHASIS_ORDER
            .iter()
            .enumerate()
            .map(|(i, &c)| (c, i as f64 * 0.1))
            .collect();
        let distinct: Vec<(Condition, Vec<u8>)> = Condition::THESIS
            .iter()
            .enumerate()
            .map(|(i, &c)| (c, px(i as u8)))
            .collect();
        assert_eq!(
            check_not_flat(&distinct, &rising, &ConditionSet::thesis()),
            Ok(())
        );
        let mut same = distinct.clone();
        same[1].1 = px(0); // Blurry = Original
        let err = check_not_flat(&same, &rising, &ConditionSet::thesis()).unwrap_err();
        assert!(err.contains("Blurry") && err.contains("identical"), "{err}");
        let mut dip = rising.clone();
        dip.insert(Condition::SHARP, -0.5);
        let err = check_not_flat(&distinct, &dip, &ConditionSet::thesis()).unwrap_err();
        assert!(
            err.contains("Sharp -0.500") && err.contains("Original 0.200"),
            "{err}"
        );
        let mut tie = rising;
        tie.insert(Condition::BLURRY, 0.0);
        assert!(check_not_flat(&distinct, &tie, &ConditionSet::thesis()).is_err());
    }

    #[test]
    fn ks_maps_follow_the_condition_table() {
        let (w, h) = (64, 32);
        let target = rasterize_polygon(&rectangle_polygon(4.0, 4.0, 10.0, 10.0), w, h);
        let d = rasterize_polygon(&rectangle_polygon(40.0, 4.0, 10.0, 10.0), w, h);
        for c in Condition::THESIS {
            let s = c.thesis_region_scales().unwrap();
            let ks = ks_map(w, h, &target, std::slice::from_ref(&d), s);
            assert_eq!(ks.get(8, 8), s.target, "{c}");
            assert_eq!(ks.get(44, 8), s.distractors, "{c}");
            assert_eq!(ks.get(30, 25), s.rest, "{c}");
        }
    }
}
