//! Numerical derivatives of the deviance, as R's numDeriv computes them:
//! central differences refined by Richardson extrapolation (four levels,
//! the step halved at each), from an initial step relative to the
//! coordinate. The deviance has no analytic gradient in θ here; these
//! give the optimiser's final Newton steps, the convergence check and
//! lmerTest's Satterthwaite quantities the same derivatives.

use nalgebra::DMatrix;

/// The gradient of `f` at `x` by Richardson-extrapolated central
/// differences with initial relative step 0.1, as [`hessian`]. (numDeriv's
/// `grad` starts at 1e-4; its rounding error, about |f|·1e-16 over the
/// step, would hold Newton steps on the deviance to 1e-7 in θ, which
/// Richardson's four levels do not need.) No one-sided difference is
/// needed at a bound: the deviance is defined and smooth for negative θ.
pub fn gradient(f: &mut dyn FnMut(&[f64]) -> f64, x: &[f64]) -> Vec<f64> {
    (0..x.len())
        .map(|i| {
            let h0 = base_step(x[i], 0.1);
            richardson(&mut |s| {
                let h = h0 * s;
                let (mut a, mut b) = (x.to_vec(), x.to_vec());
                a[i] += h;
                b[i] -= h;
                (f(&a) - f(&b)) / (2.0 * h)
            })
        })
        .collect()
}

/// Richardson extrapolation of an estimate with an error series in even
/// powers of the step: `estimate(h)` at h, h/2, h/4, h/8 (numDeriv's
/// `r = 4, v = 2`).
pub fn richardson(estimate: &mut dyn FnMut(f64) -> f64) -> f64 {
    const LEVELS: usize = 4;
    let mut t: Vec<f64> = (0..LEVELS)
        .map(|m| estimate(0.5f64.powi(m as i32)))
        .collect();
    for k in 1..LEVELS {
        let f = 4f64.powi(k as i32);
        for m in 0..LEVELS - k {
            t[m] = (f * t[m + 1] - t[m]) / (f - 1.0);
        }
    }
    t[0]
}

/// [`richardson`] for a vector-valued estimate of length `n`.
pub fn richardson_vec(n: usize, estimate: &mut dyn FnMut(f64) -> Vec<f64>) -> Vec<f64> {
    const LEVELS: usize = 4;
    let levels: Vec<Vec<f64>> = (0..LEVELS)
        .map(|m| estimate(0.5f64.powi(m as i32)))
        .collect();
    (0..n)
        .map(|e| {
            let mut k = 0;
            richardson(&mut |_| {
                k += 1;
                levels[k - 1][e]
            })
        })
        .collect()
}

/// numDeriv's first step: `d·|x|`, or `eps` where x is (near) zero.
pub fn base_step(x: f64, d: f64) -> f64 {
    const ZERO_TOL: f64 = 1.781_111_161_631_3e-5; // sqrt(.Machine$double.eps / 7e-7)
    (d * x).abs() + if x.abs() < ZERO_TOL { 1e-4 } else { 0.0 }
}

/// The Hessian of `f` at `x` by Richardson-extrapolated central
/// differences with initial relative step 0.1 (numDeriv's `hessian`).
pub fn hessian(f: &mut dyn FnMut(&[f64]) -> f64, x: &[f64]) -> DMatrix<f64> {
    let n = x.len();
    let h0: Vec<f64> = x.iter().map(|&v| base_step(v, 0.1)).collect();
    let f0 = f(x);
    let mut h = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        let v = richardson(&mut |s| {
            let hi = h0[i] * s;
            let (mut a, mut b) = (x.to_vec(), x.to_vec());
            a[i] += hi;
            b[i] -= hi;
            (f(&a) - 2.0 * f0 + f(&b)) / (hi * hi)
        });
        h[(i, i)] = v;
        for j in 0..i {
            let v = richardson(&mut |s| {
                let (hi, hj) = (h0[i] * s, h0[j] * s);
                let at = |di: f64, dj: f64| {
                    let mut p = x.to_vec();
                    p[i] += di;
                    p[j] += dj;
                    p
                };
                (f(&at(hi, hj)) - f(&at(hi, -hj)) - f(&at(-hi, hj)) + f(&at(-hi, -hj)))
                    / (4.0 * hi * hj)
            });
            h[(i, j)] = v;
            h[(j, i)] = v;
        }
    }
    h
}
