//! Regions of a stimulus as pixel masks: rasterising outlines, feathering
//! them into soft masks, and tracing the outline of a mask image.
//!
//! Coordinates are pixels with the origin at the top-left corner of the
//! frame, x to the right, y down; pixel `(i, j)` covers `[i, i+1] × [j, j+1]`
//! and has its centre at `(i + 0.5, j + 0.5)`, as in the manifest. A
//! [`SoftMask`] stores only the window of the frame where it is non-zero, so
//! a region of a 1024×768 stimulus costs its bounding box, not the frame.
//!
//! Outlines are simple polygons ([`crate::stimuli::manifest::Region`]);
//! ellipses and rectangles become polygons first ([`ellipse_polygon`],
//! [`rectangle_polygon`]), so every region has an outline to hit-test
//! against.

use crate::texture::{gaussian_blur, Plane};

/// Vertices used for an ellipse's outline: the polygon departs from the true
/// ellipse by less than 0.2 px for radii up to 80 px.
pub const ELLIPSE_VERTICES: usize = 48;

/// A mask over a frame of `frame_width × frame_height` pixels, with values
/// in `0..=1` (1 = fully inside), stored on the window where it may be
/// non-zero; it is 0 outside the window.
#[derive(Debug, Clone, PartialEq)]
pub struct SoftMask {
    frame_width: usize,
    frame_height: usize,
    x0: usize,
    y0: usize,
    width: usize,
    height: usize,
    data: Vec<f32>,
}

impl SoftMask {
    /// A mask covering the whole frame, from row-major values in `0..=1`.
    ///
    /// # Panics
    /// If `data` does not hold `frame_width · frame_height` values.
    #[must_use]
    pub fn from_frame(frame_width: usize, frame_height: usize, data: Vec<f32>) -> SoftMask {
        assert_eq!(data.len(), frame_width * frame_height, "mask size");
        SoftMask {
            frame_width,
            frame_height,
            x0: 0,
            y0: 0,
            width: frame_width,
            height: frame_height,
            data,
        }
    }

    /// Width of the frame the mask lies in.
    #[must_use]
    pub fn frame_width(&self) -> usize {
        self.frame_width
    }

    /// Height of the frame the mask lies in.
    #[must_use]
    pub fn frame_height(&self) -> usize {
        self.frame_height
    }

    /// The stored window `(x0, y0, width, height)` in frame pixels.
    #[must_use]
    pub fn window(&self) -> (usize, usize, usize, usize) {
        (self.x0, self.y0, self.width, self.height)
    }

    /// The mask's value at frame pixel `(x, y)`; 0 outside the window.
    #[must_use]
    pub fn get(&self, x: usize, y: usize) -> f32 {
        if x < self.x0 || y < self.y0 || x >= self.x0 + self.width || y >= self.y0 + self.height {
            return 0.0;
        }
        self.data[(y - self.y0) * self.width + (x - self.x0)]
    }

    /// Sum of the mask's values: its area in pixels.
    #[must_use]
    pub fn area_px(&self) -> f64 {
        self.data.iter().map(|&v| f64::from(v)).sum()
    }

    /// Number of pixels where both masks are at least one half.
    #[must_use]
    pub fn overlap_px(&self, other: &SoftMask) -> usize {
        let x0 = self.x0.max(other.x0);
        let y0 = self.y0.max(other.y0);
        let x1 = (self.x0 + self.width).min(other.x0 + other.width);
        let y1 = (self.y0 + self.height).min(other.y0 + other.height);
        let mut count = 0;
        for y in y0..y1 {
            for x in x0..x1 {
                if self.get(x, y) >= 0.5 && other.get(x, y) >= 0.5 {
                    count += 1;
                }
            }
        }
        count
    }

    /// Calls `f(x, y, value)` for every pixel of the window.
    pub fn for_each(&self, mut f: impl FnMut(usize, usize, f32)) {
        for j in 0..self.height {
            for i in 0..self.width {
                f(self.x0 + i, self.y0 + j, self.data[j * self.width + i]);
            }
        }
    }

    /// The same mask stored on the smallest window holding all its non-zero
    /// values (an empty window if there are none).
    #[must_use]
    pub fn trimmed(&self) -> SoftMask {
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        self.for_each(|x, y, v| {
            if v > 0.0 {
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x + 1);
                y1 = y1.max(y + 1);
            }
        });
        if x0 == usize::MAX {
            return self.cropped(0, 0, 0, 0);
        }
        self.cropped(x0, y0, x1 - x0, y1 - y0)
    }

    fn cropped(&self, x0: usize, y0: usize, width: usize, height: usize) -> SoftMask {
        let mut data = Vec::with_capacity(width * height);
        for y in y0..y0 + height {
            for x in x0..x0 + width {
                data.push(self.get(x, y));
            }
        }
        SoftMask {
            frame_width: self.frame_width,
            frame_height: self.frame_height,
            x0,
            y0,
            width,
            height,
            data,
        }
    }
}

/// Anti-aliased coverage of a polygon: each pixel's value is `0.5 − d`
/// clamped to `0..=1`, where `d` is the signed distance (negative inside)
/// from the pixel centre to the outline, so an edge ramps over one pixel.
#[must_use]
pub fn rasterize_polygon(
    polygon: &[[f64; 2]],
    frame_width: usize,
    frame_height: usize,
) -> SoftMask {
    let (bx0, by0, bx1, by1) = bounds(polygon);
    let clamp_x = |v: f64| (v.max(0.0) as usize).min(frame_width);
    let clamp_y = |v: f64| (v.max(0.0) as usize).min(frame_height);
    let (x0, x1) = (clamp_x((bx0 - 1.0).floor()), clamp_x((bx1 + 1.0).ceil()));
    let (y0, y1) = (clamp_y((by0 - 1.0).floor()), clamp_y((by1 + 1.0).ceil()));
    let (width, height) = (x1.saturating_sub(x0), y1.saturating_sub(y0));
    let field = distance_field(polygon, x0 as isize, y0 as isize, width, height, 1.0, 1.0);
    let data = field.iter().map(|&d| (0.5 - d).clamp(0.0, 1.0)).collect();
    SoftMask {
        frame_width,
        frame_height,
        x0,
        y0,
        width,
        height,
        data,
    }
}

/// The signed distance (negative inside) from every pixel centre of the
/// window `x0, y0, width × height` to the outline of `polygon`, exact
/// within `reach_px` of the outline outside it and within
/// `inside_reach_px` inside, and clamped to `reach_px` and
/// `−inside_reach_px` beyond.
///
/// It visits, per 16×16 tile, only the edges that can be nearest, and
/// takes inside/outside from each row's crossings, so a window costs about
/// its area rather than its area times the number of edges; a tile wholly
/// beyond the reach on its side costs nothing more.
#[must_use]
pub fn distance_field(
    polygon: &[[f64; 2]],
    x0: isize,
    y0: isize,
    width: usize,
    height: usize,
    reach_px: f64,
    inside_reach_px: f64,
) -> Vec<f32> {
    const TILE: usize = 16;
    let n = polygon.len();
    let edges: Vec<([f64; 2], [f64; 2])> =
        (0..n).map(|i| (polygon[i], polygon[(i + 1) % n])).collect();
    let mut out = vec![0.0_f32; width * height];
    // Inside/outside per pixel from each row's edge crossings (even-odd).
    let mut crossings: Vec<f64> = Vec::with_capacity(n);
    for j in 0..height {
        let py = (y0 + j as isize) as f64 + 0.5;
        crossings.clear();
        for &(a, b) in &edges {
            if (a[1] > py) != (b[1] > py) {
                crossings.push(a[0] + (py - a[1]) * (b[0] - a[0]) / (b[1] - a[1]));
            }
        }
        crossings.sort_by(f64::total_cmp);
        let mut k = 0;
        for i in 0..width {
            let px = (x0 + i as isize) as f64 + 0.5;
            while k < crossings.len() && crossings[k] <= px {
                k += 1;
            }
            out[j * width + i] = if k % 2 == 1 { -1.0 } else { 1.0 };
        }
    }
    let half_diag = (TILE as f64) * std::f64::consts::FRAC_1_SQRT_2;
    let mut candidates: Vec<([f64; 2], [f64; 2])> = Vec::with_capacity(n);
    for ty in (0..height).step_by(TILE) {
        for tx in (0..width).step_by(TILE) {
            let cx = (x0 + tx as isize) as f64 + TILE as f64 / 2.0;
            let cy = (y0 + ty as isize) as f64 + TILE as f64 / 2.0;
            let dists: Vec<f64> = edges
                .iter()
                .map(|&(a, b)| segment_distance([cx, cy], a, b))
                .collect();
            let nearest = dists.iter().copied().fold(f64::INFINITY, f64::min);
            let (tw, th) = (TILE.min(width - tx), TILE.min(height - ty));
            let reach_on = |sign: f32| {
                if sign < 0.0 {
                    inside_reach_px
                } else {
                    reach_px
                }
            };
            // Every pixel of the tile is at least `clear` from the outline.
            let clear = nearest - half_diag;
            // Then no outline crosses the tile: its pixels share one side.
            if clear > 0.0 {
                let reach = reach_on(out[ty * width + tx]);
                if clear > reach {
                    for j in ty..ty + th {
                        for v in &mut out[j * width + tx..j * width + tx + tw] {
                            *v *= reach as f32;
                        }
                    }
                    continue;
                }
            }
            // An edge farther than the nearest by more than the tile's
            // diagonal cannot be the nearest to any pixel of the tile.
            candidates.clear();
            candidates.extend(
                edges
                    .iter()
                    .zip(&dists)
                    .filter(|(_, &d)| d - 2.0 * half_diag <= nearest)
                    .map(|(e, _)| *e),
            );
            for j in ty..ty + th {
                let py = (y0 + j as isize) as f64 + 0.5;
                for i in tx..tx + tw {
                    let px = (x0 + i as isize) as f64 + 0.5;
                    let d = candidates
                        .iter()
                        .map(|&(a, b)| segment_distance2([px, py], a, b))
                        .fold(f64::INFINITY, f64::min)
                        .sqrt()
                        .min(reach_on(out[j * width + i]));
                    out[j * width + i] *= d as f32;
                }
            }
        }
    }
    out
}

/// Feathers a mask: blurs it with a Gaussian of σ = `radius_px` / 2, so a
/// straight hard edge ramps from 0.02 to 0.98 over `radius_px` on either
/// side. The window grows by `2 · radius_px`; the frame's borders reflect.
/// A radius of 0 returns the mask unchanged.
#[must_use]
pub fn feather(mask: &SoftMask, radius_px: f32) -> SoftMask {
    if radius_px <= 0.0 {
        return mask.clone();
    }
    let grow = (2.0 * radius_px).ceil() as usize + 1;
    let x0 = mask.x0.saturating_sub(grow);
    let y0 = mask.y0.saturating_sub(grow);
    let x1 = (mask.x0 + mask.width + grow).min(mask.frame_width);
    let y1 = (mask.y0 + mask.height + grow).min(mask.frame_height);
    let grown = mask.cropped(x0, y0, x1 - x0, y1 - y0);
    if grown.data.is_empty() {
        return grown;
    }
    let plane = Plane::new(grown.width, grown.height, grown.data);
    let blurred = gaussian_blur(&plane, radius_px / 2.0);
    SoftMask {
        data: blurred
            .into_data()
            .into_iter()
            .map(|v| v.clamp(0.0, 1.0))
            .collect(),
        ..grown
    }
}

/// The outline of the largest connected part of a mask (pixels ≥ 0.5,
/// 4-connected), as a polygon along pixel edges with staircases simplified
/// to within 0.75 px; `None` if no pixel reaches 0.5.
#[must_use]
pub fn trace_outline(mask: &SoftMask) -> Option<Vec<[f64; 2]>> {
    let (w, h) = (mask.width, mask.height);
    let inside = |i: isize, j: isize| {
        i >= 0 && j >= 0 && (i as usize) < w && (j as usize) < h && {
            mask.data[j as usize * w + i as usize] >= 0.5
        }
    };
    // Directed boundary edges with the inside on their right (y down):
    // vertex ids index the (w+1)×(h+1) grid of pixel corners.
    let vid = |x: isize, y: isize| (y as usize) * (w + 1) + x as usize;
    let mut next: Vec<[usize; 2]> = vec![[usize::MAX; 2]; (w + 1) * (h + 1)];
    let mut add = |from: usize, to: usize| {
        let slot = &mut next[from];
        if slot[0] == usize::MAX {
            slot[0] = to;
        } else {
            slot[1] = to;
        }
    };
    for j in 0..h as isize {
        for i in 0..w as isize {
            if !inside(i, j) {
                continue;
            }
            if !inside(i, j - 1) {
                add(vid(i, j), vid(i + 1, j));
            }
            if !inside(i + 1, j) {
                add(vid(i + 1, j), vid(i + 1, j + 1));
            }
            if !inside(i, j + 1) {
                add(vid(i + 1, j + 1), vid(i, j + 1));
            }
            if !inside(i - 1, j) {
                add(vid(i, j + 1), vid(i, j));
            }
        }
    }
    let coord = |v: usize| ((v % (w + 1)) as isize, (v / (w + 1)) as isize);
    let mut best: Option<(f64, Vec<[f64; 2]>)> = None;
    for start in 0..next.len() {
        while next[start][0] != usize::MAX {
            let mut loop_px: Vec<(isize, isize)> = Vec::new();
            let mut cur = start;
            let mut dir_in = (1, 0);
            loop {
                let slot = next[cur];
                if slot[0] == usize::MAX {
                    break;
                }
                let (cx, cy) = coord(cur);
                // At a corner touched by two diagonal pixels there are two
                // ways on; turning right keeps hugging the same pixel, so
                // 4-connected parts stay apart.
                let pick = if slot[1] == usize::MAX {
                    0
                } else {
                    let (nx, ny) = coord(slot[0]);
                    usize::from((nx - cx, ny - cy) != (-dir_in.1, dir_in.0))
                };
                let to = slot[pick];
                next[cur] = [slot[1 - pick], usize::MAX];
                loop_px.push((cx, cy));
                let (tx, ty) = coord(to);
                dir_in = (tx - cx, ty - cy);
                cur = to;
                if cur == start {
                    break;
                }
            }
            let polygon: Vec<[f64; 2]> = loop_px
                .iter()
                .map(|&(x, y)| [(x as usize + mask.x0) as f64, (y as usize + mask.y0) as f64])
                .collect();
            let area = signed_area(&polygon);
            // Outer boundaries run clockwise on screen (positive shoelace area
            // with y down); holes run the other way.
            if area > 0.0 && best.as_ref().is_none_or(|(a, _)| area > *a) {
                best = Some((area, polygon));
            }
        }
    }
    best.map(|(_, p)| simplify_closed(&p, 0.75))
}

/// Shoelace area, positive for clockwise loops on screen (y down).
#[must_use]
pub fn signed_area(polygon: &[[f64; 2]]) -> f64 {
    let n = polygon.len();
    (0..n)
        .map(|i| {
            let [ax, ay] = polygon[i];
            let [bx, by] = polygon[(i + 1) % n];
            ax * by - bx * ay
        })
        .sum::<f64>()
        / 2.0
}

/// The first pair of edges `(i, j)` (edge `k` runs from vertex `k` to
/// vertex `k + 1`) at which a closed polygon crosses or touches itself, or
/// `None` if it is simple. Any figure-8 is caught, whatever its lobes'
/// areas, as are spikes that fold back along an edge. Repeated consecutive
/// vertices are ignored. O(n²) in the vertex count.
#[must_use]
pub fn self_intersection(polygon: &[[f64; 2]]) -> Option<(usize, usize)> {
    // Vertices with the repeats dropped, each with its index in `polygon`.
    let mut points: Vec<(usize, [f64; 2])> = Vec::with_capacity(polygon.len());
    for (i, &p) in polygon.iter().enumerate() {
        if points.last().is_none_or(|&(_, q)| q != p) {
            points.push((i, p));
        }
    }
    while points.len() > 1 && points[0].1 == points[points.len() - 1].1 {
        points.pop();
    }
    let n = points.len();
    if n < 3 {
        return None;
    }
    let edge = |k: usize| (points[k].1, points[(k + 1) % n].1);
    for i in 0..n {
        let (a, b) = edge(i);
        for j in i + 1..n {
            let (c, d) = edge(j);
            let adjacent = j == i + 1 || (i == 0 && j == n - 1);
            let meets = if adjacent {
                // They share a vertex; they meet elsewhere only when
                // collinear and folding back over each other.
                let (shared, from_a, from_b) = if j == i + 1 { (b, a, d) } else { (a, b, c) };
                let (u, v) = (
                    [from_a[0] - shared[0], from_a[1] - shared[1]],
                    [from_b[0] - shared[0], from_b[1] - shared[1]],
                );
                u[0] * v[1] - u[1] * v[0] == 0.0 && u[0] * v[0] + u[1] * v[1] > 0.0
            } else {
                segments_meet(a, b, c, d)
            };
            if meets {
                return Some((points[i].0, points[j].0));
            }
        }
    }
    None
}

/// Whether the closed segments `a–b` and `c–d` share a point.
fn segments_meet(a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]) -> bool {
    if a[0].max(b[0]) < c[0].min(d[0])
        || c[0].max(d[0]) < a[0].min(b[0])
        || a[1].max(b[1]) < c[1].min(d[1])
        || c[1].max(d[1]) < a[1].min(b[1])
    {
        return false;
    }
    let orient = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        let v = (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]);
        v.partial_cmp(&0.0).map_or(0, |o| o as i32)
    };
    let on_segment = |p: [f64; 2], q: [f64; 2], r: [f64; 2]| {
        r[0] >= p[0].min(q[0])
            && r[0] <= p[0].max(q[0])
            && r[1] >= p[1].min(q[1])
            && r[1] <= p[1].max(q[1])
    };
    let (o1, o2, o3, o4) = (
        orient(a, b, c),
        orient(a, b, d),
        orient(c, d, a),
        orient(c, d, b),
    );
    (o1 != o2 && o3 != o4)
        || (o1 == 0 && on_segment(a, b, c))
        || (o2 == 0 && on_segment(a, b, d))
        || (o3 == 0 && on_segment(c, d, a))
        || (o4 == 0 && on_segment(c, d, b))
}

/// Douglas–Peucker simplification of a closed polygon to within `tol_px`.
fn simplify_closed(polygon: &[[f64; 2]], tol_px: f64) -> Vec<[f64; 2]> {
    let n = polygon.len();
    if n <= 4 {
        return polygon.to_vec();
    }
    // Split at vertex 0 and the vertex farthest from it.
    let far = (1..n)
        .max_by(|&a, &b| dist2(polygon[0], polygon[a]).total_cmp(&dist2(polygon[0], polygon[b])))
        .unwrap_or(n / 2);
    let mut first: Vec<[f64; 2]> = polygon[..=far].to_vec();
    let mut second: Vec<[f64; 2]> = polygon[far..].to_vec();
    second.push(polygon[0]);
    first = douglas_peucker(&first, tol_px);
    second = douglas_peucker(&second, tol_px);
    first.pop();
    second.pop();
    first.extend(second);
    first
}

fn douglas_peucker(points: &[[f64; 2]], tol: f64) -> Vec<[f64; 2]> {
    if points.len() < 3 {
        return points.to_vec();
    }
    let (a, b) = (points[0], points[points.len() - 1]);
    let (index, dmax) = points[1..points.len() - 1]
        .iter()
        .enumerate()
        .map(|(i, &p)| (i + 1, segment_distance(p, a, b)))
        .fold((0, -1.0), |acc, x| if x.1 > acc.1 { x } else { acc });
    if dmax <= tol {
        return vec![a, b];
    }
    let mut left = douglas_peucker(&points[..=index], tol);
    let right = douglas_peucker(&points[index..], tol);
    left.pop();
    left.extend(right);
    left
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

fn segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    segment_distance2(p, a, b).sqrt()
}

/// Squared distance from `p` to the segment `a–b` (no `hypot`: it is slow
/// and the extra precision buys nothing at pixel scale).
fn segment_distance2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (ex, ey) = (p[0] - (a[0] + t * dx), p[1] - (a[1] + t * dy));
    ex * ex + ey * ey
}

/// Signed distance from `(x, y)` to a simple polygon's outline: negative
/// inside (even-odd rule), positive outside.
#[must_use]
pub fn signed_distance(polygon: &[[f64; 2]], x: f64, y: f64) -> f64 {
    let n = polygon.len();
    let mut d2 = f64::INFINITY;
    let mut inside = false;
    for i in 0..n {
        let a = polygon[(i + n - 1) % n];
        let b = polygon[i];
        let s = segment_distance([x, y], a, b);
        d2 = d2.min(s);
        if (b[1] > y) != (a[1] > y) && x < (a[0] - b[0]) * (y - b[1]) / (a[1] - b[1]) + b[0] {
            inside = !inside;
        }
    }
    if inside {
        -d2
    } else {
        d2
    }
}

/// Whether two polygons overlap or lie within `gap_px` of each other.
#[must_use]
pub fn polygons_within(a: &[[f64; 2]], b: &[[f64; 2]], gap_px: f64) -> bool {
    let (ax0, ay0, ax1, ay1) = bounds(a);
    let (bx0, by0, bx1, by1) = bounds(b);
    if ax0 > bx1 + gap_px || bx0 > ax1 + gap_px || ay0 > by1 + gap_px || by0 > ay1 + gap_px {
        return false;
    }
    a.iter().any(|p| signed_distance(b, p[0], p[1]) <= gap_px)
        || b.iter().any(|p| signed_distance(a, p[0], p[1]) <= gap_px)
}

/// `(x0, y0, x1, y1)` bounds of a polygon's vertices.
#[must_use]
pub fn bounds(polygon: &[[f64; 2]]) -> (f64, f64, f64, f64) {
    polygon.iter().fold(
        (
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ),
        |(x0, y0, x1, y1), &[x, y]| (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
    )
}

/// An ellipse centred at `(cx, cy)` with radii `rx`, `ry` along axes turned
/// by `angle_deg` (clockwise on screen), as a polygon of
/// [`ELLIPSE_VERTICES`] vertices.
#[must_use]
pub fn ellipse_polygon(cx: f64, cy: f64, rx: f64, ry: f64, angle_deg: f64) -> Vec<[f64; 2]> {
    let (s, c) = angle_deg.to_radians().sin_cos();
    (0..ELLIPSE_VERTICES)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / ELLIPSE_VERTICES as f64;
            let (u, v) = (rx * t.cos(), ry * t.sin());
            [cx + u * c - v * s, cy + u * s + v * c]
        })
        .collect()
}

/// An axis-aligned rectangle with top-left corner `(x, y)` as a polygon.
#[must_use]
pub fn rectangle_polygon(x: f64, y: f64, width: f64, height: f64) -> Vec<[f64; 2]> {
    vec![
        [x, y],
        [x + width, y],
        [x + width, y + height],
        [x, y + height],
    ]
}

/// A concave L, 10 × 10 with the top-right 5 × 5 quarter cut out, for
/// the tests here and in [`super::manifest`].
#[cfg(test)]
pub(crate) fn l_shape() -> Vec<[f64; 2]> {
    vec![
        [0.0, 0.0],
        [10.0, 0.0],
        [10.0, 5.0],
        [5.0, 5.0],
        [5.0, 10.0],
        [0.0, 10.0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_coverage_sums_to_its_area() {
        let poly = rectangle_polygon(10.0, 20.0, 30.0, 15.0);
        let m = rasterize_polygon(&poly, 64, 64);
        assert!((m.area_px() - 450.0).abs() < 1e-3, "{}", m.area_px());
        let e = ellipse_polygon(32.0, 32.0, 20.0, 10.0, 30.0);
        let area = std::f64::consts::PI * 200.0;
        let me = rasterize_polygon(&e, 64, 64);
        assert!(
            (me.area_px() - area).abs() / area < 0.01,
            "{}",
            me.area_px()
        );
        assert!((signed_area(&e).abs() - area).abs() / area < 0.01);
    }

    #[test]
    fn feathering_keeps_the_area_and_softens_the_edge() {
        let poly = rectangle_polygon(20.0, 20.0, 24.0, 24.0);
        let hard = rasterize_polygon(&poly, 64, 64);
        let soft = feather(&hard, 8.0);
        assert!((soft.area_px() - hard.area_px()).abs() < 1.0);
        // On the edge the feathered mask is about one half; 8 px out, about 0.
        assert!((soft.get(20, 32) - 0.5).abs() < 0.1, "{}", soft.get(20, 32));
        assert!(soft.get(11, 32) < 0.05);
        assert!(soft.get(30, 32) > 0.95);
    }

    #[test]
    fn feathering_at_the_frame_border_reflects() {
        let poly = rectangle_polygon(0.0, 0.0, 10.0, 64.0);
        let soft = feather(&rasterize_polygon(&poly, 64, 64), 6.0);
        // The border column stays fully inside: no darkening from outside.
        assert!(soft.get(0, 32) > 0.99, "{}", soft.get(0, 32));
    }

    #[test]
    fn traced_outline_of_a_rasterised_polygon_follows_it() {
        let poly = ellipse_polygon(40.0, 30.0, 25.0, 12.0, 20.0);
        let m = rasterize_polygon(&poly, 80, 60);
        let outline = trace_outline(&m).expect("outline");
        let area = signed_area(&outline);
        let true_area = std::f64::consts::PI * 25.0 * 12.0;
        assert!((area - true_area).abs() / true_area < 0.03, "{area}");
        for p in &outline {
            assert!(signed_distance(&poly, p[0], p[1]).abs() < 1.5, "{p:?}");
        }
    }

    #[test]
    fn traced_outline_picks_the_largest_part_and_ignores_holes() {
        let (w, h) = (40, 30);
        let mut data = vec![0.0; w * h];
        for y in 5..25 {
            for x in 5..30 {
                data[y * w + x] = 1.0;
            }
        }
        for y in 10..15 {
            for x in 10..15 {
                data[y * w + x] = 0.0; // a hole
            }
        }
        data[2 * w + 36] = 1.0; // a speck
        let outline = trace_outline(&SoftMask::from_frame(w, h, data)).unwrap();
        assert_eq!(bounds(&outline), (5.0, 5.0, 30.0, 25.0));
        assert_eq!(outline.len(), 4);
        assert!(trace_outline(&SoftMask::from_frame(4, 4, vec![0.2; 16])).is_none());
    }

    #[test]
    fn diagonal_pixels_are_separate_parts() {
        let mut data = vec![0.0; 16];
        data[5] = 1.0;
        data[10] = 1.0;
        let outline = trace_outline(&SoftMask::from_frame(4, 4, data)).unwrap();
        assert_eq!(signed_area(&outline), 1.0);
    }

    #[test]
    fn the_distance_field_agrees_with_the_direct_distance() {
        let poly = vec![
            [10.0, 12.0],
            [70.0, 5.0],
            [60.0, 50.0],
            [35.0, 30.0],
            [8.0, 55.0],
        ];
        let (x0, y0, w, h) = (-5_isize, -3_isize, 90, 70);
        // The same reach on both sides, and a shorter one inside.
        for (reach, inside) in [(20.0, 20.0), (20.0, 1.0), (3.0, 12.0)] {
            let field = distance_field(&poly, x0, y0, w, h, reach, inside);
            for j in 0..h {
                for i in 0..w {
                    let (px, py) = (
                        (x0 + i as isize) as f64 + 0.5,
                        (y0 + j as isize) as f64 + 0.5,
                    );
                    let d = signed_distance(&poly, px, py).clamp(-inside, reach);
                    assert!(
                        (f64::from(field[j * w + i]) - d).abs() < 1e-4,
                        "{i} {j}, reach {reach} / {inside}"
                    );
                }
            }
        }
    }

    #[test]
    fn self_intersections_are_found_whatever_the_lobes() {
        let square = rectangle_polygon(0.0, 0.0, 10.0, 10.0);
        assert_eq!(self_intersection(&square), None);
        let ellipse = ellipse_polygon(50.0, 40.0, 30.0, 12.0, 25.0);
        assert_eq!(self_intersection(&ellipse), None);
        // A concave L is simple.
        assert_eq!(self_intersection(&l_shape()), None);
        // Equal lobes (signed area 0) and unequal ones (area far from 0).
        let bowtie = [[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0]];
        assert!(self_intersection(&bowtie).is_some());
        let lopsided = [[0.0, 0.0], [30.0, 10.0], [30.0, 0.0], [0.0, 10.0]];
        assert!(signed_area(&lopsided).abs() < 1e-9 || self_intersection(&lopsided).is_some());
        let unequal = [
            [0.0, 0.0],
            [40.0, 40.0],
            [40.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
        ];
        assert!(signed_area(&unequal).abs() > 100.0);
        assert!(self_intersection(&unequal).is_some());
        // A vertex touching another edge, and a spike folding back.
        let touching = [
            [0.0, 0.0],
            [10.0, 0.0],
            [5.0, 5.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [5.0, 0.0],
        ];
        assert!(self_intersection(&touching).is_some());
        let spike = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [10.0, 5.0],
            [0.0, 10.0],
        ];
        assert!(self_intersection(&spike).is_some());
        // Repeated vertices are not crossings.
        let repeated = [
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [0.0, 0.0],
        ];
        assert_eq!(self_intersection(&repeated), None);
    }

    #[test]
    fn overlap_and_gap_tests_agree_with_geometry() {
        let a = rectangle_polygon(0.0, 0.0, 10.0, 10.0);
        let b = rectangle_polygon(15.0, 0.0, 10.0, 10.0);
        assert!(!polygons_within(&a, &b, 4.0));
        assert!(polygons_within(&a, &b, 5.5));
        let c = rectangle_polygon(5.0, 5.0, 10.0, 10.0);
        assert!(polygons_within(&a, &c, 0.0));
        let (ma, mc) = (rasterize_polygon(&a, 32, 32), rasterize_polygon(&c, 32, 32));
        assert_eq!(ma.overlap_px(&mc), 25);
        assert_eq!(ma.overlap_px(&rasterize_polygon(&b, 32, 32)), 0);
    }
}
