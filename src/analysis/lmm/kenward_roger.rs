//! The Kenward–Roger (1997) adjusted covariance of β̂ and the scaled F test
//! of a hypothesis Lβ = 0, as pbkrtest computes them (Halekoh & Højsgaard
//! 2014, JSS 59(9)): the covariance parameters are the variances and
//! covariances of the random effects and the residual variance, in which
//! V = Σ γᵢ Gᵢ is linear, so the second-derivative terms vanish.
//!
//! pbkrtest forms the n × n matrix V⁻¹; here everything is computed in the
//! space of the q random effects instead, from the cross-products ZᵀZ, ZᵀX
//! and XᵀX and the identities (with W = ZΛ, K = (WᵀW + I)⁻¹ and
//! M = σ²V⁻¹ = I − WKWᵀ)
//!
//! ```text
//! M W = W K,   M² = M − W K² Wᵀ,   M³ = M² − W K³ Wᵀ,   tr M² = n − q + ‖K‖²_F,
//! ```
//!
//! so the cost is a few dense q × q products, not O(n³).

use nalgebra::{DMatrix, SymmetricEigen};

use super::pls::{lambda, Design, Structure};
use crate::analysis::model::Dataset;

/// The largest number of random effects for which the adjustment is
/// computed (its cost grows as q³; pbkrtest and emmeans stop far earlier,
/// at 3,000 trials by default).
pub const MAX_RANDOM_EFFECTS: usize = 3000;

/// The adjusted covariance and what the F test needs from it.
#[derive(Debug, Clone)]
pub struct Adjusted {
    /// Φ_A, the adjusted covariance of β̂.
    pub phi_a: DMatrix<f64>,
    /// Φ, the unadjusted covariance.
    phi: DMatrix<f64>,
    /// P_i = −Xᵀ V⁻¹ G_i V⁻¹ X.
    p: Vec<DMatrix<f64>>,
    /// 2 × the inverse expected information of the covariance parameters.
    w: DMatrix<f64>,
}

/// The Kenward–Roger F test of one hypothesis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Test {
    /// The scaled F statistic.
    pub f: f64,
    /// Numerator df (rank of L).
    pub num_df: usize,
    /// Adjusted denominator df.
    pub den_df: f64,
}

/// The covariance parameter matrices E_i in random-effect space, as lists
/// of (row, column) entries equal to one (G_i = Z E_i Zᵀ).
fn parameter_patterns(d: &Design) -> Vec<Vec<(usize, usize)>> {
    let (k, s, nl) = (d.k, d.n_subjects, d.n_layouts);
    let mut out = Vec::new();
    let block = |a: usize, b: usize| -> Vec<(usize, usize)> {
        (0..s)
            .flat_map(|g| {
                let (r, c) = (g * k + a, g * k + b);
                if a == b {
                    vec![(r, r)]
                } else {
                    vec![(r, c), (c, r)]
                }
            })
            .collect()
    };
    match d.structure {
        Structure::Intercepts => out.push(block(0, 0)),
        Structure::SubjectCondition => {
            out.push(block(0, 0));
            out.push((1..k).flat_map(|a| block(a, a)).collect());
        }
        Structure::Slopes => {
            for b in 0..k {
                for a in b..k {
                    out.push(block(a, b));
                }
            }
        }
    }
    out.push((0..nl).map(|l| (s * k + l, s * k + l)).collect());
    out
}

/// Dense ZᵀZ and ZᵀX of `ds` in the design's random-effect order.
fn dense_cross_products(
    ds: &Dataset,
    d: &Design,
    terms: super::pls::Terms,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (q, p, k) = (d.q(), d.p, d.k);
    let mut zz = DMatrix::<f64>::zeros(q, q);
    let mut zx = DMatrix::<f64>::zeros(q, p);
    let (mut x, mut z) = (Vec::new(), Vec::new());
    let mut idx: Vec<(usize, f64)> = Vec::new();
    for i in 0..ds.len() {
        let c = ds.condition[i] as usize;
        let m = ds.mode.get(i).map_or(0, |&m| m as usize);
        let covariate = ds.covariate.get(i).copied().unwrap_or(0.0);
        super::pls::x_row(c, m, d.n_conditions, d.n_modes, terms, covariate, &mut x);
        super::pls::z_row(d.structure, c, d.n_conditions, &mut z);
        idx.clear();
        let g = ds.subject[i] as usize;
        idx.extend(
            z.iter()
                .enumerate()
                .filter(|(_, v)| **v != 0.0)
                .map(|(a, v)| (g * k + a, *v)),
        );
        idx.push((d.n_subjects * k + ds.layout[i] as usize, 1.0));
        for &(r, vr) in &idx {
            for &(c2, vc) in &idx {
                zz[(r, c2)] += vr * vc;
            }
            for (b, &xb) in x.iter().enumerate() {
                zx[(r, b)] += vr * xb;
            }
        }
    }
    (zz, zx)
}

/// The smallest Λ_s (or θ_layout) singular value for which the moments
/// are computed through Λ⁻¹ ([`moments_by_blocks`]); below it the
/// rounding error of I − K, amplified by Λ⁻¹ twice, would no longer be
/// negligible, and the dense products are used instead.
const MIN_SINGULAR_VALUE: f64 = 1e-3;

/// The smallest singular value of a small square matrix.
fn smallest_singular_value(m: &DMatrix<f64>) -> f64 {
    SymmetricEigen::new(m.transpose() * m)
        .eigenvalues
        .iter()
        .fold(f64::INFINITY, |a, &v| a.min(v.max(0.0).sqrt()))
}

/// What the adjustment needs of V⁻¹ (with M = σ²V⁻¹): A1 = ZᵀMZ/σ²,
/// the sums of A2 = ZᵀM²Z/σ⁴ over each parameter pattern, B1 = ZᵀMX/σ²,
/// B2 = ZᵀM²X/σ⁴, C2 = XᵀM²X/σ⁴, C3 = XᵀM³X/σ⁶ and tr(V⁻²)·… as
/// tr M²/σ⁴.
struct Moments {
    a1: DMatrix<f64>,
    a2_sums: Vec<f64>,
    b1: DMatrix<f64>,
    b2: DMatrix<f64>,
    c2: DMatrix<f64>,
    c3: DMatrix<f64>,
    tr_v2: f64,
}

/// Per parameter pattern, the sum of `a2(c, r)` over its `(r, c)` cells.
fn pattern_sums(patterns: &[Vec<(usize, usize)>], a2: impl Fn(usize, usize) -> f64) -> Vec<f64> {
    patterns
        .iter()
        .map(|pat| pat.iter().map(|&(r, c)| a2(c, r)).sum())
        .collect()
}

/// [`Moments`] from dense q × q products of ZᵀZ: valid at every θ, its
/// cost grows as q³.
fn moments_dense(
    ds: &Dataset,
    d: &Design,
    terms: super::pls::Terms,
    patterns: &[Vec<(usize, usize)>],
    ls: &[f64],
    tl: f64,
    sigma: f64,
) -> Option<Moments> {
    let (q, p, k) = (d.q(), d.p, d.k);
    let (zz, zx) = dense_cross_products(ds, d, terms);
    let xx = DMatrix::from_row_slice(p, p, &d.xx);
    let mut lam = DMatrix::<f64>::zeros(q, q);
    for g in 0..d.n_subjects {
        for a in 0..k {
            for b in 0..k {
                lam[(g * k + a, g * k + b)] = ls[a * k + b];
            }
        }
    }
    for l in 0..d.n_layouts {
        let r = d.n_subjects * k + l;
        lam[(r, r)] = tl;
    }
    let fz = lam.transpose() * &zz; // ΛᵀZᵀZ = WᵀZ
    let fx = lam.transpose() * &zx; // WᵀX
    let wtw = &fz * &lam;
    let kmat = (wtw + DMatrix::<f64>::identity(q, q)).cholesky()?.inverse();
    let g1 = &kmat * &fz; // K WᵀZ
    let hx = &kmat * &fx; // K WᵀX
    let s2 = sigma * sigma;
    let zmz = &zz - fz.transpose() * &g1;
    let a1 = &zmz / s2;
    let a2 = (&zmz - g1.transpose() * &g1) / (s2 * s2);
    let zmx = &zx - fz.transpose() * &hx;
    let b1 = &zmx / s2;
    let b2 = (&zmx - g1.transpose() * &hx) / (s2 * s2);
    let xmx = &xx - fx.transpose() * &hx;
    let hth = hx.transpose() * &hx;
    let c2 = (&xmx - &hth) / (s2 * s2);
    let c3 = (&xmx - &hth - hx.transpose() * &kmat * &hx) / (s2 * s2 * s2);
    let tr_v2 = (d.n as f64 - q as f64 + kmat.norm_squared()) / (s2 * s2);
    let a2_sums = pattern_sums(patterns, |c, r| a2[(c, r)]);
    Some(Moments {
        a1,
        a2_sums,
        b1,
        b2,
        c2,
        c3,
        tr_v2,
    })
}

/// [`Moments`] through the block structure of P = ΛᵀZᵀZΛ + I (a
/// block-diagonal subject part, a diagonal layout part) and Λ⁻¹, for an
/// invertible Λ. K = P⁻¹ is formed by eliminating the subjects onto the
/// layouts (O(subjects² · k² · layouts)), and with W = ZΛ, Ã = WᵀW,
/// ÃK = KÃ = I − K:
///
/// ```text
/// ZᵀMZ = Λ⁻ᵀ(I − K)Λ⁻¹,   ZᵀM²Z = Λ⁻ᵀ(K − K²)Λ⁻¹,
/// ZᵀMX = Λ⁻ᵀ K WᵀX,       ZᵀM²X = Λ⁻ᵀ K² WᵀX,
/// ```
///
/// so beyond K only O(q² · (k + p)) work remains (ZᵀM²Z is needed only
/// inside the diagonal blocks).
fn moments_by_blocks(
    d: &Design,
    patterns: &[Vec<(usize, usize)>],
    lam_s: &DMatrix<f64>,
    tl: f64,
    sigma: f64,
) -> Option<Moments> {
    let (q, p, k, s, nl) = (d.q(), d.p, d.k, d.n_subjects, d.n_layouts);
    let sk = s * k;
    let li_s = lam_s.clone().try_inverse()?;
    let li_l = 1.0 / tl;
    // P's subject blocks D_g (inverted), its subject × layout part B and
    // F = D⁻¹B.
    let mut d_inv = Vec::with_capacity(s);
    let mut b = DMatrix::<f64>::zeros(sk, nl);
    let mut f = DMatrix::<f64>::zeros(sk, nl);
    for g in 0..s {
        let zz_g = DMatrix::from_row_slice(k, k, &d.zz[g * k * k..(g + 1) * k * k]);
        let dg = lam_s.transpose() * zz_g * lam_s + DMatrix::<f64>::identity(k, k);
        let dg_inv = dg.cholesky()?.inverse();
        let zl_g = DMatrix::from_row_slice(k, nl, &d.zl[g * k * nl..(g + 1) * k * nl]);
        let bg = lam_s.transpose() * zl_g * tl;
        f.view_mut((g * k, 0), (k, nl)).copy_from(&(&dg_inv * &bg));
        b.view_mut((g * k, 0), (k, nl)).copy_from(&bg);
        d_inv.push(dg_inv);
    }
    let mut sc = -(b.transpose() * &f);
    for l in 0..nl {
        sc[(l, l)] += tl * tl * d.layout_n[l] + 1.0;
    }
    drop(b);
    let sc_inv = sc.cholesky()?.inverse();
    let fs = &f * &sc_inv;
    let mut kmat = DMatrix::<f64>::zeros(q, q);
    kmat.view_mut((0, 0), (sk, sk))
        .gemm(1.0, &fs, &f.transpose(), 0.0);
    drop(f);
    for (g, dg_inv) in d_inv.iter().enumerate() {
        let mut blk = kmat.view_mut((g * k, g * k), (k, k));
        blk += dg_inv;
    }
    kmat.view_mut((0, sk), (sk, nl)).copy_from(&(-&fs));
    kmat.view_mut((sk, 0), (nl, sk))
        .copy_from(&(-fs.transpose()));
    kmat.view_mut((sk, sk), (nl, nl)).copy_from(&sc_inv);
    drop(fs);

    // Λ⁻ᵀ Y for Y with q rows.
    let left = |y: &DMatrix<f64>| -> DMatrix<f64> {
        let mut out = DMatrix::<f64>::zeros(q, y.ncols());
        let li_t = li_s.transpose();
        for g in 0..s {
            out.view_mut((g * k, 0), (k, y.ncols()))
                .copy_from(&(&li_t * y.view((g * k, 0), (k, y.ncols()))));
        }
        for l in 0..nl {
            for c in 0..y.ncols() {
                out[(sk + l, c)] = li_l * y[(sk + l, c)];
            }
        }
        out
    };
    let s2 = sigma * sigma;
    let mut imk = -&kmat;
    for i in 0..q {
        imk[(i, i)] += 1.0;
    }
    // Λ⁻ᵀ(I − K)Λ⁻¹ = Λ⁻ᵀ (Λ⁻ᵀ(I − K))ᵀ, as I − K is symmetric.
    let half = left(&imk).transpose();
    drop(imk);
    let a1 = left(&half) / s2;
    drop(half);

    let mut fx = DMatrix::<f64>::zeros(q, p); // WᵀX = ΛᵀZᵀX
    for g in 0..s {
        let zx_g = DMatrix::from_row_slice(k, p, &d.zx[g * k * p..(g + 1) * k * p]);
        fx.view_mut((g * k, 0), (k, p))
            .copy_from(&(lam_s.transpose() * zx_g));
    }
    for l in 0..nl {
        for c in 0..p {
            fx[(sk + l, c)] = tl * d.lx[l * p + c];
        }
    }
    let hx = &kmat * &fx;
    let khx = &kmat * &hx;
    let b1 = left(&hx) / s2;
    let b2 = left(&khx) / (s2 * s2);
    let xx = DMatrix::from_row_slice(p, p, &d.xx);
    let xmx = &xx - fx.transpose() * &hx;
    let hth = hx.transpose() * &hx;
    let c2 = (&xmx - &hth) / (s2 * s2);
    let c3 = (&xmx - &hth - hx.transpose() * &khx) / (s2 * s2 * s2);
    let tr_v2 = (d.n as f64 - q as f64 + kmat.norm_squared()) / (s2 * s2);

    // The diagonal blocks of Λ⁻ᵀ(K − K²)Λ⁻¹/σ⁴ (K symmetric: (K²)_uv is
    // the dot product of columns u and v).
    let block_a2 = |r0: usize, size: usize, li: &DMatrix<f64>| -> DMatrix<f64> {
        let x = DMatrix::from_fn(size, size, |a, c| {
            kmat[(r0 + a, r0 + c)] - kmat.column(r0 + a).dot(&kmat.column(r0 + c))
        });
        li.transpose() * x * li / (s2 * s2)
    };
    let subject_a2: Vec<DMatrix<f64>> = (0..s).map(|g| block_a2(g * k, k, &li_s)).collect();
    let layout_li = DMatrix::from_element(1, 1, li_l);
    let layout_a2: Vec<f64> = (0..nl)
        .map(|l| block_a2(sk + l, 1, &layout_li)[(0, 0)])
        .collect();
    let a2_at = |c: usize, r: usize| -> f64 {
        if c < sk {
            debug_assert_eq!(c / k, r / k, "a pattern stays inside a subject block");
            subject_a2[c / k][(c % k, r % k)]
        } else {
            debug_assert_eq!(c, r, "a layout pattern is diagonal");
            layout_a2[c - sk]
        }
    };
    let a2_sums = pattern_sums(patterns, a2_at);
    Some(Moments {
        a1,
        a2_sums,
        b1,
        b2,
        c2,
        c3,
        tr_v2,
    })
}

/// Φ_A and its parts for the REML fit at θ with residual SD σ; `phi` is
/// vcov(β̂). `None` when q exceeds [`MAX_RANDOM_EFFECTS`] or a matrix is
/// singular.
#[must_use]
pub fn adjust(
    ds: &Dataset,
    d: &Design,
    terms: super::pls::Terms,
    theta: &[f64],
    sigma: f64,
    phi: &DMatrix<f64>,
) -> Option<Adjusted> {
    let (q, p, k) = (d.q(), d.p, d.k);
    if q > MAX_RANDOM_EFFECTS {
        return None;
    }
    let patterns = parameter_patterns(d);
    let (ls, tl) = lambda(d.structure, k, theta);
    let lam_s = DMatrix::from_row_slice(k, k, &ls);
    let mom = if smallest_singular_value(&lam_s).min(tl.abs()) >= MIN_SINGULAR_VALUE {
        moments_by_blocks(d, &patterns, &lam_s, tl, sigma)?
    } else {
        moments_dense(ds, d, terms, &patterns, &ls, tl, sigma)?
    };
    let Moments {
        a1,
        a2_sums,
        b1,
        b2,
        c2,
        c3,
        tr_v2,
    } = mom;
    let nr = patterns.len();
    let ng = nr + 1; // with the residual variance
    let rows_sum = |m: &DMatrix<f64>, pat: &[(usize, usize)], other: &DMatrix<f64>| {
        // Σ_{(r,c)} m[r,:]ᵀ other[c,:]  (p × p)
        let mut out = DMatrix::<f64>::zeros(p, p);
        for &(r, c) in pat {
            for a in 0..p {
                let v = m[(r, a)];
                if v != 0.0 {
                    for b in 0..p {
                        out[(a, b)] += v * other[(c, b)];
                    }
                }
            }
        }
        out
    };
    let mut pp = Vec::with_capacity(ng);
    for pat in &patterns {
        pp.push(-rows_sum(&b1, pat, &b1));
    }
    pp.push(-c2.clone());
    // T_j = A1 E_j B1 (q × p).
    let t: Vec<DMatrix<f64>> = patterns
        .iter()
        .map(|pat| {
            let mut out = DMatrix::<f64>::zeros(q, p);
            for &(s, tt) in pat {
                for b in 0..p {
                    let v = b1[(tt, b)];
                    if v != 0.0 {
                        for r in 0..q {
                            out[(r, b)] += a1[(r, s)] * v;
                        }
                    }
                }
            }
            out
        })
        .collect();
    let qq = |i: usize, j: usize| -> DMatrix<f64> {
        match (i < nr, j < nr) {
            (true, true) => rows_sum(&b1, &patterns[i], &t[j]),
            (true, false) => rows_sum(&b1, &patterns[i], &b2),
            (false, true) => rows_sum(&b1, &patterns[j], &b2).transpose(),
            (false, false) => c3.clone(),
        }
    };
    let ktrace = |i: usize, j: usize| -> f64 {
        match (i < nr, j < nr) {
            (true, true) => {
                let mut s = 0.0;
                for &(r1, c1) in &patterns[i] {
                    for &(s1, t1) in &patterns[j] {
                        s += a1[(c1, s1)] * a1[(t1, r1)];
                    }
                }
                s
            }
            (true, false) => a2_sums[i],
            (false, true) => a2_sums[j],
            (false, false) => tr_v2,
        }
    };
    let sum_prod = |a: &DMatrix<f64>, b: &DMatrix<f64>| a.component_mul(b).sum();
    let mut q_all = vec![vec![DMatrix::<f64>::zeros(p, p); ng]; ng];
    let mut ie2 = DMatrix::<f64>::zeros(ng, ng);
    for i in 0..ng {
        let phi_p = phi * &pp[i];
        for j in i..ng {
            let qij = qq(i, j);
            let v = ktrace(i, j) - 2.0 * sum_prod(phi, &qij) + sum_prod(&phi_p, &(&pp[j] * phi));
            ie2[(i, j)] = v;
            ie2[(j, i)] = v;
            q_all[i][j] = qij;
        }
    }
    let eig = SymmetricEigen::new(ie2.clone());
    let condi = eig
        .eigenvalues
        .iter()
        .map(|v| v.abs())
        .fold(f64::INFINITY, f64::min);
    let w = if condi > 1e-10 {
        ie2.try_inverse()? * 2.0
    } else {
        pseudo_inverse(&eig, 1e-10 * eig.eigenvalues.amax()) * 2.0
    };
    let mut uu = DMatrix::<f64>::zeros(p, p);
    for i in 0..ng {
        for j in i + 1..ng {
            uu += (&q_all[i][j] - &pp[i] * phi * &pp[j]) * w[(i, j)];
        }
    }
    uu = &uu + uu.transpose();
    for i in 0..ng {
        uu += (&q_all[i][i] - &pp[i] * phi * &pp[i]) * w[(i, i)];
    }
    let phi_a = phi + (phi * uu * phi) * 2.0;
    Some(Adjusted {
        phi_a,
        phi: phi.clone(),
        p: pp,
        w,
    })
}

/// The Moore–Penrose inverse from an eigendecomposition, dropping
/// eigenvalues at or below `tol` in absolute value.
#[must_use]
pub fn pseudo_inverse(eig: &SymmetricEigen<f64, nalgebra::Dyn>, tol: f64) -> DMatrix<f64> {
    let n = eig.eigenvalues.len();
    let mut out = DMatrix::<f64>::zeros(n, n);
    for (m, &v) in eig.eigenvalues.iter().enumerate() {
        if v.abs() > tol {
            let u = eig.eigenvectors.column(m);
            out += (u * u.transpose()) / v;
        }
    }
    out
}

/// x / y, or 1 when both are zero to `tol` (pbkrtest's guard).
fn div_zero(x: f64, y: f64) -> f64 {
    if x.abs() < 1e-14 && y.abs() < 1e-14 {
        1.0
    } else {
        x / y
    }
}

impl Adjusted {
    /// The Kenward–Roger F test of `l β = 0` (`l` has full row rank).
    #[must_use]
    pub fn test(&self, l: &DMatrix<f64>, beta: &[f64]) -> Option<Test> {
        let phi = &self.phi;
        let q = l.nrows();
        let lpl = l * phi * l.transpose();
        let theta = l.transpose() * lpl.clone().try_inverse()? * l;
        let theta_phi = &theta * phi;
        let ng = self.p.len();
        let (mut a1, mut a2) = (0.0, 0.0);
        let u: Vec<DMatrix<f64>> = self.p.iter().map(|p| &theta_phi * p * phi).collect();
        for i in 0..ng {
            for j in i..ng {
                let e = if i == j { 1.0 } else { 2.0 };
                a1 += e * self.w[(i, j)] * u[i].trace() * u[j].trace();
                a2 += e * self.w[(i, j)] * u[i].component_mul(&u[j].transpose()).sum();
            }
        }
        let qf = q as f64;
        let b = (a1 + 6.0 * a2) / (2.0 * qf);
        let g = ((qf + 1.0) * a1 - (qf + 4.0) * a2) / ((qf + 2.0) * a2);
        let den = 3.0 * qf + 2.0 * (1.0 - g);
        let (c1, c2, c3) = (g / den, (qf - g) / den, (qf + 2.0 - g) / den);
        let mut v0 = 1.0 + c1 * b;
        let v1 = 1.0 - c2 * b;
        let v2 = 1.0 - c3 * b;
        if v0.abs() < 1e-10 {
            v0 = 0.0;
        }
        let rho = div_zero(1.0 - a2 / qf, v1).powi(2) * v0 / (v2 * qf);
        let den_df = 4.0 + (qf + 2.0) / (qf * rho - 1.0);
        let scaling = if (den_df - 2.0).abs() < 1e-2 {
            1.0
        } else {
            den_df * (1.0 - a2 / qf) / (den_df - 2.0)
        };
        let b_vec = nalgebra::DVector::from_column_slice(beta);
        let lb = l * b_vec;
        let lpal = l * &self.phi_a * l.transpose();
        let wald = (lb.transpose() * lpal.try_inverse()? * &lb)[(0, 0)];
        Some(Test {
            f: scaling * wald / qf,
            num_df: q,
            den_df,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::lmm::pls::{crossed_dataset, Terms};

    #[test]
    fn moments_by_blocks_equal_the_dense_products() {
        let ds = crossed_dataset(14, 9, 5, &[2, 5]);
        for structure in [
            Structure::Intercepts,
            Structure::SubjectCondition,
            Structure::Slopes,
        ] {
            let d = Design::new(&ds, structure, Terms::CONDITION);
            let theta: Vec<f64> = (0..d.n_theta())
                .map(|i| {
                    if structure.is_diagonal(i, 5) {
                        0.3 + 0.07 * i as f64
                    } else {
                        0.1 - 0.02 * i as f64
                    }
                })
                .collect();
            let (ls, tl) = lambda(structure, d.k, &theta);
            let lam_s = DMatrix::from_row_slice(d.k, d.k, &ls);
            let patterns = parameter_patterns(&d);
            let sigma = 0.7;
            let fast = moments_by_blocks(&d, &patterns, &lam_s, tl, sigma).unwrap();
            let dense =
                moments_dense(&ds, &d, Terms::CONDITION, &patterns, &ls, tl, sigma).unwrap();
            let same = |a: &DMatrix<f64>, b: &DMatrix<f64>, what: &str| {
                let scale = b.amax().max(1e-300);
                assert!(
                    (a - b).amax() <= 1e-9 * scale,
                    "{structure:?} {what}: {}",
                    (a - b).amax() / scale
                );
            };
            same(&fast.a1, &dense.a1, "A1");
            same(&fast.b1, &dense.b1, "B1");
            same(&fast.b2, &dense.b2, "B2");
            same(&fast.c2, &dense.c2, "C2");
            same(&fast.c3, &dense.c3, "C3");
            assert!(
                (fast.tr_v2 / dense.tr_v2 - 1.0).abs() < 1e-9,
                "{structure:?}"
            );
            for (x, y) in fast.a2_sums.iter().zip(&dense.a2_sums) {
                assert!(
                    (x - y).abs() <= 1e-9 * y.abs().max(1.0),
                    "{structure:?}: {x} vs {y}"
                );
            }
        }
    }
}
