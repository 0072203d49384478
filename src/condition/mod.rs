//! Search conditions: their names, the five of Su (2005) §5.1.1, and the
//! conditions a stimulus set defines ([`spec`]).
//!
//! A [`Condition`] is a name. Every file and report spells a condition as
//! [`Condition::name`] does. The thesis's five — `Original`, `Blurry`,
//! `Blurrier`, `Sharp`, `Sharper` — are the constants below, with their
//! texture scale factors `ks` per region (the table in `docs/design.md`,
//! "Contracts": positive values increase texture variation, "sharpen" in
//! texture space, negative values decrease it, "blur"), their emphasis order
//! and Su's Table 5.1 means. A set may name other conditions
//! ([`spec::ConditionSet`]); they are conditions like any other everywhere
//! downstream.
//!
//! Names are interned once per process, so a `Condition` is a small `Copy`
//! value; the number of distinct names is bounded ([`MAX_DISTINCT_NAMES`]),
//! and each is at most [`MAX_NAME_LEN`] characters.

pub mod spec;

use std::fmt;
use std::str::FromStr;
use std::sync::RwLock;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

pub use spec::{ConditionSet, ConditionSpec, ConditionsFileError, Method, Regions, Strength};

/// One condition of the experiment: the name of one version of a layout.
///
/// Ordering is the thesis's condition list for the five (`Original`,
/// `Blurry`, `Blurrier`, `Sharp`, `Sharper`), then other names in byte
/// order; figures order conditions by their set's emphasis order where
/// one is known ([`ConditionSet::display_order`]).
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Condition(u16);

impl Ord for Condition {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        let rank = |c: &Condition| c.0.min(THESIS_NAMES.len() as u16);
        rank(self)
            .cmp(&rank(other))
            .then_with(|| self.name().cmp(other.name()))
    }
}

impl PartialOrd for Condition {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

/// The texture scale factor `ks` applied to each kind of region.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RegionScales {
    /// `ks` inside the target region.
    pub target: f32,
    /// `ks` inside the distractor regions.
    pub distractors: f32,
    /// `ks` everywhere else.
    pub rest: f32,
}

/// Longest condition name, in characters.
pub const MAX_NAME_LEN: usize = 32;

/// Most distinct condition names one process interns.
pub const MAX_DISTINCT_NAMES: usize = 4096;

const THESIS_NAMES: [&str; 5] = ["Original", "Blurry", "Blurrier", "Sharp", "Sharper"];

/// Names beyond the thesis's five, in the order first met; index `i` here
/// is `Condition(5 + i)`. Names are leaked so that [`Condition::name`] can
/// hand out `&'static str`; [`MAX_DISTINCT_NAMES`] bounds the leak.
static OTHER_NAMES: RwLock<Vec<&'static str>> = RwLock::new(Vec::new());

impl Condition {
    /// The unmodified photograph.
    pub const ORIGINAL: Condition = Condition(0);
    /// Target texture-blurred (ks = −1), distractors sharpened (ks = +1).
    pub const BLURRY: Condition = Condition(1);
    /// Target texture-blurred (ks = −2), distractors sharpened (ks = +2).
    pub const BLURRIER: Condition = Condition(2);
    /// Target sharpened (ks = +1), everything else blurred (ks = −1).
    pub const SHARP: Condition = Condition(3);
    /// Target sharpened (ks = +2), everything else blurred (ks = −2).
    pub const SHARPER: Condition = Condition(4);

    /// The thesis's five conditions, in the order of its condition list.
    pub const THESIS: [Condition; 5] = [
        Condition::ORIGINAL,
        Condition::BLURRY,
        Condition::BLURRIER,
        Condition::SHARP,
        Condition::SHARPER,
    ];

    /// The thesis's conditions ordered by the target's texture emphasis,
    /// from most hidden to most emphasised: Blurrier < Blurry < Original <
    /// Sharp < Sharper. The thesis's hypothesis is that search time falls
    /// along this order.
    pub const THESIS_EMPHASIS_ORDER: [Condition; 5] = [
        Condition::BLURRIER,
        Condition::BLURRY,
        Condition::ORIGINAL,
        Condition::SHARP,
        Condition::SHARPER,
    ];

    /// The condition called `name`: one of the thesis's five or any other
    /// valid name (1–32 ASCII letters, digits, `-` or `_`, starting with a
    /// letter), interned on first use.
    pub fn named(name: &str) -> Result<Condition, InvalidConditionName> {
        if let Some(i) = THESIS_NAMES.iter().position(|&n| n == name) {
            return Ok(Condition(i as u16));
        }
        check_name(name)?;
        if let Some(thesis) = THESIS_NAMES.iter().find(|n| n.eq_ignore_ascii_case(name)) {
            return Err(InvalidConditionName {
                name: name.to_string(),
                reason: format!("the thesis's condition is spelled {thesis}"),
            });
        }
        let offset = THESIS_NAMES.len();
        {
            let names = OTHER_NAMES.read().unwrap_or_else(|e| e.into_inner());
            if let Some(i) = names.iter().position(|&n| n == name) {
                return Ok(Condition((offset + i) as u16));
            }
        }
        let mut names = OTHER_NAMES.write().unwrap_or_else(|e| e.into_inner());
        if let Some(i) = names.iter().position(|&n| n == name) {
            return Ok(Condition((offset + i) as u16));
        }
        if offset + names.len() >= MAX_DISTINCT_NAMES {
            return Err(InvalidConditionName {
                name: name.to_string(),
                reason: format!("more than {MAX_DISTINCT_NAMES} distinct condition names"),
            });
        }
        names.push(Box::leak(name.to_string().into_boxed_str()));
        Ok(Condition((offset + names.len() - 1) as u16))
    }

    /// The name used in every file and report.
    #[must_use]
    pub fn name(self) -> &'static str {
        let i = usize::from(self.0);
        match THESIS_NAMES.get(i) {
            Some(name) => name,
            None => {
                let names = OTHER_NAMES.read().unwrap_or_else(|e| e.into_inner());
                names[i - THESIS_NAMES.len()]
            }
        }
    }

    /// A number for this condition, unique within the process (not stable
    /// across processes beyond the thesis's five, 0–4): a compact sort
    /// or hash key.
    #[must_use]
    pub fn interned_index(self) -> u16 {
        self.0
    }

    /// Whether this is one of the thesis's five conditions.
    #[must_use]
    pub fn is_thesis(self) -> bool {
        usize::from(self.0) < THESIS_NAMES.len()
    }

    /// The mean search time (time to fixation) Su (2005) reports for this
    /// condition in Table 5.1 (§5.1.1), in seconds; `None` for a condition
    /// the thesis does not have.
    #[must_use]
    pub fn su2005_mean_search_time_s(self) -> Option<f64> {
        const TABLE_5_1_S: [f64; 5] = [2.34, 2.36, 2.76, 2.28, 2.12];
        TABLE_5_1_S.get(usize::from(self.0)).copied()
    }

    /// The thesis's `ks` per region for this condition (`docs/design.md`,
    /// thesis §5.1.1); `None` for a condition the thesis does not have.
    #[must_use]
    pub fn thesis_region_scales(self) -> Option<RegionScales> {
        const KS: [(f32, f32, f32); 5] = [
            (0.0, 0.0, 0.0),
            (-1.0, 1.0, 0.0),
            (-2.0, 2.0, 0.0),
            (1.0, -1.0, -1.0),
            (2.0, -2.0, -2.0),
        ];
        KS.get(usize::from(self.0))
            .map(|&(target, distractors, rest)| RegionScales {
                target,
                distractors,
                rest,
            })
    }
}

/// Whether `conditions` are exactly the thesis's five, in any order: the
/// only case in which Su's published values are set beside the results.
#[must_use]
pub fn are_thesis_five(conditions: &[Condition]) -> bool {
    conditions.len() == 5 && Condition::THESIS.iter().all(|c| conditions.contains(c))
}

fn check_name(name: &str) -> Result<(), InvalidConditionName> {
    let bad = |reason: &str| {
        Err(InvalidConditionName {
            name: name.chars().take(MAX_NAME_LEN + 8).collect(),
            reason: reason.to_string(),
        })
    };
    if name.is_empty() {
        return bad("a condition name may not be empty");
    }
    if name.len() > MAX_NAME_LEN {
        return bad("longer than 32 characters");
    }
    if !name.starts_with(|c: char| c.is_ascii_alphabetic()) {
        return bad("a condition name starts with a letter");
    }
    if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
    {
        return bad("a condition name has only ASCII letters, digits, '-' and '_'");
    }
    Ok(())
}

impl fmt::Display for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl fmt::Debug for Condition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A string that cannot name a condition.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{name:?} is not a condition name: {reason}")]
pub struct InvalidConditionName {
    /// The string given (cut to a few characters over the longest name).
    pub name: String,
    /// What is wrong with it.
    pub reason: String,
}

impl FromStr for Condition {
    type Err = InvalidConditionName;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Condition::named(s)
    }
}

impl Serialize for Condition {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Condition {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor;
        impl serde::de::Visitor<'_> for Visitor {
            type Value = Condition;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a condition name")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Condition, E> {
                Condition::named(v).map_err(E::custom)
            }
        }
        deserializer.deserialize_str(Visitor)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for c in Condition::THESIS {
            assert_eq!(c.name().parse::<Condition>(), Ok(c));
            assert!(c.is_thesis());
        }
        let other = Condition::named("GaussianBlurry").unwrap();
        assert!(!other.is_thesis());
        assert_eq!(other.name(), "GaussianBlurry");
        assert_eq!(Condition::named("GaussianBlurry").unwrap(), other);
        let e = "sharp".parse::<Condition>().unwrap_err();
        assert!(e.to_string().contains("spelled Sharp"), "{e}");
        assert_eq!(other.su2005_mean_search_time_s(), None);
        assert_eq!(other.thesis_region_scales(), None);
    }

    #[test]
    fn bad_names_are_refused_with_the_reason() {
        for bad in ["", "1st", "two words", "a/b", "é", &"x".repeat(33)] {
            let e = Condition::named(bad).unwrap_err();
            assert!(!e.reason.is_empty(), "{bad:?}");
        }
        assert!(Condition::named(&"x".repeat(32)).is_ok());
    }

    #[test]
    fn serde_spells_the_name() {
        let json = serde_json::to_string(&[Condition::SHARP]).unwrap();
        assert_eq!(json, r#"["Sharp"]"#);
        let back: Vec<Condition> = serde_json::from_str(r#"["Blurry","Extra-1"]"#).unwrap();
        assert_eq!(back[0], Condition::BLURRY);
        assert_eq!(back[1].name(), "Extra-1");
        assert!(serde_json::from_str::<Condition>(r#""no way""#).is_err());
    }

    #[test]
    fn original_changes_nothing_and_stronger_conditions_double_ks() {
        let ks = |c: Condition| c.thesis_region_scales().unwrap();
        let o = ks(Condition::ORIGINAL);
        assert_eq!((o.target, o.distractors, o.rest), (0.0, 0.0, 0.0));
        let (a, b) = (ks(Condition::BLURRY), ks(Condition::BLURRIER));
        assert_eq!(b.target, 2.0 * a.target);
        assert_eq!(b.distractors, 2.0 * a.distractors);
        let (a, b) = (ks(Condition::SHARP), ks(Condition::SHARPER));
        assert_eq!(b.target, 2.0 * a.target);
        assert_eq!(b.rest, 2.0 * a.rest);
    }

    #[test]
    fn table_5_1() {
        let means: Vec<f64> = Condition::THESIS
            .iter()
            .map(|c| c.su2005_mean_search_time_s().unwrap())
            .collect();
        assert_eq!(means, [2.34, 2.36, 2.76, 2.28, 2.12]);
        assert!(are_thesis_five(&Condition::THESIS_EMPHASIS_ORDER));
        assert!(!are_thesis_five(&Condition::THESIS[..4]));
    }

    #[test]
    fn order_is_the_thesis_list_then_names() {
        let z = Condition::named("Zeta").unwrap();
        let a = Condition::named("Alpha").unwrap();
        let mut v = vec![z, Condition::SHARPER, a, Condition::ORIGINAL];
        v.sort();
        assert_eq!(v, [Condition::ORIGINAL, Condition::SHARPER, a, z]);
    }
}
