//! The words of every page around the trials — instructions, consent,
//! participant fields, target preview, break, pause and end — built once from the experiment,
//! so the lab window and the browser say the same thing.
//!
//! The experiment file gives the instructions, the consent text and the
//! preview's line; the rest is fixed here. The only texts that differ
//! between the lab and the browser are the pause's and the end's, because
//! what the subject can do there differs: in the lab the experimenter
//! quits with Q and resumes with `texsearch run --resume`, online the
//! page left fullscreen and the participant closes the tab. Feedback after
//! practice trials is worded by the trial machine (it knows the trial).
//!
//! ```
//! use texsearch::experiment::texts::{ScreenTexts, Medium};
//! # let experiment = texsearch::experiment::Experiment::read("experiments/texture-search.toml".as_ref()).unwrap();
//! let texts = ScreenTexts::new(&experiment, Medium::Lab);
//! assert!(texts.break_text.starts_with("Take a short break."));
//! ```

use super::definition::{Experiment, DEFAULT_PREVIEW_TEXT};
use super::flow::paragraphs;
use super::trial::SessionStatus;

/// Where the pages are shown: what the subject can do on the pause and end
/// pages depends on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Medium {
    /// The lab window (`texsearch run`).
    Lab,
    /// The browser (`texsearch serve`).
    Online,
}

/// The line under the consent text in the lab (online, the keys are buttons).
pub const CONSENT_KEYS_TEXT: &str =
    "A: I agree and take part.   D: I do not agree.   Up/Down: scroll.";

/// The lab's pause text (the experimenter reads it).
const LAB_PAUSE_TEXT: &str = "Paused.\n\n\
    Space: continue (the interrupted trial starts again at its dot).\n\n\
    Q: quit (texsearch run --resume continues the session later).";

/// The online pause text: leaving fullscreen paused the study.
const ONLINE_PAUSE_TEXT: &str = "The study is paused: the page left fullscreen.\n\n\
    Press the space bar to return to fullscreen and go on with the picture you were on. \
    Press Q to stop the study here.";

/// The lab's participant fields page: the experimenter asks them at the
/// terminal meanwhile.
const LAB_FIELDS_TEXT: &str = "Thank you.\n\n\
    The experimenter will now ask you a few questions; the experiment goes on after them.";

/// The online participant fields page's heading (the form follows).
const ONLINE_FIELDS_TEXT: &str = "About you";

/// The lab's end text, whatever the status: the window closes next.
const LAB_END_TEXT: &str = "The session is over. Thank you!\n\nPress any key to close.";

/// The break page's text, `min_s` the shortest break in seconds.
#[must_use]
pub fn break_text(min_s: f64) -> String {
    let wait = if min_s > 0.0 {
        format!(" (after at least {min_s:.0} s)")
    } else {
        String::new()
    };
    format!("Take a short break.\n\nWhen you are ready, click or press space to go on{wait}.")
}

/// Every page's words for one experiment and medium.
#[derive(Debug, Clone, PartialEq)]
pub struct ScreenTexts {
    /// The instructions, as the experiment file gives them.
    pub instructions: String,
    /// The consent text's paragraphs (empty: no consent page).
    pub consent: Vec<String>,
    /// The line under the target preview.
    pub preview: String,
    /// The break page.
    pub break_text: String,
    /// The pause page.
    pub pause: String,
    /// The participant fields page (lab: while the experimenter asks them;
    /// online: the form's heading).
    pub participant_fields: String,
    /// Where they are shown (the end page's words depend on it).
    pub medium: Medium,
}

impl ScreenTexts {
    /// The pages of `experiment` as shown in `medium`.
    #[must_use]
    pub fn new(experiment: &Experiment, medium: Medium) -> ScreenTexts {
        let d = &experiment.definition;
        ScreenTexts {
            instructions: d.instructions.text.clone(),
            consent: experiment
                .consent_text
                .as_deref()
                .map(paragraphs)
                .unwrap_or_default(),
            preview: d
                .preview
                .text
                .clone()
                .unwrap_or_else(|| DEFAULT_PREVIEW_TEXT.to_string()),
            break_text: break_text(d.breaks.min_s),
            pause: match medium {
                Medium::Lab => LAB_PAUSE_TEXT,
                Medium::Online => ONLINE_PAUSE_TEXT,
            }
            .to_string(),
            participant_fields: match medium {
                Medium::Lab => LAB_FIELDS_TEXT,
                Medium::Online => ONLINE_FIELDS_TEXT,
            }
            .to_string(),
            medium,
        }
    }

    /// The end page after a session that ended `status` (`None`: not
    /// known, as when a finished session is opened again).
    #[must_use]
    pub fn end(&self, status: Option<SessionStatus>) -> String {
        match (self.medium, status) {
            (Medium::Lab, _) => LAB_END_TEXT.into(),
            (Medium::Online, Some(SessionStatus::Aborted)) => {
                "You stopped the study. Thank you for your time.".into()
            }
            (Medium::Online, Some(SessionStatus::Declined)) => {
                "You did not agree to take part, so the study ends here and nothing was recorded.\n\n\
                 Thank you for your time; you may close this page."
                    .into()
            }
            (Medium::Online, _) => "The study is complete. Thank you!".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_break_names_its_shortest_length_only_when_there_is_one() {
        assert!(break_text(30.0).ends_with("go on (after at least 30 s)."));
        assert!(break_text(0.0).ends_with("go on."));
    }

    #[test]
    fn the_online_end_page_says_what_happened() {
        let experiment = Experiment::read(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/experiments/texture-search.toml"
        )))
        .unwrap();
        let online = ScreenTexts::new(&experiment, Medium::Online);
        assert!(online
            .end(Some(SessionStatus::Declined))
            .contains("nothing was recorded"));
        assert!(online.end(Some(SessionStatus::Aborted)).contains("stopped"));
        assert!(online
            .end(Some(SessionStatus::Complete))
            .contains("complete"));
        let lab = ScreenTexts::new(&experiment, Medium::Lab);
        assert_eq!(lab.end(Some(SessionStatus::Declined)), LAB_END_TEXT);
        assert_ne!(lab.pause, online.pause);
        assert_eq!(lab.break_text, online.break_text);
    }
}
