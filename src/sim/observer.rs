//! Simulated observers: what a subject's search times, misclicks and
//! calibration clicks look like, as a generative model with named
//! parameters.
//!
//! A search time is log-normal around a condition mean, with a subject
//! effect, a layout effect and trial noise, all multiplicative:
//!
//! ```text
//! rt_s = max(min_rt_s, mean_s(layout, condition) · exp(u_subject + w_subject,condition + v_layout + e_trial − (σu² + σw² + σv² + σe²)/2))
//! u ~ N(0, subject_sd_log²), w ~ N(0, subject_condition_sd_log²),
//! v ~ N(0, layout_sd_log²), e ~ N(0, trial_sd_log²)
//! ```
//!
//! The subject × condition effect `w` is how much a subject's benefit from
//! a condition differs from the average benefit: real subjects differ in
//! that too, and a simulation without it overstates the power of the
//! condition effect (docs/pilot.md).
//!
//! The correction term makes `mean_s` the expected search time over subjects,
//! layouts and trials, and the log-normal makes the times right-skewed as real
//! search times are. Two models give `mean_s`:
//!
//! - [`ObserverKind::Thesis`]: a mean per condition, whatever the images
//!   look like: the means of Su (2005) Table 5.1
//!   ([`Condition::su2005_mean_search_time_s`]) for the thesis's five unless
//!   set (`mean_<Condition>_s`), any other condition's if set; a condition
//!   without one gets, per layout, the mean interpolated piecewise-linearly
//!   in the target's texture contrast (manifest `texture_contrast`) through
//!   the set's conditions that have one, clamped at the ends
//!   ([`interpolated_mean_s`]).
//! - [`ObserverKind::Saliency`]: `base_s · exp(−slope_per_log_power ·
//!   texture_contrast)`, with the target's texture contrast of that layout in
//!   that condition read from the stimulus manifest, so the generated images
//!   themselves drive the result.
//!
//! What lives here: the parameters ([`ObserverParams`]), the per-experiment
//! draws ([`Observer`]: layout effects, texture contrasts) and the
//! per-subject draws ([`SimSubject`], one [`TrialDraw`] per trial). Turning a
//! draw into clicks on a screen is [`super::drive`]'s job.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::str::FromStr;

use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

use super::random::Stream;
use super::SimError;
use crate::condition::Condition;
use crate::stimuli::manifest::Manifest;

/// Stream domain of the layout effects.
pub(crate) const LAYOUT_DOMAIN: &str = "texsearch/sim/layouts/v1";
/// Stream domain of a subject's search times and calibration.
pub(crate) const SUBJECT_DOMAIN: &str = "texsearch/sim/subject/v1";
/// Stream domain of a subject's click positions (pilot sessions only), kept
/// apart so in-memory and on-disk simulations draw the same times.
pub(crate) const CLICK_DOMAIN: &str = "texsearch/sim/clicks/v1";
/// Stream domain of a subject's subject × condition effects, its own so
/// that the search times' stream is the same with or without them.
pub(crate) const SUBJECT_CONDITION_DOMAIN: &str = "texsearch/sim/subject-condition/v1";

/// Which model gives the mean search time of a layout in a condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ObserverKind {
    /// Condition means from Su (2005) Table 5.1.
    Thesis,
    /// Search time falls with the target's texture contrast in the manifest.
    Saliency,
}

impl ObserverKind {
    /// The name used on the command line and in outputs.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            ObserverKind::Thesis => "thesis",
            ObserverKind::Saliency => "saliency",
        }
    }
}

impl fmt::Display for ObserverKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ObserverKind {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        match s {
            "thesis" => Ok(ObserverKind::Thesis),
            "saliency" => Ok(ObserverKind::Saliency),
            _ => Err(SimError::UnknownObserver(s.to_string())),
        }
    }
}

/// Every parameter of a simulated observer. Times in seconds, `_sd_log` are
/// standard deviations of natural logarithms, `_p` probabilities.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObserverParams {
    /// Which model gives the mean search times.
    pub kind: ObserverKind,
    /// Thesis model: the conditions' explicit mean search times.
    #[serde(flatten)]
    pub means_s: ConditionMeans,
    /// Saliency model: mean search time of a target with zero texture contrast.
    pub saliency_base_s: f64,
    /// Saliency model: how fast search time falls with texture contrast
    /// (per unit of mean log power).
    pub saliency_slope_per_log_power: f64,
    /// SD of the subject effect (log search time): some people are faster.
    pub subject_sd_log: f64,
    /// SD of the subject × condition effect (log search time): subjects
    /// differ in how much each condition helps them.
    pub subject_condition_sd_log: f64,
    /// SD of the layout effect (log search time): some scenes are harder.
    pub layout_sd_log: f64,
    /// SD of the trial noise (log search time).
    pub trial_sd_log: f64,
    /// Shortest possible search time (a click needs a saccade and a hand movement).
    pub min_rt_s: f64,
    /// Probability of a misclick before the target click; each misclick is
    /// followed by another with the same probability.
    pub misclick_p: f64,
    /// Time spent on the instruction screen.
    pub instructions_s: f64,
    /// Mean time from calibration-dot onset to its click.
    pub calibration_mean_s: f64,
    /// SD of the calibration time (log).
    pub calibration_sd_log: f64,
    /// Probability of first clicking beside the calibration dot.
    pub calibration_miss_p: f64,
}

impl ObserverParams {
    /// The defaults of `kind`.
    #[must_use]
    pub fn new(kind: ObserverKind) -> ObserverParams {
        ObserverParams {
            kind,
            means_s: ConditionMeans::su2005(),
            saliency_base_s: 2.34,
            saliency_slope_per_log_power: 0.25,
            subject_sd_log: 0.20,
            subject_condition_sd_log: 0.10,
            layout_sd_log: 0.25,
            trial_sd_log: 0.55,
            min_rt_s: 0.25,
            misclick_p: 0.10,
            instructions_s: 6.0,
            calibration_mean_s: 0.7,
            calibration_sd_log: 0.3,
            calibration_miss_p: 0.03,
        }
    }

    /// The names [`ObserverParams::set`] accepts; `mean_<Condition>_s`
    /// stands for the mean of any condition (e.g. `mean_Blurry_s`).
    pub const NAMES: [&'static str; 13] = [
        "mean_<Condition>_s",
        "saliency_base_s",
        "saliency_slope_per_log_power",
        "subject_sd_log",
        "subject_condition_sd_log",
        "layout_sd_log",
        "trial_sd_log",
        "min_rt_s",
        "misclick_p",
        "instructions_s",
        "calibration_mean_s",
        "calibration_sd_log",
        "calibration_miss_p",
    ];

    /// Sets parameter `name` (one of [`ObserverParams::NAMES`]) to `value`.
    ///
    /// # Errors
    /// [`SimError::Parameter`] for an unknown name or a value out of range
    /// (negative, not finite, a probability ≥ 1, a mean time ≤ 0).
    pub fn set(&mut self, name: &str, value: f64) -> Result<(), SimError> {
        let bad = |why: &str| SimError::Parameter {
            name: name.to_string(),
            message: format!("{value} {why}"),
        };
        if !value.is_finite() || value < 0.0 {
            return Err(bad("is not a finite number ≥ 0"));
        }
        let positive = |v: f64| {
            if v > 0.0 {
                Ok(v)
            } else {
                Err(bad("must be > 0"))
            }
        };
        let probability = |v: f64| {
            if v < 1.0 {
                Ok(v)
            } else {
                Err(bad("must be < 1"))
            }
        };
        if let Some(c) = name
            .strip_prefix("mean_")
            .and_then(|r| r.strip_suffix("_s"))
        {
            let c: Condition = c.parse().map_err(|e| SimError::Parameter {
                name: name.to_string(),
                message: format!("{e}; known parameters: {}", Self::NAMES.join(", ")),
            })?;
            self.means_s.set(c, positive(value)?);
            return Ok(());
        }
        let slot = match name {
            "saliency_base_s" => {
                self.saliency_base_s = positive(value)?;
                return Ok(());
            }
            "calibration_mean_s" => {
                self.calibration_mean_s = positive(value)?;
                return Ok(());
            }
            "misclick_p" => {
                self.misclick_p = probability(value)?;
                return Ok(());
            }
            "calibration_miss_p" => {
                self.calibration_miss_p = probability(value)?;
                return Ok(());
            }
            "saliency_slope_per_log_power" => &mut self.saliency_slope_per_log_power,
            "subject_sd_log" => &mut self.subject_sd_log,
            "subject_condition_sd_log" => &mut self.subject_condition_sd_log,
            "layout_sd_log" => &mut self.layout_sd_log,
            "trial_sd_log" => &mut self.trial_sd_log,
            "min_rt_s" => &mut self.min_rt_s,
            "instructions_s" => &mut self.instructions_s,
            "calibration_sd_log" => &mut self.calibration_sd_log,
            _ => {
                return Err(SimError::Parameter {
                    name: name.to_string(),
                    message: format!("unknown parameter; known: {}", Self::NAMES.join(", ")),
                })
            }
        };
        *slot = value;
        Ok(())
    }

    /// Applies `name=value` settings in order.
    ///
    /// # Errors
    /// [`SimError::Parameter`] for a setting without `=`, a value that is not
    /// a number, or what [`ObserverParams::set`] refuses.
    pub fn apply(&mut self, settings: &[String]) -> Result<(), SimError> {
        for s in settings {
            let (name, value) = s.split_once('=').ok_or_else(|| SimError::Parameter {
                name: s.clone(),
                message: "expected NAME=VALUE".into(),
            })?;
            let v: f64 = value.trim().parse().map_err(|_| SimError::Parameter {
                name: name.to_string(),
                message: format!("expected a number, found {value:?}"),
            })?;
            self.set(name.trim(), v)?;
        }
        Ok(())
    }
}

/// The thesis model's explicit mean search times, by condition: always the
/// thesis's five (Su 2005 Table 5.1 unless set), and any other condition
/// given one.
///
/// Written as `thesis_means_s` (the five, in [`Condition::THESIS`] order)
/// and, only when there are others, `means_s` (by name).
#[derive(Debug, Clone, PartialEq)]
pub struct ConditionMeans(BTreeMap<Condition, f64>);

impl ConditionMeans {
    /// The thesis's five at their means in Su (2005) Table 5.1.
    #[must_use]
    pub fn su2005() -> ConditionMeans {
        ConditionMeans(
            Condition::THESIS
                .into_iter()
                .map(|c| {
                    (
                        c,
                        c.su2005_mean_search_time_s().expect("a thesis condition"),
                    )
                })
                .collect(),
        )
    }

    /// The explicit mean of `condition`, if it has one.
    #[must_use]
    pub fn get(&self, condition: Condition) -> Option<f64> {
        self.0.get(&condition).copied()
    }

    /// Gives `condition` the mean `mean_s`.
    pub fn set(&mut self, condition: Condition, mean_s: f64) {
        self.0.insert(condition, mean_s);
    }

    /// Every explicit mean, the thesis's five first.
    pub fn iter(&self) -> impl Iterator<Item = (Condition, f64)> + '_ {
        self.0.iter().map(|(c, m)| (*c, *m))
    }
}

impl Serialize for ConditionMeans {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let thesis: Vec<f64> = Condition::THESIS
            .iter()
            .map(|c| self.0.get(c).copied().unwrap_or(f64::NAN))
            .collect();
        let others: BTreeMap<&str, f64> = self
            .0
            .iter()
            .filter(|(c, _)| !c.is_thesis())
            .map(|(c, m)| (c.name(), *m))
            .collect();
        let mut map = serializer.serialize_map(None)?;
        map.serialize_entry("thesis_means_s", &thesis)?;
        if !others.is_empty() {
            map.serialize_entry("means_s", &others)?;
        }
        map.end()
    }
}

/// The thesis model's mean search time of a condition without an explicit
/// mean, in a layout where its target has texture contrast `contrast`:
/// piecewise-linear through `points` (texture contrast, mean search time)
/// of the conditions with explicit means, clamped to the end points'
/// means outside their range. Points at the same contrast are averaged.
/// `None` when there are no points.
#[must_use]
pub fn interpolated_mean_s(contrast: f64, points: &[(f64, f64)]) -> Option<f64> {
    let mut sorted: Vec<(f64, f64)> = points.to_vec();
    sorted.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut knots: Vec<(f64, f64, usize)> = Vec::new();
    for (x, y) in sorted {
        match knots.last_mut() {
            Some((kx, ky, n)) if *kx == x => {
                *ky += y;
                *n += 1;
            }
            _ => knots.push((x, y, 1)),
        }
    }
    let knots: Vec<(f64, f64)> = knots
        .into_iter()
        .map(|(x, y, n)| (x, y / n as f64))
        .collect();
    let (first, last) = (knots.first()?, knots.last()?);
    if contrast <= first.0 {
        return Some(first.1);
    }
    if contrast >= last.0 {
        return Some(last.1);
    }
    knots.windows(2).find_map(|w| {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        (contrast <= x1).then(|| y0 + (y1 - y0) * (contrast - x0) / (x1 - x0))
    })
}

/// A simulated experiment's fixed draws: the parameters, each layout's
/// effect and (saliency model) each image's texture contrast.
#[derive(Debug, Clone)]
pub struct Observer {
    params: ObserverParams,
    seed: u64,
    run: u64,
    layout_effect: HashMap<String, f64>,
    mean_s: HashMap<(String, Condition), f64>,
    /// The stimulus set's conditions, in set order.
    conditions: Vec<Condition>,
}

/// One trial's draws: everything but where the clicks land.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialDraw {
    /// Stimulus onset to the target click.
    pub search_time_s: f64,
    /// Times of misclicks after onset, ascending, all before the target click.
    pub misclick_times_s: Vec<f64>,
    /// Whether the first calibration click lands beside the dot.
    pub calibration_miss: bool,
    /// Calibration onset to the accepted calibration click.
    pub calibration_s: f64,
}

/// One simulated subject: its effect and its random stream.
#[derive(Debug, Clone)]
pub struct SimSubject {
    /// The subject id.
    pub id: String,
    /// The subject effect on log search time.
    pub effect_log: f64,
    /// The subject × condition effects on log search time: the thesis's
    /// five (drawn first, in [`Condition::THESIS`] order, whether or not the
    /// set has them) and the set's other conditions (drawn after, in set
    /// order).
    pub condition_effect_log: BTreeMap<Condition, f64>,
    stream: Stream,
}

impl Observer {
    /// Draws the layout effects of run `run` of a simulated experiment with
    /// `seed` over `layouts` (in experiment order) and fixes each image's
    /// mean search time, for every condition of `manifest`'s set. The
    /// saliency model, and the thesis model for a condition without an
    /// explicit mean, read the layouts' `texture_contrast` from `manifest`.
    ///
    /// # Errors
    /// [`SimError::MissingContrast`] when a model needs a texture contrast
    /// the manifest does not give; [`SimError::NoMean`] when a condition has
    /// no explicit mean and no condition with one has a contrast to
    /// interpolate between.
    pub fn new(
        params: ObserverParams,
        layouts: &[String],
        manifest: &Manifest,
        seed: u64,
        run: u64,
    ) -> Result<Observer, SimError> {
        let mut stream = Stream::new(LAYOUT_DOMAIN, seed, run, "");
        let layout_effect: HashMap<String, f64> = layouts
            .iter()
            .map(|l| (l.clone(), params.layout_sd_log * stream.normal()))
            .collect();
        let conditions = manifest.condition_set().conditions();
        let mut mean_s = HashMap::new();
        for layout in layouts {
            let entry = manifest.layouts.iter().find(|e| &e.id == layout);
            let contrast = |c: Condition| {
                entry
                    .and_then(|e| e.texture_contrast.get(&c))
                    .copied()
                    .filter(|v| v.is_finite())
            };
            let missing = |c: Condition| SimError::MissingContrast {
                layout: layout.clone(),
                condition: c,
            };
            for &c in &conditions {
                let m = match params.kind {
                    ObserverKind::Thesis => match params.means_s.get(c) {
                        Some(m) => m,
                        None => {
                            let x = contrast(c).ok_or_else(|| missing(c))?;
                            let points: Vec<(f64, f64)> = conditions
                                .iter()
                                .filter_map(|&k| Some((contrast(k)?, params.means_s.get(k)?)))
                                .collect();
                            interpolated_mean_s(x, &points).ok_or_else(|| SimError::NoMean {
                                condition: c,
                                layout: layout.clone(),
                            })?
                        }
                    },
                    ObserverKind::Saliency => {
                        let x = contrast(c).ok_or_else(|| missing(c))?;
                        params.saliency_base_s * (-params.saliency_slope_per_log_power * x).exp()
                    }
                };
                mean_s.insert((layout.clone(), c), m);
            }
        }
        Ok(Observer {
            params,
            seed,
            run,
            layout_effect,
            mean_s,
            conditions,
        })
    }

    /// The stimulus set's conditions the observer knows, in set order.
    #[must_use]
    pub fn conditions(&self) -> &[Condition] {
        &self.conditions
    }

    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &ObserverParams {
        &self.params
    }

    /// The model's mean search time of `layout` in `condition` over subjects,
    /// layouts' effects and trials (before the `min_rt_s` floor).
    #[must_use]
    pub fn mean_s(&self, layout: &str, condition: Condition) -> Option<f64> {
        self.mean_s.get(&(layout.to_string(), condition)).copied()
    }

    /// The simulated subject `id`, with its own stream.
    #[must_use]
    pub fn subject(&self, id: &str) -> SimSubject {
        let mut stream = Stream::new(SUBJECT_DOMAIN, self.seed, self.run, id);
        let effect_log = self.params.subject_sd_log * stream.normal();
        let mut own = Stream::new(SUBJECT_CONDITION_DOMAIN, self.seed, self.run, id);
        let sd = self.params.subject_condition_sd_log;
        let mut condition_effect_log: BTreeMap<Condition, f64> = Condition::THESIS
            .into_iter()
            .map(|c| (c, sd * own.normal()))
            .collect();
        for &c in self.conditions.iter().filter(|c| !c.is_thesis()) {
            condition_effect_log.insert(c, sd * own.normal());
        }
        SimSubject {
            id: id.to_string(),
            effect_log,
            condition_effect_log,
            stream,
        }
    }

    /// The stream of `id`'s click positions.
    #[must_use]
    pub fn click_stream(&self, id: &str) -> Stream {
        Stream::new(CLICK_DOMAIN, self.seed, self.run, id)
    }

    /// Draws `subject`'s next trial: `layout` in `condition`.
    ///
    /// # Panics
    /// When `layout` was not among the observer's layouts, or `condition`
    /// not among its set's conditions.
    pub fn trial(&self, subject: &mut SimSubject, layout: &str, condition: Condition) -> TrialDraw {
        let p = &self.params;
        let mean = self
            .mean_s(layout, condition)
            .unwrap_or_else(|| panic!("layout {layout:?} is not among the observer's layouts"));
        let v = self.layout_effect[layout];
        let correction = (p.subject_sd_log.powi(2)
            + p.subject_condition_sd_log.powi(2)
            + p.layout_sd_log.powi(2)
            + p.trial_sd_log.powi(2))
            / 2.0;
        let w = subject
            .condition_effect_log
            .get(&condition)
            .copied()
            .unwrap_or_else(|| panic!("condition {condition} is not in the observer's set"));
        let s = &mut subject.stream;
        let e = p.trial_sd_log * s.normal();
        let search_time_s =
            (mean * (subject.effect_log + w + v + e - correction).exp()).max(p.min_rt_s);
        let mut misclick_times_s = Vec::new();
        while s.chance(p.misclick_p) {
            misclick_times_s.push(s.uniform() * search_time_s);
        }
        misclick_times_s.sort_by(f64::total_cmp);
        let calibration_miss = s.chance(p.calibration_miss_p);
        let cal_sd = p.calibration_sd_log;
        let calibration_s =
            p.calibration_mean_s * (cal_sd * s.normal() - cal_sd * cal_sd / 2.0).exp();
        TrialDraw {
            search_time_s,
            misclick_times_s,
            calibration_miss,
            calibration_s,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn manifest() -> Manifest {
        Manifest {
            generator: "test".into(),
            width_px: 10,
            height_px: 10,
            seed: 0,
            layouts: vec![],
            images: vec![],
            layouts_file: None,
            conditions: None,
        }
    }

    #[test]
    fn parameters_are_set_by_name_and_bad_ones_refused() {
        let mut p = ObserverParams::new(ObserverKind::Thesis);
        p.apply(&["mean_Blurrier_s=3.5".into(), "trial_sd_log = 0.3".into()])
            .unwrap();
        assert_eq!(p.means_s.get(Condition::BLURRIER), Some(3.5));
        p.apply(&["mean_Blurriest_s=4".into()]).unwrap();
        assert_eq!(
            p.means_s.get(Condition::named("Blurriest").unwrap()),
            Some(4.0)
        );
        assert_eq!(p.trial_sd_log, 0.3);
        for bad in [
            "speed=1",
            "misclick_p=1",
            "mean_Fuzzy!_s=2",
            "mean_blurry_s=2",
            "mean_Fuzzy_s=0",
            "min_rt_s=-1",
            "trial_sd_log",
        ] {
            assert!(p.apply(&[bad.into()]).is_err(), "{bad}");
        }
        for name in ObserverParams::NAMES {
            let name = name.replace("<Condition>", "Sharp");
            p.set(&name, 0.5).unwrap();
        }
        let err = p.set("nope", 1.0).unwrap_err().to_string();
        assert!(err.contains("mean_<Condition>_s"), "{err}");
    }

    #[test]
    fn the_saliency_model_needs_every_texture_contrast() {
        let p = ObserverParams::new(ObserverKind::Saliency);
        let err = Observer::new(p, &["L01".into()], &manifest(), 1, 0).unwrap_err();
        assert!(matches!(err, SimError::MissingContrast { .. }), "{err}");
    }

    #[test]
    fn subject_by_condition_effects_have_their_sd_and_vanish_at_zero() {
        let mut p = ObserverParams::new(ObserverKind::Thesis);
        p.set("subject_condition_sd_log", 0.3).unwrap();
        let obs = Observer::new(p.clone(), &["L01".into()], &manifest(), 3, 0).unwrap();
        let w: Vec<f64> = (0..4000)
            .flat_map(|i| {
                obs.subject(&format!("{i}"))
                    .condition_effect_log
                    .into_values()
            })
            .collect();
        let n = w.len() as f64;
        let mean = w.iter().sum::<f64>() / n;
        let sd = (w.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        // SE of an SD estimate from 20,000 normals: 0.3/√40000 = 0.0015.
        assert!((sd - 0.3).abs() < 0.01 && mean.abs() < 0.01, "{sd} {mean}");
        p.set("subject_condition_sd_log", 0.0).unwrap();
        let obs = Observer::new(p, &["L01".into()], &manifest(), 3, 0).unwrap();
        assert!(obs
            .subject("7")
            .condition_effect_log
            .values()
            .all(|w| *w == 0.0));
        // The subject effect's stream does not depend on it.
        let other = Observer::new(
            ObserverParams::new(ObserverKind::Thesis),
            &["L01".into()],
            &manifest(),
            3,
            0,
        )
        .unwrap();
        assert_eq!(obs.subject("7").effect_log, other.subject("7").effect_log);
    }

    #[test]
    fn interpolation_is_piecewise_linear_and_clamped() {
        let points = [(1.0, 3.0), (-1.0, 2.0), (3.0, 1.0), (3.0, 2.0)];
        assert_eq!(interpolated_mean_s(0.0, &points), Some(2.5));
        assert_eq!(interpolated_mean_s(2.0, &points), Some(2.25));
        assert_eq!(interpolated_mean_s(-5.0, &points), Some(2.0));
        assert_eq!(interpolated_mean_s(9.0, &points), Some(1.5));
        assert_eq!(interpolated_mean_s(1.0, &points), Some(3.0));
        assert_eq!(interpolated_mean_s(1.0, &[]), None);
    }

    #[test]
    fn search_times_are_right_skewed_and_above_the_floor() {
        let p = ObserverParams::new(ObserverKind::Thesis);
        let obs = Observer::new(p, &["L01".into()], &manifest(), 3, 0).unwrap();
        let mut s = obs.subject("01");
        let rts: Vec<f64> = (0..20_000)
            .map(|_| obs.trial(&mut s, "L01", Condition::ORIGINAL).search_time_s)
            .collect();
        let n = rts.len() as f64;
        let mean = rts.iter().sum::<f64>() / n;
        let sd = (rts.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
        let skew = rts.iter().map(|x| ((x - mean) / sd).powi(3)).sum::<f64>() / n;
        assert!(skew > 1.0, "skewness {skew}");
        assert!(rts.iter().all(|&r| r >= 0.25));
    }
}
