//! Seeded random streams for the simulated observers.
//!
//! Every stream is ChaCha20 (`rand_chacha`, whose output is fixed by its
//! specification) seeded with SHA-256 of a domain tag and the inputs that
//! identify it, so a simulated subject's data is a pure function of the seed,
//! the run, and the subject id, whatever else is simulated alongside it or
//! in which order (the power analysis runs in parallel). The draws (uniform,
//! normal) are written out here rather than taken from a library whose
//! algorithms may change between versions.

use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use sha2::{Digest, Sha256};

/// How the streams are derived, for the outputs' metadata.
pub const DERIVATION: &str = "ChaCha20 (rand_chacha 0.10, stream 0) seeded with SHA-256(domain || seed as u64 LE || run as u64 LE || key UTF-8); domains \"texsearch/sim/layouts/v1\" (key: empty; one layout effect per layout in experiment order) and \"texsearch/sim/subject/v1\" (key: subject id; the subject effect, then per trial in presentation order: search time, misclicks, calibration); uniform u = ((next_u64 >> 11) + 0.5) / 2^53; normal by Box-Muller from two uniforms, cosine branch";

/// A random stream.
#[derive(Debug, Clone)]
pub struct Stream(ChaCha20Rng);

impl Stream {
    /// The stream of `domain` for (`seed`, `run`, `key`).
    #[must_use]
    pub fn new(domain: &str, seed: u64, run: u64, key: &str) -> Stream {
        let mut h = Sha256::new();
        h.update(domain.as_bytes());
        h.update(seed.to_le_bytes());
        h.update(run.to_le_bytes());
        h.update(key.as_bytes());
        Stream(ChaCha20Rng::from_seed(h.finalize().into()))
    }

    /// Uniform in the open interval (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.0.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Uniform in (`lo`, `hi`).
    pub fn uniform_in(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal (Box–Muller, one value per two uniforms).
    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.uniform() < p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_differ_by_every_input_and_repeat_for_equal_ones() {
        let draw = |d, s, r, k| Stream::new(d, s, r, k).uniform();
        let a = draw("x", 1, 0, "01");
        assert_eq!(a, draw("x", 1, 0, "01"));
        for b in [
            draw("y", 1, 0, "01"),
            draw("x", 2, 0, "01"),
            draw("x", 1, 1, "01"),
            draw("x", 1, 0, "02"),
        ] {
            assert_ne!(a, b);
        }
    }

    #[test]
    fn normal_draws_have_unit_variance_and_zero_mean() {
        let mut s = Stream::new("test", 7, 0, "");
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| s.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        // SE of the mean is 1/√n ≈ 0.0022, of the variance √(2/n) ≈ 0.0032.
        assert!(mean.abs() < 0.01, "{mean}");
        assert!((var - 1.0).abs() < 0.015, "{var}");
    }
}
