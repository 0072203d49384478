//! The built-in default layouts: the procedural scenes of [`super::scene`]
//! turned into layouts, with their distractors chosen by texture contrast.
//!
//! Per layout the distractors are the 3–5 objects (the count drawn from the
//! layout's seed) with the highest texture contrast in the unmodified
//! scene ([`super::contrast`]), among the objects that are at least 85 %
//! visible, lie wholly on the image, and keep clear of the target's ring
//! and feathered edge, so that no ks region of a distractor reaches the
//! target's measure.

use rayon::prelude::*;

use crate::texture::{EmphasisParams, Plane, PowerMapAnalysis, TextureError};

use super::contrast::{FrameMaps, CONTRAST_LEVELS, RING_OUTER_PX};
use super::layouts::{PreparedLayout, StimulusRegion};
use super::manifest::{Region, Transform};
use super::region;
use super::scene::{self, Scene};

/// Objects less visible than this are never distractors: their outline
/// would take in the objects lying on them.
const MIN_VISIBLE_FRACTION: f64 = 0.85;

/// One built-in layout and what its scene says about it.
#[derive(Debug, Clone)]
pub struct BuiltinLayout {
    /// The layout, ready for the pipeline.
    pub layout: PreparedLayout,
    /// Texture contrast in the unmodified scene of every object, bottom to
    /// top (the target last).
    pub object_contrast: Vec<f64>,
    /// Which objects are the distractors (indices into `object_contrast`).
    pub distractor_objects: Vec<usize>,
}

/// Builds built-in layout `index` of the set seeded `set_seed`: renders its
/// scene, analyses it with `params` and picks its distractors by the
/// contrast measured on that analysis's pyramid. `feather_px` is the ks
/// maps' feather radius (distractors keep clear of it). The analysis is
/// returned for the layout's four modified conditions.
pub fn builtin_layout(
    index: usize,
    set_seed: u64,
    params: &EmphasisParams,
    feather_px: f64,
) -> Result<(BuiltinLayout, PowerMapAnalysis), TextureError> {
    let seed = scene::layout_seed(set_seed, index);
    let at = scene::target_positions(set_seed, index + 1)[index];
    let scene = scene::render_scene(seed, at);
    let image = Plane::new(scene.width, scene.height, scene.pixels.clone());
    // The analysis's own log power maps: the same as FrameMaps::from_pyramid
    // would compute again from its pyramid.
    let (analysis, log_power) = PowerMapAnalysis::with_log_power(&image, params, CONTRAST_LEVELS)?;
    let maps = FrameMaps::from_log_power(log_power);
    let object_contrast: Vec<f64> = scene
        .objects
        .par_iter()
        .map(|o| maps.contrast(&o.polygon))
        .collect();
    let count = 3 + (seed % 3) as usize;
    let distractors = pick_distractors(&scene, &object_contrast, count, feather_px);
    let (w, h) = (scene.width, scene.height);
    let to_region = |polygon: &[[f64; 2]]| StimulusRegion {
        region: Region::from_polygon(polygon.to_vec()),
        mask: region::rasterize_polygon(polygon, w, h),
    };
    let target = to_region(&scene.objects[scene.target_index()].polygon);
    let distractor_objects = distractors;
    let distractors = distractor_objects
        .iter()
        .map(|&i| to_region(&scene.objects[i].polygon))
        .collect();
    let layout = BuiltinLayout {
        layout: PreparedLayout {
            id: scene::layout_id(index),
            source: format!("builtin:{}", scene::layout_id(index)),
            source_sha256: None,
            seed,
            image,
            transform: Transform {
                scale: 1.0,
                offset_x_px: 0.0,
                offset_y_px: 0.0,
            },
            photo_area: None,
            practice: scene::is_practice(index),
            pipeline: super::layouts::PipelineSettings::default(),
            target,
            distractors,
        },
        object_contrast,
        distractor_objects,
    };
    Ok((layout, analysis))
}

/// The `count` eligible objects of highest contrast, highest first.
fn pick_distractors(scene: &Scene, contrast: &[f64], count: usize, feather_px: f64) -> Vec<usize> {
    let target = &scene.objects[scene.target_index()].polygon;
    // The target's ring, plus both feathered edges, plus a pixel.
    let clearance = RING_OUTER_PX + 2.0 * feather_px + 1.0;
    let (w, h) = (scene.width as f64, scene.height as f64);
    let mut eligible: Vec<usize> = (0..scene.target_index())
        .filter(|&i| {
            let obj = &scene.objects[i];
            let (x0, y0, x1, y1) = region::bounds(&obj.polygon);
            obj.visible_fraction >= MIN_VISIBLE_FRACTION
                && x0 >= 0.0
                && y0 >= 0.0
                && x1 <= w
                && y1 <= h
                && !region::polygons_within(&obj.polygon, target, clearance)
        })
        .collect();
    eligible.sort_by(|&a, &b| contrast[b].total_cmp(&contrast[a]));
    eligible.truncate(count);
    eligible
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distractors_are_the_most_contrasted_eligible_objects_and_keep_clear_of_the_target() {
        let (built, _) =
            builtin_layout(0, scene::DEFAULT_SEED, &EmphasisParams::default(), 8.0).unwrap();
        let layout = &built.layout;
        assert!((3..=5).contains(&layout.distractors.len()));
        for d in &layout.distractors {
            assert!(!region::polygons_within(
                &d.region.polygon,
                &layout.target.region.polygon,
                RING_OUTER_PX + 16.0
            ));
        }
        // The weakest distractor out-contrasts most of the scene's objects.
        let weakest = built
            .distractor_objects
            .iter()
            .map(|&i| built.object_contrast[i])
            .fold(f64::INFINITY, f64::min);
        let above = built
            .object_contrast
            .iter()
            .filter(|&&c| c > weakest)
            .count();
        assert!(above <= built.object_contrast.len() / 3, "{above}");
    }
}
