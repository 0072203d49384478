//! The five search conditions of Su (2005) §5.1.1.
//!
//! Every file and report names conditions exactly as [`Condition::name`]
//! spells them. The texture scale factors `ks` per region are the table in
//! `docs/design.md` ("Contracts"): positive values increase texture
//! variation ("sharpen" in texture space), negative values decrease it
//! ("blur").

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// One of the five versions of a layout shown in the visual-search experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Condition {
    /// The unmodified photograph.
    Original,
    /// Target texture-blurred (ks = −1), distractors sharpened (ks = +1).
    Blurry,
    /// Target texture-blurred (ks = −2), distractors sharpened (ks = +2).
    Blurrier,
    /// Target sharpened (ks = +1), everything else blurred (ks = −1).
    Sharp,
    /// Target sharpened (ks = +2), everything else blurred (ks = −2).
    Sharper,
}

/// The texture scale factor `ks` applied to each kind of region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RegionScales {
    /// `ks` inside the target region.
    pub target: f32,
    /// `ks` inside the distractor regions.
    pub distractors: f32,
    /// `ks` everywhere else.
    pub rest: f32,
}

impl Condition {
    /// All conditions, in the order of the thesis's condition list.
    pub const ALL: [Condition; 5] = [
        Condition::Original,
        Condition::Blurry,
        Condition::Blurrier,
        Condition::Sharp,
        Condition::Sharper,
    ];

    /// The conditions ordered by the target's texture emphasis, from most
    /// hidden to most emphasised: Blurrier < Blurry < Original < Sharp <
    /// Sharper. The thesis's hypothesis is that search time falls along this
    /// order; contact sheets, plots and the linear-trend contrast use it.
    pub const EMPHASIS_ORDER: [Condition; 5] = [
        Condition::Blurrier,
        Condition::Blurry,
        Condition::Original,
        Condition::Sharp,
        Condition::Sharper,
    ];

    /// The mean search time (time to fixation) Su (2005) reports for this
    /// condition in Table 5.1 (§5.1.1), in seconds.
    #[must_use]
    pub fn su2005_mean_search_time_s(self) -> f64 {
        match self {
            Condition::Original => 2.34,
            Condition::Blurry => 2.36,
            Condition::Blurrier => 2.76,
            Condition::Sharp => 2.28,
            Condition::Sharper => 2.12,
        }
    }

    /// The name used in every file and report.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Condition::Original => "Original",
            Condition::Blurry => "Blurry",
            Condition::Blurrier => "Blurrier",
            Condition::Sharp => "Sharp",
            Condition::Sharper => "Sharper",
        }
    }

    /// The `ks` per region for this condition (`docs/design.md`, thesis §5.1.1).
    #[must_use]
    pub fn region_scales(self) -> RegionScales {
        let (target, distractors, rest) = match self {
            Condition::Original => (0.0, 0.0, 0.0),
            Condition::Blurry => (-1.0, 1.0, 0.0),
            Condition::Blurrier => (-2.0, 2.0, 0.0),
            Condition::Sharp => (1.0, -1.0, -1.0),
            Condition::Sharper => (2.0, -2.0, -2.0),
        };
        RegionScales {
            target,
            distractors,
            rest,
        }
    }
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A condition name that is not one of the five.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown condition {0:?} (expected Original, Blurry, Blurrier, Sharp or Sharper)")]
pub struct UnknownCondition(pub String);

impl FromStr for Condition {
    type Err = UnknownCondition;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Condition::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| UnknownCondition(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for c in Condition::ALL {
            assert_eq!(c.name().parse::<Condition>(), Ok(c));
        }
        assert!("original".parse::<Condition>().is_err());
    }

    #[test]
    fn original_changes_nothing_and_stronger_conditions_double_ks() {
        let o = Condition::Original.region_scales();
        assert_eq!((o.target, o.distractors, o.rest), (0.0, 0.0, 0.0));
        let (a, b) = (
            Condition::Blurry.region_scales(),
            Condition::Blurrier.region_scales(),
        );
        assert_eq!(b.target, 2.0 * a.target);
        assert_eq!(b.distractors, 2.0 * a.distractors);
        let (a, b) = (
            Condition::Sharp.region_scales(),
            Condition::Sharper.region_scales(),
        );
        assert_eq!(b.target, 2.0 * a.target);
        assert_eq!(b.rest, 2.0 * a.rest);
    }
}
