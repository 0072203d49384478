//! The penalised least-squares (PLS) core of lme4's profiled deviance
//! (Bates, Mächler, Bolker & Walker 2015, JSS 67(1), §3), specialised to
//! this experiment's designs: categorical fixed effects (and at most one
//! numeric covariate), one block of
//! random effects per subject (an intercept, possibly condition slopes or
//! subject × condition intercepts) and crossed layout intercepts.
//!
//! For a relative covariance factor Λ(θ) the PLS system is
//!
//! ```text
//! [ ΛᵀZᵀZΛ + I   ΛᵀZᵀX ] [u]   [ΛᵀZᵀy]
//! [ XᵀZΛ         XᵀX   ] [β] = [Xᵀy ]
//! ```
//!
//! Every quantity the deviance needs comes from the cross-products of Z, X
//! and y, which are accumulated once ([`Design::new`], O(trials)). The
//! subject blocks of ΛᵀZᵀZΛ + I are block diagonal, so they are eliminated
//! subject by subject (a Schur complement onto the layouts, the fixed
//! effects and the response); what remains is one dense matrix of order
//! `layouts + p + 1`, whose Cholesky factor gives log|L_θ|², log|R_X|² and
//! the penalised residual sum of squares r² as its last pivot. A
//! million trials cost one pass to accumulate and then only
//! O(subjects · (layouts + p)²) per deviance evaluation.
//!
//! The response is centred and scaled before it is accumulated: with times
//! near 3000 s and an SD of 1e-4 s, yᵀy would hold the residual sum of
//! squares only in its 16th digit. The intercept absorbs the centre (it is
//! the first column of X), so [`Design::evaluate`] gives β̂ and r² back in
//! the response's units and every quantity downstream is unchanged.

use crate::analysis::model::Dataset;

/// Which random effects the subject block holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Structure {
    /// `(1|subject) + (1|layout)`.
    #[serde(rename = "intercepts")]
    Intercepts,
    /// `(1 + condition|subject) + (1|layout)`: correlated condition slopes.
    #[serde(rename = "slopes")]
    Slopes,
    /// `(1|subject) + (1|subject:condition) + (1|layout)`.
    #[serde(rename = "subject-condition")]
    SubjectCondition,
}

/// The cross-products of one PLS problem.
#[derive(Debug, Clone)]
pub struct Design {
    /// Trials.
    pub n: usize,
    /// Fixed-effect columns.
    pub p: usize,
    /// Random effects per subject.
    pub k: usize,
    /// Subjects.
    pub n_subjects: usize,
    /// Layouts.
    pub n_layouts: usize,
    /// Conditions (levels of the factor).
    pub n_conditions: usize,
    /// Modes (levels of the factor; 0 without it).
    pub n_modes: usize,
    /// The fixed terms.
    pub terms: Terms,
    /// The subject block's structure.
    pub structure: Structure,
    /// Per subject, `k × k` row-major: Z_gᵀZ_g.
    pub(super) zz: Vec<f64>,
    /// Per subject, `k × layouts`: Z_gᵀZ_layout (counts).
    pub(super) zl: Vec<f64>,
    /// Per subject, `k × p`: Z_gᵀX.
    pub(super) zx: Vec<f64>,
    /// Per subject, `k`: Z_gᵀy.
    zy: Vec<f64>,
    /// Trials per layout.
    pub(super) layout_n: Vec<f64>,
    /// `layouts × p`: Z_layoutᵀX.
    pub(super) lx: Vec<f64>,
    /// Z_layoutᵀy.
    ly: Vec<f64>,
    /// `p × p`: XᵀX.
    pub xx: Vec<f64>,
    xy: Vec<f64>,
    yy: f64,
    /// The response's mean, subtracted before accumulating.
    y_centre: f64,
    /// The response's SD (1 when it is 0), divided out before accumulating.
    y_scale: f64,
    /// Subjects grouped by their Z_gᵀZ_g, when that makes an evaluation
    /// cheaper (see [`Groups`]).
    groups: Option<Groups>,
}

/// Subjects with the same Z_gᵀZ_g (the same trials per condition) have
/// the same `k × k` block B_g = ΛᵀZ_gᵀZ_gΛ + I at every θ, so their
/// Schur updates onto the remainder, Σ_g S U_gᵀ Λ B_g⁻¹ Λᵀ U_g S with
/// U_g = [Z_gᵀZ_layout | Z_gᵀX | Z_gᵀy] (`k × m`) and S the layout
/// scaling, sum to Σ_groups Σ_{a ≤ b} M_ab H_ab, M = Λ B⁻¹ Λᵀ, where
/// H_ab = Σ_g (u_gaᵀu_gb + u_gbᵀu_ga) (u_gaᵀu_ga for a = b, u_ga the
/// a-th row of U_g) is summed once from the data. An evaluation then costs
/// O(groups · k² · m²) instead of O(subjects · k · m²): in a design where
/// every subject sees the same number of trials per condition there is
/// one group.
#[derive(Debug, Clone)]
struct Groups {
    /// Per group, `k × k` row-major: the shared Z_gᵀZ_g.
    zz: Vec<f64>,
    /// Per group: its subjects.
    count: Vec<f64>,
    /// Per group, per pair a ≤ b (a outer), the packed lower triangle of
    /// H_ab (order m = layouts + p + 1, row i holding columns 0..=i).
    gram: Vec<f64>,
}

/// The most memory the grouped Gram matrices may take.
const GROUPED_MEMORY_BYTES: usize = 256 << 20;

/// Packed lower-triangle length of order `m`.
fn packed_len(m: usize) -> usize {
    m * (m + 1) / 2
}

/// The mean and SD of `y` (SD 1 when it is zero or not finite), by two
/// passes so that a large mean does not swamp a small spread.
fn centre_and_scale(y: &[f64]) -> (f64, f64) {
    if y.is_empty() {
        return (0.0, 1.0);
    }
    let n = y.len() as f64;
    let mean = y.iter().sum::<f64>() / n;
    let sd = (y.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n).sqrt();
    (mean, if sd > 0.0 && sd.is_finite() { sd } else { 1.0 })
}

/// The fixed terms of a model: the intercept always, then condition,
/// mode and condition:mode where asked for, each in sum-to-zero
/// (`contr.sum`) coding, in R's column order for `condition * mode`
/// (the interaction's columns with condition varying fastest), and last
/// a numeric covariate (its raw value per trial, one column) where asked
/// for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Terms {
    /// Condition's columns.
    pub condition: bool,
    /// Mode's columns.
    pub mode: bool,
    /// The condition:mode columns.
    pub interaction: bool,
    /// The covariate's column (the last).
    pub covariate: bool,
}

impl Terms {
    /// `rt ~ condition`.
    pub const CONDITION: Terms = Terms {
        condition: true,
        mode: false,
        interaction: false,
        covariate: false,
    };
    /// `rt ~ 1`.
    pub const INTERCEPT: Terms = Terms {
        condition: false,
        mode: false,
        interaction: false,
        covariate: false,
    };
    /// `rt ~ condition * mode`.
    pub const BY_MODE: Terms = Terms {
        condition: true,
        mode: true,
        interaction: true,
        covariate: false,
    };
    /// `rt ~ mode`.
    pub const MODE: Terms = Terms {
        condition: false,
        mode: true,
        interaction: false,
        covariate: false,
    };

    /// These terms and a covariate (`rt ~ … + covariate`).
    #[must_use]
    pub fn with_covariate(self, covariate: bool) -> Terms {
        Terms { covariate, ..self }
    }

    /// The number of fixed-effect columns.
    #[must_use]
    pub fn p(self, n_conditions: usize, n_modes: usize) -> usize {
        let (c, m) = (n_conditions - 1, n_modes.saturating_sub(1));
        1 + usize::from(self.condition) * c
            + usize::from(self.mode) * m
            + usize::from(self.interaction) * c * m
            + usize::from(self.covariate)
    }

    /// The first column of condition, mode and condition:mode.
    #[must_use]
    pub fn offsets(self, n_conditions: usize, n_modes: usize) -> [usize; 3] {
        let (c, m) = (n_conditions - 1, n_modes.saturating_sub(1));
        let cond = 1;
        let mode = cond + usize::from(self.condition) * c;
        let inter = mode + usize::from(self.mode) * m;
        [cond, mode, inter]
    }
}

/// The fixed-effect row of condition level `c` and mode level `m` (of
/// `n_modes`; 0 when there is no mode factor) for `terms`, with
/// `covariate` as the covariate's column when `terms` has one (ignored
/// otherwise).
pub fn x_row(
    c: usize,
    m: usize,
    n_conditions: usize,
    n_modes: usize,
    terms: Terms,
    covariate: f64,
    out: &mut Vec<f64>,
) {
    out.clear();
    out.push(1.0);
    if terms.condition {
        contr_sum(c, n_conditions, out);
    }
    let mut mode_cols = Vec::new();
    if n_modes > 1 {
        contr_sum(m, n_modes, &mut mode_cols);
    }
    if terms.mode {
        out.extend_from_slice(&mode_cols);
    }
    if terms.interaction {
        let mut cond_cols = Vec::new();
        contr_sum(c, n_conditions, &mut cond_cols);
        for b in &mode_cols {
            out.extend(cond_cols.iter().map(|a| a * b));
        }
    }
    if terms.covariate {
        out.push(covariate);
    }
}

/// Appends the `contr.sum` row of level `c` of `n` levels.
fn contr_sum(c: usize, n: usize, out: &mut Vec<f64>) {
    for j in 0..n - 1 {
        out.push(if c == n - 1 {
            -1.0
        } else if c == j {
            1.0
        } else {
            0.0
        });
    }
}

/// The subject block's random-effect row of condition level `c`.
pub fn z_row(structure: Structure, c: usize, n_conditions: usize, out: &mut Vec<f64>) {
    out.clear();
    out.push(1.0);
    match structure {
        Structure::Intercepts => {}
        Structure::Slopes => contr_sum(c, n_conditions, out),
        Structure::SubjectCondition => {
            out.extend((0..n_conditions).map(|j| if j == c { 1.0 } else { 0.0 }));
        }
    }
}

impl Structure {
    /// Random effects per subject with `n_conditions` condition levels.
    #[must_use]
    pub fn block_size(self, n_conditions: usize) -> usize {
        match self {
            Structure::Intercepts => 1,
            Structure::Slopes => n_conditions,
            Structure::SubjectCondition => 1 + n_conditions,
        }
    }

    /// Number of θ parameters (the layout's last).
    #[must_use]
    pub fn n_theta(self, n_conditions: usize) -> usize {
        match self {
            Structure::Intercepts => 2,
            Structure::Slopes => {
                let k = n_conditions;
                k * (k + 1) / 2 + 1
            }
            Structure::SubjectCondition => 3,
        }
    }

    /// Whether θ parameter `i` is a diagonal element of Λ (bounded below by
    /// 0) rather than an off-diagonal one (unbounded).
    #[must_use]
    pub fn is_diagonal(self, i: usize, n_conditions: usize) -> bool {
        match self {
            Structure::Slopes => {
                let k = n_conditions;
                i >= k * (k + 1) / 2 || diagonal_starts(k).contains(&i)
            }
            _ => true,
        }
    }

    /// The lme4 formula of the random part.
    #[must_use]
    pub fn formula(self) -> &'static str {
        match self {
            Structure::Intercepts => "(1 | subject) + (1 | layout)",
            Structure::Slopes => "(1 + condition | subject) + (1 | layout)",
            Structure::SubjectCondition => "(1 | subject) + (1 | subject:condition) + (1 | layout)",
        }
    }

    /// The name on the command line.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Structure::Intercepts => "intercepts",
            Structure::Slopes => "slopes",
            Structure::SubjectCondition => "subject-condition",
        }
    }
}

impl std::str::FromStr for Structure {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        [
            Structure::Intercepts,
            Structure::Slopes,
            Structure::SubjectCondition,
        ]
        .into_iter()
        .find(|k| k.name() == s)
        .ok_or_else(|| format!("expected intercepts, slopes or subject-condition, got {s:?}"))
    }
}

/// Indices in the column-major lower triangle of a `k × k` matrix at which
/// each column's diagonal element sits.
fn diagonal_starts(k: usize) -> Vec<usize> {
    let mut starts = Vec::with_capacity(k);
    let mut i = 0;
    for j in 0..k {
        starts.push(i);
        i += k - j;
    }
    starts
}

/// The subject block's factor Λ_s (`k × k`, row-major, lower triangular)
/// and the layout's θ, from θ.
#[must_use]
pub fn lambda(structure: Structure, k: usize, theta: &[f64]) -> (Vec<f64>, f64) {
    let mut l = vec![0.0; k * k];
    match structure {
        Structure::Intercepts => l[0] = theta[0],
        Structure::SubjectCondition => {
            l[0] = theta[0];
            for a in 1..k {
                l[a * k + a] = theta[1];
            }
        }
        Structure::Slopes => {
            let mut i = 0;
            for col in 0..k {
                for row in col..k {
                    l[row * k + col] = theta[i];
                    i += 1;
                }
            }
        }
    }
    (l, *theta.last().expect("θ has the layout's element"))
}

/// One evaluation of the PLS system at θ.
#[derive(Debug, Clone)]
pub struct Eval {
    /// log|L_θ|²: the log-determinant of ΛᵀZᵀZΛ + I.
    pub ld_l2: f64,
    /// log|R_X|²: the log-determinant of the Schur complement on X.
    pub ld_rx2: f64,
    /// Penalised residual sum of squares ‖y − Xβ − ZΛu‖² + ‖u‖².
    pub pwrss: f64,
    /// The fixed effects β̂(θ).
    pub beta: Vec<f64>,
    /// (R_XᵀR_X)⁻¹, `p × p` row-major: the covariance of β̂ over σ².
    pub rx_inv: Vec<f64>,
}

/// Lower Cholesky factor of the symmetric `n × n` row-major `a` (lower
/// triangle read) in place; `false` if it is not positive definite. The
/// strict upper triangle is scratch: it may be overwritten.
///
/// Orders above `CHOLESKY_BLOCK` are factored by blocks of columns: each
/// diagonal block by the unblocked method, the panel below it by
/// triangular solves and the trailing lower triangle by one matrix product
/// per block row, which holds most of the work.
pub fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    assert!(a.len() >= n * n, "a holds an n × n matrix");
    let mut j0 = 0;
    while j0 < n {
        let j1 = (j0 + CHOLESKY_BLOCK).min(n);
        if !cholesky_panel(a, n, j0, j1) {
            return false;
        }
        let mut r0 = j1;
        while r0 < n {
            let r1 = (r0 + CHOLESKY_BLOCK).min(n);
            // a[r0..r1, j1..r1] −= a[r0..r1, j0..j1] · a[j1..r1, j0..j1]ᵀ.
            let base = a.as_mut_ptr();
            // SAFETY: the three operands lie inside `a` (rows < n, columns
            // < n); the product reads columns j0..j1 and writes columns
            // j1..r1, so what is read is never written.
            unsafe {
                matrixmultiply::dgemm(
                    r1 - r0,
                    j1 - j0,
                    r1 - j1,
                    -1.0,
                    base.add(r0 * n + j0),
                    n as isize,
                    1,
                    base.add(j1 * n + j0),
                    1,
                    n as isize,
                    1.0,
                    base.add(r0 * n + j1),
                    n as isize,
                    1,
                );
            }
            r0 = r1;
        }
        j0 = j1;
    }
    true
}

/// Columns of the blocked Cholesky factorisation's panels.
const CHOLESKY_BLOCK: usize = 64;

/// Factors columns `j0..j1` of `a` (order `n`), whose earlier columns are
/// factored and already subtracted: the diagonal block, then every row
/// below it.
fn cholesky_panel(a: &mut [f64], n: usize, j0: usize, j1: usize) -> bool {
    for j in j0..j1 {
        let mut d = a[j * n + j];
        for t in j0..j {
            d -= a[j * n + t] * a[j * n + t];
        }
        if d.is_nan() || d <= 0.0 || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            let (ri, rj) = (&a[i * n + j0..i * n + j], &a[j * n + j0..j * n + j]);
            for (x, y) in ri.iter().zip(rj) {
                s -= x * y;
            }
            a[i * n + j] = s / d;
        }
    }
    true
}

/// `aᵀ b` (`m × m`, row-major, into `out`) for `a` and `b` of `rows × m`,
/// row-major.
fn crossprod(a: &[f64], b: &[f64], rows: usize, m: usize, out: &mut [f64]) {
    assert!(a.len() >= rows * m && b.len() >= rows * m && out.len() >= m * m);
    // SAFETY: the lengths were checked above; `out` does not alias `a` or
    // `b` (it is borrowed mutably).
    unsafe {
        matrixmultiply::dgemm(
            m,
            rows,
            m,
            1.0,
            a.as_ptr(),
            1,
            m as isize,
            b.as_ptr(),
            m as isize,
            1,
            0.0,
            out.as_mut_ptr(),
            m as isize,
            1,
        );
    }
}

impl Design {
    /// Accumulates the cross-products of `ds` for `structure`; the fixed
    /// part is `terms` in `contr.sum` coding.
    #[must_use]
    pub fn new(ds: &Dataset, structure: Structure, terms: Terms) -> Design {
        let nc = ds.n_conditions;
        let nm = ds.n_modes;
        let p = terms.p(nc, nm);
        let k = structure.block_size(nc);
        let (s, nl) = (ds.n_subjects, ds.n_layouts);
        let (y_centre, y_scale) = centre_and_scale(&ds.y);
        let mut d = Design {
            n: ds.len(),
            p,
            k,
            n_subjects: s,
            n_layouts: nl,
            n_conditions: nc,
            n_modes: nm,
            terms,
            structure,
            zz: vec![0.0; s * k * k],
            zl: vec![0.0; s * k * nl],
            zx: vec![0.0; s * k * p],
            zy: vec![0.0; s * k],
            layout_n: vec![0.0; nl],
            lx: vec![0.0; nl * p],
            ly: vec![0.0; nl],
            xx: vec![0.0; p * p],
            xy: vec![0.0; p],
            yy: 0.0,
            y_centre,
            y_scale,
            groups: None,
        };
        // Rows of X and Z depend only on the condition and mode (and the
        // covariate, the last column, set per trial): built once each.
        let nm1 = nm.max(1);
        let rows: Vec<(Vec<f64>, Vec<f64>)> = (0..nc * nm1)
            .map(|cm| {
                let (c, m) = (cm / nm1, cm % nm1);
                let (mut x, mut z) = (Vec::new(), Vec::new());
                x_row(c, m, nc, nm, terms, 0.0, &mut x);
                z_row(structure, c, nc, &mut z);
                (x, z)
            })
            .collect();
        let mut x_trial = Vec::new();
        for i in 0..ds.len() {
            let (g, l, c, y) = (
                ds.subject[i] as usize,
                ds.layout[i] as usize,
                ds.condition[i] as usize,
                (ds.y[i] - y_centre) / y_scale,
            );
            let m = ds.mode.get(i).map_or(0, |&m| m as usize);
            let (x, z) = &rows[c * nm1 + m];
            let x = if terms.covariate {
                x_trial.clone_from(x);
                *x_trial.last_mut().expect("the covariate's column") = ds.covariate[i];
                &x_trial
            } else {
                x
            };
            for (a, &za) in z.iter().enumerate() {
                if za == 0.0 {
                    continue;
                }
                let r = g * k + a;
                for (b, &zb) in z.iter().enumerate() {
                    d.zz[r * k + b] += za * zb;
                }
                d.zl[r * nl + l] += za;
                for (b, &xb) in x.iter().enumerate() {
                    d.zx[r * p + b] += za * xb;
                }
                d.zy[r] += za * y;
            }
            d.layout_n[l] += 1.0;
            for (b, &xb) in x.iter().enumerate() {
                d.lx[l * p + b] += xb;
                d.xy[b] += xb * y;
                for (a, &xa) in x.iter().enumerate() {
                    d.xx[a * p + b] += xa * xb;
                }
            }
            d.ly[l] += y;
            d.yy += y * y;
        }
        d.groups = d.group_subjects();
        d
    }

    /// Order of the dense remainder: layouts, X and y.
    fn m(&self) -> usize {
        self.n_layouts + self.p + 1
    }

    /// Row `a` of U_g = [Z_gᵀZ_layout | Z_gᵀX | Z_gᵀy] into `out` (length m).
    fn u_row(&self, g: usize, a: usize, out: &mut [f64]) {
        let (nl, p, k) = (self.n_layouts, self.p, self.k);
        let r = g * k + a;
        out[..nl].copy_from_slice(&self.zl[r * nl..(r + 1) * nl]);
        out[nl..nl + p].copy_from_slice(&self.zx[r * p..(r + 1) * p]);
        out[nl + p] = self.zy[r];
    }

    /// [`Groups`] of the subjects, or `None` when grouping would not make
    /// an evaluation at least twice as cheap or would take more than
    /// [`GROUPED_MEMORY_BYTES`].
    fn group_subjects(&self) -> Option<Groups> {
        let (k, m, s) = (self.k, self.m(), self.n_subjects);
        let mut index = std::collections::HashMap::new();
        let mut members: Vec<Vec<usize>> = Vec::new();
        for g in 0..s {
            let key: Vec<u64> = self.zz[g * k * k..(g + 1) * k * k]
                .iter()
                .map(|v| v.to_bits())
                .collect();
            let j = *index.entry(key).or_insert_with(|| {
                members.push(Vec::new());
                members.len() - 1
            });
            members[j].push(g);
        }
        let pairs = k * (k + 1) / 2;
        let cells = members.len() * pairs * packed_len(m);
        if 2 * members.len() * pairs > s * k
            || cells.saturating_mul(std::mem::size_of::<f64>()) > GROUPED_MEMORY_BYTES
        {
            return None;
        }
        let mut gram = Vec::with_capacity(cells);
        let mut zz = Vec::with_capacity(members.len() * k * k);
        let mut count = Vec::with_capacity(members.len());
        for group in &members {
            let g0 = group[0];
            zz.extend_from_slice(&self.zz[g0 * k * k..(g0 + 1) * k * k]);
            count.push(group.len() as f64);
            // u[a]: the a-th rows of the group's U_g, one subject a row.
            let rows = group.len();
            let u: Vec<Vec<f64>> = (0..k)
                .map(|a| {
                    let mut ua = vec![0.0; rows * m];
                    for (i, &g) in group.iter().enumerate() {
                        self.u_row(g, a, &mut ua[i * m..(i + 1) * m]);
                    }
                    ua
                })
                .collect();
            let mut full = vec![0.0; m * m];
            for a in 0..k {
                for b in a..k {
                    crossprod(&u[a], &u[b], rows, m, &mut full);
                    for i in 0..m {
                        for j in 0..=i {
                            gram.push(if a == b {
                                full[i * m + j]
                            } else {
                                full[i * m + j] + full[j * m + i]
                            });
                        }
                    }
                }
            }
        }
        Some(Groups { zz, count, gram })
    }

    /// B_g = ΛᵀZ_gᵀZ_gΛ + I into `bg` (`k × k`), factored in place (lower
    /// Cholesky); `false` if it is not positive definite.
    fn subject_block(zz: &[f64], ls: &[f64], k: usize, bg: &mut [f64], tmp: &mut [f64]) -> bool {
        for a in 0..k {
            for b in 0..k {
                tmp[a * k + b] = (0..k).map(|r| zz[a * k + r] * ls[r * k + b]).sum();
            }
        }
        for a in 0..k {
            for b in 0..k {
                bg[a * k + b] = (0..k).map(|r| ls[r * k + a] * tmp[r * k + b]).sum::<f64>()
                    + if a == b { 1.0 } else { 0.0 };
            }
        }
        cholesky_in_place(bg, k)
    }

    /// Eliminates the subject blocks one subject at a time: subtracts their
    /// Schur updates from `big` (lower triangle, order m) and adds their
    /// log-determinants to `ld_l2`; `false` if a block is singular.
    fn eliminate_subjects(&self, ls: &[f64], tl: f64, big: &mut [f64], ld_l2: &mut f64) -> bool {
        let (k, p, nl) = (self.k, self.p, self.n_layouts);
        let m = self.m();
        let mut bg = vec![0.0; k * k];
        let mut tmp = vec![0.0; k * k];
        let mut c = vec![0.0; k * m];
        for g in 0..self.n_subjects {
            let zz = &self.zz[g * k * k..(g + 1) * k * k];
            if !Self::subject_block(zz, ls, k, &mut bg, &mut tmp) {
                return false;
            }
            for a in 0..k {
                *ld_l2 += 2.0 * bg[a * k + a].ln();
            }
            // C = Λᵀ [θ_l Z_gᵀZ_L | Z_gᵀX | Z_gᵀy], then D = R⁻¹C.
            c.fill(0.0);
            for a in 0..k {
                let row = &mut c[a * m..(a + 1) * m];
                for r in 0..k {
                    let w = ls[r * k + a];
                    if w == 0.0 {
                        continue;
                    }
                    let gr = g * k + r;
                    let zl = &self.zl[gr * nl..(gr + 1) * nl];
                    for (o, &v) in row[..nl].iter_mut().zip(zl) {
                        *o += w * tl * v;
                    }
                    for b in 0..p {
                        row[nl + b] += w * self.zx[gr * p + b];
                    }
                    row[m - 1] += w * self.zy[gr];
                }
            }
            for a in 0..k {
                for r in 0..a {
                    let f = bg[a * k + r];
                    if f != 0.0 {
                        let (lo, hi) = c.split_at_mut(a * m);
                        for (o, &v) in hi[..m].iter_mut().zip(&lo[r * m..(r + 1) * m]) {
                            *o -= f * v;
                        }
                    }
                }
                let inv = 1.0 / bg[a * k + a];
                for o in &mut c[a * m..(a + 1) * m] {
                    *o *= inv;
                }
            }
            // big −= DᵀD (lower triangle).
            for a in 0..k {
                let d = &c[a * m..(a + 1) * m];
                for (i, &di) in d.iter().enumerate() {
                    if di == 0.0 {
                        continue;
                    }
                    let row = &mut big[i * m..i * m + i + 1];
                    for (o, &dj) in row.iter_mut().zip(&d[..=i]) {
                        *o -= di * dj;
                    }
                }
            }
        }
        true
    }

    /// Eliminates the subject blocks group by group (see [`Groups`]).
    fn eliminate_groups(
        &self,
        groups: &Groups,
        ls: &[f64],
        tl: f64,
        big: &mut [f64],
        ld_l2: &mut f64,
    ) -> bool {
        let (k, nl) = (self.k, self.n_layouts);
        let m = self.m();
        let len = packed_len(m);
        let pairs = k * (k + 1) / 2;
        let mut acc = vec![0.0; len];
        let (mut bg, mut tmp, mut v) = (vec![0.0; k * k], vec![0.0; k * k], vec![0.0; k * k]);
        for (j, &count) in groups.count.iter().enumerate() {
            let zz = &groups.zz[j * k * k..(j + 1) * k * k];
            if !Self::subject_block(zz, ls, k, &mut bg, &mut tmp) {
                return false;
            }
            *ld_l2 += count * (0..k).map(|a| 2.0 * bg[a * k + a].ln()).sum::<f64>();
            // V = R⁻¹Λᵀ (forward substitution per column), M = VᵀV = ΛB⁻¹Λᵀ.
            for c in 0..k {
                for a in 0..k {
                    let s: f64 = (0..a).map(|r| bg[a * k + r] * v[r * k + c]).sum();
                    v[a * k + c] = (ls[c * k + a] - s) / bg[a * k + a];
                }
            }
            let mut pair = 0;
            for a in 0..k {
                for b in a..k {
                    let coef: f64 = (0..k).map(|r| v[r * k + a] * v[r * k + b]).sum();
                    if coef != 0.0 {
                        let h =
                            &groups.gram[(j * pairs + pair) * len..(j * pairs + pair + 1) * len];
                        for (o, &x) in acc.iter_mut().zip(h) {
                            *o += coef * x;
                        }
                    }
                    pair += 1;
                }
            }
        }
        let scale = |i: usize| if i < nl { tl } else { 1.0 };
        for i in 0..m {
            let si = scale(i);
            let row = &mut big[i * m..i * m + i + 1];
            let packed = &acc[i * (i + 1) / 2..i * (i + 1) / 2 + i + 1];
            for (j, (o, &x)) in row.iter_mut().zip(packed).enumerate() {
                *o -= si * scale(j) * x;
            }
        }
        true
    }

    /// Number of θ parameters.
    #[must_use]
    pub fn n_theta(&self) -> usize {
        self.structure.n_theta(self.n_conditions)
    }

    /// Total random effects q.
    #[must_use]
    pub fn q(&self) -> usize {
        self.n_subjects * self.k + self.n_layouts
    }

    /// Solves the PLS system at θ. `None` when the system is not positive
    /// definite (which a valid θ never gives unless X is rank-deficient).
    #[must_use]
    pub fn evaluate(&self, theta: &[f64]) -> Option<Eval> {
        let (k, p, nl) = (self.k, self.p, self.n_layouts);
        let m = nl + p + 1;
        let (ls, tl) = lambda(self.structure, k, theta);
        // The dense remainder [layouts | X | y], lower triangle.
        let mut big = vec![0.0; m * m];
        for l in 0..nl {
            big[l * m + l] = tl * tl * self.layout_n[l] + 1.0;
            for b in 0..p {
                big[(nl + b) * m + l] = tl * self.lx[l * p + b];
            }
            big[(m - 1) * m + l] = tl * self.ly[l];
        }
        for a in 0..p {
            for b in 0..=a {
                big[(nl + a) * m + nl + b] = self.xx[a * p + b];
            }
            big[(m - 1) * m + nl + a] = self.xy[a];
        }
        big[m * m - 1] = self.yy;

        let mut ld_l2 = 0.0;
        let eliminated = match &self.groups {
            Some(groups) => self.eliminate_groups(groups, &ls, tl, &mut big, &mut ld_l2),
            None => self.eliminate_subjects(&ls, tl, &mut big, &mut ld_l2),
        };
        if !eliminated {
            return None;
        }
        if !cholesky_in_place(&mut big, m) {
            return None;
        }
        for l in 0..nl {
            ld_l2 += 2.0 * big[l * m + l].ln();
        }
        let ld_rx2 = (0..p).map(|a| 2.0 * big[(nl + a) * m + nl + a].ln()).sum();
        let r = big[m * m - 1];
        // The X block of the factor is R_Xᵀ and the y row's X part is c
        // with R_Xᵀc = X'V⁻¹y (scaled), so β̂ solves R_X β = c.
        let rx_t: Vec<f64> = (0..p * p)
            .map(|i| big[(nl + i / p) * m + nl + i % p])
            .collect();
        let cy: Vec<f64> = (0..p).map(|a| big[(m - 1) * m + nl + a]).collect();
        // Back to the response's units: β̂ and r² scale with it, and the
        // intercept takes the centre back.
        let mut beta: Vec<f64> = solve_upper_from_lower(&rx_t, p, &cy)
            .iter()
            .map(|b| b * self.y_scale)
            .collect();
        beta[0] += self.y_centre;
        let rx_inv = inverse_from_lower(&rx_t, p);
        Some(Eval {
            ld_l2,
            ld_rx2,
            pwrss: r * r * self.y_scale * self.y_scale,
            beta,
            rx_inv,
        })
    }

    /// The profiled deviance (REML criterion when `reml`) at θ; +∞ where
    /// the system cannot be solved.
    #[must_use]
    pub fn deviance(&self, theta: &[f64], reml: bool) -> f64 {
        self.evaluate(theta)
            .map_or(f64::INFINITY, |e| self.deviance_of(&e, reml))
    }

    /// The profiled deviance from an evaluation.
    #[must_use]
    pub fn deviance_of(&self, e: &Eval, reml: bool) -> f64 {
        let tau = std::f64::consts::TAU;
        if reml {
            let nmp = (self.n - self.p) as f64;
            e.ld_l2 + e.ld_rx2 + nmp * (1.0 + (tau * e.pwrss / nmp).ln())
        } else {
            let n = self.n as f64;
            e.ld_l2 + n * (1.0 + (tau * e.pwrss / n).ln())
        }
    }

    /// The deviance at θ and a given σ (not profiled), lmerTest's
    /// `devfun_vp`: the function whose Hessian gives the asymptotic
    /// covariance of (θ, σ).
    #[must_use]
    pub fn deviance_at_sigma(&self, e: &Eval, sigma: f64, reml: bool) -> f64 {
        let tau = std::f64::consts::TAU;
        let s2 = sigma * sigma;
        let n = self.n as f64;
        let dev = e.ld_l2 + e.pwrss / s2 + n * (tau * s2).ln();
        if reml {
            dev + e.ld_rx2 - self.p as f64 * (tau * s2).ln()
        } else {
            dev
        }
    }
}

/// Solves `Lᵀ x = b` for lower-triangular `L` (`n × n` row-major).
fn solve_upper_from_lower(l: &[f64], n: usize, b: &[f64]) -> Vec<f64> {
    let mut x = b.to_vec();
    for i in (0..n).rev() {
        let mut s = x[i];
        for j in i + 1..n {
            s -= l[j * n + i] * x[j];
        }
        x[i] = s / l[i * n + i];
    }
    x
}

/// `(L Lᵀ)⁻¹` for lower-triangular `L`, row-major.
fn inverse_from_lower(l: &[f64], n: usize) -> Vec<f64> {
    // Columns of L⁻¹ by forward substitution, then L⁻ᵀL⁻¹.
    let mut li = vec![0.0; n * n];
    for c in 0..n {
        for i in c..n {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for j in c..i {
                s -= l[i * n + j] * li[j * n + c];
            }
            li[i * n + c] = s / l[i * n + i];
        }
    }
    let mut out = vec![0.0; n * n];
    for a in 0..n {
        for b in 0..n {
            out[a * n + b] = (0..n).map(|r| li[r * n + a] * li[r * n + b]).sum();
        }
    }
    out
}

/// A crossed test design: every subject sees every layout once, condition
/// `(subject + layout) % conditions`; the subjects listed in `short` miss
/// their first layout (so they form other groups); pseudo-random times.
#[cfg(test)]
pub(super) fn crossed_dataset(
    subjects: usize,
    layouts: usize,
    conditions: usize,
    short: &[usize],
) -> Dataset {
    let mut ds = Dataset {
        n_subjects: subjects,
        n_layouts: layouts,
        n_conditions: conditions,
        ..Dataset::default()
    };
    let mut state = 12_345u64;
    for s in 0..subjects {
        for l in 0..layouts {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            if l == 0 && short.contains(&s) {
                continue;
            }
            let noise = (state >> 11) as f64 / (1u64 << 53) as f64;
            let c = (s + l) % conditions;
            ds.subject.push(s as u32);
            ds.layout.push(l as u32);
            ds.condition.push(c as u32);
            ds.y.push(2.0 + 0.1 * c as f64 + 0.05 * (s % 3) as f64 + 0.02 * (l % 4) as f64 + noise);
        }
    }
    ds
}

#[cfg(test)]
mod tests {
    use super::*;

    fn theta_for(structure: Structure, n_conditions: usize) -> Vec<f64> {
        let n = structure.n_theta(n_conditions);
        (0..n)
            .map(|i| {
                if structure.is_diagonal(i, n_conditions) {
                    0.4 + 0.1 * i as f64
                } else {
                    0.05 * i as f64 - 0.3
                }
            })
            .collect()
    }

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * a.abs().max(b.abs()).max(1.0)
    }

    #[test]
    fn grouped_elimination_equals_subject_by_subject() {
        let ds = crossed_dataset(30, 10, 5, &[3, 7, 8]);
        for structure in [
            Structure::Intercepts,
            Structure::SubjectCondition,
            Structure::Slopes,
        ] {
            let grouped = Design::new(&ds, structure, Terms::CONDITION);
            let groups = grouped.groups.as_ref().expect("few distinct Z_gᵀZ_g");
            assert!(
                groups.count.len() < 30,
                "{structure:?}: subjects were grouped"
            );
            let mut direct = grouped.clone();
            direct.groups = None;
            let theta = theta_for(structure, 5);
            let (a, b) = (
                grouped.evaluate(&theta).unwrap(),
                direct.evaluate(&theta).unwrap(),
            );
            assert!(close(a.ld_l2, b.ld_l2, 1e-12), "{structure:?} {a:?} {b:?}");
            assert!(close(a.ld_rx2, b.ld_rx2, 1e-12), "{structure:?}");
            assert!(close(a.pwrss, b.pwrss, 1e-10), "{structure:?}");
            for (x, y) in a
                .beta
                .iter()
                .zip(&b.beta)
                .chain(a.rx_inv.iter().zip(&b.rx_inv))
            {
                assert!(close(*x, *y, 1e-10), "{structure:?}: {x} vs {y}");
            }
        }
    }

    #[test]
    fn subjects_all_different_are_not_grouped() {
        // Each subject misses a different number of layouts: 12 groups of
        // one, no cheaper than eliminating subject by subject.
        let mut ds = crossed_dataset(12, 20, 5, &[]);
        let keep: Vec<bool> = (0..ds.len())
            .map(|i| (ds.layout[i] as usize) >= ds.subject[i] as usize)
            .collect();
        let pick = |v: &[u32]| -> Vec<u32> {
            v.iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(x, _)| *x)
                .collect()
        };
        ds.subject = pick(&ds.subject);
        ds.layout = pick(&ds.layout);
        ds.condition = pick(&ds.condition);
        ds.y =
            ds.y.iter()
                .zip(&keep)
                .filter(|(_, k)| **k)
                .map(|(y, _)| *y)
                .collect();
        let d = Design::new(&ds, Structure::Intercepts, Terms::CONDITION);
        assert!(d.groups.is_none());
        assert!(d.evaluate(&[0.5, 0.5]).is_some());
    }

    #[test]
    fn blocked_cholesky_reproduces_the_matrix() {
        // Order 150 (three panels of 64 and a remainder): A = BᵀB + n I.
        let n = 150;
        let b: Vec<f64> = (0..n * n)
            .map(|i| ((i * 7919) % 1000) as f64 / 1000.0 - 0.5)
            .collect();
        let mut a = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                a[i * n + j] = (0..n).map(|r| b[r * n + i] * b[r * n + j]).sum::<f64>()
                    + if i == j { n as f64 } else { 0.0 };
            }
        }
        let mut l = a.clone();
        assert!(cholesky_in_place(&mut l, n));
        for i in 0..n {
            for j in 0..=i {
                let v: f64 = (0..=j).map(|r| l[i * n + r] * l[j * n + r]).sum();
                assert!(
                    close(v, a[i * n + j], 1e-12),
                    "({i}, {j}): {v} vs {}",
                    a[i * n + j]
                );
            }
        }
        // Not positive definite: the last pivot fails.
        let mut bad = a.clone();
        bad[n * n - 1] = -1.0;
        assert!(!cholesky_in_place(&mut bad, n));
    }
}
