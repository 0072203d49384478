//! The built-in default scenes: cluttered tables drawn procedurally.
//!
//! Su (2005) §5.1.1 used 20 photographs of "messy" scenes, each with about
//! 50 objects of comparable scale, and one search target placed in all of
//! them. [`render_scene`] draws such a scene from a seed: about 50
//! overlapping objects (60–160 px) — books, papers, plates, balls, blocks,
//! cloths, tiles, sponges, tins, baskets — each a shape (rounded rectangle,
//! ellipse or polygon) with its own texture (band-pass noise, gratings,
//! weaves, twill, plaid, dots, wood grain, turned rings, print, checks,
//! speckle), shading, a bevelled edge and a soft drop shadow, on a wooden,
//! linen or slate table under a soft light, with a little sensor noise. The
//! target is the same object in every scene ([`TARGET`]), drawn on top at a
//! position that differs per scene ([`target_positions`]). Nothing here
//! reads or writes files; every random choice comes from ChaCha8 seeded
//! from the scene's seed, so a seed always gives the same pixels.
//!
//! ```
//! use texsearch::stimuli::scene::{render_scene, target_positions, DEFAULT_SEED};
//! let at = target_positions(DEFAULT_SEED, 1)[0];
//! let scene = render_scene(7, at);
//! assert_eq!(scene.pixels.len(), scene.width * scene.height);
//! assert!(scene.objects.len() >= 45);
//! ```

use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::region;

/// Width of a built-in scene: the display of the thesis (§5.1.1).
pub const SCENE_WIDTH_PX: usize = 1024;
/// Height of a built-in scene: the display of the thesis (§5.1.1).
pub const SCENE_HEIGHT_PX: usize = 768;
/// Number of built-in layouts (thesis §5.1.1: 20 photographs).
pub const DEFAULT_LAYOUT_COUNT: usize = 20;
/// Built-in practice scenes, drawn after the main ones (layout indices
/// [`DEFAULT_LAYOUT_COUNT`] on): a set's practice trials use them, so the
/// main trials keep all 20 layouts of the thesis design (§5.1.2: 21
/// subjects × 20 layouts, 4 per condition).
pub const PRACTICE_LAYOUT_COUNT: usize = 2;
/// The seed of the built-in set, in honour of the thesis's year.
pub const DEFAULT_SEED: u64 = 2005;
/// The target never comes closer than this to the screen centre, where the
/// calibration dot of the trial is.
pub const TARGET_CENTRE_CLEARANCE_PX: f64 = 120.0;
/// The target's outline keeps at least this far from the image border.
pub const TARGET_BORDER_CLEARANCE_PX: f64 = 48.0;
/// Target positions of different layouts lie at least this far apart.
pub const TARGET_SEPARATION_PX: f64 = 90.0;

/// Objects per scene: the thesis's "approximately 50", varied a little.
const OBJECTS_MIN: usize = 48;
const OBJECTS_MAX: usize = 56;
/// Object size (the larger extent) in pixels.
const OBJECT_SIZE_MIN_PX: f32 = 60.0;
const OBJECT_SIZE_MAX_PX: f32 = 160.0;
/// Direction towards the light, on screen (up and to the left).
const LIGHT: (f32, f32) = (-0.55, -0.835);
/// Standard deviation of the sensor noise added to the finished scene.
const SENSOR_NOISE_GREY: f32 = 1.2;

/// A rendered scene: grey levels 0..255 and the objects' outlines.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Row-major grey levels, 0..255.
    pub pixels: Vec<f32>,
    /// Every object, bottom to top; the target is the last.
    pub objects: Vec<SceneObject>,
}

/// One object of a scene as drawn.
#[derive(Debug, Clone)]
pub struct SceneObject {
    /// What it depicts, e.g. `book` or `target`.
    pub kind: &'static str,
    /// Its outline in scene pixels.
    pub polygon: Vec<[f64; 2]>,
    /// Fraction of its area not hidden by objects above it, 0..1.
    pub visible_fraction: f64,
}

impl Scene {
    /// The index of the target in [`Scene::objects`].
    #[must_use]
    pub fn target_index(&self) -> usize {
        self.objects.len() - 1
    }
}

/// The seed of built-in layout `index` of a set seeded with `set_seed`
/// (SplitMix64 of the pair, so layouts are independent streams).
#[must_use]
pub fn layout_seed(set_seed: u64, index: usize) -> u64 {
    splitmix64(set_seed ^ splitmix64(index as u64 + 1))
}

/// The id of built-in layout `index`: `scene01` … `scene20`, then the
/// practice scenes `practice01`, `practice02`.
#[must_use]
pub fn layout_id(index: usize) -> String {
    if is_practice(index) {
        format!("practice{:02}", index - DEFAULT_LAYOUT_COUNT + 1)
    } else {
        format!("scene{:02}", index + 1)
    }
}

/// Whether built-in layout `index` is a practice scene.
#[must_use]
pub fn is_practice(index: usize) -> bool {
    index >= DEFAULT_LAYOUT_COUNT
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A thin layer over ChaCha8 for the draws the scenes need.
struct Draw(ChaCha8Rng);

impl Draw {
    fn new(seed: u64) -> Draw {
        Draw(ChaCha8Rng::seed_from_u64(seed))
    }
    /// Uniform in `[0, 1)` with 24 bits.
    fn unit(&mut self) -> f32 {
        (self.0.next_u32() >> 8) as f32 / (1u32 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
    fn below(&mut self, n: usize) -> usize {
        ((self.0.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * n as f64) as usize
    }
    fn chance(&mut self, p: f32) -> bool {
        self.unit() < p
    }
    fn normal(&mut self) -> f32 {
        let u1 = self.unit().max(1e-7);
        let u2 = self.unit();
        (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
    }
}

/// Target centres for `count` layouts of a set: on the table, clear of the
/// centre and the border, and apart from each other, in pixels.
#[must_use]
pub fn target_positions(set_seed: u64, count: usize) -> Vec<(f64, f64)> {
    let mut draw = Draw::new(splitmix64(set_seed ^ 0x7A26_E7B0));
    let outline = TARGET.outline(0.0, 0.0);
    let (bx0, by0, bx1, by1) = region::bounds(&outline);
    let margin = TARGET_BORDER_CLEARANCE_PX;
    let (w, h) = (SCENE_WIDTH_PX as f64, SCENE_HEIGHT_PX as f64);
    let (xlo, xhi) = (margin - bx0, w - margin - bx1);
    let (ylo, yhi) = (margin - by0, h - margin - by1);
    let mut chosen: Vec<(f64, f64)> = Vec::with_capacity(count);
    let mut separation = TARGET_SEPARATION_PX;
    let mut tries = 0;
    while chosen.len() < count {
        let x = f64::from(draw.range(xlo as f32, xhi as f32)).round();
        let y = f64::from(draw.range(ylo as f32, yhi as f32)).round();
        let poly = TARGET.outline(x, y);
        let clear_of_centre =
            region::signed_distance(&poly, w / 2.0, h / 2.0) > TARGET_CENTRE_CLEARANCE_PX;
        let apart = chosen
            .iter()
            .all(|&(px, py)| (px - x).hypot(py - y) >= separation);
        if clear_of_centre && apart {
            chosen.push((x, y));
        }
        tries += 1;
        if tries % 2000 == 0 {
            // Only reached for very many layouts: relax the spacing.
            separation *= 0.8;
        }
    }
    chosen
}

/// Length of `(x, y)`; `f32::hypot` guards against overflow we never
/// meet and costs several times more in the per-pixel loops.
fn len(x: f32, y: f32) -> f32 {
    (x * x + y * y).sqrt()
}

// ---------------------------------------------------------------------------
// Noise

/// Perlin gradient noise on a seeded permutation, values about −1..1.
struct Noise {
    perm: [u8; 512],
    grads: [(f32, f32); 256],
}

impl Noise {
    fn new(draw: &mut Draw) -> Noise {
        let mut p: Vec<u8> = (0..=255).collect();
        for i in (1..256).rev() {
            let j = draw.below(i + 1);
            p.swap(i, j);
        }
        let mut perm = [0u8; 512];
        for i in 0..512 {
            perm[i] = p[i & 255];
        }
        let mut grads = [(0.0, 0.0); 256];
        for g in &mut grads {
            let a = draw.range(0.0, std::f32::consts::TAU);
            *g = (a.cos(), a.sin());
        }
        Noise { perm, grads }
    }

    fn at(&self, x: f32, y: f32) -> f32 {
        let (xf, yf) = (x.floor(), y.floor());
        let (xi, yi) = ((xf as i32 & 255) as usize, (yf as i32 & 255) as usize);
        let (fx, fy) = (x - xf, y - yf);
        let fade = |t: f32| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
        let (sx, sy) = (fade(fx), fade(fy));
        let g = |i: usize, j: usize, dx: f32, dy: f32| {
            let h = self.perm[self.perm[i] as usize + j] as usize;
            let (gx, gy) = self.grads[h];
            gx * dx + gy * dy
        };
        let n00 = g(xi, yi, fx, fy);
        let n10 = g(xi + 1, yi, fx - 1.0, fy);
        let n01 = g(xi, yi + 1, fx, fy - 1.0);
        let n11 = g(xi + 1, yi + 1, fx - 1.0, fy - 1.0);
        let a = n00 + sx * (n10 - n00);
        let b = n01 + sx * (n11 - n01);
        1.4 * (a + sy * (b - a))
    }

    /// Fractal sum of `octaves` octaves, each twice the frequency and
    /// `gain` times the amplitude of the last, normalised to about −1..1.
    fn fbm(&self, x: f32, y: f32, octaves: u32, gain: f32) -> f32 {
        let (mut sum, mut amp, mut norm, mut f) = (0.0, 1.0, 0.0, 1.0);
        for o in 0..octaves {
            // Offset octaves so their lattices do not line up.
            let off = o as f32 * 17.31;
            sum += amp * self.at(x * f + off, y * f - off);
            norm += amp;
            amp *= gain;
            f *= 2.0;
        }
        sum / norm
    }
}

// ---------------------------------------------------------------------------
// Textures

/// A surface pattern in object coordinates (pixels), values about −1..1.
#[derive(Debug, Clone, Copy)]
enum Texture {
    /// Almost plain: a faint low-frequency mottle.
    Smooth { scale_px: f32 },
    /// Isotropic band-pass noise (sponge, stone, orange peel).
    IsoNoise { scale_px: f32 },
    /// Noise stretched along u (brushed metal, bark).
    OrientedNoise { scale_px: f32, stretch: f32 },
    /// Stripes across u, optionally squared and warped.
    Grating {
        period_px: f32,
        square: f32,
        warp_px: f32,
    },
    /// Basket weave: blocks of threads alternating direction.
    Weave { cell_px: f32, thread_px: f32 },
    /// Diagonal twill with cross threads (denim, tweed).
    Twill { period_px: f32 },
    /// Tartan: stripes of several widths both ways.
    Plaid { period_px: f32 },
    /// Polka dots on a square or hexagonal lattice.
    Dots {
        spacing_px: f32,
        radius_px: f32,
        hex: bool,
    },
    /// Plank-sawn wood: warped growth lines and fibres along u.
    Wood { period_px: f32 },
    /// Turned rings around the centre (bowls, coasters, rolls of tape).
    Rings { period_px: f32 },
    /// Lines of print on paper.
    Print { line_px: f32 },
    /// A chequerboard.
    Checker { cell_px: f32 },
    /// Granite: thresholded noise speckles over a mottle.
    Speckle { scale_px: f32 },
}

impl Texture {
    fn random(draw: &mut Draw, size: f32) -> Texture {
        // Weights: natural surfaces (noise, wood, speckle) are common,
        // regular stripes and checks rarer. No basket weave: a woven
        // rounded rectangle is the target, and it must have no twin.
        const PICK: [u8; 16] = [0, 1, 1, 2, 2, 3, 12, 5, 6, 7, 8, 8, 9, 10, 11, 12];
        match PICK[draw.below(PICK.len())] {
            0 => Texture::Smooth {
                scale_px: draw.range(30.0, 80.0),
            },
            1 => Texture::IsoNoise {
                scale_px: draw.range(2.0, 7.0),
            },
            2 => Texture::OrientedNoise {
                scale_px: draw.range(2.0, 5.0),
                stretch: draw.range(4.0, 12.0),
            },
            3 => Texture::Grating {
                period_px: draw.range(4.0, (size / 5.0).max(6.0)),
                square: draw.range(0.0, 4.0),
                warp_px: draw.range(0.0, 3.0),
            },
            4 => Texture::Weave {
                cell_px: draw.range(7.0, 18.0),
                thread_px: draw.range(2.5, 4.5),
            },
            5 => Texture::Twill {
                period_px: draw.range(3.0, 7.0),
            },
            6 => Texture::Plaid {
                period_px: draw.range(18.0, 40.0),
            },
            7 => {
                let spacing = draw.range(7.0, 20.0);
                Texture::Dots {
                    spacing_px: spacing,
                    radius_px: spacing * draw.range(0.2, 0.38),
                    hex: draw.chance(0.5),
                }
            }
            8 => Texture::Wood {
                period_px: draw.range(4.0, 10.0),
            },
            9 => Texture::Rings {
                period_px: draw.range(3.0, 9.0),
            },
            10 => Texture::Print {
                line_px: draw.range(5.0, 9.0),
            },
            11 => Texture::Checker {
                cell_px: draw.range(6.0, 16.0),
            },
            _ => Texture::Speckle {
                scale_px: draw.range(1.5, 4.0),
            },
        }
    }

    /// The pattern at object coordinates `(u, v)`; `n` supplies noise, and
    /// `(ox, oy)` moves the object's noise so no two objects share it.
    fn eval(&self, n: &Noise, u: f32, v: f32, ox: f32, oy: f32) -> f32 {
        use std::f32::consts::TAU;
        let (nu, nv) = (u + ox, v + oy);
        match *self {
            Texture::Smooth { scale_px } => 0.35 * n.fbm(nu / scale_px, nv / scale_px, 2, 0.5),
            Texture::IsoNoise { scale_px } => {
                // Band-pass: fine noise minus its coarser octave.
                let fine = n.fbm(nu / scale_px, nv / scale_px, 2, 0.6);
                let coarse = n.at(nu / (4.0 * scale_px) + 91.0, nv / (4.0 * scale_px));
                (1.3 * fine - 0.3 * coarse).clamp(-1.0, 1.0)
            }
            Texture::OrientedNoise { scale_px, stretch } => {
                let s = n.fbm(nu / (scale_px * stretch), nv / scale_px, 3, 0.55);
                (1.5 * s).clamp(-1.0, 1.0)
            }
            Texture::Grating {
                period_px,
                square,
                warp_px,
            } => {
                let warp = warp_px * n.at(nu / 25.0, nv / 25.0);
                let s = (TAU * (u + warp) / period_px).sin();
                if square > 0.2 {
                    (square * s).tanh() / square.tanh()
                } else {
                    s
                }
            }
            Texture::Weave { cell_px, thread_px } => {
                let (cu, cv) = ((u / cell_px).floor(), (v / cell_px).floor());
                let (fu, fv) = (u / cell_px - cu, v / cell_px - cv);
                let along_u = (cu + cv) as i32 % 2 == 0;
                let (across, along) = if along_u { (v, fu) } else { (u, fv) };
                let thread = (TAU * across / thread_px).sin().abs();
                // Each block bulges: bright in its middle, dark at its ends.
                let bulge = (std::f32::consts::PI * along).sin();
                let slub = 0.15 * n.at(nu / 6.0, nv / 6.0);
                (1.6 * thread * bulge - 0.75 + slub).clamp(-1.0, 1.0)
            }
            Texture::Twill { period_px } => {
                let diag = (TAU * (u + v) / period_px).sin();
                let cross =
                    (TAU * u / (0.5 * period_px)).sin() * (TAU * v / (0.5 * period_px)).sin();
                let mottle = n.fbm(nu / 30.0, nv / 30.0, 2, 0.5);
                (0.6 * diag + 0.25 * cross + 0.35 * mottle).clamp(-1.0, 1.0)
            }
            Texture::Plaid { period_px } => {
                let stripe = |x: f32| {
                    let f = (x / period_px).rem_euclid(1.0);
                    let wide = if f < 0.3 { 1.0 } else { 0.0 };
                    let thin = if (0.55..0.62).contains(&f) { 1.0 } else { 0.0 };
                    wide + 0.7 * thin
                };
                let fine = 0.15 * (TAU * (u + v) / 3.0).sin();
                (0.9 * (stripe(u) + stripe(v)) - 0.8 + fine).clamp(-1.0, 1.0)
            }
            Texture::Dots {
                spacing_px,
                radius_px,
                hex,
            } => {
                let (row_h, shift) = if hex {
                    (spacing_px * 0.866, 0.5)
                } else {
                    (spacing_px, 0.0)
                };
                let row = (v / row_h).round();
                let offset = if (row as i32) % 2 != 0 { shift } else { 0.0 };
                let col = (u / spacing_px - offset).round() + offset;
                let d = len(u - col * spacing_px, v - row * row_h);
                let dot = (radius_px + 0.6 - d).clamp(0.0, 1.2) / 1.2;
                2.0 * dot - 1.0
            }
            Texture::Wood { period_px } => {
                let warp = 7.0 * n.fbm(nu / 160.0, nv / 30.0, 2, 0.5);
                let ring = ((TAU * (v + warp) / period_px).sin() * 0.5 + 0.5).powf(3.0);
                let fibre = n.at(nu / 40.0, nv / 1.2);
                (1.6 * ring - 0.6 + 0.3 * fibre).clamp(-1.0, 1.0)
            }
            Texture::Rings { period_px } => {
                let r = len(u, v) + 1.5 * n.at(nu / 20.0, nv / 20.0);
                let s = (TAU * r / period_px).sin();
                0.8 * s + 0.2 * n.at(nu / 3.0, nv / 3.0)
            }
            Texture::Print { line_px } => {
                let pitch = line_px * 1.7;
                let line = (v / pitch).floor();
                let fv = v / pitch - line;
                if fv > 0.6 {
                    return 0.8;
                }
                // Words: runs along the line, broken by gaps; letters: fine
                // noise inside a word.
                let word = n.at(u / (2.2 * line_px) + 37.0, line * 3.7 + oy);
                let letter = n.at(u / (0.45 * line_px), v / (0.45 * line_px) + line * 5.1);
                if word > -0.25 && letter > -0.15 {
                    -0.9
                } else {
                    0.8
                }
            }
            Texture::Checker { cell_px } => {
                let c = ((u / cell_px).floor() + (v / cell_px).floor()) as i32;
                let s = if c % 2 == 0 { 0.8 } else { -0.8 };
                s + 0.2 * n.at(nu / 8.0, nv / 8.0)
            }
            Texture::Speckle { scale_px } => {
                let fine = n.at(nu / scale_px, nv / scale_px);
                let mottle = n.fbm(nu / 20.0, nv / 20.0, 2, 0.5);
                let speck = if fine > 0.45 {
                    -1.0
                } else if fine < -0.55 {
                    0.8
                } else {
                    0.0
                };
                (0.7 * speck + 0.4 * mottle).clamp(-1.0, 1.0)
            }
        }
    }
}

// ---------------------------------------------------------------------------
// Shapes

/// An object's outline in object coordinates, centred on the origin.
#[derive(Debug, Clone)]
enum Shape {
    Ellipse { rx: f32, ry: f32 },
    RoundedRect { hw: f32, hh: f32, r: f32 },
    Polygon { vertices: Vec<(f32, f32)> },
}

impl Shape {
    /// Signed distance (negative inside) to the outline, exact for rounded
    /// rectangles and polygons and first-order for ellipses.
    fn sdf(&self, u: f32, v: f32) -> f32 {
        match self {
            Shape::Ellipse { rx, ry } => {
                let k0 = len(u / rx, v / ry);
                let k1 = len(u / (rx * rx), v / (ry * ry));
                if k1 < 1e-6 {
                    -rx.min(*ry)
                } else {
                    k0 * (k0 - 1.0) / k1
                }
            }
            Shape::RoundedRect { hw, hh, r } => {
                let qx = u.abs() - hw + r;
                let qy = v.abs() - hh + r;
                len(qx.max(0.0), qy.max(0.0)) + qx.max(qy).min(0.0) - r
            }
            Shape::Polygon { vertices } => {
                let n = vertices.len();
                let mut d2 = f32::INFINITY;
                let mut inside = false;
                for i in 0..n {
                    let (ax, ay) = vertices[(i + n - 1) % n];
                    let (bx, by) = vertices[i];
                    let (ex, ey) = (bx - ax, by - ay);
                    let (wx, wy) = (u - ax, v - ay);
                    let t = ((wx * ex + wy * ey) / (ex * ex + ey * ey)).clamp(0.0, 1.0);
                    let (dx, dy) = (wx - ex * t, wy - ey * t);
                    d2 = d2.min(dx * dx + dy * dy);
                    if (by > v) != (ay > v) && u < (ax - bx) * (v - by) / (ay - by) + bx {
                        inside = !inside;
                    }
                }
                if inside {
                    -d2.sqrt()
                } else {
                    d2.sqrt()
                }
            }
        }
    }

    /// The outline as a polygon in object coordinates.
    fn outline(&self) -> Vec<(f32, f32)> {
        match self {
            Shape::Ellipse { rx, ry } => (0..region::ELLIPSE_VERTICES)
                .map(|k| {
                    let t = std::f32::consts::TAU * k as f32 / region::ELLIPSE_VERTICES as f32;
                    (rx * t.cos(), ry * t.sin())
                })
                .collect(),
            Shape::RoundedRect { hw, hh, r } => {
                let arc = if *r > 1.0 { 6 } else { 0 };
                let corners = [
                    (hw - r, hh - r, 0.0),
                    (-(hw - r), hh - r, 90.0),
                    (-(hw - r), -(hh - r), 180.0),
                    (hw - r, -(hh - r), 270.0_f32),
                ];
                let mut out = Vec::new();
                for (cx, cy, start) in corners {
                    if arc == 0 {
                        out.push((cx.signum() * hw, cy.signum() * hh));
                        continue;
                    }
                    for k in 0..=arc {
                        let a = (start + 90.0 * k as f32 / arc as f32).to_radians();
                        out.push((cx + r * a.cos(), cy + r * a.sin()));
                    }
                }
                out
            }
            Shape::Polygon { vertices } => vertices.clone(),
        }
    }

    /// Half the larger extent.
    fn radius(&self) -> f32 {
        match self {
            Shape::Ellipse { rx, ry } => rx.max(*ry),
            Shape::RoundedRect { hw, hh, .. } => hw.hypot(*hh),
            Shape::Polygon { vertices } => vertices
                .iter()
                .map(|&(x, y)| x.hypot(y))
                .fold(0.0, f32::max),
        }
    }
}

/// How the light falls on an object.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Relief {
    /// A flat top with a bevelled edge (books, boxes, tiles, cloths).
    Flat,
    /// A dome (balls, fruit, stones).
    Dome,
    /// A dish: a raised rim around a flat, slightly sunken middle.
    Dish,
}

/// An object ready to draw.
#[derive(Debug, Clone)]
struct Object {
    kind: &'static str,
    shape: Shape,
    cx: f32,
    cy: f32,
    angle: f32,
    texture: Texture,
    /// Mean grey level of its surface.
    base: f32,
    /// Texture amplitude in grey levels.
    amplitude: f32,
    relief: Relief,
    /// Height above the table: sets the shadow's offset and softness.
    elevation: f32,
    /// Where its noise is read, so objects of one texture still differ.
    noise_offset: (f32, f32),
}

impl Object {
    fn outline(&self) -> Vec<[f64; 2]> {
        let (s, c) = self.angle.sin_cos();
        self.shape
            .outline()
            .into_iter()
            .map(|(u, v)| {
                // Multiples of 1/256 px: exact in binary, short in JSON.
                let snap = |t: f32| (f64::from(t) * 256.0).round() / 256.0;
                [snap(self.cx + u * c - v * s), snap(self.cy + u * s + v * c)]
            })
            .collect()
    }
}

/// The search target: a woven straw coaster with a bound rim, identical in
/// every layout (its noise comes from a fixed seed and it is only ever
/// moved by whole pixels).
pub struct TargetDesign {
    hw: f32,
    hh: f32,
    r: f32,
    angle: f32,
}

/// The target of the built-in scenes.
pub const TARGET: TargetDesign = TargetDesign {
    hw: 50.0,
    hh: 36.0,
    r: 12.0,
    angle: -0.21,
};

/// Fixed seed of the target's own noise: the target must look the same in
/// every layout and every set.
const TARGET_NOISE_SEED: u64 = 0x5EA2_C47A_26E7;

impl TargetDesign {
    fn object(&self, cx: f64, cy: f64) -> Object {
        Object {
            kind: "target",
            shape: Shape::RoundedRect {
                hw: self.hw,
                hh: self.hh,
                r: self.r,
            },
            cx: cx as f32,
            cy: cy as f32,
            angle: self.angle,
            texture: Texture::Weave {
                cell_px: 12.0,
                thread_px: 3.4,
            },
            base: 142.0,
            amplitude: 29.0,
            relief: Relief::Flat,
            elevation: 0.8,
            noise_offset: (0.0, 0.0),
        }
    }

    /// The target's outline when centred at `(cx, cy)`.
    #[must_use]
    pub fn outline(&self, cx: f64, cy: f64) -> Vec<[f64; 2]> {
        self.object(cx, cy).outline()
    }
}

/// A random object of clutter, centred at `(cx, cy)`.
fn random_object(draw: &mut Draw, cx: f32, cy: f32) -> Object {
    // Larger objects are more common: a table is covered by its clutter.
    let size =
        OBJECT_SIZE_MIN_PX + (OBJECT_SIZE_MAX_PX - OBJECT_SIZE_MIN_PX) * draw.unit().powf(0.6);
    let angle = draw.range(-std::f32::consts::PI, std::f32::consts::PI);
    let half = size / 2.0;
    let rect = |draw: &mut Draw, aspect_lo: f32, aspect_hi: f32, r_frac: f32| {
        let aspect = draw.range(aspect_lo, aspect_hi);
        let (hw, hh) = (half, half * aspect);
        Shape::RoundedRect {
            hw,
            hh,
            r: (hh * r_frac * draw.range(0.3, 1.0)).max(0.5),
        }
    };
    let ellipse = |draw: &mut Draw, aspect_lo: f32, aspect_hi: f32| Shape::Ellipse {
        rx: half,
        ry: half * draw.range(aspect_lo, aspect_hi),
    };
    let polygon = |draw: &mut Draw, sides_lo: usize, sides_hi: usize, jitter: f32| {
        let n = sides_lo + draw.below(sides_hi - sides_lo + 1);
        let phase = draw.range(0.0, std::f32::consts::TAU);
        let squash = draw.range(0.65, 1.0);
        let vertices = (0..n)
            .map(|k| {
                let a =
                    phase + std::f32::consts::TAU * (k as f32 + draw.range(-0.25, 0.25)) / n as f32;
                let r = half * draw.range(1.0 - jitter, 1.0);
                (r * a.cos(), r * a.sin() * squash)
            })
            .collect();
        Shape::Polygon { vertices }
    };
    let tex = |draw: &mut Draw| Texture::random(draw, size);
    // (kind, shape, texture, base grey, amplitude, relief, elevation)
    let (kind, shape, texture, base, amplitude, relief, elevation) = match draw.below(12) {
        0 => {
            let t = if draw.chance(0.5) {
                Texture::Smooth {
                    scale_px: draw.range(30.0, 60.0),
                }
            } else {
                tex(draw)
            };
            (
                "book",
                rect(draw, 0.6, 0.8, 0.1),
                t,
                draw.range(40.0, 200.0),
                draw.range(12.0, 40.0),
                Relief::Flat,
                draw.range(0.8, 1.6),
            )
        }
        1 => (
            "paper",
            rect(draw, 0.65, 0.8, 0.02),
            Texture::Print {
                line_px: draw.range(4.0, 8.0),
            },
            draw.range(185.0, 225.0),
            draw.range(20.0, 45.0),
            Relief::Flat,
            0.25,
        ),
        2 => (
            "plate",
            ellipse(draw, 0.9, 1.0),
            if draw.chance(0.5) {
                Texture::Rings {
                    period_px: draw.range(3.0, 10.0),
                }
            } else {
                tex(draw)
            },
            draw.range(120.0, 220.0),
            draw.range(8.0, 30.0),
            Relief::Dish,
            draw.range(0.6, 1.2),
        ),
        3 => (
            "ball",
            ellipse(draw, 0.85, 1.0),
            if draw.chance(0.5) {
                Texture::IsoNoise {
                    scale_px: draw.range(1.5, 4.0),
                }
            } else {
                tex(draw)
            },
            draw.range(70.0, 210.0),
            draw.range(10.0, 35.0),
            Relief::Dome,
            draw.range(1.6, 2.4),
        ),
        4 => (
            "block",
            rect(draw, 0.35, 0.8, 0.08),
            Texture::Wood {
                period_px: draw.range(4.0, 10.0),
            },
            draw.range(90.0, 190.0),
            draw.range(15.0, 40.0),
            Relief::Flat,
            draw.range(1.0, 1.6),
        ),
        5 => {
            let t = match draw.below(3) {
                0 => Texture::Plaid {
                    period_px: draw.range(16.0, 36.0),
                },
                1 => Texture::Twill {
                    period_px: draw.range(3.0, 7.0),
                },
                _ => Texture::Weave {
                    cell_px: draw.range(5.0, 10.0),
                    thread_px: draw.range(2.0, 3.5),
                },
            };
            (
                "cloth",
                polygon(draw, 4, 6, 0.2),
                t,
                draw.range(60.0, 190.0),
                draw.range(15.0, 45.0),
                Relief::Flat,
                0.35,
            )
        }
        6 => (
            "tile",
            rect(draw, 0.9, 1.0, 0.05),
            match draw.below(5) {
                0 | 1 => Texture::Checker {
                    cell_px: draw.range(6.0, 16.0),
                },
                2 => Texture::Grating {
                    period_px: draw.range(4.0, 14.0),
                    square: draw.range(0.0, 4.0),
                    warp_px: 0.0,
                },
                _ => Texture::IsoNoise {
                    scale_px: draw.range(3.0, 8.0),
                },
            },
            draw.range(80.0, 200.0),
            draw.range(15.0, 45.0),
            Relief::Flat,
            0.6,
        ),
        7 => (
            "sponge",
            polygon(draw, 6, 9, 0.3),
            if draw.chance(0.5) {
                Texture::Speckle {
                    scale_px: draw.range(1.5, 4.0),
                }
            } else {
                Texture::IsoNoise {
                    scale_px: draw.range(2.0, 6.0),
                }
            },
            draw.range(70.0, 200.0),
            draw.range(15.0, 45.0),
            Relief::Dome,
            draw.range(0.8, 1.4),
        ),
        8 => (
            "tin",
            rect(draw, 0.5, 0.9, 0.3),
            Texture::OrientedNoise {
                scale_px: draw.range(1.5, 4.0),
                stretch: draw.range(6.0, 14.0),
            },
            draw.range(110.0, 210.0),
            draw.range(10.0, 30.0),
            Relief::Flat,
            draw.range(1.2, 2.0),
        ),
        9 => (
            // Round baskets only: the target is a woven rounded rectangle.
            "basket",
            ellipse(draw, 0.6, 0.95),
            Texture::Weave {
                cell_px: draw.range(8.0, 16.0),
                thread_px: draw.range(3.0, 5.0),
            },
            draw.range(90.0, 170.0),
            draw.range(20.0, 40.0),
            Relief::Dish,
            draw.range(1.0, 1.6),
        ),
        10 => (
            "stone",
            polygon(draw, 7, 10, 0.15),
            Texture::Speckle {
                scale_px: draw.range(1.5, 3.0),
            },
            draw.range(60.0, 170.0),
            draw.range(10.0, 30.0),
            Relief::Dome,
            draw.range(1.0, 1.6),
        ),
        _ => (
            "box",
            rect(draw, 0.5, 0.95, 0.08),
            tex(draw),
            draw.range(50.0, 210.0),
            draw.range(12.0, 45.0),
            Relief::Flat,
            draw.range(1.0, 2.0),
        ),
    };
    Object {
        kind,
        shape,
        cx,
        cy,
        angle,
        texture,
        base,
        amplitude,
        relief,
        elevation,
        noise_offset: (draw.range(0.0, 5000.0), draw.range(0.0, 5000.0)),
    }
}

// ---------------------------------------------------------------------------
// Drawing

struct Canvas {
    width: usize,
    height: usize,
    pixels: Vec<f32>,
    /// Per pixel, the index of the object seen there (`u32::MAX`: table).
    owner: Vec<u32>,
}

/// Samples `f(x, y)` every `step` pixels and interpolates bilinearly: the
/// slowly varying parts of the table cost a fraction of a per-pixel noise.
fn smooth_field(w: usize, h: usize, step: usize, f: impl Fn(f32, f32) -> f32) -> Vec<f32> {
    let (gw, gh) = (w / step + 2, h / step + 2);
    let grid: Vec<f32> = (0..gh)
        .flat_map(|j| (0..gw).map(move |i| (i, j)))
        .map(|(i, j)| f((i * step) as f32, (j * step) as f32))
        .collect();
    let mut out = vec![0.0; w * h];
    let inv = 1.0 / step as f32;
    for y in 0..h {
        let (j, fy) = (y / step, (y % step) as f32 * inv);
        for x in 0..w {
            let (i, fx) = (x / step, (x % step) as f32 * inv);
            let g = |di: usize, dj: usize| grid[(j + dj) * gw + i + di];
            let top = g(0, 0) + fx * (g(1, 0) - g(0, 0));
            let bottom = g(0, 1) + fx * (g(1, 1) - g(0, 1));
            out[y * w + x] = top + fy * (bottom - top);
        }
    }
    out
}

/// The table top the objects lie on.
fn draw_table(canvas: &mut Canvas, draw: &mut Draw, noise: &Noise) {
    use std::f32::consts::TAU;
    let (w, h) = (canvas.width, canvas.height);
    match draw.below(5) {
        // Wooden planks, running left to right.
        0..=2 => {
            let mut edges = vec![0.0_f32];
            while *edges.last().unwrap_or(&0.0) < h as f32 {
                let last = *edges.last().unwrap_or(&0.0);
                edges.push(last + draw.range(110.0, 190.0));
            }
            let tones: Vec<f32> = edges.iter().map(|_| draw.range(-14.0, 14.0)).collect();
            let base = draw.range(105.0, 145.0);
            let period = draw.range(7.0, 14.0);
            let warp = smooth_field(w, h, 4, |x, y| {
                let plank = edges.iter().rposition(|&e| e <= y).unwrap_or(0);
                14.0 * noise.fbm(x / 260.0, y / 45.0 + plank as f32 * 7.0, 2, 0.5)
            });
            for y in 0..h {
                let yf = y as f32;
                let plank = edges.iter().rposition(|&e| e <= yf).unwrap_or(0);
                let dist_to_seam = (yf - edges[plank]).min(edges[plank + 1] - yf);
                for x in 0..w {
                    let xf = x as f32;
                    let phase = (yf + warp[y * w + x]) / period;
                    // Late wood: a sharp dark line once per period.
                    let f = phase - phase.floor();
                    let ring = (1.0 - (f - 0.5).abs() * 2.0).powi(4);
                    let fibre = noise.at(xf / 90.0 + 300.0, yf / 1.6);
                    let mut v = base + tones[plank] - 15.0 * ring + 4.0 * fibre;
                    if dist_to_seam < 1.5 {
                        v *= 0.5;
                    }
                    canvas.pixels[y * w + x] = v;
                }
            }
        }
        // Linen tablecloth: a fine plain weave with slubs and soft folds.
        3 => {
            let base = draw.range(150.0, 195.0);
            let p = draw.range(3.0, 4.5);
            let fold = smooth_field(w, h, 8, |x, y| {
                10.0 * noise.fbm(x / 300.0, y / 300.0, 2, 0.5)
            });
            for y in 0..h {
                for x in 0..w {
                    let (xf, yf) = (x as f32, y as f32);
                    let warp = (TAU * xf / p).sin();
                    let weft = (TAU * yf / p).sin();
                    let slub = noise.at(xf / 40.0, yf / 2.0);
                    canvas.pixels[y * w + x] =
                        base + 4.0 * warp * weft + 4.0 * slub + fold[y * w + x];
                }
            }
        }
        // Slate: a dark stone slab with a fine grain.
        _ => {
            let base = draw.range(70.0, 100.0);
            let mottle = smooth_field(w, h, 4, |x, y| {
                12.0 * noise.fbm(x / 150.0 + 900.0, y / 150.0, 4, 0.55)
            });
            for y in 0..h {
                for x in 0..w {
                    let grain = noise.at(x as f32 / 2.5, y as f32 / 2.5);
                    canvas.pixels[y * w + x] = base + mottle[y * w + x] + 3.0 * grain;
                }
            }
        }
    }
    // A soft light from above-left: a Gaussian pool, separable in x and y.
    let (lx, ly) = (
        draw.range(0.1, 0.5) * w as f32,
        draw.range(-0.2, 0.3) * h as f32,
    );
    let reach = 0.9 * w as f32;
    let gauss = |d: f32| (-d * d / (2.0 * reach * reach)).exp();
    let gx: Vec<f32> = (0..w).map(|x| gauss(x as f32 - lx)).collect();
    for y in 0..h {
        let gy = gauss(y as f32 - ly);
        for (p, g) in canvas.pixels[y * w..(y + 1) * w].iter_mut().zip(&gx) {
            *p *= 0.8 + 0.3 * g * gy;
        }
    }
}

/// Darkens the table under an object: its outline moved away from the
/// light by its elevation and softened accordingly.
fn draw_shadow(canvas: &mut Canvas, obj: &Object) {
    let offset = 5.0 * obj.elevation;
    let (sx, sy) = (-LIGHT.0 * offset, -LIGHT.1 * offset);
    let soft = 1.5 + 2.5 * obj.elevation;
    let opacity = 0.45;
    let reach = obj.shape.radius() + 3.0 * soft;
    let (scx, scy) = (obj.cx + sx, obj.cy + sy);
    let (s, c) = obj.angle.sin_cos();
    for_box(canvas, scx, scy, reach, |canvas, x, y| {
        let (dx, dy) = (x as f32 + 0.5 - scx, y as f32 + 0.5 - scy);
        let (u, v) = (dx * c + dy * s, -dx * s + dy * c);
        let d = obj.shape.sdf(u, v);
        let m = 1.0 / (1.0 + (d / (0.5 * soft)).exp());
        canvas.pixels[y * canvas.width + x] *= 1.0 - opacity * m;
    });
}

/// Draws an object over the canvas: its texture, lit by its relief, with
/// an anti-aliased edge; records it as the owner of the pixels it covers.
fn draw_object(canvas: &mut Canvas, obj: &Object, noise: &Noise, index: u32) {
    let (s, c) = obj.angle.sin_cos();
    let size = obj.shape.radius();
    // The light in object coordinates.
    let (lu, lv) = (LIGHT.0 * c + LIGHT.1 * s, -LIGHT.0 * s + LIGHT.1 * c);
    let bevel_px = 3.0 + 0.04 * size;
    for_box(canvas, obj.cx, obj.cy, size + 1.5, |canvas, x, y| {
        let (dx, dy) = (x as f32 + 0.5 - obj.cx, y as f32 + 0.5 - obj.cy);
        let (u, v) = (dx * c + dy * s, -dx * s + dy * c);
        let d = obj.shape.sdf(u, v);
        if d >= 0.5 {
            return;
        }
        let alpha = (0.5 - d).min(1.0);
        let depth = -d; // distance inside the outline
        let t = obj
            .texture
            .eval(noise, u, v, obj.noise_offset.0, obj.noise_offset.1);
        let mut value = obj.base + obj.amplitude * t;
        // Outward normal of the outline, for the light on the edges.
        let edge_normal = || {
            let gx = obj.shape.sdf(u + 1.0, v) - obj.shape.sdf(u - 1.0, v);
            let gy = obj.shape.sdf(u, v + 1.0) - obj.shape.sdf(u, v - 1.0);
            let norm = len(gx, gy).max(1e-6);
            (gx / norm, gy / norm)
        };
        let light = match obj.relief {
            Relief::Flat => {
                // A gentle gradient across the top, and a bevel that is lit
                // on the side facing the light.
                let across = 1.0 + 0.06 * (u * lu + v * lv) / size;
                if depth < 3.0 * bevel_px {
                    let (nu, nv) = edge_normal();
                    let facing = nu * lu + nv * lv;
                    across * (1.0 + 0.22 * facing * (-depth / bevel_px).exp())
                } else {
                    across
                }
            }
            Relief::Dome => {
                // Lambert shading of a dome rising from the outline.
                let h = (depth / (0.45 * size)).clamp(0.0, 1.0);
                let z = (1.0 - (1.0 - h).powi(2)).sqrt();
                let slope = 1.0 - z;
                let (nu, nv) = if depth < 0.45 * size {
                    edge_normal()
                } else {
                    (0.0, 0.0)
                };
                let (nx, ny, nz) = (nu * slope, nv * slope, z.max(0.2));
                let len = (nx * nx + ny * ny + nz * nz).sqrt();
                let lambert = (nx * lu + ny * lv + 0.6 * nz) / (len * 1.16);
                0.55 + 0.55 * lambert.max(0.0) + 0.05
            }
            Relief::Dish => {
                // A rim 12 % of the size wide, lit on its outer slope on the
                // light's side and its inner slope on the far side.
                let rim = 0.12 * size;
                let (nu, nv) = if depth < 2.0 * rim {
                    edge_normal()
                } else {
                    (0.0, 0.0)
                };
                let facing = nu * lu + nv * lv;
                if depth < rim {
                    1.0 + 0.2 * facing * (1.0 - depth / rim)
                } else if depth < 2.0 * rim {
                    0.94 - 0.15 * facing * (1.0 - (depth - rim) / rim)
                } else {
                    0.92
                }
            }
        };
        value *= light;
        // A thin dark line where the object meets the table.
        value *= 1.0 - 0.25 * (-depth.max(0.0) / 0.8).exp();
        let p = &mut canvas.pixels[y * canvas.width + x];
        *p = *p * (1.0 - alpha) + value * alpha;
        if alpha >= 0.5 {
            canvas.owner[y * canvas.width + x] = index;
        }
    });
}

/// Calls `f` for every canvas pixel in the square of half-side `reach`
/// around `(cx, cy)`.
fn for_box(
    canvas: &mut Canvas,
    cx: f32,
    cy: f32,
    reach: f32,
    mut f: impl FnMut(&mut Canvas, usize, usize),
) {
    let clamp = |v: f32, n: usize| (v.max(0.0) as usize).min(n);
    let (x0, x1) = (
        clamp(cx - reach, canvas.width),
        clamp(cx + reach + 1.0, canvas.width),
    );
    let (y0, y1) = (
        clamp(cy - reach, canvas.height),
        clamp(cy + reach + 1.0, canvas.height),
    );
    for y in y0..y1 {
        for x in x0..x1 {
            f(canvas, x, y);
        }
    }
}

/// Renders one built-in scene from `seed`, with the target centred at
/// `target_at` (see [`target_positions`]).
#[must_use]
pub fn render_scene(seed: u64, target_at: (f64, f64)) -> Scene {
    let (w, h) = (SCENE_WIDTH_PX, SCENE_HEIGHT_PX);
    let mut draw = Draw::new(seed);
    let noise = Noise::new(&mut draw);
    let mut canvas = Canvas {
        width: w,
        height: h,
        pixels: vec![0.0; w * h],
        owner: vec![u32::MAX; w * h],
    };
    draw_table(&mut canvas, &mut draw, &noise);

    let count = OBJECTS_MIN + draw.below(OBJECTS_MAX - OBJECTS_MIN + 1);
    // Clutter gathers in a few heaps; the rest spreads over the table,
    // each object put where it is most needed (the best of a few candidate
    // spots, farthest from the objects already placed).
    let heaps: Vec<(f32, f32)> = (0..2 + draw.below(3))
        .map(|_| {
            (
                draw.range(0.15, 0.85) * w as f32,
                draw.range(0.15, 0.85) * h as f32,
            )
        })
        .collect();
    let mut placed: Vec<(f32, f32)> = Vec::with_capacity(count);
    let mut objects: Vec<Object> = Vec::with_capacity(count + 1);
    for _ in 0..count {
        let (cx, cy) = if draw.chance(0.3) {
            let (hx, hy) = heaps[draw.below(heaps.len())];
            (hx + 90.0 * draw.normal(), hy + 70.0 * draw.normal())
        } else {
            let mut best = (0.0, 0.0);
            let mut best_gap = -1.0_f32;
            for _ in 0..4 {
                let c = (draw.range(0.0, w as f32), draw.range(0.0, h as f32));
                let gap = placed
                    .iter()
                    .map(|p| (p.0 - c.0).hypot(p.1 - c.1))
                    .fold(f32::INFINITY, f32::min);
                if gap > best_gap {
                    (best, best_gap) = (c, gap);
                }
            }
            best
        };
        let (cx, cy) = (
            cx.clamp(10.0, w as f32 - 10.0),
            cy.clamp(10.0, h as f32 - 10.0),
        );
        placed.push((cx, cy));
        objects.push(random_object(&mut draw, cx, cy));
    }
    // Thin things (paper, cloth) tend to lie underneath.
    objects.sort_by(|a, b| a.elevation.total_cmp(&b.elevation));
    // ... but not strictly: swap a third of neighbours at random.
    for i in 1..objects.len() {
        if draw.chance(0.33) {
            objects.swap(i - 1, i);
        }
    }
    objects.push(TARGET.object(target_at.0, target_at.1));

    let target_noise = Noise::new(&mut Draw::new(TARGET_NOISE_SEED));
    for (i, obj) in objects.iter().enumerate() {
        draw_shadow(&mut canvas, obj);
        let n = if obj.kind == "target" {
            &target_noise
        } else {
            &noise
        };
        draw_object(&mut canvas, obj, n, i as u32);
    }

    let mut visible = vec![0usize; objects.len()];
    for &o in &canvas.owner {
        if o != u32::MAX {
            visible[o as usize] += 1;
        }
    }
    // Sensor noise: the sum of four uniform bytes is close enough to a
    // Gaussian (Irwin–Hall) and costs one draw per pixel.
    const BYTES_SUM_SD: f32 = 147.8;
    for p in &mut canvas.pixels {
        let r = draw.0.next_u32().to_le_bytes();
        let sum: f32 = r.iter().map(|&b| f32::from(b)).sum();
        *p = (*p + SENSOR_NOISE_GREY * (sum - 510.0) / BYTES_SUM_SD).clamp(0.0, 255.0);
    }
    let scene_objects = objects
        .iter()
        .zip(visible)
        .map(|(obj, seen)| {
            let polygon = obj.outline();
            let area = region::signed_area(&polygon).abs().max(1.0);
            SceneObject {
                kind: obj.kind,
                polygon,
                visible_fraction: (seen as f64 / area).min(1.0),
            }
        })
        .collect();
    Scene {
        width: w,
        height: h,
        pixels: canvas.pixels,
        objects: scene_objects,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_always_gives_the_same_scene() {
        let at = target_positions(DEFAULT_SEED, 1)[0];
        let a = render_scene(11, at);
        let b = render_scene(11, at);
        assert_eq!(a.pixels, b.pixels);
        let c = render_scene(12, at);
        assert_ne!(a.pixels, c.pixels);
    }

    #[test]
    fn target_positions_keep_clear_of_centre_border_and_each_other() {
        let at = target_positions(DEFAULT_SEED, DEFAULT_LAYOUT_COUNT);
        assert_eq!(at.len(), DEFAULT_LAYOUT_COUNT);
        for (i, &(x, y)) in at.iter().enumerate() {
            let poly = TARGET.outline(x, y);
            let (x0, y0, x1, y1) = region::bounds(&poly);
            assert!(x0 >= TARGET_BORDER_CLEARANCE_PX && y0 >= TARGET_BORDER_CLEARANCE_PX);
            assert!(x1 <= SCENE_WIDTH_PX as f64 - TARGET_BORDER_CLEARANCE_PX);
            assert!(y1 <= SCENE_HEIGHT_PX as f64 - TARGET_BORDER_CLEARANCE_PX);
            let centre = region::signed_distance(&poly, 512.0, 384.0);
            assert!(centre > TARGET_CENTRE_CLEARANCE_PX, "{centre}");
            for &(px, py) in &at[..i] {
                assert!((px - x).hypot(py - y) >= TARGET_SEPARATION_PX);
            }
        }
    }

    #[test]
    fn the_target_looks_the_same_wherever_it_lies() {
        let at = target_positions(DEFAULT_SEED, 2);
        let crop = |scene: &Scene, (cx, cy): (f64, f64)| {
            // The inside of the target, away from its anti-aliased edge.
            let mut out = Vec::new();
            for dy in -25..25 {
                for dx in -35..35 {
                    let (x, y) = ((cx as i64 + dx) as usize, (cy as i64 + dy) as usize);
                    out.push(scene.pixels[y * scene.width + x]);
                }
            }
            out
        };
        let (a, b) = (render_scene(1, at[0]), render_scene(2, at[1]));
        let (ca, cb) = (crop(&a, at[0]), crop(&b, at[1]));
        // Equal but for the sensor noise.
        let mean_abs: f32 =
            ca.iter().zip(&cb).map(|(p, q)| (p - q).abs()).sum::<f32>() / ca.len() as f32;
        assert!(mean_abs < 2.0, "{mean_abs}");
        assert_eq!(a.objects.last().map(|o| o.kind), Some("target"));
        assert!(a.objects[a.target_index()].visible_fraction > 0.97);
    }

    #[test]
    fn scenes_hold_about_fifty_objects_of_comparable_size() {
        let scene = render_scene(5, target_positions(DEFAULT_SEED, 1)[0]);
        assert!((OBJECTS_MIN + 1..=OBJECTS_MAX + 1).contains(&scene.objects.len()));
        for obj in &scene.objects {
            // The longest chord: the object's extent whatever its angle
            // (a 160 px rectangle's diagonal is up to √2 longer).
            let extent = obj
                .polygon
                .iter()
                .flat_map(|a| {
                    obj.polygon
                        .iter()
                        .map(move |b| (a[0] - b[0]).hypot(a[1] - b[1]))
                })
                .fold(0.0, f64::max);
            assert!((50.0..=230.0).contains(&extent), "{} {extent}", obj.kind);
            let side = region::signed_area(&obj.polygon).abs().sqrt();
            assert!((25.0..=160.0).contains(&side), "{} {side}", obj.kind);
        }
        let kinds: std::collections::BTreeSet<_> = scene.objects.iter().map(|o| o.kind).collect();
        assert!(kinds.len() >= 8, "{kinds:?}");
    }
}
