//! Finishing a fit and judging whether it converged, as lme4 judges it.
//!
//! Nelder–Mead ([`super::optimize`]) stops where its simplex is small,
//! which on a flat optimum can be 1e-7 away from the minimum in θ and
//! depend on the order in which the trials were summed. From there a few
//! Newton steps on the numerical gradient and Hessian
//! ([`super::derivatives`]) land on the minimum itself, whatever the
//! order of the rows.
//!
//! Convergence is then judged by lme4's `checkConv`: the gradient scaled
//! by the Hessian, `solve(chol(H), g)`, whose size does not grow with the
//! number of trials as the raw gradient's does, and per coordinate the
//! smaller of the scaled and the raw one, against [`GRADIENT_TOLERANCE`].
//! A coordinate on its lower bound with the deviance rising inward is at
//! a constrained minimum and is left out (a singular fit, reported as
//! such, not as a failure to converge).

use nalgebra::{DMatrix, DVector};

use super::derivatives::{gradient, hessian};

/// The largest scaled gradient at which a fit counts as converged,
/// lme4's default `check.conv.grad` tolerance.
pub const GRADIENT_TOLERANCE: f64 = 2e-3;

/// Most Newton steps after the simplex.
const MAX_NEWTON_STEPS: usize = 8;

/// Halvings of a Newton step before it is given up.
const MAX_HALVINGS: usize = 30;

/// A Newton step smaller than this (relative to the coordinate) ends the
/// steps: x is the minimum to far below what any reported number shows.
/// (On a million trials the numerical gradient's own rounding makes the
/// steps wander at about 1e-12; a tolerance there would spend every one of
/// [`MAX_NEWTON_STEPS`] on that noise.)
const STEP_TOLERANCE: f64 = 1e-10;

/// The relative rounding error of a deviance evaluation (a sum of a few
/// thousand terms, each exact to 1e-16).
const F_NOISE: f64 = 1e-12;

/// Where a fit ended and how close to a minimum that is.
#[derive(Debug, Clone, PartialEq)]
pub struct Finish {
    /// The final point.
    pub x: Vec<f64>,
    /// The largest of min(|scaled gradient|, |gradient|) over the free
    /// coordinates there (0 when none is free).
    pub max_gradient: f64,
    /// Function evaluations used.
    pub evaluations: usize,
}

impl Finish {
    /// Whether the fit converged by lme4's rule.
    #[must_use]
    pub fn converged(&self) -> bool {
        self.max_gradient < GRADIENT_TOLERANCE
    }
}

/// The coordinates not held by their bound: off it, or on it with the
/// function falling inward (a negative derivative).
fn free_coordinates(x: &[f64], lower: &[f64], g: &[f64]) -> Vec<usize> {
    (0..x.len())
        .filter(|&i| !(x[i] <= lower[i] && g[i] >= 0.0))
        .collect()
}

/// lme4's convergence measure from the gradient and the Hessian over the
/// free coordinates; the raw gradient alone where the Hessian is not
/// positive definite (lme4's "unable to evaluate scaled gradient").
fn max_gradient(g: &DVector<f64>, h: &DMatrix<f64>) -> f64 {
    let scaled = h
        .clone()
        .cholesky()
        .and_then(|c| c.l().transpose().solve_upper_triangular(g));
    (0..g.len())
        .map(|i| {
            let raw = g[i].abs();
            scaled.as_ref().map_or(raw, |s| s[i].abs().min(raw))
        })
        .fold(0.0, f64::max)
}

/// Takes Newton steps from `start` (within `x ≥ lower`) while they lower
/// `f`, and measures the gradient where they end.
pub fn finish(f: &mut dyn FnMut(&[f64]) -> f64, start: &[f64], lower: &[f64]) -> Finish {
    let mut evaluations = 0;
    let mut counted = |x: &[f64]| {
        evaluations += 1;
        f(x)
    };
    let mut x = start.to_vec();
    let mut fx = counted(&x);
    let mut measure = f64::INFINITY;
    for _ in 0..=MAX_NEWTON_STEPS {
        let g = gradient(&mut counted, &x);
        let free = free_coordinates(&x, lower, &g);
        if free.is_empty() {
            measure = 0.0;
            break;
        }
        let at = |y: &[f64], x: &[f64]| {
            let mut z = x.to_vec();
            for (k, &i) in free.iter().enumerate() {
                z[i] = y[k];
            }
            z
        };
        let y0: Vec<f64> = free.iter().map(|&i| x[i]).collect();
        let h = {
            let base = x.clone();
            hessian(&mut |y| counted(&at(y, &base)), &y0)
        };
        let gf = DVector::from_iterator(free.len(), free.iter().map(|&i| g[i]));
        measure = max_gradient(&gf, &h);
        let Some(step) = h.cholesky().map(|c| c.solve(&gf)) else {
            break;
        };
        let relative_step = y0
            .iter()
            .zip(step.iter())
            .map(|(y, s)| s.abs() / y.abs().max(1.0))
            .fold(0.0, f64::max);
        if relative_step < STEP_TOLERANCE {
            break;
        }
        // Near the minimum a Newton step lowers f by less than f's own
        // rounding error, so "lower" is read to within that error; the
        // gradient, not f, then decides where the steps end.
        let slack = F_NOISE * fx.abs().max(1.0);
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..MAX_HALVINGS {
            let y: Vec<f64> = y0.iter().zip(step.iter()).map(|(y, s)| y - t * s).collect();
            let mut candidate = at(&y, &x);
            for (v, &lo) in candidate.iter_mut().zip(lower) {
                *v = v.max(lo);
            }
            let fc = counted(&candidate);
            if fc <= fx + slack {
                accepted = Some((candidate, fc));
                break;
            }
            t *= 0.5;
        }
        match accepted {
            Some((candidate, fc)) => {
                x = candidate;
                fx = fc.min(fx);
            }
            // No step lowers f: x is the minimum to the function's own
            // precision, and `measure` was taken there.
            None => break,
        }
    }
    Finish {
        x,
        max_gradient: measure,
        evaluations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn newton_steps_reach_the_minimum_of_a_badly_scaled_quadratic() {
        // Minimum at (1, -2); curvatures 1e6 and 1e-2.
        let mut f = |x: &[f64]| 1e6 * (x[0] - 1.0).powi(2) + 1e-2 * (x[1] + 2.0).powi(2);
        let end = finish(&mut f, &[1.001, 0.0], &[f64::NEG_INFINITY; 2]);
        assert!(
            (end.x[0] - 1.0).abs() < 1e-9 && (end.x[1] + 2.0).abs() < 1e-6,
            "{end:?}"
        );
        assert!(end.converged(), "{end:?}");
    }

    #[test]
    fn the_scaled_gradient_forgives_a_large_raw_gradient_on_a_steep_function() {
        // f = 1e8 (x − 1)² at x = 1 + 1e-9: raw gradient 0.2, but the
        // Newton decrement (g / sqrt(H)) is 1.4e-5.
        let g = DVector::from_vec(vec![0.2]);
        let h = DMatrix::from_element(1, 1, 2e8);
        assert!(max_gradient(&g, &h) < GRADIENT_TOLERANCE);
        // Not positive definite: the raw gradient decides.
        let h = DMatrix::from_element(1, 1, -2e8);
        assert!(max_gradient(&g, &h) > GRADIENT_TOLERANCE);
    }

    #[test]
    fn a_minimum_on_the_bound_with_the_function_rising_inward_is_converged() {
        let mut f = |x: &[f64]| (x[0] + 1.0).powi(2) + (x[1] - 3.0).powi(2);
        let end = finish(&mut f, &[0.0, 2.5], &[0.0, f64::NEG_INFINITY]);
        assert_eq!(end.x[0], 0.0);
        assert!((end.x[1] - 3.0).abs() < 1e-9, "{end:?}");
        assert!(end.converged(), "{end:?}");
    }

    #[test]
    fn a_saddle_is_not_converged() {
        // Concave in x: the Hessian is not positive definite, so no Newton
        // step is taken and the raw gradient (1) decides.
        let mut f = |x: &[f64]| -x[0] * x[0];
        let end = finish(&mut f, &[0.5], &[0.0]);
        assert!(!end.converged(), "{end:?}");
        assert!((end.max_gradient - 1.0).abs() < 1e-6, "{end:?}");
    }
}
