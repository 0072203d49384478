//! The two exclusions that look at a subject's trials together rather than
//! at one trial: subjects whose hit rate is below `--min-accuracy`, and
//! trials more than `--trim-sd` standard deviations from their subject's
//! mean.
//!
//! Both are small pure functions over per-trial columns; which trials they
//! see, and in which order the exclusions are applied, is decided by
//! [`super::analyze`]: accuracy first (over all main trials, misses
//! included, since it is accuracy), then misses and the search-time limits,
//! then the SD trim, once, on the trials that are left and on the scale
//! that is analysed.
//!
//! ```
//! use texsearch::analysis::exclusions::trim_sd;
//! // Subject 0's 10.0 lies 2.04 SDs from its mean; subject 1 has two trials
//! // only and is not trimmed.
//! let subject = [0, 0, 0, 0, 0, 0, 1, 1];
//! let y = [1.0, 1.1, 0.9, 1.0, 1.05, 10.0, 1.0, 50.0];
//! let trim = trim_sd(&subject, &y, 2, 2.0);
//! assert_eq!(trim.beyond, [false, false, false, false, false, true, false, false]);
//! assert_eq!(trim.untrimmed, [1]);
//! ```

use crate::range::InRange;

/// The fewest trials a subject must have left for the SD trim to apply:
/// with two, both lie exactly 0.71 SDs from their mean whatever the data,
/// so a trim could never exclude one and would only pretend to.
pub const MIN_TRIALS_TO_TRIM: usize = 3;

/// The range `--trim-sd K` accepts: below one SD a trim removes a third of
/// normal data; beyond ten it removes nothing a real experiment records.
pub const TRIM_SD_RANGE: InRange<f64> = InRange::from_to(1.0, 10.0, "a number of SDs");

/// The range `--min-accuracy A` accepts: a hit rate.
pub const HIT_RATE_RANGE: InRange<f64> = InRange::from_to(0.0, 1.0, "a hit rate");

/// The range of `--max-rt` and `--min-rt`: a search time.
pub const RT_S_RANGE: InRange<f64> = InRange::above(0.0, "a search time in seconds");

/// One subject's accuracy over its main trials.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SubjectAccuracy {
    /// The subject id.
    pub subject: String,
    /// Main (non-practice) trials, misses included.
    pub trials: usize,
    /// Hits among them.
    pub hits: usize,
    /// `hits / trials`.
    pub hit_rate: f64,
}

/// Trials and hits per subject: `(trials, hits)` indexed by subject code,
/// over the trials `rows` (indices into `subject` and `hit`).
#[must_use]
pub fn subject_hits(
    subject: &[u32],
    hit: &[bool],
    rows: impl Iterator<Item = usize>,
    n_subjects: usize,
) -> Vec<(usize, usize)> {
    let mut counts = vec![(0usize, 0usize); n_subjects];
    for i in rows {
        let c = &mut counts[subject[i] as usize];
        c.0 += 1;
        c.1 += usize::from(hit[i]);
    }
    counts
}

/// Whether a subject with `hits` of `trials` falls below the hit rate
/// `min_accuracy`. The rate is the correctly rounded quotient, so a rate
/// equal to A in decimal (16 of 20 against 0.8) is the same double as A
/// and is kept. A subject without trials is not below any rate.
#[must_use]
pub fn below_accuracy(trials: usize, hits: usize, min_accuracy: f64) -> bool {
    trials > 0 && (hits as f64 / trials as f64) < min_accuracy
}

/// The result of [`trim_sd`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Trim {
    /// Per trial: whether it lies more than K SDs from its subject's mean.
    pub beyond: Vec<bool>,
    /// The subject codes with fewer than [`MIN_TRIALS_TO_TRIM`] trials,
    /// which were not trimmed, in ascending order.
    pub untrimmed: Vec<u32>,
}

/// Marks the trials whose value `y` lies more than `k` sample SDs (n − 1)
/// from the mean of their subject's trials (`subject[i]`, codes below
/// `n_subjects`). One pass: the mean and SD are those of all the trials
/// given, and are not recomputed after the trim. A subject with fewer than
/// [`MIN_TRIALS_TO_TRIM`] trials is not trimmed.
#[must_use]
pub fn trim_sd(subject: &[u32], y: &[f64], n_subjects: usize, k: f64) -> Trim {
    let mut n = vec![0usize; n_subjects];
    let mut sum = vec![0.0f64; n_subjects];
    for (&s, &v) in subject.iter().zip(y) {
        n[s as usize] += 1;
        sum[s as usize] += v;
    }
    let mean: Vec<f64> = sum.iter().zip(&n).map(|(s, &c)| s / c as f64).collect();
    // Two passes, as the condition table: the one-pass formula loses digits
    // when the SD is small against the mean.
    let mut squares = vec![0.0f64; n_subjects];
    for (&s, &v) in subject.iter().zip(y) {
        squares[s as usize] += (v - mean[s as usize]).powi(2);
    }
    let limit: Vec<Option<f64>> = (0..n_subjects)
        .map(|s| (n[s] >= MIN_TRIALS_TO_TRIM).then(|| k * (squares[s] / (n[s] - 1) as f64).sqrt()))
        .collect();
    let beyond = subject
        .iter()
        .zip(y)
        .map(|(&s, &v)| limit[s as usize].is_some_and(|l| (v - mean[s as usize]).abs() > l))
        .collect();
    let untrimmed = (0..n_subjects)
        .filter(|&s| n[s] > 0 && n[s] < MIN_TRIALS_TO_TRIM)
        .map(|s| s as u32)
        .collect();
    Trim { beyond, untrimmed }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trim_uses_the_sample_sd_of_each_subject_in_one_pass() {
        // Mean 2, sample SD sqrt(8/4) = 1.4142 (the population SD would be
        // 1.2649): 4.0 and 0.0 lie 1.4142 SDs out. With K = 1.4 both go,
        // with K = 1.42 neither.
        let subject = [0, 0, 0, 0, 0];
        let y = [0.0, 2.0, 2.0, 2.0, 4.0];
        let t = trim_sd(&subject, &y, 1, 1.4);
        assert_eq!(t.beyond, [true, false, false, false, true]);
        assert!(trim_sd(&subject, &y, 1, 1.42).beyond.iter().all(|b| !b));
        // Constant values: nothing lies beyond, and nothing is NaN.
        let t = trim_sd(&[0, 0, 0], &[1.0, 1.0, 1.0], 1, 1.0);
        assert_eq!(t.beyond, [false; 3]);
    }

    #[test]
    fn subjects_with_fewer_than_three_trials_are_not_trimmed() {
        let t = trim_sd(&[0, 0, 2], &[1.0, 9.0, 5.0], 3, 1.0);
        assert_eq!(t.beyond, [false; 3]);
        // Subject 1 has no trials at all and is not listed.
        assert_eq!(t.untrimmed, [0, 2]);
    }

    #[test]
    fn accuracy_equal_to_the_threshold_is_kept() {
        assert!(!below_accuracy(20, 16, 0.8));
        assert!(below_accuracy(20, 15, 0.8));
        assert!(!below_accuracy(3, 1, 1.0 / 3.0));
        assert!(!below_accuracy(10, 0, 0.0));
        assert!(below_accuracy(10, 9, 1.0));
        let counts = subject_hits(&[0, 1, 0, 1], &[true, false, true, true], 0..4, 3);
        assert_eq!(counts, [(2, 2), (2, 1), (0, 0)]);
    }
}
