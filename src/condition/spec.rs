//! The conditions a stimulus set defines: each a name and a method.
//!
//! The thesis's five are the default ([`ConditionSet::thesis`]). A
//! conditions file (TOML, `generate --conditions FILE`) adds conditions to
//! them or replaces them:
//!
//! ```toml
//! thesis = true                    # keep the five (false: replace them)
//! emphasis_order = ["Blurrier", "GaussianBlurry", "Blurry", "Original",
//!                   "Sharp", "UnsharpSharp", "Sharper"]   # optional
//!
//! [[condition]]
//! name = "GaussianBlurry"
//! method = "gaussian-blur"
//! match_contrast_of = "Blurry"     # or sigma_px = 2.0, or target_contrast = -0.3
//!
//! [[condition]]
//! name = "UnsharpSharp"
//! method = "unsharp-mask"
//! radius_px = 2.0
//! match_contrast_of = "Sharp"      # or amount = 0.8
//! threshold = 0                    # grey levels, as image editors define it
//!
//! [[condition]]
//! name = "Blurriest"
//! method = "texture"
//! target_ks = -3.0
//! distractors_ks = 3.0
//! rest_ks = 0.0
//! ```
//!
//! The same records, one per condition, are the manifest's `conditions`
//! list, written only when the set's conditions are not the thesis's five
//! (so the default manifest is unchanged). A set has 2 to
//! [`MAX_CONDITIONS`] conditions, names unique regardless of case (they
//! are file names), and exactly one `original`-method condition at most;
//! a matched condition matches a condition of the set whose strength is
//! given, not matched itself.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Condition, RegionScales};

/// Fewest conditions a set may have.
pub const MIN_CONDITIONS: usize = 2;
/// Most conditions a set may have.
pub const MAX_CONDITIONS: usize = 12;
/// Largest |ks| a texture condition may use.
pub const MAX_ABS_KS: f64 = 8.0;
/// Largest Gaussian σ (and unsharp-mask radius), pixels.
pub const MAX_SIGMA_PX: f64 = 64.0;
/// Largest unsharp-mask amount (1 = 100%).
pub const MAX_AMOUNT: f64 = 20.0;
/// Largest |target texture contrast| a condition may ask for, nepers.
pub const MAX_ABS_CONTRAST: f64 = 20.0;
/// Largest conditions file read, bytes.
pub const MAX_FILE_BYTES: u64 = 64 * 1024;

/// Where a traditional filter (Gaussian blur, unsharp mask) is applied,
/// through the same feathered masks the texture conditions use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Regions {
    /// Inside the target only.
    #[default]
    Target,
    /// Inside the distractor regions only.
    Distractors,
    /// Everywhere but the target.
    OutsideTarget,
}

/// How strong a traditional filter is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Strength {
    /// This parameter value.
    Value(f64),
    /// The value that gives the target the texture contrast this other
    /// condition of the set gives it, found per layout.
    MatchContrastOf(Condition),
    /// The value that gives the target this texture contrast (nepers),
    /// found per layout.
    TargetContrast(f64),
}

/// How a condition's image is made from the layout's photograph.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// The photograph unchanged.
    Original,
    /// The texture-power-map pipeline with these `ks` per region.
    Texture(RegionScales),
    /// A Gaussian blur of standard deviation `sigma_px` inside `apply_to`.
    GaussianBlur {
        /// σ, pixels (or how it is found).
        sigma_px: Strength,
        /// Where it is applied.
        apply_to: Regions,
    },
    /// An unsharp mask inside `apply_to`: `out = in + amount · (in − G_r ∗ in)`
    /// wherever `|in − G_r ∗ in|` exceeds `threshold` grey levels.
    UnsharpMask {
        /// The Gaussian's σ, pixels.
        radius_px: f64,
        /// The amount (1 = 100%), or how it is found.
        amount: Strength,
        /// Differences at or below this many grey levels are left alone.
        threshold: f64,
        /// Where it is applied.
        apply_to: Regions,
    },
}

impl Method {
    /// The condition this one's strength is matched to, if any.
    #[must_use]
    pub fn matched_to(&self) -> Option<Condition> {
        match self {
            Method::GaussianBlur {
                sigma_px: Strength::MatchContrastOf(c),
                ..
            }
            | Method::UnsharpMask {
                amount: Strength::MatchContrastOf(c),
                ..
            } => Some(*c),
            _ => None,
        }
    }

    /// Whether the strength is found by matching a contrast (of another
    /// condition or a value).
    #[must_use]
    pub fn is_matched(&self) -> bool {
        matches!(
            self,
            Method::GaussianBlur {
                sigma_px: Strength::MatchContrastOf(_) | Strength::TargetContrast(_),
                ..
            } | Method::UnsharpMask {
                amount: Strength::MatchContrastOf(_) | Strength::TargetContrast(_),
                ..
            }
        )
    }
}

/// One condition of a set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConditionSpec {
    /// Its name.
    pub condition: Condition,
    /// How its image is made.
    pub method: Method,
}

/// The conditions of a stimulus set, in the set's order.
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionSet {
    specs: Vec<ConditionSpec>,
    emphasis_order: Option<Vec<Condition>>,
}

/// Why a conditions file (or a manifest's condition list) cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub struct ConditionsFileError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line, where known.
    pub line: Option<usize>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ConditionsFileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file.display())?;
        if let Some(line) = self.line {
            write!(f, ":{line}")?;
        }
        write!(f, ": {}", self.message)
    }
}

/// One condition as a file and the manifest spell it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConditionRecord {
    /// The condition's name.
    pub name: String,
    /// `original`, `texture`, `gaussian-blur` or `unsharp-mask`.
    pub method: String,
    /// Texture: `ks` in the target.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_ks: Option<f64>,
    /// Texture: `ks` in the distractors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distractors_ks: Option<f64>,
    /// Texture: `ks` elsewhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_ks: Option<f64>,
    /// Gaussian blur: σ, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_px: Option<f64>,
    /// Unsharp mask: the Gaussian's σ, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius_px: Option<f64>,
    /// Unsharp mask: the amount (1 = 100%).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub amount: Option<f64>,
    /// Unsharp mask: the threshold, grey levels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold: Option<f64>,
    /// Blur or unsharp mask: where (`target`, `distractors`, `outside-target`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub apply_to: Option<Regions>,
    /// Matched strength: the condition whose target contrast to match.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub match_contrast_of: Option<String>,
    /// Matched strength: the target contrast to reach, nepers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target_contrast: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default = "yes")]
    thesis: bool,
    #[serde(default)]
    emphasis_order: Option<Vec<String>>,
    #[serde(default)]
    condition: Vec<toml::Spanned<ConditionRecord>>,
}

fn yes() -> bool {
    true
}

impl ConditionSet {
    /// The thesis's five conditions with their `ks` (§5.1.1).
    #[must_use]
    pub fn thesis() -> ConditionSet {
        ConditionSet {
            specs: Condition::THESIS
                .iter()
                .map(|&c| ConditionSpec {
                    condition: c,
                    method: thesis_method(c),
                })
                .collect(),
            emphasis_order: None,
        }
    }

    /// A set of these conditions; the same checks as a conditions file.
    pub fn new(
        specs: Vec<ConditionSpec>,
        emphasis_order: Option<Vec<Condition>>,
    ) -> Result<ConditionSet, String> {
        let set = ConditionSet {
            specs,
            emphasis_order,
        };
        set.check()?;
        Ok(set)
    }

    /// Whether these are exactly the thesis's five, as the thesis makes
    /// them, in its order, with its emphasis order.
    #[must_use]
    pub fn is_thesis(&self) -> bool {
        *self == ConditionSet::thesis()
    }

    /// The conditions, in the set's order.
    #[must_use]
    pub fn conditions(&self) -> Vec<Condition> {
        self.specs.iter().map(|s| s.condition).collect()
    }

    /// The specs, in the set's order.
    #[must_use]
    pub fn specs(&self) -> &[ConditionSpec] {
        &self.specs
    }

    /// How many conditions.
    #[must_use]
    pub fn len(&self) -> usize {
        self.specs.len()
    }

    /// Never true for a checked set (kept for the `len` convention).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.specs.is_empty()
    }

    /// The spec of `condition`, if the set has it.
    #[must_use]
    pub fn get(&self, condition: Condition) -> Option<&ConditionSpec> {
        self.specs.iter().find(|s| s.condition == condition)
    }

    /// The conditions from the most hidden to the most emphasised target,
    /// when known: the file's `emphasis_order`, or the thesis's for a set
    /// of exactly its five conditions.
    #[must_use]
    pub fn emphasis_order(&self) -> Option<Vec<Condition>> {
        match &self.emphasis_order {
            Some(order) => Some(order.clone()),
            None if super::are_thesis_five(&self.conditions()) => {
                Some(Condition::THESIS_EMPHASIS_ORDER.to_vec())
            }
            None => None,
        }
    }

    /// The order figures and contact sheets show the conditions in: the
    /// emphasis order when known, else the set's order.
    #[must_use]
    pub fn display_order(&self) -> Vec<Condition> {
        self.emphasis_order().unwrap_or_else(|| self.conditions())
    }

    /// Parses and checks a conditions file's text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<ConditionSet, ConditionsFileError> {
        let err = |line, message: String| ConditionsFileError {
            file: path.to_path_buf(),
            line,
            message,
        };
        let line_of = |offset: usize| text[..offset.min(text.len())].matches('\n').count() + 1;
        let raw: RawFile = toml::from_str(text)
            .map_err(|e| err(e.span().map(|s| line_of(s.start)), e.message().to_string()))?;
        let mut specs = if raw.thesis {
            ConditionSet::thesis().specs
        } else {
            Vec::new()
        };
        if raw.condition.len() > MAX_CONDITIONS {
            return Err(err(
                None,
                format!(
                    "{} [[condition]] entries; a set has at most {MAX_CONDITIONS} conditions",
                    raw.condition.len()
                ),
            ));
        }
        for entry in &raw.condition {
            let line = Some(line_of(entry.span().start));
            let spec = entry.get_ref().to_spec().map_err(|m| err(line, m))?;
            specs.push(spec);
        }
        let emphasis_order = raw
            .emphasis_order
            .map(|names| {
                names
                    .iter()
                    .map(|n| Condition::named(n).map_err(|e| e.to_string()))
                    .collect::<Result<Vec<_>, _>>()
            })
            .transpose()
            .map_err(|m| err(None, format!("emphasis_order: {m}")))?;
        ConditionSet::new(specs, emphasis_order).map_err(|m| err(None, m))
    }

    /// The records of this set for the manifest: `None` for the thesis's
    /// five (the manifest then has no `conditions` key).
    #[must_use]
    pub fn records(&self) -> Option<ConditionsRecord> {
        (!self.is_thesis()).then(|| ConditionsRecord {
            conditions: self.specs.iter().map(ConditionRecord::of).collect(),
            emphasis_order: self.emphasis_order.clone(),
        })
    }

    /// The set a manifest's records describe (the thesis's when absent).
    pub fn from_records(records: Option<&ConditionsRecord>) -> Result<ConditionSet, String> {
        let Some(records) = records else {
            return Ok(ConditionSet::thesis());
        };
        let specs = records
            .conditions
            .iter()
            .map(|r| {
                r.to_spec()
                    .map_err(|m| format!("condition {:?}: {m}", r.name))
            })
            .collect::<Result<Vec<_>, _>>()?;
        ConditionSet::new(specs, records.emphasis_order.clone())
    }

    fn check(&self) -> Result<(), String> {
        let n = self.specs.len();
        if !(MIN_CONDITIONS..=MAX_CONDITIONS).contains(&n) {
            return Err(format!(
                "{n} conditions; a set has {MIN_CONDITIONS} to {MAX_CONDITIONS}"
            ));
        }
        for (i, a) in self.specs.iter().enumerate() {
            if let Some(b) = self.specs[..i]
                .iter()
                .find(|b| b.condition.name().eq_ignore_ascii_case(a.condition.name()))
            {
                return Err(format!(
                    "conditions {:?} and {:?} have the same name (names are compared regardless of case: they name files)",
                    b.condition.name(),
                    a.condition.name()
                ));
            }
            if let Some(of) = a.method.matched_to() {
                let Some(target) = self.get(of) else {
                    return Err(format!(
                        "condition {:?} matches the contrast of {of:?}, which the set does not have",
                        a.condition.name()
                    ));
                };
                if target.method.is_matched() {
                    return Err(format!(
                        "condition {:?} matches {of:?}, whose own strength is matched; match a condition whose strength is given",
                        a.condition.name()
                    ));
                }
                if of == a.condition {
                    return Err(format!(
                        "condition {:?} matches its own contrast",
                        a.condition.name()
                    ));
                }
            }
        }
        let originals = self
            .specs
            .iter()
            .filter(|s| s.method == Method::Original)
            .count();
        if originals > 1 {
            return Err("more than one condition has method \"original\"".into());
        }
        if let Some(order) = &self.emphasis_order {
            let mut listed = order.clone();
            listed.sort();
            let mut all = self.conditions();
            all.sort();
            if listed != all {
                let names =
                    |v: &[Condition]| v.iter().map(|c| c.name()).collect::<Vec<_>>().join(", ");
                return Err(format!(
                    "emphasis_order lists [{}]; it must list each of the set's conditions [{}] once",
                    names(order),
                    names(&self.conditions())
                ));
            }
        }
        Ok(())
    }
}

/// The manifest's `conditions` and `emphasis_order`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConditionsRecord {
    /// One record per condition, in the set's order.
    pub conditions: Vec<ConditionRecord>,
    /// The emphasis order, when the set gave one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub emphasis_order: Option<Vec<Condition>>,
}

fn thesis_method(c: Condition) -> Method {
    match c.thesis_region_scales() {
        Some(s) if c != Condition::ORIGINAL => Method::Texture(s),
        _ => Method::Original,
    }
}

fn within(name: &str, v: f64, lo: f64, hi: f64, lo_open: bool) -> Result<f64, String> {
    let ok = v.is_finite() && v <= hi && if lo_open { v > lo } else { v >= lo };
    if ok {
        Ok(v)
    } else {
        let open = if lo_open { "(" } else { "[" };
        Err(format!(
            "{name} = {v}: expected a number in {open}{lo}, {hi}]"
        ))
    }
}

impl ConditionRecord {
    fn of(spec: &ConditionSpec) -> ConditionRecord {
        let mut r = ConditionRecord {
            name: spec.condition.name().to_string(),
            method: String::new(),
            target_ks: None,
            distractors_ks: None,
            rest_ks: None,
            sigma_px: None,
            radius_px: None,
            amount: None,
            threshold: None,
            apply_to: None,
            match_contrast_of: None,
            target_contrast: None,
        };
        let mut matched: Option<String> = None;
        let mut contrast: Option<f64> = None;
        match spec.method {
            Method::Original => r.method = "original".into(),
            Method::Texture(s) => {
                r.method = "texture".into();
                r.target_ks = Some(f64::from(s.target));
                r.distractors_ks = Some(f64::from(s.distractors));
                r.rest_ks = Some(f64::from(s.rest));
            }
            Method::GaussianBlur { sigma_px, apply_to } => {
                r.method = "gaussian-blur".into();
                r.apply_to = Some(apply_to);
                split_strength(sigma_px, &mut r.sigma_px, &mut matched, &mut contrast);
            }
            Method::UnsharpMask {
                radius_px,
                amount,
                threshold,
                apply_to,
            } => {
                r.method = "unsharp-mask".into();
                r.radius_px = Some(radius_px);
                r.threshold = Some(threshold);
                r.apply_to = Some(apply_to);
                split_strength(amount, &mut r.amount, &mut matched, &mut contrast);
            }
        }
        r.match_contrast_of = matched;
        r.target_contrast = contrast;
        r
    }

    fn to_spec(&self) -> Result<ConditionSpec, String> {
        let condition = Condition::named(&self.name).map_err(|e| e.to_string())?;
        let unused = |keys: &[(&str, bool)]| -> Result<(), String> {
            match keys.iter().find(|(_, given)| *given) {
                Some((key, _)) => Err(format!(
                    "condition {:?}: {key} does not apply to method {:?}",
                    self.name, self.method
                )),
                None => Ok(()),
            }
        };
        let texture_keys = [
            ("target_ks", self.target_ks.is_some()),
            ("distractors_ks", self.distractors_ks.is_some()),
            ("rest_ks", self.rest_ks.is_some()),
        ];
        let filter_keys = [
            ("sigma_px", self.sigma_px.is_some()),
            ("radius_px", self.radius_px.is_some()),
            ("amount", self.amount.is_some()),
            ("threshold", self.threshold.is_some()),
            ("apply_to", self.apply_to.is_some()),
            ("match_contrast_of", self.match_contrast_of.is_some()),
            ("target_contrast", self.target_contrast.is_some()),
        ];
        let at = |e: String| format!("condition {:?}: {e}", self.name);
        let method = match self.method.as_str() {
            "original" => {
                unused(&texture_keys)?;
                unused(&filter_keys)?;
                Method::Original
            }
            "texture" => {
                unused(&filter_keys)?;
                let ks = |key: &str, v: Option<f64>| -> Result<f32, String> {
                    let v = v.unwrap_or(0.0);
                    within(key, v, -MAX_ABS_KS, MAX_ABS_KS, false)
                        .map(|v| v as f32)
                        .map_err(at)
                };
                let scales = RegionScales {
                    target: ks("target_ks", self.target_ks)?,
                    distractors: ks("distractors_ks", self.distractors_ks)?,
                    rest: ks("rest_ks", self.rest_ks)?,
                };
                if scales.target == 0.0 && scales.distractors == 0.0 && scales.rest == 0.0 {
                    return Err(at(
                        "every ks is 0, which is the original image; use method = \"original\""
                            .into(),
                    ));
                }
                Method::Texture(scales)
            }
            "gaussian-blur" => {
                unused(&texture_keys)?;
                unused(&[
                    ("radius_px", self.radius_px.is_some()),
                    ("amount", self.amount.is_some()),
                    ("threshold", self.threshold.is_some()),
                ])?;
                Method::GaussianBlur {
                    sigma_px: self.strength("sigma_px", self.sigma_px, MAX_SIGMA_PX)?,
                    apply_to: self.apply_to.unwrap_or_default(),
                }
            }
            "unsharp-mask" => {
                unused(&texture_keys)?;
                unused(&[("sigma_px", self.sigma_px.is_some())])?;
                let radius_px = self
                    .radius_px
                    .ok_or_else(|| at("radius_px is missing (the Gaussian's σ, pixels)".into()))
                    .and_then(|v| within("radius_px", v, 0.0, MAX_SIGMA_PX, true).map_err(at))?;
                let threshold = within("threshold", self.threshold.unwrap_or(0.0), 0.0, 255.0, false)
                    .map_err(at)?;
                Method::UnsharpMask {
                    radius_px,
                    amount: self.strength("amount", self.amount, MAX_AMOUNT)?,
                    threshold,
                    apply_to: self.apply_to.unwrap_or_default(),
                }
            }
            other => {
                return Err(at(format!(
                    "method {other:?}: expected \"original\", \"texture\", \"gaussian-blur\" or \"unsharp-mask\""
                )))
            }
        };
        Ok(ConditionSpec { condition, method })
    }

    /// The strength of a filter: exactly one of the parameter's value,
    /// `match_contrast_of` or `target_contrast`.
    fn strength(&self, key: &str, value: Option<f64>, max: f64) -> Result<Strength, String> {
        let at = |e: String| format!("condition {:?}: {e}", self.name);
        match (value, &self.match_contrast_of, self.target_contrast) {
            (Some(v), None, None) => within(key, v, 0.0, max, true)
                .map(Strength::Value)
                .map_err(at),
            (None, Some(of), None) => Condition::named(of)
                .map(Strength::MatchContrastOf)
                .map_err(|e| at(format!("match_contrast_of: {e}"))),
            (None, None, Some(c)) => within(
                "target_contrast",
                c,
                -MAX_ABS_CONTRAST,
                MAX_ABS_CONTRAST,
                false,
            )
            .map(Strength::TargetContrast)
            .map_err(at),
            _ => Err(at(format!(
                "give exactly one of {key}, match_contrast_of and target_contrast"
            ))),
        }
    }
}

fn split_strength(
    s: Strength,
    value: &mut Option<f64>,
    matched: &mut Option<String>,
    contrast: &mut Option<f64>,
) {
    match s {
        Strength::Value(v) => *value = Some(v),
        Strength::MatchContrastOf(c) => *matched = Some(c.name().to_string()),
        Strength::TargetContrast(v) => *contrast = Some(v),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<ConditionSet, ConditionsFileError> {
        ConditionSet::parse(text, Path::new("conditions.toml"))
    }

    #[test]
    fn the_thesis_set_is_the_default_and_writes_no_records() {
        let set = parse("").unwrap();
        assert!(set.is_thesis());
        assert_eq!(set.records(), None);
        assert_eq!(set.conditions(), Condition::THESIS);
        assert_eq!(
            set.emphasis_order().unwrap(),
            Condition::THESIS_EMPHASIS_ORDER
        );
    }

    #[test]
    fn added_conditions_round_trip_through_the_manifest_records() {
        let set = parse(
            r#"
emphasis_order = ["Blurrier", "GBlur", "Blurry", "Original", "Sharp", "USM", "Sharper"]
[[condition]]
name = "GBlur"
method = "gaussian-blur"
match_contrast_of = "Blurry"
[[condition]]
name = "USM"
method = "unsharp-mask"
radius_px = 2.0
amount = 0.8
"#,
        )
        .unwrap();
        assert_eq!(set.len(), 7);
        assert!(!set.is_thesis());
        let json = serde_json::to_string(&set.records().unwrap()).unwrap();
        let back: ConditionsRecord = serde_json::from_str(&json).unwrap();
        assert_eq!(ConditionSet::from_records(Some(&back)).unwrap(), set);
        let g = set.get(Condition::named("GBlur").unwrap()).unwrap();
        assert_eq!(g.method.matched_to(), Some(Condition::BLURRY));
        assert_eq!(set.display_order()[1].name(), "GBlur");
    }

    #[test]
    fn replacing_the_thesis_set_with_two_conditions() {
        let set = parse(
            "thesis = false\n[[condition]]\nname = \"Plain\"\nmethod = \"original\"\n\
             [[condition]]\nname = \"Hidden\"\nmethod = \"texture\"\ntarget_ks = -2.0\n",
        )
        .unwrap();
        assert_eq!(set.len(), 2);
        assert_eq!(set.emphasis_order(), None);
        assert_eq!(set.display_order(), set.conditions());
    }

    #[test]
    fn errors_name_the_line_and_what_was_expected() {
        let cases = [
            (
                "[[condition]]\nname = \"A\"\nmethod = \"texture\"\ntarget_ks = 9.0\n",
                "target_ks = 9: expected a number in [-8, 8]",
                Some(1),
            ),
            (
                "[[condition]]\nname = \"A\"\nmethod = \"gaussian-blur\"\n",
                "give exactly one of sigma_px",
                Some(1),
            ),
            (
                "\n[[condition]]\nname = \"A\"\nmethod = \"gaussian-blur\"\nsigma_px = 1.0\namount = 2.0\n",
                "amount does not apply",
                Some(2),
            ),
            (
                "[[condition]]\nname = \"A\"\nmethod = \"gaussian-blur\"\nmatch_contrast_of = \"Zed\"\n",
                "which the set does not have",
                None,
            ),
            (
                "[[condition]]\nname = \"Extra\"\nmethod = \"texture\"\ntarget_ks = 3.0\n\
                 [[condition]]\nname = \"EXTRA\"\nmethod = \"texture\"\ntarget_ks = 2.0\n",
                "have the same name",
                None,
            ),
            ("thesis = false\n", "0 conditions; a set has 2 to 12", None),
            ("emphasis_order = [\"Sharp\"]\n", "must list each", None),
            ("colour = 1\n", "unknown field", Some(1)),
            (
                "[[condition]]\nname = \"A\"\nmethod = \"swirl\"\n",
                "expected \"original\", \"texture\"",
                Some(1),
            ),
        ];
        for (text, wanted, line) in cases {
            let e = parse(text).unwrap_err();
            assert!(e.to_string().contains(wanted), "{text:?}: {e}");
            assert!(e.to_string().starts_with("conditions.toml"), "{e}");
            assert_eq!(e.line, line, "{text:?}: {e}");
        }
        let many: String = (0..8)
            .map(|i| {
                format!("[[condition]]\nname = \"T{i}\"\nmethod = \"texture\"\ntarget_ks = 1.5\n")
            })
            .collect();
        assert!(parse(&many).unwrap_err().message.contains("13 conditions"));
    }
}
