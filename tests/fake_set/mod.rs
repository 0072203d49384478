//! The one builder of fake stimulus sets for the tests: PNGs and a
//! `manifest.json` laid out as `texsearch generate` writes them, with a
//! target per layout, every condition's image drawn by a function, and
//! target previews cut as generate cuts them (the target's box plus a
//! margin out of the Original, grey 128 outside the box).
#![allow(dead_code)]

use std::path::Path;

use texsearch::condition::Condition;
use texsearch::stimuli::manifest::{
    FileEntry, ImageEntry, LayoutEntry, Manifest, Region, Transform, MANIFEST_FILE,
};

/// A fake set's shape: its size, targets and pixels.
#[derive(Clone, Copy)]
pub struct FakeSet {
    /// Stimulus width, pixels.
    pub width_px: u32,
    /// Stimulus height, pixels.
    pub height_px: u32,
    /// The manifest's `generator`.
    pub generator: &'static str,
    /// The target of layout `i` (0-based), in stimulus pixels.
    pub target: fn(usize) -> Region,
    /// The grey level of layout `i`, condition `k` (index in
    /// [`Condition::THESIS`]) at `(x, y)`.
    pub grey: fn(usize, usize, u32, u32) -> u8,
    /// Target previews with this margin, pixels; `None`: no previews.
    pub preview_margin_px: Option<u32>,
}

impl FakeSet {
    /// Writes `layouts` layouts (ids `L01`, `L02`, ...) into `dir`.
    pub fn write(&self, dir: &Path, layouts: usize) -> Manifest {
        std::fs::create_dir_all(dir).unwrap();
        let mut manifest = Manifest {
            generator: self.generator.into(),
            width_px: self.width_px,
            height_px: self.height_px,
            seed: 1,
            layouts: vec![],
            images: vec![],
            layouts_file: None,
            conditions: None,
        };
        for i in 0..layouts {
            let id = format!("L{:02}", i + 1);
            let target = (self.target)(i);
            manifest.layouts.push(LayoutEntry {
                id: id.clone(),
                source: format!("builtin:test{i}"),
                seed: i as u64,
                target: target.clone(),
                distractors: vec![],
                transform: Transform {
                    scale: 1.0,
                    offset_x_px: 0.0,
                    offset_y_px: 0.0,
                },
                parameters: Default::default(),
                texture_contrast: Default::default(),
                target_preview: self
                    .preview_margin_px
                    .map(|margin_px| self.write_preview(dir, &id, i, margin_px)),
                source_sha256: None,
                photo_area: None,
                practice: false,
                contact_sheet: None,
            });
            for (k, condition) in Condition::THESIS.into_iter().enumerate() {
                let file = format!("{id}_{condition}.png");
                self.image(i, k).save(dir.join(&file)).unwrap();
                manifest.images.push(ImageEntry {
                    layout: id.clone(),
                    condition,
                    sha256: sha256(&std::fs::read(dir.join(&file)).unwrap()),
                    file,
                    target: target.clone(),
                    clipped: None,
                    saliency_map: None,
                    target_saliency_mean: None,
                    target_saliency_peak: None,
                    target_saliency_rank: None,
                    matched: None,
                });
            }
        }
        std::fs::write(
            dir.join(MANIFEST_FILE),
            serde_json::to_string_pretty(&manifest).unwrap(),
        )
        .unwrap();
        manifest
    }

    /// The image of layout `i` in condition `k`.
    pub fn image(&self, i: usize, k: usize) -> image::GrayImage {
        image::GrayImage::from_fn(self.width_px, self.height_px, |x, y| {
            image::Luma([(self.grey)(i, k, x, y)])
        })
    }

    /// Writes layout `i`'s `{id}_target.png`: its target's box plus
    /// `margin_px` cut out of the Original, grey 128 outside the box.
    fn write_preview(&self, dir: &Path, id: &str, i: usize, margin_px: u32) -> FileEntry {
        let original = Condition::THESIS
            .iter()
            .position(|&c| c == Condition::ORIGINAL)
            .unwrap();
        let b = (self.target)(i).bbox;
        let (x0, y0) = (b.x0 as u32 - margin_px, b.y0 as u32 - margin_px);
        let w = (b.x1 - b.x0) as u32 + 2 * margin_px;
        let h = (b.y1 - b.y0) as u32 + 2 * margin_px;
        let preview = image::GrayImage::from_fn(w, h, |x, y| {
            let (sx, sy) = (x0 + x, y0 + y);
            let inside =
                (b.x0..b.x1).contains(&f64::from(sx)) && (b.y0..b.y1).contains(&f64::from(sy));
            image::Luma([if inside {
                (self.grey)(i, original, sx, sy)
            } else {
                128
            }])
        });
        let file = format!("{id}_target.png");
        preview.save(dir.join(&file)).unwrap();
        FileEntry {
            sha256: sha256(&std::fs::read(dir.join(&file)).unwrap()),
            file,
        }
    }
}

/// SHA-256 hex, computed independently of the library.
pub fn sha256(bytes: &[u8]) -> String {
    use sha2::Digest;
    sha2::Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}
