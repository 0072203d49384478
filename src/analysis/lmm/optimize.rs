//! Nelder–Mead minimisation with lower bounds, for the profiled deviance
//! over θ (a handful of parameters, a smooth function, no gradient).
//!
//! The simplex method of Nelder & Mead (1965) with the standard
//! coefficients (reflection 1, expansion 2, contraction ½, shrink ½);
//! points outside the bounds are projected onto them, so a variance that
//! is best at zero reaches exactly zero (a singular fit, reported as such).
//! After convergence the search restarts from the best point with a fresh
//! simplex until a restart no longer improves it, the usual guard against
//! a simplex that collapsed before reaching the minimum.

/// How the minimisation ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Minimum {
    /// The best point.
    pub x: Vec<f64>,
    /// The function there.
    pub f: f64,
    /// Function evaluations used.
    pub evaluations: usize,
    /// Whether the tolerances were met within the evaluation budget.
    pub converged: bool,
}

/// Tolerances of [`minimize`].
#[derive(Debug, Clone, Copy)]
pub struct Tolerances {
    /// Stop when the simplex's function values span less than this times
    /// max(1, |f|) ...
    pub f_rel: f64,
    /// ... and its vertices lie within this of the best one, per
    /// coordinate (times max(1, |x|)).
    pub x_rel: f64,
    /// Most function evaluations.
    pub max_evaluations: usize,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            f_rel: 1e-14,
            x_rel: 1e-9,
            max_evaluations: 100_000,
        }
    }
}

fn project(x: &mut [f64], lower: &[f64]) {
    for (v, &lo) in x.iter_mut().zip(lower) {
        if *v < lo {
            *v = lo;
        }
    }
}

/// Minimises `f` from `start` subject to `x ≥ lower` (use −∞ for a free
/// coordinate); `step` is the initial simplex's edge length.
pub fn minimize(
    f: &mut dyn FnMut(&[f64]) -> f64,
    start: &[f64],
    lower: &[f64],
    step: f64,
    tol: Tolerances,
) -> Minimum {
    let mut evaluations = 0;
    let mut best = start.to_vec();
    project(&mut best, lower);
    let mut eval = |x: &[f64], n: &mut usize| {
        *n += 1;
        let v = f(x);
        if v.is_nan() {
            f64::INFINITY
        } else {
            v
        }
    };
    let mut best_f = eval(&best, &mut evaluations);
    let mut converged = false;
    let mut step = step;
    for _restart in 0..20 {
        let (x, fx, ok) = simplex(&mut eval, &best, lower, step, tol, &mut evaluations);
        let improved = fx < best_f - tol.f_rel * best_f.abs().max(1.0);
        if fx <= best_f {
            best = x;
            best_f = fx;
        }
        converged = ok;
        if !ok || !improved {
            break;
        }
        step = (step * 0.1).max(1e-4);
    }
    Minimum {
        x: best,
        f: best_f,
        evaluations,
        converged,
    }
}

/// One Nelder–Mead run; returns the best vertex, its value and whether the
/// tolerances were met.
fn simplex(
    eval: &mut dyn FnMut(&[f64], &mut usize) -> f64,
    start: &[f64],
    lower: &[f64],
    step: f64,
    tol: Tolerances,
    evaluations: &mut usize,
) -> (Vec<f64>, f64, bool) {
    let n = start.len();
    let mut pts: Vec<Vec<f64>> = vec![start.to_vec()];
    for i in 0..n {
        let mut p = start.to_vec();
        // Step away from a bound rather than onto it.
        p[i] += if p[i] - step < lower[i] { step } else { -step };
        if p[i] == start[i] {
            p[i] += step;
        }
        project(&mut p, lower);
        pts.push(p);
    }
    let mut fs: Vec<f64> = pts.iter().map(|p| eval(p, evaluations)).collect();
    let mut order: Vec<usize> = (0..=n).collect();
    loop {
        order.sort_by(|&a, &b| fs[a].total_cmp(&fs[b]));
        let (b, w) = (order[0], order[n]);
        let spread = fs[w] - fs[b];
        let size = pts
            .iter()
            .flat_map(|p| {
                p.iter()
                    .zip(&pts[b])
                    .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
            })
            .fold(0.0, f64::max);
        let f_tol = tol.f_rel * fs[b].abs().max(1.0);
        if spread.is_finite() && spread <= f_tol && size <= tol.x_rel {
            return (pts[b].clone(), fs[b], true);
        }
        if size == 0.0 || *evaluations >= tol.max_evaluations {
            return (pts[b].clone(), fs[b], size == 0.0);
        }
        let sw = order[n - 1];
        let centroid: Vec<f64> = (0..n)
            .map(|j| order[..n].iter().map(|&i| pts[i][j]).sum::<f64>() / n as f64)
            .collect();
        let along = |t: f64| -> Vec<f64> {
            let mut p: Vec<f64> = centroid
                .iter()
                .zip(&pts[w])
                .map(|(c, x)| c + t * (c - x))
                .collect();
            project(&mut p, lower);
            p
        };
        let r = along(1.0);
        let fr = eval(&r, evaluations);
        if fr < fs[b] {
            let e = along(2.0);
            let fe = eval(&e, evaluations);
            if fe < fr {
                pts[w] = e;
                fs[w] = fe;
            } else {
                pts[w] = r;
                fs[w] = fr;
            }
        } else if fr < fs[sw] {
            pts[w] = r;
            fs[w] = fr;
        } else {
            let (c, fc) = if fr < fs[w] {
                let c = along(0.5);
                let fc = eval(&c, evaluations);
                (c, fc)
            } else {
                let c = along(-0.5);
                let fc = eval(&c, evaluations);
                (c, fc)
            };
            if fc < fs[w].min(fr) {
                pts[w] = c;
                fs[w] = fc;
            } else {
                // Shrink towards the best vertex.
                let xb = pts[b].clone();
                for &i in &order[1..] {
                    let mut p: Vec<f64> = pts[i]
                        .iter()
                        .zip(&xb)
                        .map(|(x, y)| y + 0.5 * (x - y))
                        .collect();
                    project(&mut p, lower);
                    fs[i] = eval(&p, evaluations);
                    pts[i] = p;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_minimum_of_rosenbrock() {
        let mut f = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let m = minimize(
            &mut f,
            &[-1.2, 1.0],
            &[f64::NEG_INFINITY; 2],
            0.5,
            Tolerances::default(),
        );
        assert!(m.converged);
        assert!(
            (m.x[0] - 1.0).abs() < 1e-7 && (m.x[1] - 1.0).abs() < 1e-7,
            "{m:?}"
        );
    }

    #[test]
    fn a_minimum_beyond_the_bound_lands_exactly_on_it() {
        let mut f = |x: &[f64]| (x[0] + 1.0).powi(2) + (x[1] - 2.0).powi(2);
        let m = minimize(&mut f, &[1.0, 1.0], &[0.0, 0.0], 0.2, Tolerances::default());
        assert_eq!(m.x[0], 0.0);
        assert!((m.x[1] - 2.0).abs() < 1e-8);
    }
}
