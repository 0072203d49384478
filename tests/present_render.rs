//! Every screen rendered offscreen on the software Vulkan driver (lavapipe)
//! and read back: the stimulus pixels are the PNG's exactly, the dot is at
//! the centre with the configured radius, the texts are there.
//!
//! Needs `scripts/setup.d/present.sh` (mesa-vulkan-drivers); never skipped.

mod present_support;

use texsearch::experiment::definition::Experiment;
use texsearch::experiment::definition::{CalibrationSettings, DisplaySettings, Scaling};
use texsearch::experiment::texts::{Medium, ScreenTexts};
use texsearch::experiment::trial::{Rect, Screen};
use texsearch::present::gpu::Gpu;
use texsearch::present::images::StimulusImage;
use texsearch::present::renderer::Renderer;
use texsearch::present::screens::{Look, TextScreen};

const SCREEN_W: u32 = 400;
const SCREEN_H: u32 = 300;

fn gpu() -> Gpu {
    Gpu::offscreen().expect("a Vulkan or GL adapter; run scripts/setup.d/present.sh")
}

/// The fixture pattern written as a PNG and decoded back, as the presenter
/// reads it.
fn stimulus(dir: &std::path::Path, w: u32, h: u32, seed: u32) -> (StimulusImage, image::GrayImage) {
    let path = dir.join(format!("s{seed}.png"));
    present_support::pattern(w, h, seed).save(&path).unwrap();
    let png = image::open(&path).unwrap().into_luma8();
    let image = StimulusImage {
        file: format!("s{seed}.png"),
        width_px: w,
        height_px: h,
        pixels: png.as_raw().clone(),
    };
    (image, png)
}

fn look(background_grey: u8, dot_radius_px: f64) -> Look {
    let display = DisplaySettings {
        background_grey,
        scaling: Scaling::Native,
    };
    let calibration = CalibrationSettings {
        dot_radius_px,
        ..CalibrationSettings::default()
    };
    Look::new(&display, &calibration)
}

fn renderer(
    gpu: &Gpu,
    format: wgpu::TextureFormat,
    look: Look,
    images: &[StimulusImage],
    rect: Rect,
) -> Renderer {
    Renderer::new(
        gpu,
        format,
        look,
        texts(),
        images,
        SCREEN_W,
        SCREEN_H,
        rect,
        (f64::from(SCREEN_W) / 2.0, f64::from(SCREEN_H) / 2.0),
    )
}

/// The lab's texts of the shipped experiment, with these instructions.
fn texts() -> ScreenTexts {
    let shipped =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/texture-search.toml");
    ScreenTexts {
        instructions:
            "Find the target object in each picture and click on it.\n\nClick or press space to start."
                .into(),
        ..ScreenTexts::new(&Experiment::read(&shipped).unwrap(), Medium::Lab)
    }
}

fn native_rect(w: u32, h: u32) -> Rect {
    Rect::for_stimulus(&DisplaySettings::default(), SCREEN_W, SCREEN_H, w, h).unwrap()
}

fn grey_at(img: &image::RgbaImage, x: u32, y: u32) -> u8 {
    let p = img.get_pixel(x, y).0;
    assert!(
        p[0] == p[1] && p[1] == p[2] && p[3] == 255,
        "not an opaque grey at ({x}, {y}): {p:?}"
    );
    p[0]
}

#[test]
fn stimulus_pixels_are_the_pngs_exactly_in_both_surface_formats() {
    let dir = tempfile::tempdir().unwrap();
    let gpu = gpu();
    let (image, png) = stimulus(dir.path(), 160, 120, 3);
    let rect = native_rect(160, 120);
    assert_eq!((rect.x_px, rect.y_px), (120.0, 90.0));
    for format in [
        wgpu::TextureFormat::Rgba8Unorm,
        wgpu::TextureFormat::Bgra8Unorm,
    ] {
        let r = renderer(
            &gpu,
            format,
            look(77, 8.0),
            std::slice::from_ref(&image),
            rect,
        );
        let shot = r
            .render_to_image(&Screen::Stimulus {
                trial: 1,
                image: image.file.clone(),
            })
            .unwrap();
        let mut levels = std::collections::BTreeSet::new();
        for y in 0..SCREEN_H {
            for x in 0..SCREEN_W {
                let inside = (120..280).contains(&x) && (90..210).contains(&y);
                let expected = if inside {
                    png.get_pixel(x - 120, y - 90).0[0]
                } else {
                    77
                };
                let got = grey_at(&shot, x, y);
                assert_eq!(got, expected, "{format:?} pixel ({x}, {y})");
                levels.insert(got);
            }
        }
        assert_eq!(
            levels.len(),
            256,
            "every grey level passes through unchanged"
        );
    }
}

#[test]
fn fit_scaling_draws_the_stimulus_scaled_into_its_rectangle() {
    let gpu = gpu();
    let flat = StimulusImage {
        file: "flat.png".into(),
        width_px: 800,
        height_px: 600,
        pixels: vec![200; 800 * 600],
    };
    let display = DisplaySettings {
        background_grey: 128,
        scaling: Scaling::Fit,
    };
    let rect = Rect::for_stimulus(&display, SCREEN_W, SCREEN_H, 800, 600).unwrap();
    assert_eq!((rect.width_px, rect.height_px), (400.0, 300.0));
    let r = renderer(
        &gpu,
        wgpu::TextureFormat::Rgba8Unorm,
        look(128, 8.0),
        &[flat],
        rect,
    );
    let shot = r
        .render_to_image(&Screen::Stimulus {
            trial: 1,
            image: "flat.png".into(),
        })
        .unwrap();
    assert!(shot.pixels().all(|p| p.0 == [200, 200, 200, 255]));
}

#[test]
fn the_calibration_dot_is_a_disc_of_the_configured_radius_at_the_centre() {
    let gpu = gpu();
    let radius = 11.0;
    let r = renderer(
        &gpu,
        wgpu::TextureFormat::Rgba8Unorm,
        look(128, radius),
        &[],
        native_rect(10, 10),
    );
    let shot = r
        .render_to_image(&Screen::Calibration { trial: 1 })
        .unwrap();
    let (cx, cy) = (f64::from(SCREEN_W) / 2.0, f64::from(SCREEN_H) / 2.0);
    let (mut ink_area, mut sx, mut sy) = (0.0, 0.0, 0.0);
    for y in 0..SCREEN_H {
        for x in 0..SCREEN_W {
            let g = grey_at(&shot, x, y);
            let d = (f64::from(x) + 0.5 - cx).hypot(f64::from(y) + 0.5 - cy);
            if d <= radius - 0.75 {
                assert_eq!(g, 0, "inside the dot at ({x}, {y})");
            } else if d >= radius + 0.75 {
                assert_eq!(g, 128, "outside the dot at ({x}, {y})");
            }
            // Coverage of this pixel by the dot, from its grey.
            let coverage = f64::from(128 - g) / 128.0;
            ink_area += coverage;
            sx += coverage * (f64::from(x) + 0.5);
            sy += coverage * (f64::from(y) + 0.5);
        }
    }
    let area = std::f64::consts::PI * radius * radius;
    assert!(
        (ink_area - area).abs() < 0.02 * area,
        "area {ink_area} vs {area}"
    );
    assert!((sx / ink_area - cx).abs() < 0.05 && (sy / ink_area - cy).abs() < 0.05);
}

#[test]
fn text_screens_show_their_text_as_set() {
    let gpu = gpu();
    let r = renderer(
        &gpu,
        wgpu::TextureFormat::Bgra8Unorm,
        look(128, 8.0),
        &[],
        native_rect(10, 10),
    );
    let mut shots = Vec::new();
    for (screen, kind) in [
        (Screen::Instructions, TextScreen::Instructions),
        (Screen::Pause, TextScreen::Pause),
        (Screen::End, TextScreen::End),
    ] {
        let shot = r.render_to_image(&screen).unwrap();
        let (block, rect) = r.text_block(kind);
        assert!(
            block.width_px > 100 && block.height_px > 30,
            "{kind:?}: {block:?}"
        );
        let (x0, y0) = (rect.x_px as u32, rect.y_px as u32);
        let mut inked = 0;
        for y in 0..SCREEN_H {
            for x in 0..SCREEN_W {
                let g = i32::from(grey_at(&shot, x, y));
                let inside = (x0..x0 + block.width_px).contains(&x)
                    && (y0..y0 + block.height_px).contains(&y);
                let coverage = if inside {
                    f64::from(block.coverage[((y - y0) * block.width_px + (x - x0)) as usize])
                        / 255.0
                } else {
                    0.0
                };
                let expected = (128.0 * (1.0 - coverage)).round() as i32;
                assert!(
                    (g - expected).abs() <= 1,
                    "{kind:?} ({x}, {y}): {g} vs {expected}"
                );
                inked += i32::from(g < 64);
            }
        }
        assert!(inked > 300, "{kind:?}: only {inked} dark pixels");
        shots.push(shot);
    }
    assert_ne!(shots[0], shots[1]);
    assert_ne!(shots[1], shots[2]);
}

/// Rows, from the top, of the first line of ink on `shot` (pixels darker
/// than 64 on the mid-grey background).
fn first_line_rows(shot: &image::RgbaImage) -> u32 {
    let inked = |y: u32| (0..SCREEN_W).any(|x| grey_at(shot, x, y) < 64);
    let top = (0..SCREEN_H).find(|&y| inked(y)).expect("some ink");
    (top..SCREEN_H).take_while(|&y| inked(y)).count() as u32
}

#[test]
fn a_german_texts_table_and_a_markdown_consent_are_what_the_window_draws() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("einwilligung.md"),
        "# Einwilligung\n\nSie können *jederzeit* aufhören.\n\n- eins\n- zwei\n",
    )
    .unwrap();
    let toml = "name = \"de\"\nstimulus_set = \"set\"\nseed = 1\n\
        [consent]\ntext_file = \"einwilligung.md\"\n\
        [breaks]\nevery_trials = 1\nmin_s = 5\n\
        [texts]\nbreak = \"Kurze Pause (mindestens {min_s} s).\"\n\
        pause_lab = \"Angehalten.\"\nend_lab = \"Ende. Danke!\"\n\
        consent_keys_lab = \"A: ja   D: nein\"\n";
    let experiment = Experiment::from_toml_str(toml, &dir.path().join("de.toml")).unwrap();
    let gpu = gpu();
    let make = |words: ScreenTexts| {
        Renderer::new(
            &gpu,
            wgpu::TextureFormat::Rgba8Unorm,
            look(128, 8.0),
            words,
            &[],
            SCREEN_W,
            SCREEN_H,
            native_rect(10, 10),
            (f64::from(SCREEN_W) / 2.0, f64::from(SCREEN_H) / 2.0),
        )
    };
    let words = ScreenTexts::new(&experiment, Medium::Lab);
    let mut r = make(words.clone());
    let consent = Screen::Consent { paragraph: 0 };
    let pause_break = Screen::Break { after_trial: 1 };
    for screen in [&consent, &pause_break] {
        r.prepare(screen);
    }
    assert_eq!(
        r.drawn_texts(&pause_break),
        ["Kurze Pause (mindestens 5 s)."]
    );
    assert_eq!(r.drawn_texts(&Screen::Pause), ["Angehalten."]);
    assert_eq!(r.drawn_texts(&Screen::End), ["Ende. Danke!"]);
    let drawn = r.drawn_texts(&consent);
    assert_eq!(drawn[1], "A: ja   D: nein");
    assert!(drawn[0].starts_with("# Einwilligung\n\n"), "{drawn:?}");
    // The heading is set larger than the same words as a paragraph.
    let heading = r.render_to_image(&consent).unwrap();
    let mut plain = make(ScreenTexts {
        consent: vec!["Einwilligung".into()],
        ..words
    });
    plain.prepare(&consent);
    let plain = plain.render_to_image(&consent).unwrap();
    let (h, p) = (first_line_rows(&heading), first_line_rows(&plain));
    assert!(
        h as f64 >= 1.35 * p as f64,
        "heading line {h} px tall, paragraph line {p} px"
    );
}
