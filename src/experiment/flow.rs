//! The session flow around the trials: consent, instructions, target
//! preview, practice with feedback, breaks, end — what the
//! [`TrialMachine`](super::trial::TrialMachine) runs besides the trials
//! themselves, and the measures taken from cursor paths.
//!
//! One machine runs the whole session, with no window in it; the
//! presenter, the simulated observers and the online server all drive it
//! with the same events (frame presented at t, click at x,y,t, key at t,
//! cursor moved) and carry out the same actions, so no rule is written
//! twice. The order of screens:
//!
//! ```text
//! consent (A agrees, D declines → status declined, nothing kept but that)
//!   → participant fields (asked by the driver; skipped without fields,
//!     or once given in an earlier run)
//!   → instructions
//!   → preview (show = "once": the experiment's image, or a layout's target)
//!   → per trial, practice trials first:
//!       [preview (show = "every-trial")] → calibration dot → stimulus
//!       → [feedback, practice trials only]
//!       → [break, after every `every_trials` main trials, never after the last]
//!   → end
//! ```
//!
//! Escape pauses from any screen but consent, the participant fields and
//! end; continuing restarts
//! an interrupted trial at its calibration dot and re-shows any other
//! screen. A resumed session skips consent once given and practice once
//! finished.
//!
//! [`FlowPlan`] is what the machine needs to know of the experiment file;
//! [`FlowPlan::from_definition`] builds it.

use serde::{Deserialize, Serialize};

use super::definition::{Definition, PreviewShow};
use super::texts::{fill, FeedbackWords};

/// Cursor displacement from the start point (stimulus pixels) that counts
/// as the start of a movement: more than sensor jitter, less than any
/// deliberate move.
pub const MOVEMENT_THRESHOLD_PX: f64 = 2.0;

/// What the trial machine runs besides the trials.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FlowPlan {
    /// Paragraphs of the consent text; empty: no consent page.
    pub consent_paragraphs: usize,
    /// Whether the session waits for the participant fields (after consent,
    /// or first without one): the experiment has `[participant] fields`.
    pub participant_fields: bool,
    /// When the target preview is shown.
    pub preview: PreviewShow,
    /// With `once`: the layout whose target is shown (the first trial's if `None`).
    pub preview_layout: Option<String>,
    /// With `once`: the experiment's own preview image (`[preview] image`
    /// as written), shown instead of a layout's target.
    pub preview_image: Option<String>,
    /// Feedback after practice trials.
    pub feedback: bool,
    /// Its words (`[texts]`).
    pub feedback_words: FeedbackWords,
    /// A break after every this many main trials (0: none).
    pub break_every_trials: usize,
    /// A break can be ended this long after its onset, nanoseconds.
    pub break_min_ns: u64,
}

impl FlowPlan {
    /// The plan an experiment file asks for; `consent_paragraphs` from the
    /// consent text when there is one.
    #[must_use]
    pub fn from_definition(d: &Definition, consent_text: Option<&str>) -> FlowPlan {
        FlowPlan {
            consent_paragraphs: consent_text.map_or(0, |t| paragraphs(t).len()),
            participant_fields: !d.participant.fields.is_empty(),
            preview: d.preview.show,
            preview_layout: d.preview.layout.clone(),
            preview_image: d
                .preview
                .image
                .as_ref()
                .map(|p| p.to_string_lossy().into_owned()),
            feedback: d.practice.feedback,
            feedback_words: FeedbackWords::new(&d.texts),
            break_every_trials: d.breaks.every_trials,
            break_min_ns: (d.breaks.min_s * 1e9).round() as u64,
        }
    }
}

/// The paragraphs of a text: separated by blank lines, each with its line
/// breaks as spaces, empty ones dropped.
#[must_use]
pub fn paragraphs(text: &str) -> Vec<String> {
    text.replace("\r\n", "\n")
        .split("\n\n")
        .map(|p| p.split_whitespace().collect::<Vec<_>>().join(" "))
        .filter(|p| !p.is_empty())
        .collect()
}

/// The text of the feedback screen after a practice trial, in `words`
/// (the experiment's `[texts]`; `{rt_s}` is the search time, seconds to
/// one decimal).
#[must_use]
pub fn feedback_text(
    rt_s: Option<f64>,
    hit: bool,
    last_practice: bool,
    words: &FeedbackWords,
) -> String {
    let how = match (hit, rt_s) {
        (true, Some(rt)) => fill(&words.hit, &[("rt_s", &format!("{rt:.1}"))]),
        (false, Some(_)) => words.miss.clone(),
        (_, None) => words.timeout.clone(),
    };
    let next = if last_practice {
        &words.last
    } else {
        &words.next
    };
    format!("{how}\n\n{next}\n\n{}", words.go_on)
}

/// Which screen a cursor sample was taken on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CursorScreen {
    /// The calibration dot.
    Calibration,
    /// The stimulus.
    Stimulus,
}

impl CursorScreen {
    /// The name written in the cursor file.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            CursorScreen::Calibration => "calibration",
            CursorScreen::Stimulus => "stimulus",
        }
    }
}

/// One cursor position as the window reported it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CursorSample {
    /// The screen it was on.
    pub screen: CursorScreen,
    /// Seconds since that screen's onset.
    pub t_s: f64,
    /// Stimulus pixels (may be outside the image).
    pub x_px: f64,
    /// Stimulus pixels.
    pub y_px: f64,
}

/// Movement measures of one stimulus presentation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathMeasures {
    /// First sample more than [`MOVEMENT_THRESHOLD_PX`] from the start, seconds after onset.
    pub movement_onset_s: Option<f64>,
    /// Length of the path start → samples → end, stimulus pixels.
    pub path_length_px: Option<f64>,
    /// Straight-line distance start → end over the path length; `None` for a
    /// path of length 0.
    pub path_efficiency: Option<f64>,
}

/// The measures of a path that starts at `start` (where the cursor was at
/// stimulus onset), passes through `samples` (stimulus screen, in time
/// order) and ends at `end` (the ending click, or the last position on a
/// timeout). All in stimulus pixels.
#[must_use]
pub fn path_measures(
    start: Option<(f64, f64)>,
    samples: &[CursorSample],
    end: Option<(f64, f64)>,
) -> PathMeasures {
    let points: Vec<(f64, f64)> = samples
        .iter()
        .filter(|s| s.screen == CursorScreen::Stimulus)
        .map(|s| (s.x_px, s.y_px))
        .chain(end)
        .collect();
    let Some(start) = start.or_else(|| points.first().copied()) else {
        return PathMeasures::default();
    };
    let movement_onset_s = samples
        .iter()
        .filter(|s| s.screen == CursorScreen::Stimulus)
        .find(|s| (s.x_px - start.0).hypot(s.y_px - start.1) > MOVEMENT_THRESHOLD_PX)
        .map(|s| s.t_s);
    let mut length = 0.0;
    let mut at = start;
    for &p in &points {
        length += (p.0 - at.0).hypot(p.1 - at.1);
        at = p;
    }
    let straight = (at.0 - start.0).hypot(at.1 - start.1);
    PathMeasures {
        movement_onset_s,
        path_length_px: Some(length),
        path_efficiency: (length > 0.0).then(|| straight / length),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(t_s: f64, x_px: f64, y_px: f64) -> CursorSample {
        CursorSample {
            screen: CursorScreen::Stimulus,
            t_s,
            x_px,
            y_px,
        }
    }

    #[test]
    fn a_straight_path_is_fully_efficient_and_a_detour_is_not() {
        let m = path_measures(
            Some((0.0, 0.0)),
            &[s(0.1, 1.0, 0.0), s(0.2, 3.0, 0.0)],
            Some((4.0, 0.0)),
        );
        assert_eq!(m.path_length_px, Some(4.0));
        assert_eq!(m.path_efficiency, Some(1.0));
        // The 1-px move is within the threshold; the 3-px one is not.
        assert_eq!(m.movement_onset_s, Some(0.2));
        // Out 3 px up and back down to the target 4 px along: 3 + 5 = 8.
        let m = path_measures(Some((0.0, 0.0)), &[s(0.1, 0.0, 3.0)], Some((4.0, 0.0)));
        assert_eq!(m.path_length_px, Some(8.0));
        assert_eq!(m.path_efficiency, Some(0.5));
    }

    #[test]
    fn no_movement_gives_no_onset_and_no_efficiency() {
        let m = path_measures(Some((5.0, 5.0)), &[], Some((5.0, 5.0)));
        assert_eq!(m.movement_onset_s, None);
        assert_eq!(m.path_length_px, Some(0.0));
        assert_eq!(m.path_efficiency, None);
        assert_eq!(path_measures(None, &[], None), PathMeasures::default());
    }

    #[test]
    fn paragraphs_split_at_blank_lines() {
        assert_eq!(paragraphs("a\nb\r\n\r\nc\n\n\n"), vec!["a b", "c"]);
        let english = FeedbackWords::default();
        assert_eq!(
            feedback_text(Some(2.14), true, false, &english),
            "Found in 2.1 s.\n\nNext: another practice picture.\n\nClick or press space to go on."
        );
        let german = FeedbackWords {
            hit: "Gefunden in {rt_s} s.".into(),
            ..english
        };
        assert!(feedback_text(Some(2.14), true, true, &german).starts_with("Gefunden in 2.1 s."));
    }
}
