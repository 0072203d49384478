//! The observer model straight into memory: the trials a simulated
//! experiment would record, without a state machine or files.
//!
//! A power analysis simulates thousands of experiments; writing three
//! session files per subject for each would cost far more than the analysis.
//! [`simulate`] draws the same [`TrialDraw`]s in the same order as a pilot
//! session does (the same subject streams, trial by trial in presentation
//! order), applies the trial machine's own outcome rule (timeout, response
//! policy: [`trial_outcome`]) and returns [`Trials`] for
//! [`crate::analysis::analyze`]. A pilot session and this function give the
//! same `rt_s` for the same seed, which the tests check.

use std::path::PathBuf;

use super::observer::{Observer, TrialDraw};
use super::SimError;
use crate::analysis::data::{Source, Trials};
use crate::condition::Condition;
use crate::experiment::definition::{Experiment, TrialSettings};
use crate::experiment::schedule::{Schedule, SubjectId};
use crate::experiment::trial::{trial_outcome, Outcome};

/// The name standing for the data source in messages about simulated trials.
pub const SOURCE_NAME: &str = "<simulated>";

/// How a simulated trial ends under the experiment's trial settings, by
/// the trial machine's own rule ([`trial_outcome`]): `(hit, rt_s)`, `rt_s`
/// NaN on a timeout.
#[must_use]
pub fn outcome(draw: &TrialDraw, settings: &TrialSettings) -> (bool, f64) {
    let (outcome, ending_s) = trial_outcome(
        settings,
        draw.misclick_times_s.first().copied(),
        Some(draw.search_time_s),
    );
    (outcome == Outcome::Hit, ending_s.unwrap_or(f64::NAN))
}

/// The schedules of `subjects` (ids) in `experiment`, session 1, over `layouts`.
///
/// # Errors
/// A subject id that is not a label, or a schedule that cannot be built.
pub fn schedules(
    experiment: &Experiment,
    layouts: &[String],
    conditions: &[Condition],
    subjects: &[String],
) -> Result<Vec<Schedule>, SimError> {
    let d = &experiment.definition;
    subjects
        .iter()
        .map(|id| {
            let id: SubjectId = id.parse()?;
            Ok(Schedule::build(
                d.seed,
                &id,
                1,
                layouts,
                conditions,
                d.assignment,
            )?)
        })
        .collect()
}

/// Simulates one experiment: every subject of `schedules` runs its schedule
/// with `observer`; the trials as the analysis reads them.
#[must_use]
pub fn simulate(observer: &Observer, settings: &TrialSettings, schedules: &[Schedule]) -> Trials {
    let mut trials = Trials {
        files: vec![PathBuf::from(SOURCE_NAME)],
        ..Trials::default()
    };
    let mut layout_index = std::collections::HashMap::<&str, u32>::new();
    for (s, schedule) in schedules.iter().enumerate() {
        let mut subject = observer.subject(schedule.subject.as_str());
        trials.subject_ids.push(schedule.subject.to_string());
        for t in &schedule.trials {
            let draw = observer.trial(&mut subject, &t.layout, t.condition);
            let (hit, rt_s) = outcome(&draw, settings);
            let next = layout_index.len() as u32;
            let l = *layout_index.entry(t.layout.as_str()).or_insert_with(|| {
                trials.layout_ids.push(t.layout.clone());
                next
            });
            push(&mut trials, s as u32, l, t.condition, rt_s, hit);
        }
    }
    trials
}

fn push(
    trials: &mut Trials,
    subject: u32,
    layout: u32,
    condition: Condition,
    rt_s: f64,
    hit: bool,
) {
    let line = trials.subject.len() as u64 + 2;
    trials.subject.push(subject);
    trials.layout.push(layout);
    trials.condition.push(condition);
    trials.rt_s.push(rt_s);
    trials.hit.push(hit);
    trials.source.push(Source { file: 0, line });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiment::definition::ResponsePolicy;

    fn draw(search_time_s: f64, misclicks: &[f64]) -> TrialDraw {
        TrialDraw {
            search_time_s,
            misclick_times_s: misclicks.to_vec(),
            calibration_miss: false,
            calibration_s: 0.5,
        }
    }

    #[test]
    fn outcomes_follow_the_response_policy_and_the_timeout() {
        let mut s = TrialSettings {
            timeout_s: 10.0,
            ..TrialSettings::default()
        };
        assert_eq!(outcome(&draw(2.0, &[0.5]), &s), (true, 2.0));
        let (hit, rt) = outcome(&draw(12.0, &[]), &s);
        assert!(!hit && rt.is_nan());
        s.response = ResponsePolicy::FirstClick;
        assert_eq!(outcome(&draw(2.0, &[0.5, 1.0]), &s), (false, 0.5));
        assert_eq!(outcome(&draw(2.0, &[]), &s), (true, 2.0));
    }
}
