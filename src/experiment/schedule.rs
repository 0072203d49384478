//! The trial schedule of one session: which layout, in which condition, in
//! which order.
//!
//! Every random choice is a pure function of the experiment seed, the subject
//! id and the session number, drawn from ChaCha20 (`rand_chacha`), whose
//! stream is fixed by its specification, never from a generator whose output
//! may change between library versions. The shuffles and uniform draws are
//! written out here (Fisher–Yates, rejection sampling) rather than taken from
//! `rand`, whose algorithms have changed between releases.
//!
//! Assignment of conditions to layouts:
//!
//! - **latin-square** (default): the experiment seed shuffles the layouts
//!   once into positions `p = 0..L`; subject number `s` sees layout `p` in
//!   condition `(p + s) mod K` of the set's K conditions, in the set's
//!   order (the thesis's five: [`Condition::THESIS`]). Any K consecutive
//!   subject numbers therefore see every layout in every condition exactly
//!   once, for any L. When L is a multiple of K every subject sees each
//!   condition L/K times; otherwise each condition ⌊L/K⌋ or ⌈L/K⌉ times
//!   (and some not at all when L < K).
//! - **random**: as in Su (2005) §5.1.2, each layout's condition is drawn
//!   uniformly for each subject and session; nothing is balanced.
//!
//! Then the order of the layouts is shuffled per subject and session. Each
//! layout appears once, so no subject sees a layout twice in a session.
//!
//! ```
//! use texsearch::experiment::definition::Assignment;
//! use texsearch::experiment::schedule::{Schedule, SubjectId};
//! let layouts: Vec<String> = (1..=10).map(|i| format!("L{i}")).collect();
//! let subject: SubjectId = "7".parse()?;
//! let conditions = texsearch::condition::Condition::THESIS;
//! let schedule = Schedule::build(42, &subject, 1, &layouts, &conditions, Assignment::LatinSquare)?;
//! assert_eq!(schedule.trials.len(), 10);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::fmt;
use std::str::FromStr;

use rand_chacha::rand_core::{Rng, SeedableRng};
use rand_chacha::ChaCha20Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::definition::Assignment;
use crate::condition::Condition;

/// A subject's id: a non-empty run of ASCII letters and digits (a BIDS
/// label), e.g. `07` or `P12`. The latin square uses its number: the decimal
/// digits it ends with.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct SubjectId(String);

/// A subject id that is not a BIDS label.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("subject id {0:?}: expected letters and digits only (a BIDS label), e.g. 07 or P12")]
pub struct InvalidSubjectId(pub String);

impl SubjectId {
    /// The id as written.
    #[must_use]
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The decimal number the id ends with (`P12` → 12, `007` → 7), if any.
    #[must_use]
    pub fn number(&self) -> Option<u64> {
        let digits_from = self
            .0
            .char_indices()
            .rev()
            .take_while(|(_, c)| c.is_ascii_digit())
            .last()?
            .0;
        // Keep the last 18 digits so the number fits; only its residue mod 5 matters.
        let digits = &self.0[digits_from..];
        digits[digits.len().saturating_sub(18)..].parse().ok()
    }
}

impl FromStr for SubjectId {
    type Err = InvalidSubjectId;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric()) {
            Ok(SubjectId(s.to_string()))
        } else {
            Err(InvalidSubjectId(s.to_string()))
        }
    }
}

impl TryFrom<String> for SubjectId {
    type Error = InvalidSubjectId;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<SubjectId> for String {
    fn from(id: SubjectId) -> String {
        id.0
    }
}

impl fmt::Display for SubjectId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// One scheduled trial.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScheduledTrial {
    /// 1-based trial number within the session.
    pub trial: usize,
    /// Layout id.
    pub layout: String,
    /// Condition shown.
    pub condition: Condition,
}

/// How the session's random stream was derived, for the sidecar.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngRecord {
    /// The generator.
    pub algorithm: String,
    /// How its 32-byte seed was made.
    pub derivation: String,
    /// The 32-byte seed of the subject's stream, hex.
    pub subject_seed_hex: String,
}

/// The trials of one session, in presentation order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    /// The experiment seed.
    pub seed: u64,
    /// The subject.
    pub subject: SubjectId,
    /// The session number (1-based).
    pub session: u32,
    /// How conditions were assigned.
    pub assignment: Assignment,
    /// The random stream used.
    pub rng: RngRecord,
    /// The trials in order.
    pub trials: Vec<ScheduledTrial>,
}

/// Why a schedule could not be built.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ScheduleError {
    /// The latin square needs a subject number.
    #[error("subject id {0:?} ends in no number; the latin-square assignment rotates conditions by subject number (use ids like 07 or P12, or assignment = \"random\")")]
    SubjectNotNumbered(String),
    /// No layouts to schedule.
    #[error("no layouts to schedule")]
    NoLayouts,
    /// The same layout twice.
    #[error("layout {0:?} is listed twice")]
    LayoutRepeated(String),
    /// No conditions to assign.
    #[error("no conditions to assign")]
    NoConditions,
}

const SUBJECT_DOMAIN: &[u8] = b"texsearch/schedule/v1";
const SQUARE_DOMAIN: &[u8] = b"texsearch/latin-square/v1";

impl Schedule {
    /// The schedule of `subject`'s session `session` over `layouts` (in
    /// experiment order) and `conditions` (in the set's order).
    pub fn build(
        seed: u64,
        subject: &SubjectId,
        session: u32,
        layouts: &[String],
        conditions: &[Condition],
        assignment: Assignment,
    ) -> Result<Schedule, ScheduleError> {
        if layouts.is_empty() {
            return Err(ScheduleError::NoLayouts);
        }
        if conditions.is_empty() {
            return Err(ScheduleError::NoConditions);
        }
        let k = conditions.len() as u64;
        let mut seen = std::collections::BTreeSet::new();
        if let Some(twice) = layouts.iter().find(|l| !seen.insert(l.as_str())) {
            return Err(ScheduleError::LayoutRepeated(twice.clone()));
        }
        let subject_seed = subject_seed(seed, subject, session);
        let mut rng = ChaCha20Rng::from_seed(subject_seed);
        let assigned: Vec<Condition> = match assignment {
            Assignment::LatinSquare => {
                let s = subject
                    .number()
                    .ok_or_else(|| ScheduleError::SubjectNotNumbered(subject.to_string()))?;
                let positions = square_positions(seed, layouts.len());
                positions
                    .iter()
                    .map(|&p| conditions[((p as u64 + s % k) % k) as usize])
                    .collect()
            }
            Assignment::Random => layouts
                .iter()
                .map(|_| conditions[uniform_below(&mut rng, k) as usize])
                .collect(),
        };
        let mut order: Vec<usize> = (0..layouts.len()).collect();
        shuffle(&mut rng, &mut order);
        let trials = order
            .iter()
            .enumerate()
            .map(|(i, &j)| ScheduledTrial {
                trial: i + 1,
                layout: layouts[j].clone(),
                condition: assigned[j],
            })
            .collect();
        Ok(Schedule {
            seed,
            subject: subject.clone(),
            session,
            assignment,
            rng: RngRecord {
                algorithm: "ChaCha20 (rand_chacha 0.10, 32-byte seed, stream 0)".into(),
                derivation: format!("seed = SHA-256(\"texsearch/schedule/v1\" || experiment seed as u64 LE || subject id UTF-8 || 0x00 || session as u32 LE); conditions (random: one uniform draw in 0..{k} per layout in experiment order, by rejection sampling on next_u64) then Fisher-Yates shuffle of the layout order, i from L-1 down to 1, j uniform in 0..=i; latin-square positions: Fisher-Yates of 0..L with seed SHA-256(\"texsearch/latin-square/v1\" || experiment seed as u64 LE), condition index (position + subject number mod {k}) mod {k}"),
                subject_seed_hex: crate::provenance::hex(&subject_seed),
            },
            trials,
        })
    }
}

/// The 32-byte ChaCha seed of one subject's session.
fn subject_seed(seed: u64, subject: &SubjectId, session: u32) -> [u8; 32] {
    let mut h = Sha256::new();
    h.update(SUBJECT_DOMAIN);
    h.update(seed.to_le_bytes());
    h.update(subject.as_str().as_bytes());
    h.update([0u8]);
    h.update(session.to_le_bytes());
    h.finalize().into()
}

/// The latin-square position of each layout (in experiment order): a
/// permutation of `0..n` fixed by the experiment seed alone, so every subject
/// shares it.
fn square_positions(seed: u64, n: usize) -> Vec<usize> {
    let mut h = Sha256::new();
    h.update(SQUARE_DOMAIN);
    h.update(seed.to_le_bytes());
    let mut rng = ChaCha20Rng::from_seed(h.finalize().into());
    let mut positions: Vec<usize> = (0..n).collect();
    shuffle(&mut rng, &mut positions);
    positions
}

/// A uniform integer in `0..n` (n > 0) by rejection sampling, unbiased.
fn uniform_below(rng: &mut ChaCha20Rng, n: u64) -> u64 {
    let zone = u64::MAX - (u64::MAX % n) - 1;
    loop {
        let x = rng.next_u64();
        if x <= zone {
            return x % n;
        }
    }
}

/// Fisher–Yates shuffle.
fn shuffle<T>(rng: &mut ChaCha20Rng, items: &mut [T]) {
    for i in (1..items.len()).rev() {
        let j = uniform_below(rng, i as u64 + 1) as usize;
        items.swap(i, j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subject_numbers_are_the_trailing_digits() {
        let n = |s: &str| s.parse::<SubjectId>().unwrap().number();
        assert_eq!(n("07"), Some(7));
        assert_eq!(n("P12"), Some(12));
        assert_eq!(n("12P"), None);
        assert_eq!(n("99999999999999999999999"), Some(999_999_999_999_999_999));
        assert!("a-b".parse::<SubjectId>().is_err());
        assert!("".parse::<SubjectId>().is_err());
    }

    #[test]
    fn uniform_draws_cover_the_range_without_bias() {
        let mut rng = ChaCha20Rng::from_seed([7; 32]);
        let mut counts = [0u32; 5];
        for _ in 0..50_000 {
            counts[uniform_below(&mut rng, 5) as usize] += 1;
        }
        for c in counts {
            assert!((9_500..10_500).contains(&c), "{counts:?}");
        }
    }

    #[test]
    fn the_chacha_stream_is_the_one_the_sidecar_promises() {
        // RFC 7539 appendix A.1, test vector 1: all-zero key and nonce, block
        // counter 0; the keystream starts 76 b8 e0 ad a0 f1 3d 90, read as a
        // little-endian u64. If this ever fails, old schedules can no longer
        // be reproduced.
        let mut rng = ChaCha20Rng::from_seed([0; 32]);
        assert_eq!(rng.next_u64(), 0x903d_f1a0_ade0_b876);
    }
}
