//! The order of the analysed conditions and their colours: which level is
//! which in the models, which order the figures draw, whether a linear
//! trend has an order to follow, and the colour of each condition.
//!
//! The order comes from the stimulus set the sessions used when the
//! analysis finds it (the set's order for the models, its emphasis order,
//! if known, for the trend and the figures); without a set, the thesis's
//! five keep the thesis's orders and other names follow [`Condition`]'s
//! `Ord`, with no emphasis order unless every condition is one of the
//! thesis's. Nothing here reads files.
//!
//! ```
//! use texsearch::analysis::order::ConditionOrder;
//! use texsearch::condition::Condition;
//! let order = ConditionOrder::new(&[Condition::SHARP, Condition::ORIGINAL], None);
//! assert_eq!(order.levels(), [Condition::ORIGINAL, Condition::SHARP]);
//! assert_eq!(order.figure_order(), [Condition::SHARP, Condition::ORIGINAL]);
//! ```

use plotters::style::RGBColor;

use crate::condition::{Condition, ConditionSet};

/// The most conditions a set has, and so the most colours the figures
/// need.
pub const MAX_CONDITIONS: usize = 12;

/// The analysed conditions in the models' order, with their emphasis
/// order when one is known.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ConditionOrder {
    levels: Vec<Condition>,
    emphasis: Option<Vec<Condition>>,
}

impl ConditionOrder {
    /// The order of the conditions `read` (any order, duplicates allowed):
    /// `set`'s order and emphasis order when the set is known (conditions
    /// the set lacks follow in `Ord`, and then no emphasis order is
    /// known); else `Ord` (the thesis's list order for its five) and, when
    /// every condition is one of the thesis's, the thesis's emphasis order.
    #[must_use]
    pub fn new(read: &[Condition], set: Option<&ConditionSet>) -> ConditionOrder {
        let mut sorted = read.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        let (mut levels, emphasis) = match set {
            Some(set) => (set.conditions(), set.emphasis_order()),
            None => (
                Vec::new(),
                sorted
                    .iter()
                    .all(|c| c.is_thesis())
                    .then(|| Condition::THESIS_EMPHASIS_ORDER.to_vec()),
            ),
        };
        levels.retain(|c| sorted.contains(c));
        let missing: Vec<Condition> = sorted
            .iter()
            .copied()
            .filter(|c| !levels.contains(c))
            .collect();
        levels.extend(missing);
        let emphasis = emphasis
            .map(|e| {
                e.into_iter()
                    .filter(|c| levels.contains(c))
                    .collect::<Vec<_>>()
            })
            .filter(|e| e.len() == levels.len());
        ConditionOrder { levels, emphasis }
    }

    /// The order of `read` without a set ([`ConditionOrder::new`] with
    /// `None`).
    #[must_use]
    pub fn without_set(read: &[Condition]) -> ConditionOrder {
        ConditionOrder::new(read, None)
    }

    /// This order restricted to `present` (the conditions left after the
    /// exclusions), in the same order.
    #[must_use]
    pub fn restricted_to(&self, present: &[Condition]) -> ConditionOrder {
        let keep = |v: &[Condition]| -> Vec<Condition> {
            v.iter().copied().filter(|c| present.contains(c)).collect()
        };
        ConditionOrder {
            levels: keep(&self.levels),
            emphasis: self.emphasis.as_deref().map(keep),
        }
    }

    /// The conditions in the models' level order.
    #[must_use]
    pub fn levels(&self) -> &[Condition] {
        &self.levels
    }

    /// The conditions from the most hidden to the most emphasised target,
    /// when known.
    #[must_use]
    pub fn emphasis(&self) -> Option<&[Condition]> {
        self.emphasis.as_deref()
    }

    /// The order the figures draw: the most emphasised target first (the
    /// emphasis order reversed) when it is known, else the level order.
    #[must_use]
    pub fn figure_order(&self) -> Vec<Condition> {
        match &self.emphasis {
            Some(e) => e.iter().rev().copied().collect(),
            None => self.levels.clone(),
        }
    }

    /// The colour of `c` in every figure: the thesis's five keep theirs
    /// ([`thesis_colour`]); every other condition takes the next of
    /// [`OTHER_COLOURS`] by its position among the non-thesis conditions
    /// of the level order, so up to [`MAX_CONDITIONS`] conditions are
    /// drawn in distinct colours, the same in every figure of an analysis.
    #[must_use]
    pub fn colour(&self, c: Condition) -> RGBColor {
        if let Some(colour) = thesis_colour(c) {
            return colour;
        }
        let k = self
            .levels
            .iter()
            .filter(|d| !d.is_thesis())
            .position(|&d| d == c)
            .unwrap_or(0);
        OTHER_COLOURS[k % OTHER_COLOURS.len()]
    }
}

/// The colours of the thesis's conditions (Okabe & Ito's colour-blind-safe
/// palette): warm for sharpened targets, blue for blurred ones, green for
/// Original; none is grey, so every path stands out on a grey stimulus.
#[must_use]
pub fn thesis_colour(c: Condition) -> Option<RGBColor> {
    Some(match c {
        Condition::SHARPER => RGBColor(213, 94, 0),
        Condition::SHARP => RGBColor(230, 159, 0),
        Condition::ORIGINAL => RGBColor(0, 158, 115),
        Condition::BLURRY => RGBColor(86, 180, 233),
        Condition::BLURRIER => RGBColor(0, 114, 178),
        _ => return None,
    })
}

/// The colours of conditions other than the thesis's, in the order they
/// are handed out: the rest of Okabe & Ito's palette (reddish purple,
/// yellow, black), then darker and lighter tones far from those and from
/// the thesis's five, none grey.
pub const OTHER_COLOURS: [RGBColor; MAX_CONDITIONS] = [
    RGBColor(204, 121, 167),
    RGBColor(240, 228, 66),
    RGBColor(0, 0, 0),
    RGBColor(148, 52, 110),
    RGBColor(120, 110, 20),
    RGBColor(0, 80, 60),
    RGBColor(130, 60, 0),
    RGBColor(90, 60, 170),
    RGBColor(200, 30, 40),
    RGBColor(20, 40, 110),
    RGBColor(150, 220, 120),
    RGBColor(250, 170, 200),
];

#[cfg(test)]
mod tests {
    use super::*;

    fn named(names: &[&str]) -> Vec<Condition> {
        names.iter().map(|n| Condition::named(n).unwrap()).collect()
    }

    #[test]
    fn the_thesis_five_keep_the_thesis_orders_without_a_set() {
        let mut read = Condition::THESIS_EMPHASIS_ORDER.to_vec();
        read.extend(Condition::THESIS);
        let order = ConditionOrder::without_set(&read);
        assert_eq!(order.levels(), Condition::THESIS);
        assert_eq!(
            order.emphasis(),
            Some(&Condition::THESIS_EMPHASIS_ORDER[..])
        );
        let reversed: Vec<Condition> = Condition::THESIS_EMPHASIS_ORDER
            .iter()
            .rev()
            .copied()
            .collect();
        assert_eq!(order.figure_order(), reversed);
        assert_eq!(
            ConditionOrder::new(&read, Some(&ConditionSet::thesis())),
            order
        );
    }

    #[test]
    fn other_names_without_a_set_follow_ord_and_have_no_emphasis_order() {
        let read = named(&["Plain", "Hidden", "Original", "Hidden"]);
        let order = ConditionOrder::without_set(&read);
        assert_eq!(order.levels(), named(&["Original", "Hidden", "Plain"]));
        assert_eq!(order.emphasis(), None);
        assert_eq!(order.figure_order(), order.levels());
    }

    #[test]
    fn a_sets_order_and_emphasis_order_are_kept_for_the_conditions_read() {
        let spec = |name: &str, ks: f32| crate::condition::ConditionSpec {
            condition: Condition::named(name).unwrap(),
            method: crate::condition::Method::Texture(crate::condition::RegionScales {
                target: ks,
                distractors: -ks,
                rest: 0.0,
            }),
        };
        let set = ConditionSet::new(
            vec![
                spec("Plain", 0.5),
                spec("Hidden", -2.0),
                spec("Extra", -1.0),
            ],
            Some(named(&["Hidden", "Extra", "Plain"])),
        )
        .unwrap();
        let order = ConditionOrder::new(&named(&["Hidden", "Plain", "Extra"]), Some(&set));
        assert_eq!(order.levels(), named(&["Plain", "Hidden", "Extra"]));
        assert_eq!(
            order.emphasis(),
            Some(&named(&["Hidden", "Extra", "Plain"])[..])
        );
        assert_eq!(order.figure_order(), named(&["Plain", "Extra", "Hidden"]));
        // Fewer read than the set has: both orders shrink alike.
        let two = ConditionOrder::new(&named(&["Plain", "Hidden"]), Some(&set));
        assert_eq!(two.levels(), named(&["Plain", "Hidden"]));
        assert_eq!(two.emphasis(), Some(&named(&["Hidden", "Plain"])[..]));
        // A condition the set lacks: last, and no emphasis order.
        let odd = ConditionOrder::new(&named(&["Plain", "Zzz", "Hidden"]), Some(&set));
        assert_eq!(odd.levels(), named(&["Plain", "Hidden", "Zzz"]));
        assert_eq!(odd.emphasis(), None);
        assert_eq!(
            order.restricted_to(&named(&["Extra", "Plain"])),
            ConditionOrder {
                levels: named(&["Plain", "Extra"]),
                emphasis: Some(named(&["Extra", "Plain"])),
            }
        );
    }

    #[test]
    fn twelve_conditions_get_twelve_distinct_colours_and_the_thesis_keep_theirs() {
        let mut read = Condition::THESIS.to_vec();
        read.extend(named(&["A1", "A2", "A3", "A4", "A5", "A6", "A7"]));
        let order = ConditionOrder::without_set(&read);
        let colours: Vec<RGBColor> = read.iter().map(|&c| order.colour(c)).collect();
        for (i, a) in colours.iter().enumerate() {
            for b in &colours[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert_eq!(order.colour(Condition::SHARPER), RGBColor(213, 94, 0));
        let others = named(&[
            "B01", "B02", "B03", "B04", "B05", "B06", "B07", "B08", "B09", "B10", "B11", "B12",
        ]);
        let order = ConditionOrder::without_set(&others);
        let mut all: Vec<RGBColor> = others.iter().map(|&c| order.colour(c)).collect();
        all.extend(Condition::THESIS.iter().map(|&c| thesis_colour(c).unwrap()));
        for (i, a) in all.iter().enumerate() {
            for b in &all[i + 1..] {
                assert_ne!(a, b, "{all:?}");
            }
        }
    }

    #[test]
    fn a_colour_depends_on_the_position_in_the_list_not_on_interning() {
        // The same names interned in another order get the same colours.
        let _ = named(&["Zeta9", "Alpha9"]);
        let order = ConditionOrder::without_set(&named(&["Zeta9", "Alpha9"]));
        assert_eq!(
            order.colour(Condition::named("Alpha9").unwrap()),
            OTHER_COLOURS[0]
        );
        assert_eq!(
            order.colour(Condition::named("Zeta9").unwrap()),
            OTHER_COLOURS[1]
        );
    }
}
