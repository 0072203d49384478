//! The words of every page around the trials — instructions, consent,
//! participant fields, target preview, practice feedback, break, pause,
//! end and the online buttons — built once from the experiment, so the lab
//! window and the browser say the same thing.
//!
//! The experiment file gives the instructions, the consent text (Markdown,
//! see [`super::markdown`]) and, in its optional `[texts]` table
//! ([`TextSettings`]), any of the other words; a key left out keeps its
//! English default ([`TEXT_KEYS`]). The only texts that differ between the
//! lab and the browser are the pause's, the end's and the participant
//! fields' page, because what the subject can do there differs: in the lab
//! the experimenter quits with Q and resumes with `texsearch run --resume`,
//! online the page left fullscreen and the participant closes the tab.
//! Feedback after practice trials is worded by the trial machine (it knows
//! the trial) from [`FeedbackWords`]. The browser page's own words — its
//! start and loading pages, connection notices and refusals, shown before
//! or without a screen from the server — are [`ClientWords`], written into
//! the page when it is served; the online form's notices are
//! [`FormWords`].
//!
//! ```
//! use texsearch::experiment::texts::{ScreenTexts, Medium};
//! # let experiment = texsearch::experiment::Experiment::read("experiments/texture-search.toml".as_ref()).unwrap();
//! let texts = ScreenTexts::new(&experiment, Medium::Lab);
//! assert!(texts.break_text.starts_with("Take a short break."));
//! ```

use serde::{Deserialize, Serialize};

use super::definition::{Experiment, DEFAULT_PREVIEW_TEXT};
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

/// The break page's default; without its part in brackets when the break
/// has no shortest length.
pub const BREAK_TEXT: &str = "Take a short break.\n\n\
    When you are ready, click or press space to go on (after at least {min_s} s).";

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

/// The lab's end text, whatever the status: the window closes next.
const LAB_END_TEXT: &str = "The session is over. Thank you!\n\nPress any key to close.";

/// The online end text after consent was declined.
const DECLINE_TEXT: &str =
    "You did not agree to take part, so the study ends here and nothing was recorded.\n\n\
     Thank you for your time; you may close this page.";

/// The online start page's text.
const START_TEXT: &str = "This study runs in fullscreen. Please use a computer with a mouse, \
    close other tabs and keep this window open until the end.";

/// The online page of a screen too small for the stimuli at native size.
const SCREENED_OUT_TEXT: &str = "The screen is {screen_width_px}×{screen_height_px} px, \
    smaller than the {stimulus_width_px}×{stimulus_height_px} px pictures of this study. \
    Use a larger screen, or a fullscreen window.";

/// Longest text of one `[texts]` key, characters.
pub const MAX_TEXT_CHARS: usize = 2_000;

/// `[texts]`: the words of the pages around the trials, so that a study
/// runs in its participants' language. Every key is optional; an absent
/// one keeps its English default ([`TEXT_KEYS`]).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TextSettings {
    /// The break page (lab and online). Default: today's English, naming the shortest break when there is one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub r#break: Option<String>,
    /// The break page's heading (online).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub break_title: Option<String>,
    /// Feedback after a practice trial whose click hit the target.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_hit: Option<String>,
    /// Feedback after a practice click that missed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_miss: Option<String>,
    /// Feedback after a practice trial that timed out.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_timeout: Option<String>,
    /// Feedback's second line when more practice follows.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_next: Option<String>,
    /// Feedback's second line after the last practice trial.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_last: Option<String>,
    /// Feedback's last line.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_go_on: Option<String>,
    /// The feedback page's heading (online).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feedback_title: Option<String>,
    /// The line under the target preview (the same as `[preview] text`; give one of them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub preview: Option<String>,
    /// The lab's pause page (the experimenter reads it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pause_lab: Option<String>,
    /// The online pause page (the page left fullscreen).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pause_online: Option<String>,
    /// The online pause page's heading.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pause_title: Option<String>,
    /// The lab's end page.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_lab: Option<String>,
    /// The online end page of a completed session.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_online: Option<String>,
    /// The online end page after the participant stopped (Q on the pause).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub end_stopped: Option<String>,
    /// The online end page after consent was declined.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub decline: Option<String>,
    /// The lab's page while the experimenter asks the participant fields.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fields_lab: Option<String>,
    /// The online participant form's heading.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fields_title: Option<String>,
    /// Shown after an optional field's name on the online form.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field_optional: Option<String>,
    /// The online consent page's heading.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub consent_title: Option<String>,
    /// The line under the consent text in the lab.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub consent_keys_lab: Option<String>,
    /// Online consent button that agrees (sends A).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_agree: Option<String>,
    /// Online consent button that declines (sends D).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_decline: Option<String>,
    /// Online consent button that scrolls back (sends Up).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_back: Option<String>,
    /// Online consent button that scrolls on (sends Down).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_more: Option<String>,
    /// Online pause button that goes on (sends space).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_go_on: Option<String>,
    /// Online pause button that stops the study (sends Q).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_stop: Option<String>,
    /// The online participant form's submit button.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_submit: Option<String>,
    /// The link to the study's completion, decline or screen-out address.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_link: Option<String>,
    /// The online page's title and the start page's heading.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub page_title: Option<String>,
    /// The online start page, above its button.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub start: Option<String>,
    /// The online start page's button.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub button_start: Option<String>,
    /// The online page while the pictures load.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub loading: Option<String>,
    /// The online notice while the server cannot be reached to open the session.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub connection_retrying: Option<String>,
    /// The online notice while answers cannot be sent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub connection_lost: Option<String>,
    /// The online page of a screen too small for the stimuli.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub screened_out: Option<String>,
    /// The online page of a second tab or window of the same participant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub other_tab: Option<String>,
    /// The online page of a recruitment id that enrolled already.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub enrolled_already: Option<String>,
    /// The online page of a link the study does not know.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unknown_link: Option<String>,
    /// The online page opened without a study link.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_link: Option<String>,
    /// The online page when the pictures could not be loaded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub images_failed: Option<String>,
    /// The online page when the study stopped because of an error.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The online page when the participant's records reached the study's limit.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub over_budget: Option<String>,
    /// The online form's notice of a required field left empty.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field_missing: Option<String>,
    /// The online form's notice of a value that does not fit its field.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub field_invalid: Option<String>,
    /// The language of these texts, as a BCP 47 tag (`de`, `pt-BR`): the
    /// online page's `lang`, so that the browser reads, hyphenates and
    /// offers to translate it as what it is.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub language: Option<String>,
}

/// One key of `[texts]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TextKey {
    /// Its name in the table.
    pub name: &'static str,
    /// `texts.` and its name, as errors name it.
    pub key: &'static str,
    /// Its English default (`break`'s loses its part in brackets when
    /// `breaks.min_s` is 0).
    pub default: &'static str,
    /// The placeholders it may hold, written `{name}`.
    pub placeholders: &'static [&'static str],
}

/// How many keys `[texts]` has.
pub const TEXT_KEY_COUNT: usize = 47;

/// Every key of `[texts]`, in the order of [`TextSettings::values`].
pub const TEXT_KEYS: [TextKey; TEXT_KEY_COUNT] = [
    TextKey {
        name: "break",
        key: "texts.break",
        default: BREAK_TEXT,
        placeholders: &["min_s"],
    },
    TextKey {
        name: "break_title",
        key: "texts.break_title",
        default: "Break",
        placeholders: &[],
    },
    TextKey {
        name: "feedback_hit",
        key: "texts.feedback_hit",
        default: "Found in {rt_s} s.",
        placeholders: &["rt_s"],
    },
    TextKey {
        name: "feedback_miss",
        key: "texts.feedback_miss",
        default: "That click missed the target.",
        placeholders: &[],
    },
    TextKey {
        name: "feedback_timeout",
        key: "texts.feedback_timeout",
        default: "Time is up: the target was not found.",
        placeholders: &[],
    },
    TextKey {
        name: "feedback_next",
        key: "texts.feedback_next",
        default: "Next: another practice picture.",
        placeholders: &[],
    },
    TextKey {
        name: "feedback_last",
        key: "texts.feedback_last",
        default: "That was the last practice picture; the experiment starts now.",
        placeholders: &[],
    },
    TextKey {
        name: "feedback_go_on",
        key: "texts.feedback_go_on",
        default: "Click or press space to go on.",
        placeholders: &[],
    },
    TextKey {
        name: "feedback_title",
        key: "texts.feedback_title",
        default: "Practice",
        placeholders: &[],
    },
    TextKey {
        name: "preview",
        key: "texts.preview",
        default: DEFAULT_PREVIEW_TEXT,
        placeholders: &[],
    },
    TextKey {
        name: "pause_lab",
        key: "texts.pause_lab",
        default: LAB_PAUSE_TEXT,
        placeholders: &[],
    },
    TextKey {
        name: "pause_online",
        key: "texts.pause_online",
        default: ONLINE_PAUSE_TEXT,
        placeholders: &[],
    },
    TextKey {
        name: "pause_title",
        key: "texts.pause_title",
        default: "Paused",
        placeholders: &[],
    },
    TextKey {
        name: "end_lab",
        key: "texts.end_lab",
        default: LAB_END_TEXT,
        placeholders: &[],
    },
    TextKey {
        name: "end_online",
        key: "texts.end_online",
        default: "The study is complete. Thank you!",
        placeholders: &[],
    },
    TextKey {
        name: "end_stopped",
        key: "texts.end_stopped",
        default: "You stopped the study. Thank you for your time.",
        placeholders: &[],
    },
    TextKey {
        name: "decline",
        key: "texts.decline",
        default: DECLINE_TEXT,
        placeholders: &[],
    },
    TextKey {
        name: "fields_lab",
        key: "texts.fields_lab",
        default: LAB_FIELDS_TEXT,
        placeholders: &[],
    },
    TextKey {
        name: "fields_title",
        key: "texts.fields_title",
        default: "About you",
        placeholders: &[],
    },
    TextKey {
        name: "field_optional",
        key: "texts.field_optional",
        default: "(optional)",
        placeholders: &[],
    },
    TextKey {
        name: "consent_title",
        key: "texts.consent_title",
        default: "Consent",
        placeholders: &[],
    },
    TextKey {
        name: "consent_keys_lab",
        key: "texts.consent_keys_lab",
        default: CONSENT_KEYS_TEXT,
        placeholders: &[],
    },
    TextKey {
        name: "button_agree",
        key: "texts.button_agree",
        default: "I agree and take part (A)",
        placeholders: &[],
    },
    TextKey {
        name: "button_decline",
        key: "texts.button_decline",
        default: "I do not agree (D)",
        placeholders: &[],
    },
    TextKey {
        name: "button_back",
        key: "texts.button_back",
        default: "Back (Up)",
        placeholders: &[],
    },
    TextKey {
        name: "button_more",
        key: "texts.button_more",
        default: "More (Down)",
        placeholders: &[],
    },
    TextKey {
        name: "button_go_on",
        key: "texts.button_go_on",
        default: "Go on (space)",
        placeholders: &[],
    },
    TextKey {
        name: "button_stop",
        key: "texts.button_stop",
        default: "Stop the study (Q)",
        placeholders: &[],
    },
    TextKey {
        name: "button_submit",
        key: "texts.button_submit",
        default: "Continue",
        placeholders: &[],
    },
    TextKey {
        name: "button_link",
        key: "texts.button_link",
        default: "Continue",
        placeholders: &[],
    },
    TextKey {
        name: "page_title",
        key: "texts.page_title",
        default: "Visual search study",
        placeholders: &[],
    },
    TextKey {
        name: "start",
        key: "texts.start",
        default: START_TEXT,
        placeholders: &[],
    },
    TextKey {
        name: "button_start",
        key: "texts.button_start",
        default: "Start",
        placeholders: &[],
    },
    TextKey {
        name: "loading",
        key: "texts.loading",
        default: "Loading the pictures…",
        placeholders: &[],
    },
    TextKey {
        name: "connection_retrying",
        key: "texts.connection_retrying",
        default: "No connection to the study server; trying again…",
        placeholders: &[],
    },
    TextKey {
        name: "connection_lost",
        key: "texts.connection_lost",
        default: "Connection lost; your answers are kept and will be sent…",
        placeholders: &[],
    },
    TextKey {
        name: "screened_out",
        key: "texts.screened_out",
        default: SCREENED_OUT_TEXT,
        placeholders: &["screen_width_px", "screen_height_px", "stimulus_width_px", "stimulus_height_px"],
    },
    TextKey {
        name: "other_tab",
        key: "texts.other_tab",
        default: "This study is open in another tab or window; go on there (or close it, wait ten seconds and reload).",
        placeholders: &[],
    },
    TextKey {
        name: "enrolled_already",
        key: "texts.enrolled_already",
        default: "You are enrolled already; continue with the link of your first enrolment (the same browser keeps it).",
        placeholders: &[],
    },
    TextKey {
        name: "unknown_link",
        key: "texts.unknown_link",
        default: "This link is not valid for this study.",
        placeholders: &[],
    },
    TextKey {
        name: "no_link",
        key: "texts.no_link",
        default: "This page needs a study link.",
        placeholders: &[],
    },
    TextKey {
        name: "images_failed",
        key: "texts.images_failed",
        default: "The pictures could not be loaded ({reason}). Please reload the page.",
        placeholders: &["reason"],
    },
    TextKey {
        name: "error",
        key: "texts.error",
        default: "The study stopped because of an error.",
        placeholders: &[],
    },
    TextKey {
        name: "over_budget",
        key: "texts.over_budget",
        default: "This study records a limited amount of each participant's answers, and yours are there; nothing more can be recorded.",
        placeholders: &[],
    },
    TextKey {
        name: "field_missing",
        key: "texts.field_missing",
        default: "{field}: please give a value",
        placeholders: &["field"],
    },
    TextKey {
        name: "field_invalid",
        key: "texts.field_invalid",
        default: "{field}: {reason}",
        placeholders: &["field", "reason"],
    },
    TextKey {
        name: "language",
        key: "texts.language",
        default: "en",
        placeholders: &[],
    },
];

impl TextSettings {
    /// Whether no key is given.
    #[must_use]
    pub fn is_default(&self) -> bool {
        *self == TextSettings::default()
    }

    /// The value of every key, in the order of [`TEXT_KEYS`].
    #[must_use]
    pub fn values(&self) -> [Option<&str>; TEXT_KEY_COUNT] {
        [
            self.r#break.as_deref(),
            self.break_title.as_deref(),
            self.feedback_hit.as_deref(),
            self.feedback_miss.as_deref(),
            self.feedback_timeout.as_deref(),
            self.feedback_next.as_deref(),
            self.feedback_last.as_deref(),
            self.feedback_go_on.as_deref(),
            self.feedback_title.as_deref(),
            self.preview.as_deref(),
            self.pause_lab.as_deref(),
            self.pause_online.as_deref(),
            self.pause_title.as_deref(),
            self.end_lab.as_deref(),
            self.end_online.as_deref(),
            self.end_stopped.as_deref(),
            self.decline.as_deref(),
            self.fields_lab.as_deref(),
            self.fields_title.as_deref(),
            self.field_optional.as_deref(),
            self.consent_title.as_deref(),
            self.consent_keys_lab.as_deref(),
            self.button_agree.as_deref(),
            self.button_decline.as_deref(),
            self.button_back.as_deref(),
            self.button_more.as_deref(),
            self.button_go_on.as_deref(),
            self.button_stop.as_deref(),
            self.button_submit.as_deref(),
            self.button_link.as_deref(),
            self.page_title.as_deref(),
            self.start.as_deref(),
            self.button_start.as_deref(),
            self.loading.as_deref(),
            self.connection_retrying.as_deref(),
            self.connection_lost.as_deref(),
            self.screened_out.as_deref(),
            self.other_tab.as_deref(),
            self.enrolled_already.as_deref(),
            self.unknown_link.as_deref(),
            self.no_link.as_deref(),
            self.images_failed.as_deref(),
            self.error.as_deref(),
            self.over_budget.as_deref(),
            self.field_missing.as_deref(),
            self.field_invalid.as_deref(),
            self.language.as_deref(),
        ]
    }
}

/// `template` with each `{name}` of `values` replaced by its value.
#[must_use]
pub fn fill(template: &str, values: &[(&str, &str)]) -> String {
    values
        .iter()
        .fold(template.to_string(), |t, (name, value)| {
            t.replace(&format!("{{{name}}}"), value)
        })
}

/// The placeholders `{name}` written in `text`, in order.
fn placeholders_in(text: &str) -> Vec<&str> {
    let mut found = Vec::new();
    let mut rest = text;
    while let Some(open) = rest.find('{') {
        let after = &rest[open + 1..];
        let Some(close) = after.find('}') else { break };
        found.push(&after[..close]);
        rest = &after[close + 1..];
    }
    found
}

/// Checks a `[texts]` table: every text non-empty, at most
/// [`MAX_TEXT_CHARS`] characters, with no placeholder its key does not
/// have, and `preview` not given twice. Returns the key and what was
/// expected.
pub fn check_texts(
    texts: &TextSettings,
    preview_text: Option<&str>,
) -> Result<(), (&'static str, String)> {
    for (key, value) in TEXT_KEYS.iter().zip(texts.values()) {
        let Some(value) = value else { continue };
        if value.trim().is_empty() {
            return Err((
                key.key,
                "expected text (leave the key out for the default)".into(),
            ));
        }
        let chars = value.chars().count();
        if chars > MAX_TEXT_CHARS {
            return Err((
                key.key,
                format!("{chars} characters: expected at most {MAX_TEXT_CHARS}"),
            ));
        }
        if let Some(bad) = placeholders_in(value)
            .into_iter()
            .find(|p| !key.placeholders.contains(p))
        {
            let allowed = if key.placeholders.is_empty() {
                "this text has no placeholders".to_string()
            } else {
                let names: Vec<String> = key
                    .placeholders
                    .iter()
                    .map(|p| format!("{{{p}}}"))
                    .collect();
                format!("expected only {}", names.join(", "))
            };
            return Err((
                key.key,
                format!("{{{bad}}}: unknown placeholder; {allowed}"),
            ));
        }
    }
    if let Some(tag) = &texts.language {
        if !is_language_tag(tag) {
            return Err((
                "texts.language",
                format!("{tag:?}: expected a language tag such as \"de\" or \"pt-BR\""),
            ));
        }
    }
    if texts.preview.is_some() && preview_text.is_some() {
        return Err((
            "texts.preview",
            "give texts.preview or preview.text, not both".into(),
        ));
    }
    Ok(())
}

/// Whether `tag` has the shape of a BCP 47 language tag: a primary
/// language of 2–8 letters, then subtags of 1–8 letters or digits, joined
/// by `-`.
fn is_language_tag(tag: &str) -> bool {
    let mut parts = tag.split('-');
    let primary = parts.next().unwrap_or("");
    (2..=8).contains(&primary.len())
        && primary.chars().all(|c| c.is_ascii_alphabetic())
        && parts.all(|p| (1..=8).contains(&p.len()) && p.chars().all(|c| c.is_ascii_alphanumeric()))
}

/// The text of `key` (a name of [`TEXT_KEYS`]): the experiment's, or the
/// default.
fn text_of<'a>(texts: &'a TextSettings, name: &str) -> &'a str {
    let i = TEXT_KEYS
        .iter()
        .position(|k| k.name == name)
        .expect("a key of TEXT_KEYS");
    texts.values()[i].unwrap_or(TEXT_KEYS[i].default)
}

/// The break page's text, `min_s` the shortest break in seconds.
#[must_use]
pub fn break_text(texts: &TextSettings, min_s: f64) -> String {
    let seconds = format!("{min_s:.0}");
    match &texts.r#break {
        Some(own) => fill(own, &[("min_s", &seconds)]),
        None if min_s > 0.0 => fill(BREAK_TEXT, &[("min_s", &seconds)]),
        None => BREAK_TEXT
            .replace(" (after at least {min_s} s)", "")
            .to_string(),
    }
}

/// The words of the feedback after a practice trial, which the trial
/// machine puts together ([`super::flow::feedback_text`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FeedbackWords {
    /// After a hit; `{rt_s}` is the search time in seconds, one decimal.
    pub hit: String,
    /// After a miss.
    pub miss: String,
    /// After a timeout.
    pub timeout: String,
    /// When more practice follows.
    pub next: String,
    /// After the last practice trial.
    pub last: String,
    /// The last line.
    pub go_on: String,
}

impl FeedbackWords {
    /// The words `[texts]` gives, English where it gives none.
    #[must_use]
    pub fn new(texts: &TextSettings) -> FeedbackWords {
        let t = |name| text_of(texts, name).to_string();
        FeedbackWords {
            hit: t("feedback_hit"),
            miss: t("feedback_miss"),
            timeout: t("feedback_timeout"),
            next: t("feedback_next"),
            last: t("feedback_last"),
            go_on: t("feedback_go_on"),
        }
    }
}

impl Default for FeedbackWords {
    fn default() -> Self {
        FeedbackWords::new(&TextSettings::default())
    }
}

/// The labels of the online pages' buttons and link.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ButtonLabels {
    /// Consent: agree (A).
    pub agree: String,
    /// Consent: decline (D).
    pub decline: String,
    /// Consent: scroll back (Up).
    pub back: String,
    /// Consent: scroll on (Down).
    pub more: String,
    /// Pause: go on (space).
    pub go_on: String,
    /// Pause: stop (Q).
    pub stop: String,
    /// The participant form's submit button.
    pub submit: String,
    /// The link to the study's outcome address.
    pub link: String,
}

/// The words the browser page holds of its own: those it shows before
/// the server is asked (start, loading), while the server cannot be
/// reached, and when a request is refused. They come with the page
/// itself (the server writes them into it), so that none of them waits for
/// an answer.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClientWords {
    /// The page's language (`<html lang>`).
    pub language: String,
    /// The page's title and the start page's heading.
    pub page_title: String,
    /// The start page's paragraphs.
    pub start: Vec<String>,
    /// The start page's button.
    pub button_start: String,
    /// The page while the pictures load.
    pub loading: String,
    /// The notice while the server cannot be reached to open the session.
    pub connection_retrying: String,
    /// The notice while answers cannot be sent.
    pub connection_lost: String,
    /// A screen too small for the stimuli; the page fills in
    /// `{screen_width_px}`, `{screen_height_px}`, `{stimulus_width_px}` and
    /// `{stimulus_height_px}` from the refusal.
    pub screened_out: String,
    /// The label of the link to the study's screen-out address.
    pub button_link: String,
    /// A second tab or window of the same participant.
    pub other_tab: String,
    /// A recruitment id that enrolled already.
    pub enrolled_already: String,
    /// A link the study does not know.
    pub unknown_link: String,
    /// The page opened without a study link.
    pub no_link: String,
    /// The pictures could not be loaded; the page fills in `{reason}`.
    pub images_failed: String,
    /// Any other refusal.
    pub error: String,
    /// The participant's records reached the study's limit.
    pub over_budget: String,
}

impl ClientWords {
    /// The words `[texts]` gives, English where it gives none.
    #[must_use]
    pub fn new(texts: &TextSettings) -> ClientWords {
        let t = |name| text_of(texts, name).to_string();
        ClientWords {
            language: t("language"),
            page_title: t("page_title"),
            start: super::flow::paragraphs(text_of(texts, "start")),
            button_start: t("button_start"),
            loading: t("loading"),
            connection_retrying: t("connection_retrying"),
            connection_lost: t("connection_lost"),
            screened_out: t("screened_out"),
            button_link: t("button_link"),
            other_tab: t("other_tab"),
            enrolled_already: t("enrolled_already"),
            unknown_link: t("unknown_link"),
            no_link: t("no_link"),
            images_failed: t("images_failed"),
            error: t("error"),
            over_budget: t("over_budget"),
        }
    }
}

/// The online form's notices of a value it refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FormWords {
    /// A required field left empty; `{field}` is its name.
    pub missing: String,
    /// A value that does not fit; `{field}` is its name, `{reason}` what
    /// was expected.
    pub invalid: String,
}

impl FormWords {
    /// The words `[texts]` gives, English where it gives none.
    #[must_use]
    pub fn new(texts: &TextSettings) -> FormWords {
        FormWords {
            missing: text_of(texts, "field_missing").to_string(),
            invalid: text_of(texts, "field_invalid").to_string(),
        }
    }
}

/// Every page's words for one experiment and medium.
#[derive(Debug, Clone, PartialEq)]
pub struct ScreenTexts {
    /// The instructions, as the experiment file gives them.
    pub instructions: String,
    /// The consent text's parts, separated by blank lines, as written
    /// (Markdown, line breaks kept): the unit the consent page scrolls by
    /// (empty: no consent page).
    pub consent: Vec<String>,
    /// The consent page's heading (online).
    pub consent_title: String,
    /// The line under the consent text (lab).
    pub consent_keys: String,
    /// The line under the target preview.
    pub preview: String,
    /// The break page.
    pub break_text: String,
    /// The break page's heading (online).
    pub break_title: String,
    /// The feedback page's heading (online).
    pub feedback_title: String,
    /// The pause page.
    pub pause: String,
    /// The pause page's heading (online).
    pub pause_title: String,
    /// The participant fields page (lab: while the experimenter asks them;
    /// online: the form's heading).
    pub participant_fields: String,
    /// Shown after an optional field's name (online form).
    pub field_optional: String,
    /// The online form's notices of a refused value.
    pub form: FormWords,
    /// The online buttons.
    pub buttons: ButtonLabels,
    /// Where they are shown (the end page's words depend on it).
    pub medium: Medium,
    /// The lab's end page ([`ScreenTexts::end`] picks the end page).
    pub end_lab: String,
    /// The online end page of a completed session.
    pub end_online: String,
    /// The online end page after the participant stopped.
    pub end_stopped: String,
    /// The online end page after consent was declined.
    pub decline: String,
}

/// The parts of a consent text: separated by blank lines, each as written,
/// empty ones dropped (as many as [`super::flow::paragraphs`] finds).
#[must_use]
pub fn consent_parts(text: &str) -> Vec<String> {
    text.replace("\r\n", "\n")
        .split("\n\n")
        .map(|p| p.trim_matches('\n').to_string())
        .filter(|p| !p.trim().is_empty())
        .collect()
}

impl ScreenTexts {
    /// The pages of `experiment` as shown in `medium`.
    #[must_use]
    pub fn new(experiment: &Experiment, medium: Medium) -> ScreenTexts {
        let d = &experiment.definition;
        let texts = &d.texts;
        let t = |name| text_of(texts, name).to_string();
        let lab = medium == Medium::Lab;
        ScreenTexts {
            instructions: d.instructions.text.clone(),
            consent: experiment
                .consent_text
                .as_deref()
                .map(consent_parts)
                .unwrap_or_default(),
            consent_title: t("consent_title"),
            consent_keys: t("consent_keys_lab"),
            preview: d
                .preview
                .text
                .clone()
                .or_else(|| texts.preview.clone())
                .unwrap_or_else(|| DEFAULT_PREVIEW_TEXT.to_string()),
            break_text: break_text(texts, d.breaks.min_s),
            break_title: t("break_title"),
            feedback_title: t("feedback_title"),
            pause: t(if lab { "pause_lab" } else { "pause_online" }),
            pause_title: t("pause_title"),
            participant_fields: t(if lab { "fields_lab" } else { "fields_title" }),
            field_optional: t("field_optional"),
            form: FormWords::new(texts),
            buttons: ButtonLabels {
                agree: t("button_agree"),
                decline: t("button_decline"),
                back: t("button_back"),
                more: t("button_more"),
                go_on: t("button_go_on"),
                stop: t("button_stop"),
                submit: t("button_submit"),
                link: t("button_link"),
            },
            medium,
            end_lab: t("end_lab"),
            end_online: t("end_online"),
            end_stopped: t("end_stopped"),
            decline: t("decline"),
        }
    }

    /// The end page after a session that ended `status` (`None`: not
    /// known, as when a finished session is opened again).
    #[must_use]
    pub fn end(&self, status: Option<SessionStatus>) -> String {
        match (self.medium, status) {
            (Medium::Lab, _) => self.end_lab.clone(),
            (Medium::Online, Some(SessionStatus::Aborted)) => self.end_stopped.clone(),
            (Medium::Online, Some(SessionStatus::Declined)) => self.decline.clone(),
            (Medium::Online, _) => self.end_online.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> Experiment {
        Experiment::read(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/experiments/texture-search.toml"
        )))
        .unwrap()
    }

    #[test]
    fn a_break_names_its_shortest_length_only_when_there_is_one() {
        let none = TextSettings::default();
        assert!(break_text(&none, 30.0).ends_with("go on (after at least 30 s)."));
        assert!(break_text(&none, 0.0).ends_with("go on."));
        let own = TextSettings {
            r#break: Some("Pause von mindestens {min_s} s.".into()),
            ..TextSettings::default()
        };
        assert_eq!(break_text(&own, 20.0), "Pause von mindestens 20 s.");
    }

    #[test]
    fn the_online_end_page_says_what_happened() {
        let experiment = shipped();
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

    #[test]
    fn every_key_is_checked_for_emptiness_length_and_placeholders() {
        let with = |f: fn(&mut TextSettings)| {
            let mut t = TextSettings::default();
            f(&mut t);
            check_texts(&t, None)
        };
        assert_eq!(with(|_| {}), Ok(()));
        assert_eq!(
            with(|t| t.feedback_hit = Some("In {rt_s} s gefunden.".into())),
            Ok(())
        );
        let (key, message) = with(|t| t.feedback_hit = Some("{rt} s".into())).unwrap_err();
        assert_eq!(key, "texts.feedback_hit");
        assert!(
            message.contains("{rt}") && message.contains("{rt_s}"),
            "{message}"
        );
        let (key, _) = with(|t| t.pause_title = Some("{min_s}".into())).unwrap_err();
        assert_eq!(key, "texts.pause_title");
        let (key, _) = with(|t| t.button_stop = Some("  ".into())).unwrap_err();
        assert_eq!(key, "texts.button_stop");
        let (key, message) = with(|t| t.end_online = Some("x".repeat(2001))).unwrap_err();
        assert_eq!((key, message.contains("2001")), ("texts.end_online", true));
        let both = TextSettings {
            preview: Some("Das Ziel.".into()),
            ..TextSettings::default()
        };
        assert_eq!(
            check_texts(&both, Some("x")).unwrap_err().0,
            "texts.preview"
        );
    }

    #[test]
    fn every_default_passes_its_own_check_and_keys_are_unique() {
        let mut names = std::collections::BTreeSet::new();
        for key in TEXT_KEYS {
            assert!(names.insert(key.name), "{} twice", key.name);
            assert_eq!(key.key, format!("texts.{}", key.name));
            for p in placeholders_in(key.default) {
                assert!(key.placeholders.contains(&p), "{}: {p}", key.name);
            }
        }
    }

    #[test]
    fn every_key_has_a_row_in_the_experiment_docs() {
        let docs =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/docs/experiment.md"))
                .unwrap();
        let section = &docs[docs.find("#### The words on the screens").unwrap()..];
        let section = &section[..section.find("\n#### ").unwrap()];
        let rows: Vec<&str> = section.lines().filter(|l| l.starts_with("| `")).collect();
        for key in TEXT_KEYS {
            let cell = format!("`{}`", key.name);
            assert!(
                rows.iter()
                    .any(|r| r.split(" | ").next().unwrap().contains(&cell)),
                "{} has no row in docs/experiment.md",
                key.name
            );
        }
    }

    #[test]
    fn the_page_s_own_words_follow_the_table_and_keep_english_defaults() {
        let english = ClientWords::new(&TextSettings::default());
        assert_eq!(english.button_start, "Start");
        assert_eq!(english.start.len(), 1);
        assert!(english.screened_out.contains("{screen_width_px}"));
        let german = TextSettings {
            start: Some("Die Studie läuft im Vollbild.\n\nBitte mit Maus.".into()),
            connection_lost: Some("Verbindung unterbrochen.".into()),
            field_missing: Some("{field}: bitte angeben".into()),
            ..TextSettings::default()
        };
        assert_eq!(check_texts(&german, None), Ok(()));
        let words = ClientWords::new(&german);
        assert_eq!(
            words.start,
            ["Die Studie läuft im Vollbild.", "Bitte mit Maus."]
        );
        assert_eq!(words.connection_lost, "Verbindung unterbrochen.");
        assert_eq!(words.loading, english.loading);
        let form = FormWords::new(&german);
        assert_eq!(
            fill(&form.missing, &[("field", "age")]),
            "age: bitte angeben"
        );
        let bad = TextSettings {
            screened_out: Some("{width}".into()),
            ..TextSettings::default()
        };
        assert_eq!(check_texts(&bad, None).unwrap_err().0, "texts.screened_out");
        for (tag, good) in [
            ("de", true),
            ("pt-BR", true),
            ("zh-Hant-TW", true),
            ("", false),
            ("d", false),
            ("de_DE", false),
            ("de\" onload=\"x", false),
            ("de-", false),
        ] {
            let texts = TextSettings {
                language: Some(tag.into()),
                ..TextSettings::default()
            };
            assert_eq!(check_texts(&texts, None).is_ok(), good, "{tag:?}");
        }
    }

    #[test]
    fn consent_parts_are_as_many_as_paragraphs_and_keep_their_lines() {
        let text = "# Title\n\nOne\ntwo\r\n\r\n- a\n- b\n\n\n\n";
        let parts = consent_parts(text);
        assert_eq!(parts, ["# Title", "One\ntwo", "- a\n- b"]);
        assert_eq!(parts.len(), super::super::flow::paragraphs(text).len());
    }
}
