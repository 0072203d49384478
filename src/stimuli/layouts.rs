//! Layouts files: the user's photographs and their marked regions.
//!
//! A layouts file is TOML. Each `[[layout]]` names a photograph and its
//! **target** and **distractor** regions, given inline (polygon, ellipse,
//! rectangle or mask PNG, in the photograph's pixels) or as a LabelMe JSON
//! annotation with shapes labelled `target` and `distractor`. Paths are
//! relative to the layouts file.
//!
//! ```toml
//! seed = 7                 # optional; written into the manifest
//! width_px = 1024          # stimulus size, default 1024×768 (thesis §5.1.1)
//! height_px = 768
//! feather_px = 8           # soft edge of the ks maps, default 8
//!
//! [pipeline]               # optional; thesis §5.1.1 values by default
//! sigma_low_px = 5.0
//! sigma_high_px = 60.0
//! clamp = 0.5
//!
//! [[layout]]
//! id = "kitchen"
//! photo = "photos/kitchen.jpg"
//! target = { polygon = [[410, 300], [470, 296], [476, 350], [405, 356]] }
//! distractors = [
//!   { ellipse = { cx = 120, cy = 200, rx = 40, ry = 30, angle_deg = 15 } },
//!   { rect = { x = 600, y = 90, width = 80, height = 60 } },
//!   { mask = "masks/kitchen-mug.png" },
//! ]
//!
//! [[layout]]
//! id = "desk"
//! labelme = "photos/desk.json"   # the photo is the one its imagePath names
//! pipeline = { clamp = 0.3 }     # optional; this layout's own settings
//!
//! [[layout]]
//! id = "hall"
//! labelme = "photos/hall.json"
//! practice = true                # only for practice trials, never a main trial
//! ```
//!
//! A LabelMe file can also be given on its own instead of a layouts file: it
//! is a set of one layout, named after the file, with every default.
//!
//! [`LayoutsFile::load`] parses and checks the file's syntax; [`prepare`]
//! reads every photograph and mask, fits them to the stimulus size and
//! checks every region, so that nothing is written for a set with a bad
//! layout. Parsing knows nothing of the texture pipeline.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::imageio::{self, ImageIoError, ReadLimits};
use crate::texture::{resample, Plane, Resampling};

use super::manifest::{PhotoArea, Region, SourceFile, Transform};
use super::region::{self, SoftMask};

/// Stimulus width of the thesis's display (§5.1.1).
pub const DEFAULT_WIDTH_PX: u32 = 1024;
/// Stimulus height of the thesis's display (§5.1.1).
pub const DEFAULT_HEIGHT_PX: u32 = 768;
/// Default feather radius of the region masks: wider than one σ_low of the
/// pipeline (5 px), so the ks map has no edge the power maps would see.
pub const DEFAULT_FEATHER_PX: f64 = 8.0;
/// Grey level of the canvas around a photograph of another aspect ratio.
pub const CANVAS_GREY: f32 = 128.0;
/// Closest a target's outline may come to the stimulus centre, pixels.
/// Every search starts with the cursor on the calibration dot there, so a
/// target nearer than the calibration's click tolerance (16 px by default)
/// plus the dot's radius (8 px) would be found without searching.
pub const CENTRE_CLEARANCE_PX: f64 = 24.0;
/// Most vertices a region's polygon may have.
pub const MAX_POLYGON_VERTICES: usize = 10_000;

/// Why a layouts file or one of its layouts cannot be used.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutError {
    /// The file at fault: the layouts file, a photograph, a mask or a
    /// LabelMe annotation.
    pub file: PathBuf,
    /// 1-based line in `file`, where known.
    pub line: Option<usize>,
    /// The layout concerned, where there is one.
    pub layout: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for LayoutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        write!(f, ": ")?;
        if let Some(layout) = &self.layout {
            write!(f, "layout {layout:?}: ")?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for LayoutError {}

/// A region as the user gives it, in source (photograph) pixels.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum RegionSpec {
    /// A simple polygon, vertices `[x, y]`.
    Polygon(Vec<[f64; 2]>),
    /// An ellipse: centre, radii and the turn of its x axis (clockwise on
    /// screen, degrees).
    Ellipse {
        /// Centre x.
        cx: f64,
        /// Centre y.
        cy: f64,
        /// Radius along its own x axis.
        rx: f64,
        /// Radius along its own y axis.
        ry: f64,
        /// Turn of its x axis, degrees.
        #[serde(default)]
        angle_deg: f64,
    },
    /// An axis-aligned rectangle: top-left corner and size.
    Rect {
        /// Left edge.
        x: f64,
        /// Top edge.
        y: f64,
        /// Width.
        width: f64,
        /// Height.
        height: f64,
    },
    /// An 8-bit grey PNG of the photograph's size; 255 = inside.
    Mask(PathBuf),
}

/// The texture-pipeline settings of a layouts file (thesis §5.1.1 values
/// where not given).
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipelineSettings {
    /// σ of the power map's low-pass, subband pixels.
    pub sigma_low_px: Option<f32>,
    /// σ of the power map's high-pass at the finest level, pixels.
    pub sigma_high_px: Option<f32>,
    /// Soft-clamp factor c of kh = c · max(phigh).
    pub clamp: Option<f32>,
    /// Pyramid height (levels of oriented bands).
    pub height: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    seed: Option<u64>,
    width_px: Option<u32>,
    height_px: Option<u32>,
    feather_px: Option<f64>,
    #[serde(default)]
    pipeline: PipelineSettings,
    #[serde(default, rename = "layout")]
    layouts: Vec<RawLayout>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLayout {
    id: toml::Spanned<String>,
    photo: Option<PathBuf>,
    labelme: Option<PathBuf>,
    target: Option<RegionSpec>,
    #[serde(default)]
    distractors: Vec<RegionSpec>,
    #[serde(default)]
    pipeline: PipelineSettings,
    #[serde(default)]
    practice: bool,
}

/// A parsed layouts file with paths resolved against its folder.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutsFile {
    /// The file it was read from.
    pub path: PathBuf,
    /// SHA-256 of the file's bytes, lower-case hex.
    pub sha256: String,
    /// Seed of the set (0 when not given; user layouts draw nothing at
    /// random, but the manifest records it).
    pub seed: u64,
    /// Stimulus width in pixels.
    pub width_px: u32,
    /// Stimulus height in pixels.
    pub height_px: u32,
    /// Feather radius of the region masks in stimulus pixels.
    pub feather_px: f64,
    /// Texture-pipeline settings.
    pub pipeline: PipelineSettings,
    /// The layouts in file order.
    pub layouts: Vec<LayoutSpec>,
}

/// One layout as given: where its photograph and regions come from.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutSpec {
    /// Unique id, used in file names.
    pub id: String,
    /// 1-based line of its `id` in the layouts file.
    pub line: usize,
    /// The photograph.
    pub photo: PathBuf,
    /// The LabelMe annotation the regions come from, if any.
    pub labelme: Option<PathBuf>,
    /// The target region.
    pub target: RegionSpec,
    /// The distractor regions.
    pub distractors: Vec<RegionSpec>,
    /// This layout's texture-pipeline settings, over the file's.
    pub pipeline: PipelineSettings,
    /// Reserved for practice trials (`practice = true`).
    pub practice: bool,
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

impl LayoutsFile {
    /// Reads and checks a layouts file (syntax, keys, ids, which regions
    /// are given); photographs and masks are read by [`prepare`].
    pub fn load(path: &Path) -> Result<LayoutsFile, LayoutError> {
        let error = |line, layout: Option<&str>, message: String| LayoutError {
            file: path.to_path_buf(),
            line,
            layout: layout.map(str::to_string),
            message,
        };
        let text = read_bounded(path)
            .map_err(|e| error(None, None, format!("cannot read the layouts file: {e}")))?;
        let sha256 = crate::provenance::sha256_hex(text.as_bytes());
        if is_json(path, &text) {
            return Ok(LayoutsFile {
                sha256,
                ..LayoutsFile::from_labelme(path)?
            });
        }
        let raw: RawFile = toml::from_str(&text).map_err(|e| {
            let line = e.span().map(|s| line_of(&text, s.start));
            error(line, None, e.message().to_string())
        })?;
        let base = path.parent().unwrap_or(Path::new(""));
        if raw.layouts.is_empty() {
            return Err(error(None, None, "no [[layout]] entries".into()));
        }
        let width_px = raw.width_px.unwrap_or(DEFAULT_WIDTH_PX);
        let height_px = raw.height_px.unwrap_or(DEFAULT_HEIGHT_PX);
        if width_px < 64 || height_px < 64 || width_px > 16384 || height_px > 16384 {
            return Err(error(
                None,
                None,
                format!("stimulus size {width_px}×{height_px}: expected 64 to 16384 pixels a side"),
            ));
        }
        let feather_px = raw.feather_px.unwrap_or(DEFAULT_FEATHER_PX);
        if !(0.0..=100.0).contains(&feather_px) {
            return Err(error(
                None,
                None,
                format!("feather_px = {feather_px}: expected 0 to 100"),
            ));
        }
        let mut seen: BTreeMap<String, usize> = BTreeMap::new();
        let mut layouts = Vec::with_capacity(raw.layouts.len());
        for raw_layout in raw.layouts {
            let line = line_of(&text, raw_layout.id.span().start);
            let id = raw_layout.id.into_inner();
            let at = |message: String| error(Some(line), Some(&id), message);
            check_id(&id).map_err(at)?;
            if let Some(first) = seen.insert(id.clone(), line) {
                return Err(at(format!("duplicate id (first used on line {first})")));
            }
            let spec = match (raw_layout.labelme, raw_layout.target) {
                (Some(_), Some(_)) => {
                    return Err(at(
                        "give the regions either inline or as labelme, not both".into()
                    ))
                }
                (Some(_), None) if !raw_layout.distractors.is_empty() => {
                    return Err(at(
                        "give the regions either inline or as labelme, not both".into()
                    ))
                }
                (None, None) => return Err(at("no target region (and no labelme file)".into())),
                (None, Some(target)) => {
                    let photo = raw_layout.photo.ok_or_else(|| at("no photo".into()))?;
                    LayoutSpec {
                        id: id.clone(),
                        line,
                        photo: base.join(photo),
                        labelme: None,
                        target: resolve(target, base),
                        distractors: raw_layout
                            .distractors
                            .into_iter()
                            .map(|d| resolve(d, base))
                            .collect(),
                        pipeline: raw_layout.pipeline,
                        practice: raw_layout.practice,
                    }
                }
                (Some(_), None) if raw_layout.photo.is_some() => {
                    // The annotation's regions belong to its own imagePath;
                    // pairing them with another photograph would be silent
                    // nonsense.
                    return Err(at(
                        "give either photo (with inline regions) or labelme (whose imagePath \
                         names the photo), not both"
                            .into(),
                    ));
                }
                (Some(labelme), None) => LayoutSpec {
                    pipeline: raw_layout.pipeline,
                    practice: raw_layout.practice,
                    ..labelme_layout(&base.join(labelme), &id, line)?
                },
            };
            layouts.push(spec);
        }
        Ok(LayoutsFile {
            path: path.to_path_buf(),
            sha256,
            seed: raw.seed.unwrap_or(0),
            width_px,
            height_px,
            feather_px,
            pipeline: raw.pipeline,
            layouts,
        })
    }
}

/// Largest layouts or LabelMe file read, bytes (a LabelMe file with an
/// embedded image is a few megabytes).
pub const MAX_LAYOUTS_FILE_BYTES: u64 = 64 << 20;

/// Reads a text file of at most [`MAX_LAYOUTS_FILE_BYTES`].
fn read_bounded(path: &Path) -> Result<String, String> {
    crate::bounded::read_text(path, MAX_LAYOUTS_FILE_BYTES)
}

/// Whether a layouts argument is a LabelMe JSON file rather than TOML: by
/// its extension, or by its first character.
fn is_json(path: &Path, text: &str) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("json"))
        || text.trim_start().starts_with('{')
}

/// A layout from a LabelMe annotation: its regions, and the photo its
/// `imagePath` names (relative to the annotation).
fn labelme_layout(labelme: &Path, id: &str, line: usize) -> Result<LayoutSpec, LayoutError> {
    let parsed = read_labelme(labelme, id)?;
    let photo = parsed.image_path.ok_or_else(|| LayoutError {
        file: labelme.to_path_buf(),
        line: None,
        layout: Some(id.to_string()),
        message: "no imagePath: the annotation must name its photograph".into(),
    })?;
    Ok(LayoutSpec {
        id: id.to_string(),
        line,
        photo: labelme.parent().unwrap_or(Path::new("")).join(photo),
        labelme: Some(labelme.to_path_buf()),
        target: parsed.target,
        distractors: parsed.distractors,
        pipeline: PipelineSettings::default(),
        practice: false,
    })
}

/// A layout id made from a file name: letters, digits, `-` and `_` kept,
/// anything else turned into `-`, at most 64 characters.
fn id_from_file_name(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map_or_else(|| "layout".into(), |s| s.to_string_lossy());
    let id: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .take(64)
        .collect();
    if id.is_empty() {
        "layout".into()
    } else {
        id
    }
}

impl LayoutsFile {
    /// A set of one layout from a LabelMe annotation given directly (the
    /// layout's id is the file's name without extension; every setting has
    /// its default).
    fn from_labelme(path: &Path) -> Result<LayoutsFile, LayoutError> {
        let id = id_from_file_name(path);
        let layout = labelme_layout(path, &id, 1)?;
        Ok(LayoutsFile {
            path: path.to_path_buf(),
            sha256: String::new(),
            seed: 0,
            width_px: DEFAULT_WIDTH_PX,
            height_px: DEFAULT_HEIGHT_PX,
            feather_px: DEFAULT_FEATHER_PX,
            pipeline: PipelineSettings::default(),
            layouts: vec![layout],
        })
    }
}

fn resolve(spec: RegionSpec, base: &Path) -> RegionSpec {
    match spec {
        RegionSpec::Mask(p) => RegionSpec::Mask(base.join(p)),
        other => other,
    }
}

/// Ids become file names: letters, digits, `-` and `_` only.
fn check_id(id: &str) -> Result<(), String> {
    if id.is_empty() || id.len() > 64 {
        return Err(format!("id {id:?}: expected 1 to 64 characters"));
    }
    if !id
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return Err(format!(
            "id {id:?}: use only letters, digits, '-' and '_' (it becomes a file name)"
        ));
    }
    Ok(())
}

#[derive(Debug, Deserialize)]
struct LabelMeFile {
    shapes: Vec<LabelMeShape>,
    #[serde(rename = "imagePath")]
    image_path: Option<PathBuf>,
}

#[derive(Debug, Deserialize)]
struct LabelMeShape {
    label: String,
    points: Vec<[f64; 2]>,
    shape_type: Option<String>,
}

struct LabelMeRegions {
    target: RegionSpec,
    distractors: Vec<RegionSpec>,
    image_path: Option<PathBuf>,
}

/// Reads a LabelMe annotation: one shape labelled `target`, any number
/// labelled `distractor` (polygons, rectangles or circles).
fn read_labelme(path: &Path, layout: &str) -> Result<LabelMeRegions, LayoutError> {
    let error = |line, message: String| LayoutError {
        file: path.to_path_buf(),
        line,
        layout: Some(layout.to_string()),
        message,
    };
    let text = read_bounded(path)
        .map_err(|e| error(None, format!("cannot read the LabelMe file: {e}")))?;
    let parsed: LabelMeFile = serde_json::from_str(&text)
        .map_err(|e| error(Some(e.line()), format!("not a LabelMe annotation: {e}")))?;
    let mut target = None;
    let mut distractors = Vec::new();
    for (i, shape) in parsed.shapes.into_iter().enumerate() {
        let kind = shape.shape_type.as_deref().unwrap_or("polygon");
        let region = match (kind, shape.points.as_slice()) {
            ("polygon", points) => RegionSpec::Polygon(points.to_vec()),
            ("rectangle", [a, b]) => RegionSpec::Rect {
                x: a[0].min(b[0]),
                y: a[1].min(b[1]),
                width: (a[0] - b[0]).abs(),
                height: (a[1] - b[1]).abs(),
            },
            ("circle", [c, p]) => {
                let r = (p[0] - c[0]).hypot(p[1] - c[1]);
                RegionSpec::Ellipse {
                    cx: c[0],
                    cy: c[1],
                    rx: r,
                    ry: r,
                    angle_deg: 0.0,
                }
            }
            (kind @ ("rectangle" | "circle"), points) => {
                return Err(error(
                    None,
                    format!(
                        "shape {} ({kind}) has {} points, expected 2",
                        i + 1,
                        points.len()
                    ),
                ))
            }
            (kind, _) => {
                return Err(error(
                    None,
                    format!(
                        "shape {} is a {kind}; expected a polygon, rectangle or circle",
                        i + 1
                    ),
                ))
            }
        };
        match shape.label.trim().to_ascii_lowercase().as_str() {
            "target" if target.is_some() => {
                return Err(error(None, format!("shape {}: a second target", i + 1)))
            }
            "target" => target = Some(region),
            "distractor" => distractors.push(region),
            other => {
                return Err(error(
                    None,
                    format!(
                        "shape {} is labelled {other:?}; expected \"target\" or \"distractor\"",
                        i + 1
                    ),
                ))
            }
        }
    }
    let target = target.ok_or_else(|| error(None, "no shape labelled \"target\"".into()))?;
    Ok(LabelMeRegions {
        target,
        distractors,
        image_path: parsed.image_path,
    })
}

/// A region in stimulus pixels: its outline (what the manifest records and
/// clicks are tested against) and its mask before feathering.
#[derive(Debug, Clone, PartialEq)]
pub struct StimulusRegion {
    /// Outline and bounding box.
    pub region: Region,
    /// Coverage in stimulus pixels, 0..1.
    pub mask: SoftMask,
}

impl PipelineSettings {
    /// `self`'s settings where given, `base`'s elsewhere.
    #[must_use]
    pub fn over(self, base: PipelineSettings) -> PipelineSettings {
        PipelineSettings {
            sigma_low_px: self.sigma_low_px.or(base.sigma_low_px),
            sigma_high_px: self.sigma_high_px.or(base.sigma_high_px),
            clamp: self.clamp.or(base.clamp),
            height: self.height.or(base.height),
        }
    }
}

impl LayoutsFile {
    /// The file as the manifest records it: its path as given and its hash.
    #[must_use]
    pub fn source_file(&self) -> SourceFile {
        SourceFile {
            path: self.path.display().to_string(),
            sha256: self.sha256.clone(),
        }
    }
}

/// A layout ready for the pipeline: the stimulus-sized image and its
/// regions in stimulus pixels.
#[derive(Debug, Clone)]
pub struct PreparedLayout {
    /// Unique id.
    pub id: String,
    /// Where it came from: a photograph's path relative to the layouts
    /// file, or `builtin:<name>`.
    pub source: String,
    /// SHA-256 of the photograph's bytes (none for a built-in scene).
    pub source_sha256: Option<String>,
    /// The layout's seed.
    pub seed: u64,
    /// The image at the stimulus size, grey levels 0..255.
    pub image: Plane,
    /// How source pixels map to stimulus pixels.
    pub transform: Transform,
    /// Where the fitted photograph lies in the image; the rest is
    /// [`CANVAS_GREY`]. None for a built-in scene, which fills the image.
    pub photo_area: Option<PhotoArea>,
    /// The layout's own texture-pipeline settings, over the set's.
    pub pipeline: PipelineSettings,
    /// Reserved for practice trials: never a main-trial layout.
    pub practice: bool,
    /// The search target.
    pub target: StimulusRegion,
    /// The distractors.
    pub distractors: Vec<StimulusRegion>,
}

/// The transform that fits a `src_w × src_h` image into `dst_w × dst_h`,
/// keeping its aspect ratio, centred; and the scaled size.
#[must_use]
pub fn fit_transform(
    src_w: usize,
    src_h: usize,
    dst_w: usize,
    dst_h: usize,
) -> (Transform, usize, usize) {
    let scale = (dst_w as f64 / src_w as f64).min(dst_h as f64 / src_h as f64);
    let w = ((src_w as f64 * scale).round() as usize).clamp(1, dst_w);
    let h = ((src_h as f64 * scale).round() as usize).clamp(1, dst_h);
    let transform = Transform {
        scale,
        offset_x_px: ((dst_w - w) / 2) as f64,
        offset_y_px: ((dst_h - h) / 2) as f64,
    };
    (transform, w, h)
}

/// Resamples `image` to `w × h` with `filter` and pastes it into a canvas
/// of `dst_w × dst_h` filled with `fill`, at the transform's offset; the
/// result is clipped to 0–255 (Lanczos overshoots a little at edges).
fn fit_image(
    image: &Plane,
    transform: &Transform,
    (w, h): (usize, usize),
    (dst_w, dst_h): (usize, usize),
    fill: f32,
    filter: Resampling,
) -> Plane {
    let scaled = resample(image, w, h, filter);
    let scaled = scaled.data();
    let mut data = vec![fill; dst_w * dst_h];
    let (ox, oy) = (
        transform.offset_x_px as usize,
        transform.offset_y_px as usize,
    );
    for y in 0..h {
        let row = &scaled[y * w..(y + 1) * w];
        data[(oy + y) * dst_w + ox..(oy + y) * dst_w + ox + w].copy_from_slice(row);
    }
    for v in &mut data {
        *v = v.clamp(0.0, 255.0);
    }
    Plane::new(dst_w, dst_h, data)
}

/// Reads an image as grey levels; the error says why, not which file.
fn read_grey(path: &Path, limits: &ReadLimits) -> Result<Plane, String> {
    imageio::read_luma(path, limits).map_err(read_message)
}

/// What went wrong reading an image, without the file's name (the caller
/// names it).
fn read_message(e: ImageIoError) -> String {
    match e {
        ImageIoError::Read { message, .. } => message,
        other => other.to_string(),
    }
}

/// `photo` relative to the folder of the layouts file `layouts` (the path
/// the file gives, or its LabelMe annotation's `imagePath` below it), or
/// as it is when it lies elsewhere.
fn relative_to_layouts_file(photo: &Path, layouts: &Path) -> String {
    let base = layouts.parent().unwrap_or(Path::new(""));
    photo
        .strip_prefix(base)
        .unwrap_or(photo)
        .display()
        .to_string()
}

/// Reads every photograph and mask of `file`, fits them to the stimulus
/// size and checks every region: non-empty, the target inside the
/// photograph and clear of every distractor, masks of the photograph's
/// size. The first problem found is returned; nothing is written.
pub fn prepare(
    file: &LayoutsFile,
    limits: &ReadLimits,
) -> Result<Vec<PreparedLayout>, LayoutError> {
    file.layouts
        .iter()
        .map(|spec| prepare_one(file, spec, limits))
        .collect()
}

fn prepare_one(
    file: &LayoutsFile,
    spec: &LayoutSpec,
    limits: &ReadLimits,
) -> Result<PreparedLayout, LayoutError> {
    let err = |path: &Path, message: String| LayoutError {
        file: path.to_path_buf(),
        line: if path == file.path && spec.labelme.as_deref() != Some(path) {
            Some(spec.line)
        } else {
            None
        },
        layout: Some(spec.id.clone()),
        message,
    };
    // Region problems are the layouts file's (or the LabelMe file's).
    let regions_file = spec.labelme.clone().unwrap_or_else(|| file.path.clone());
    let (photo, photo_sha256) = imageio::read_luma_hashed(&spec.photo, limits)
        .map_err(|e| err(&spec.photo, format!("photo: {}", read_message(e))))?;
    let (dst_w, dst_h) = (file.width_px as usize, file.height_px as usize);
    let (transform, w, h) = fit_transform(photo.width(), photo.height(), dst_w, dst_h);
    let photo_area = PhotoArea {
        x_px: transform.offset_x_px as usize,
        y_px: transform.offset_y_px as usize,
        width_px: w,
        height_px: h,
    };
    let image = fit_image(
        &photo,
        &transform,
        (w, h),
        (dst_w, dst_h),
        CANVAS_GREY,
        Resampling::Lanczos3,
    );
    let to_stimulus = |polygon: &[[f64; 2]]| -> Vec<[f64; 2]> {
        polygon
            .iter()
            .map(|&[x, y]| {
                [
                    x * transform.scale + transform.offset_x_px,
                    y * transform.scale + transform.offset_y_px,
                ]
            })
            .collect()
    };
    let build = |spec_region: &RegionSpec, what: &str| -> Result<StimulusRegion, LayoutError> {
        let source_polygon = match spec_region {
            RegionSpec::Mask(path) => {
                let mask =
                    read_grey(path, limits).map_err(|m| err(path, format!("{what} mask: {m}")))?;
                if mask.size() != photo.size() {
                    return Err(err(
                        path,
                        format!(
                            "{what} mask is {}×{}, but the photo {} is {}×{}",
                            mask.width(),
                            mask.height(),
                            spec.photo.display(),
                            photo.width(),
                            photo.height()
                        ),
                    ));
                }
                let unit = Plane::new(
                    mask.width(),
                    mask.height(),
                    mask.data().iter().map(|v| v / 255.0).collect(),
                );
                let fitted = fit_image(
                    &unit,
                    &transform,
                    (w, h),
                    (dst_w, dst_h),
                    0.0,
                    Resampling::Bilinear,
                );
                let soft = SoftMask::from_frame(
                    dst_w,
                    dst_h,
                    fitted.data().iter().map(|v| v.min(1.0)).collect(),
                )
                .trimmed();
                let outline = region::trace_outline(&soft)
                    .ok_or_else(|| err(path, format!("{what} mask is empty (no pixel ≥ 128)")))?;
                return Ok(StimulusRegion {
                    region: Region::from_polygon(outline),
                    mask: soft,
                });
            }
            RegionSpec::Polygon(points) => points.clone(),
            RegionSpec::Ellipse {
                cx,
                cy,
                rx,
                ry,
                angle_deg,
            } => {
                if !(*rx > 0.0 && *ry > 0.0) {
                    return Err(err(
                        &regions_file,
                        format!("{what} ellipse has radii {rx} and {ry}; expected both > 0"),
                    ));
                }
                region::ellipse_polygon(*cx, *cy, *rx, *ry, *angle_deg)
            }
            RegionSpec::Rect {
                x,
                y,
                width,
                height,
            } => {
                if !(*width > 0.0 && *height > 0.0) {
                    return Err(err(
                        &regions_file,
                        format!("{what} rectangle is {width}×{height}; expected a positive size"),
                    ));
                }
                region::rectangle_polygon(*x, *y, *width, *height)
            }
        };
        if source_polygon.iter().flatten().any(|v| !v.is_finite()) {
            return Err(err(
                &regions_file,
                format!("{what} has a coordinate that is not a finite number"),
            ));
        }
        if source_polygon.len() > MAX_POLYGON_VERTICES {
            return Err(err(
                &regions_file,
                format!(
                    "{what} has {} vertices; expected at most {MAX_POLYGON_VERTICES}",
                    source_polygon.len()
                ),
            ));
        }
        // A crossing polygon is named as such before its area is judged:
        // the lobes of a bow tie cancel to no area.
        if source_polygon.len() < 3 {
            return Err(err(
                &regions_file,
                format!("{what} is empty (a polygon needs at least 3 vertices and some area)"),
            ));
        }
        if let Some((i, j)) = region::self_intersection(&source_polygon) {
            return Err(err(
                &regions_file,
                format!(
                    "{what} crosses itself (edge {} from vertex {} meets edge {} from vertex {}); \
                     give a simple polygon",
                    i + 1,
                    i + 1,
                    j + 1,
                    j + 1
                ),
            ));
        }
        if region::signed_area(&source_polygon).abs() < 1.0 {
            return Err(err(
                &regions_file,
                format!("{what} is empty (a polygon needs at least 3 vertices and some area)"),
            ));
        }
        let polygon = to_stimulus(&source_polygon);
        let mask = region::rasterize_polygon(&polygon, dst_w, dst_h);
        if mask.area_px() < 1.0 {
            return Err(err(&regions_file, format!("{what} lies outside the photo")));
        }
        Ok(StimulusRegion {
            region: Region::from_polygon(polygon),
            mask,
        })
    };
    let target = build(&spec.target, "target")?;
    // The target must lie inside the photograph (half a pixel of slack for
    // outlines drawn along the border).
    let b = target.region.bbox;
    let (x0, y0) = (transform.offset_x_px - 0.5, transform.offset_y_px - 0.5);
    let (x1, y1) = (x0 + w as f64 + 1.0, y0 + h as f64 + 1.0);
    if b.x0 < x0 || b.y0 < y0 || b.x1 > x1 || b.y1 > y1 {
        let file_at_fault = match &spec.target {
            RegionSpec::Mask(p) => p.clone(),
            _ => regions_file.clone(),
        };
        return Err(err(
            &file_at_fault,
            format!(
                "target reaches outside the {}×{} photo",
                photo.width(),
                photo.height()
            ),
        ));
    }
    let centre = (dst_w as f64 / 2.0, dst_h as f64 / 2.0);
    let centre_distance = region::signed_distance(&target.region.polygon, centre.0, centre.1);
    if centre_distance <= CENTRE_CLEARANCE_PX {
        let file_at_fault = match &spec.target {
            RegionSpec::Mask(p) => p.clone(),
            _ => regions_file.clone(),
        };
        let where_ = if centre_distance <= 0.0 {
            "covers the screen centre".to_string()
        } else {
            format!("comes within {centre_distance:.1} px of the screen centre")
        };
        return Err(err(
            &file_at_fault,
            format!(
                "target {where_} ({:.0}, {:.0} in stimulus pixels), where every search starts \
                 (the calibration dot); keep it at least {CENTRE_CLEARANCE_PX} px away",
                centre.0, centre.1
            ),
        ));
    }
    let mut distractors = Vec::with_capacity(spec.distractors.len());
    for (i, d) in spec.distractors.iter().enumerate() {
        let what = format!("distractor {}", i + 1);
        let region = build(d, &what)?;
        let overlap = region.mask.overlap_px(&target.mask);
        if overlap > 0 {
            let file_at_fault = match d {
                RegionSpec::Mask(p) => p.clone(),
                _ => regions_file.clone(),
            };
            return Err(err(
                &file_at_fault,
                format!("{what} overlaps the target ({overlap} pixels)"),
            ));
        }
        distractors.push(region);
    }
    Ok(PreparedLayout {
        id: spec.id.clone(),
        source: relative_to_layouts_file(&spec.photo, &file.path),
        source_sha256: Some(photo_sha256),
        seed: file.seed,
        image,
        transform,
        photo_area: Some(photo_area),
        pipeline: spec.pipeline,
        practice: spec.practice,
        target,
        distractors,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn photo(dir: &Path, name: &str, w: u32, h: u32) {
        image::GrayImage::from_fn(w, h, |x, y| image::Luma([((x * 7 + y * 3) % 256) as u8]))
            .save(dir.join(name))
            .unwrap();
    }

    #[test]
    fn a_photo_of_another_shape_is_fitted_and_centred() {
        let (t, w, h) = fit_transform(2000, 1000, 1024, 768);
        assert_eq!((w, h), (1024, 512));
        assert!((t.scale - 0.512).abs() < 1e-12);
        assert_eq!((t.offset_x_px, t.offset_y_px), (0.0, 128.0));
        let (t, w, h) = fit_transform(300, 600, 1024, 768);
        assert_eq!((w, h), (384, 768));
        assert_eq!((t.offset_x_px, t.offset_y_px), (320.0, 0.0));
    }

    #[test]
    fn regions_follow_the_photo_into_stimulus_pixels() {
        let dir = tempfile::tempdir().unwrap();
        photo(dir.path(), "p.png", 200, 100);
        let path = write(
            dir.path(),
            "l.toml",
            r#"
width_px = 400
height_px = 300
[[layout]]
id = "a"
photo = "p.png"
target = { rect = { x = 10, y = 10, width = 20, height = 20 } }
distractors = [{ ellipse = { cx = 150, cy = 50, rx = 20, ry = 10 } }]
"#,
        );
        let file = LayoutsFile::load(&path).unwrap();
        let prepared = prepare(&file, &ReadLimits::default()).unwrap();
        let l = &prepared[0];
        assert_eq!(l.image.size(), (400, 300));
        assert_eq!(l.transform.scale, 2.0);
        assert_eq!(l.transform.offset_y_px, 50.0);
        let b = l.target.region.bbox;
        assert_eq!((b.x0, b.y0, b.x1, b.y1), (20.0, 70.0, 60.0, 110.0));
        // The canvas around the photo is grey.
        assert_eq!(l.image.data()[0], CANVAS_GREY);
        assert!((l.target.mask.area_px() - 1600.0).abs() < 1.0);
    }

    #[test]
    fn unknown_keys_are_reported_with_their_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = write(
            dir.path(),
            "l.toml",
            "[[layout]]\nid = \"a\"\nphoto = \"p.png\"\ntraget = { rect = { x = 1, y = 1, width = 2, height = 2 } }\n",
        );
        let e = LayoutsFile::load(&path).unwrap_err();
        assert_eq!(e.line, Some(4), "{e}");
        assert!(
            e.to_string().contains("traget") && e.to_string().contains("l.toml"),
            "{e}"
        );
    }

    #[test]
    fn duplicate_ids_name_both_lines() {
        let dir = tempfile::tempdir().unwrap();
        let region = "target = { rect = { x = 1, y = 1, width = 2, height = 2 } }";
        let text = format!(
            "[[layout]]\nid = \"a\"\nphoto = \"p.png\"\n{region}\n[[layout]]\nid = \"a\"\nphoto = \"p.png\"\n{region}\n"
        );
        let e = LayoutsFile::load(&write(dir.path(), "l.toml", &text)).unwrap_err();
        assert_eq!(e.line, Some(6));
        assert!(e.message.contains("line 2"), "{e}");
    }

    fn prepare_err(toml_text: &str, setup: impl Fn(&Path)) -> LayoutError {
        let dir = tempfile::tempdir().unwrap();
        photo(dir.path(), "p.png", 100, 80);
        setup(dir.path());
        let path = write(dir.path(), "l.toml", toml_text);
        let file = LayoutsFile::load(&path).unwrap();
        prepare(&file, &ReadLimits::default()).unwrap_err()
    }

    #[test]
    fn bad_regions_are_named_with_layout_and_file() {
        let head = "[[layout]]\nid = \"kitchen\"\nphoto = \"p.png\"\n";
        let e = prepare_err(
            &format!("{head}target = {{ polygon = [[1, 1], [5, 5]] }}\n"),
            |_| {},
        );
        assert!(
            e.message.contains("empty") && e.layout.as_deref() == Some("kitchen"),
            "{e}"
        );
        let e = prepare_err(
            &format!("{head}target = {{ rect = {{ x = 90, y = 10, width = 20, height = 20 }} }}\n"),
            |_| {},
        );
        assert!(e.message.contains("outside"), "{e}");
        let e = prepare_err(
            &format!(
                "{head}target = {{ rect = {{ x = 10, y = 10, width = 20, height = 20 }} }}\n\
                 distractors = [{{ rect = {{ x = 60, y = 10, width = 9, height = 9 }} }}, \
                 {{ ellipse = {{ cx = 30, cy = 30, rx = 5, ry = 5 }} }}]\n"
            ),
            |_| {},
        );
        assert!(
            e.message.contains("distractor 2 overlaps the target"),
            "{e}"
        );
        let e = prepare_err(
            "[[layout]]\nid = \"k\"\nphoto = \"missing.jpg\"\ntarget = { rect = { x = 1, y = 1, width = 9, height = 9 } }\n",
            |_| {},
        );
        assert!(
            e.file.ends_with("missing.jpg") && e.layout.as_deref() == Some("k"),
            "{e}"
        );
    }

    #[test]
    fn crossing_polygons_and_targets_at_the_centre_are_refused() {
        let head = "[[layout]]\nid = \"k\"\nphoto = \"p.png\"\n";
        // A figure-8 with unequal lobes: its signed area is far from zero.
        let e = prepare_err(
            &format!(
                "{head}target = {{ polygon = [[5, 5], [45, 45], [45, 5], [15, 15], [5, 15]] }}\n"
            ),
            |_| {},
        );
        assert!(e.message.contains("crosses itself"), "{e}");
        assert_eq!(e.line, Some(2), "{e}");
        // A symmetric bow tie: its lobes cancel to no signed area, yet it is
        // refused for crossing itself, not as empty.
        let e = prepare_err(
            &format!("{head}target = {{ polygon = [[5, 5], [25, 25], [25, 5], [5, 25]] }}\n"),
            |_| {},
        );
        assert!(e.message.contains("crosses itself"), "{e}");
        // The 100×80 photo fills 960×768 at scale 9.6 from x = 32: the
        // stimulus centre (512, 384) is photo pixel (50, 40).
        let e = prepare_err(
            &format!("{head}target = {{ rect = {{ x = 45, y = 35, width = 10, height = 10 }} }}\n"),
            |_| {},
        );
        assert!(e.message.contains("covers the screen centre"), "{e}");
        // 2 photo px (19.2 stimulus px) to the right of the centre: too near.
        let e = prepare_err(
            &format!("{head}target = {{ rect = {{ x = 52, y = 30, width = 10, height = 20 }} }}\n"),
            |_| {},
        );
        assert!(e.message.contains("within 19.2 px"), "{e}");
    }

    #[test]
    fn a_layout_naming_both_photo_and_labelme_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = write(
            dir.path(),
            "l.toml",
            "[[layout]]\nid = \"a\"\nphoto = \"other.png\"\nlabelme = \"desk.json\"\n",
        );
        let e = LayoutsFile::load(&path).unwrap_err();
        assert!(e.message.contains("not both") && e.line == Some(2), "{e}");
    }

    #[test]
    fn masks_must_match_the_photo_and_hold_something() {
        let head = "[[layout]]\nid = \"m\"\nphoto = \"p.png\"\n";
        let e = prepare_err(&format!("{head}target = {{ mask = \"t.png\" }}\n"), |d| {
            image::GrayImage::new(50, 40).save(d.join("t.png")).unwrap();
        });
        assert!(
            e.file.ends_with("t.png") && e.message.contains("50×40"),
            "{e}"
        );
        let e = prepare_err(&format!("{head}target = {{ mask = \"t.png\" }}\n"), |d| {
            image::GrayImage::new(100, 80)
                .save(d.join("t.png"))
                .unwrap();
        });
        assert!(e.message.contains("empty"), "{e}");
    }

    #[test]
    fn a_mask_region_gets_a_traced_outline() {
        let dir = tempfile::tempdir().unwrap();
        photo(dir.path(), "p.png", 512, 384);
        image::GrayImage::from_fn(512, 384, |x, y| {
            image::Luma([if (100..160).contains(&x) && (50..90).contains(&y) {
                255
            } else {
                0
            }])
        })
        .save(dir.path().join("t.png"))
        .unwrap();
        let path = write(
            dir.path(),
            "l.toml",
            "[[layout]]\nid = \"m\"\nphoto = \"p.png\"\ntarget = { mask = \"t.png\" }\n",
        );
        let l = &prepare(&LayoutsFile::load(&path).unwrap(), &ReadLimits::default()).unwrap()[0];
        let b = l.target.region.bbox;
        // Scaled by 2 into 1024×768.
        assert!(
            (b.x0 - 200.0).abs() <= 1.0 && (b.x1 - 320.0).abs() <= 1.0,
            "{b:?}"
        );
        assert!(
            (b.y0 - 100.0).abs() <= 1.0 && (b.y1 - 180.0).abs() <= 1.0,
            "{b:?}"
        );
        assert!(l.target.region.contains(260.0, 140.0, 0.0));
    }

    #[test]
    fn labelme_shapes_become_target_and_distractors() {
        let dir = tempfile::tempdir().unwrap();
        photo(dir.path(), "desk.png", 1024, 768);
        write(
            dir.path(),
            "desk.json",
            r#"{"version": "5.2.1", "flags": {}, "imagePath": "desk.png", "imageHeight": 768, "imageWidth": 1024,
                "shapes": [
                  {"label": "target", "points": [[100, 100], [200, 100], [150, 180]], "shape_type": "polygon", "flags": {}},
                  {"label": "distractor", "points": [[400, 400], [460, 450]], "shape_type": "rectangle"},
                  {"label": "distractor", "points": [[700, 300], [730, 300]], "shape_type": "circle"}
                ]}"#,
        );
        let path = write(
            dir.path(),
            "l.toml",
            "[[layout]]\nid = \"desk\"\nlabelme = \"desk.json\"\n",
        );
        let l = &prepare(&LayoutsFile::load(&path).unwrap(), &ReadLimits::default()).unwrap()[0];
        assert_eq!(l.transform.scale, 1.0);
        // The same annotation given on its own is a set of one layout.
        let direct = LayoutsFile::load(&dir.path().join("desk.json")).unwrap();
        assert_eq!(direct.layouts.len(), 1);
        assert_eq!(direct.layouts[0].id, "desk");
        assert_eq!(direct.layouts[0].photo, dir.path().join("desk.png"));
        assert_eq!(
            prepare(&direct, &ReadLimits::default()).unwrap()[0].target,
            l.target
        );
        assert!(l.target.region.contains(150.0, 130.0, 0.0));
        assert_eq!(l.distractors.len(), 2);
        assert!(l.distractors[1].region.contains(700.0, 325.0, 0.0));
        assert!(!l.distractors[1].region.contains(700.0, 335.0, 0.0));

        write(
            dir.path(),
            "bad.json",
            r#"{"imagePath": "desk.png", "shapes": [{"label": "cup", "points": [[1, 1], [9, 1], [5, 9]]}]}"#,
        );
        let path = write(
            dir.path(),
            "l2.toml",
            "[[layout]]\nid = \"d2\"\nlabelme = \"bad.json\"\n",
        );
        let e = LayoutsFile::load(&path).unwrap_err();
        assert!(
            e.file.ends_with("bad.json") && e.message.contains("\"cup\""),
            "{e}"
        );
    }
}
