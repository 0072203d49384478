//! The stimulus-set manifest: what a generated set contains.
//!
//! A stimulus set is a folder with one 8-bit grey PNG per layout and
//! condition and a `manifest.json` described by [`Manifest`]. The presenter
//! and the simulated observers hit-test clicks against [`Region`]s read from
//! it, so regions are given in stimulus pixels (origin at the top-left corner
//! of the image, x to the right, y down, pixel centres at half-integers).
//!
//! ```no_run
//! use texsearch::stimuli::manifest::Manifest;
//! let manifest = Manifest::read("stimuli/sets/default/manifest.json".as_ref())?;
//! let image = &manifest.images[0];
//! let hit = image.target.contains(512.0, 384.0, 8.0);
//! # Ok::<(), texsearch::stimuli::manifest::ManifestError>(())
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::condition::spec::ConditionsRecord;
use crate::condition::{Condition, ConditionSet};

/// File name of the manifest inside a stimulus-set folder.
pub const MANIFEST_FILE: &str = "manifest.json";

/// Everything a stimulus set holds, as written to `manifest.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Name and version of the program that wrote the set, e.g. `texsearch 0.1.0`.
    pub generator: String,
    /// Width of every stimulus image in pixels.
    pub width_px: u32,
    /// Height of every stimulus image in pixels.
    pub height_px: u32,
    /// The seed every random choice of the set was derived from.
    pub seed: u64,
    /// Per layout: its regions, pipeline parameters and measures.
    pub layouts: Vec<LayoutEntry>,
    /// One entry per image file (layouts × conditions).
    pub images: Vec<ImageEntry>,
    /// The layouts file the set was made from (absent for the built-in
    /// scenes and in sets written before it was recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layouts_file: Option<SourceFile>,
    /// The set's conditions, when they are not the thesis's five
    /// ([`ConditionSet::records`]); read with [`Manifest::condition_set`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub conditions: Option<ConditionsRecord>,
}

/// An input file of the set, traced by its content.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceFile {
    /// The path as it was given to `generate`.
    pub path: String,
    /// SHA-256 of the file's bytes, lower-case hex.
    pub sha256: String,
}

/// Where a fitted photograph lies in the stimulus, in whole pixels; the
/// rest of the stimulus is the canvas grey in every condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhotoArea {
    /// Left column.
    pub x_px: usize,
    /// Top row.
    pub y_px: usize,
    /// Width.
    pub width_px: usize,
    /// Height.
    pub height_px: usize,
}

impl PhotoArea {
    /// Whether pixel `(x, y)` lies in the photograph.
    #[must_use]
    pub fn contains(&self, x: usize, y: usize) -> bool {
        (self.x_px..self.x_px + self.width_px).contains(&x)
            && (self.y_px..self.y_px + self.height_px).contains(&y)
    }
}

/// Pixels of an image that the pipeline pushed outside 0–255 and that were
/// clipped to 0 or 255 when the image was rounded to 8 bits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClippedPixels {
    /// Inside the target (its mask at one half or more).
    pub target: ClippedCount,
    /// Inside any distractor and not in the target.
    pub distractors: ClippedCount,
    /// Anywhere in the image.
    pub image: ClippedCount,
}

/// Clipped pixels of one part of an image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClippedCount {
    /// Pixels clipped.
    pub pixels: usize,
    /// Pixels clipped over the pixels of that part, to nine decimals (0
    /// when it has none).
    pub fraction: f64,
}

/// One layout of a stimulus set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayoutEntry {
    /// Layout id, unique within the set.
    pub id: String,
    /// Where the layout came from: a photograph's path relative to the
    /// layouts file (as the file gives it), or `builtin:<name>`.
    pub source: String,
    /// SHA-256 of the photograph's bytes (absent for built-in scenes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_sha256: Option<String>,
    /// Where the fitted photograph lies in the stimulus (absent for
    /// built-in scenes, which fill it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub photo_area: Option<PhotoArea>,
    /// Reserved for practice trials: an experiment never makes it a
    /// main-trial layout unless it lists it in `layouts`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub practice: bool,
    /// The seed of this layout's random choices.
    pub seed: u64,
    /// The search target, in stimulus pixels.
    pub target: Region,
    /// The distractor regions, in stimulus pixels.
    pub distractors: Vec<Region>,
    /// How the source was mapped to stimulus pixels (scale, offset).
    pub transform: Transform,
    /// Pipeline parameters, by name (e.g. `sigma_low_px`).
    pub parameters: BTreeMap<String, f64>,
    /// The target's texture contrast per condition.
    pub texture_contrast: BTreeMap<Condition, f64>,
    /// The target cut out of the Original with a small margin, outside the
    /// target filled with mid grey (`{layout}_target.png`), to show the
    /// subject what to look for. Absent in sets written before previews.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_preview: Option<FileEntry>,
    /// The contact sheet (`{layout}_contact.png`), so that `--force` can
    /// tell it is this program's (absent in sets written before it was
    /// recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact_sheet: Option<FileEntry>,
}

/// A file of the set other than a condition's image.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileEntry {
    /// File name relative to the set's folder.
    pub file: String,
    /// SHA-256 of the file's bytes, lower-case hex.
    pub sha256: String,
}

/// A similarity transform from source pixels to stimulus pixels:
/// `stimulus = source · scale + offset`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Transform {
    /// Uniform scale factor.
    pub scale: f64,
    /// Horizontal offset in stimulus pixels.
    pub offset_x_px: f64,
    /// Vertical offset in stimulus pixels.
    pub offset_y_px: f64,
}

/// One image file of the set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageEntry {
    /// The layout this image shows.
    pub layout: String,
    /// The condition this image shows.
    pub condition: Condition,
    /// File name relative to the set's folder.
    pub file: String,
    /// SHA-256 of the file's bytes, lower-case hex.
    pub sha256: String,
    /// The search target, in stimulus pixels.
    pub target: Region,
    /// Pixels clipped to 0 or 255 (absent in sets written before it was
    /// recorded).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clipped: Option<ClippedPixels>,
    /// The image's saliency map (`saliency/{file}`), when the set was
    /// generated with saliency ([`crate::stimuli::saliency`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub saliency_map: Option<FileEntry>,
    /// The target's mean saliency, weighted by its mask's coverage (0–1),
    /// when the set was generated with saliency.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_saliency_mean: Option<f64>,
    /// The target's largest saliency (0–1), when the set was generated with
    /// saliency.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_saliency_peak: Option<f64>,
    /// The target's rank by mean saliency among the layout's annotated
    /// regions (the target and its distractors; 1 = most salient, ties
    /// share the better rank), when the set was generated with saliency.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_saliency_rank: Option<usize>,
    /// For a condition whose strength was matched to a texture contrast
    /// ([`crate::stimuli::traditional::match_strength`]): the parameter
    /// found for this image and the contrast it gave.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matched: Option<MatchedStrength>,
}

/// The strength found for one image of a matched condition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MatchedStrength {
    /// Which parameter was searched: `sigma_px` (Gaussian blur) or
    /// `amount` (unsharp mask).
    pub parameter: MatchedParameter,
    /// The value found.
    pub value: f64,
    /// The target texture contrast wanted, nepers: the matched condition's
    /// measured contrast in this layout, or the value the set gives.
    pub wanted_contrast: f64,
    /// The target texture contrast of the image made with `value`, nepers.
    pub achieved_contrast: f64,
}

/// The parameter a matched condition's strength is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MatchedParameter {
    /// A Gaussian blur's σ, pixels.
    SigmaPx,
    /// An unsharp mask's amount (1 = 100%).
    Amount,
}

impl MatchedParameter {
    /// The parameter's name as the conditions file spells it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            MatchedParameter::SigmaPx => "sigma_px",
            MatchedParameter::Amount => "amount",
        }
    }
}

/// A region of a stimulus: a simple polygon and its bounding box, in pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Region {
    /// Vertices `[x, y]` in order (either winding); the last connects to the first.
    pub polygon: Vec<[f64; 2]>,
    /// Axis-aligned bounding box of the polygon.
    pub bbox: BoundingBox,
}

/// An axis-aligned box `[x0, x1] × [y0, y1]` in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundingBox {
    /// Left edge.
    pub x0: f64,
    /// Top edge.
    pub y0: f64,
    /// Right edge.
    pub x1: f64,
    /// Bottom edge.
    pub y1: f64,
}

/// Why a manifest could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The manifest's path.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The file is not a valid manifest.
    #[error("{path}: line {line}, column {column}: {message}")]
    Parse {
        /// The manifest's path.
        path: PathBuf,
        /// 1-based line of the error.
        line: usize,
        /// 1-based column of the error.
        column: usize,
        /// What was wrong.
        message: String,
    },
    /// The manifest parses but contradicts itself.
    #[error("{path}: {message}")]
    Invalid {
        /// The manifest's path.
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
}

/// Largest `manifest.json` read, bytes: some 100,000 layouts' entries.
pub const MAX_MANIFEST_BYTES: u64 = 256 << 20;

impl Manifest {
    /// Reads and checks `manifest.json` at `path`.
    pub fn read(path: &Path) -> Result<Manifest, ManifestError> {
        let bytes =
            crate::bounded::read(path, MAX_MANIFEST_BYTES).map_err(|source| ManifestError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        Manifest::parse(path, &bytes)
    }

    /// Parses and checks the bytes of a manifest read from `path` (named in
    /// errors), for callers that also need the bytes themselves, e.g. to hash.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Manifest, ManifestError> {
        let manifest: Manifest =
            serde_json::from_slice(bytes).map_err(|e| ManifestError::Parse {
                path: path.to_path_buf(),
                line: e.line(),
                column: e.column(),
                message: e.to_string(),
            })?;
        manifest.check().map_err(|message| ManifestError::Invalid {
            path: path.to_path_buf(),
            message,
        })?;
        Ok(manifest)
    }

    /// The image entry of `layout` in `condition`, if the set has it.
    #[must_use]
    pub fn image(&self, layout: &str, condition: Condition) -> Option<&ImageEntry> {
        self.images
            .iter()
            .find(|i| i.layout == layout && i.condition == condition)
    }

    /// The set's conditions: the thesis's five unless the manifest names
    /// others. Checked when the manifest is read, so this cannot fail for
    /// a manifest from [`Manifest::read`] or [`Manifest::parse`].
    #[must_use]
    pub fn condition_set(&self) -> ConditionSet {
        ConditionSet::from_records(self.conditions.as_ref())
            .unwrap_or_else(|_| ConditionSet::thesis())
    }

    /// The layout ids in the order the manifest lists them.
    pub fn layout_ids(&self) -> impl Iterator<Item = &str> {
        self.layouts.iter().map(|l| l.id.as_str())
    }

    fn check(&self) -> Result<(), String> {
        let set = ConditionSet::from_records(self.conditions.as_ref())
            .map_err(|m| format!("conditions: {m}"))?;
        let mut seen = std::collections::BTreeSet::new();
        for layout in &self.layouts {
            if !seen.insert(layout.id.as_str()) {
                return Err(format!("layout id {:?} appears twice", layout.id));
            }
            for file in layout.target_preview.iter().chain(&layout.contact_sheet) {
                check_file_name(&file.file)?;
            }
        }
        let mut pairs = std::collections::BTreeSet::new();
        for image in &self.images {
            if !seen.contains(image.layout.as_str()) {
                return Err(format!(
                    "image {:?} names layout {:?}, which the manifest does not list",
                    image.file, image.layout
                ));
            }
            check_file_name(&image.file)?;
            if let Some(map) = &image.saliency_map {
                check_saliency_map_name(&map.file)?;
            }
            if set.get(image.condition).is_none() {
                return Err(format!(
                    "image {:?} is of condition {}, which the set's conditions ({}) do not include",
                    image.file,
                    image.condition,
                    set.conditions()
                        .iter()
                        .map(|c| c.name())
                        .collect::<Vec<_>>()
                        .join(", ")
                ));
            }
            if !pairs.insert((image.layout.as_str(), image.condition)) {
                return Err(format!(
                    "layout {:?} has two images for condition {}",
                    image.layout, image.condition
                ));
            }
            if image.target.polygon.len() < 3 {
                return Err(format!(
                    "image {:?}: target polygon has {} vertices, expected at least 3",
                    image.file,
                    image.target.polygon.len()
                ));
            }
        }
        Ok(())
    }
}

/// Folder of a set's saliency maps, inside the set's folder.
pub const SALIENCY_DIR: &str = "saliency";

/// Refuses a saliency map's name that is not `saliency/` and a plain PNG
/// file name.
fn check_saliency_map_name(file: &str) -> Result<(), String> {
    match file
        .strip_prefix(SALIENCY_DIR)
        .and_then(|f| f.strip_prefix('/'))
    {
        Some(name) => check_file_name(name),
        None => Err(format!(
            "saliency map {file:?} is not in the set's {SALIENCY_DIR}/ folder"
        )),
    }
}

/// Refuses a file name that is not a plain PNG file name inside the set's
/// folder: no folder part, no `..`, nothing hidden, ending in `.png`.
fn check_file_name(file: &str) -> Result<(), String> {
    let plain = !file.is_empty()
        && !file.starts_with('.')
        && file
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
        && file.ends_with(".png");
    if plain {
        Ok(())
    } else {
        Err(format!(
            "file name {file:?} is not a plain PNG file name inside the set's folder \
             (letters, digits, '-', '_' and '.', ending in .png)"
        ))
    }
}

impl Region {
    /// A region from a polygon, with its bounding box computed.
    #[must_use]
    pub fn from_polygon(polygon: Vec<[f64; 2]>) -> Region {
        let mut bbox = BoundingBox {
            x0: f64::INFINITY,
            y0: f64::INFINITY,
            x1: f64::NEG_INFINITY,
            y1: f64::NEG_INFINITY,
        };
        for &[x, y] in &polygon {
            bbox.x0 = bbox.x0.min(x);
            bbox.y0 = bbox.y0.min(y);
            bbox.x1 = bbox.x1.max(x);
            bbox.y1 = bbox.y1.max(y);
        }
        Region { polygon, bbox }
    }

    /// Whether the point `(x, y)` lies inside the polygon or within
    /// `margin_px` of its outline.
    #[must_use]
    pub fn contains(&self, x: f64, y: f64, margin_px: f64) -> bool {
        let b = &self.bbox;
        if x < b.x0 - margin_px
            || x > b.x1 + margin_px
            || y < b.y0 - margin_px
            || y > b.y1 + margin_px
        {
            return false;
        }
        point_in_polygon(&self.polygon, x, y)
            || (margin_px > 0.0 && distance_to_outline(&self.polygon, x, y) <= margin_px)
    }
}

/// Even-odd rule point-in-polygon test.
fn point_in_polygon(polygon: &[[f64; 2]], x: f64, y: f64) -> bool {
    let mut inside = false;
    let n = polygon.len();
    for i in 0..n {
        let [xi, yi] = polygon[i];
        let [xj, yj] = polygon[(i + n - 1) % n];
        if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
            inside = !inside;
        }
    }
    inside
}

/// Shortest distance from `(x, y)` to any edge of the polygon.
fn distance_to_outline(polygon: &[[f64; 2]], x: f64, y: f64) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|i| {
            let [ax, ay] = polygon[i];
            let [bx, by] = polygon[(i + 1) % n];
            let (dx, dy) = (bx - ax, by - ay);
            let len_sq = dx * dx + dy * dy;
            let t = if len_sq > 0.0 {
                (((x - ax) * dx + (y - ay) * dy) / len_sq).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (x - (ax + t * dx)).hypot(y - (ay + t * dy))
        })
        .fold(f64::INFINITY, f64::min)
}

/// A 64 × 48 manifest with no layouts or images, for tests.
#[cfg(test)]
pub(crate) fn empty_manifest() -> Manifest {
    Manifest {
        generator: "texsearch test".into(),
        width_px: 64,
        height_px: 48,
        seed: 1,
        layouts: vec![],
        images: vec![],
        layouts_file: None,
        conditions: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> Region {
        Region::from_polygon(vec![[10.0, 10.0], [20.0, 10.0], [20.0, 20.0], [10.0, 20.0]])
    }

    #[test]
    fn contains_points_inside_and_within_the_margin_only() {
        let r = square();
        assert!(r.contains(15.0, 15.0, 0.0));
        assert!(!r.contains(25.0, 15.0, 0.0));
        assert!(r.contains(25.0, 15.0, 5.0));
        assert!(!r.contains(25.1, 15.0, 5.0));
        // Diagonal from the corner: distance √2·4 ≈ 5.66 > 5.
        assert!(!r.contains(24.0, 24.0, 5.0));
    }

    #[test]
    fn concave_polygons_are_hit_tested_by_their_outline() {
        // An L shape: the notch at the top right is outside.
        let r = Region::from_polygon(crate::stimuli::region::l_shape());
        assert!(r.contains(2.0, 8.0, 0.0));
        assert!(!r.contains(8.0, 8.0, 0.0));
    }

    #[test]
    fn a_manifest_naming_an_unknown_layout_is_rejected_with_its_path() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(MANIFEST_FILE);
        let manifest = Manifest {
            images: vec![ImageEntry {
                layout: "ghost".into(),
                condition: Condition::ORIGINAL,
                file: "ghost_Original.png".into(),
                sha256: String::new(),
                target: square(),
                clipped: None,
                saliency_map: None,
                target_saliency_mean: None,
                target_saliency_peak: None,
                target_saliency_rank: None,
                matched: None,
            }],
            ..empty_manifest()
        };
        std::fs::write(&path, serde_json::to_string(&manifest).unwrap()).unwrap();
        let err = Manifest::read(&path).unwrap_err().to_string();
        assert!(
            err.contains("manifest.json") && err.contains("ghost"),
            "{err}"
        );
    }
}
