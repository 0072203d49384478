//! The one place where the browser's event stream meets the experiment:
//! a client's events replayed through [`Session`] (and so through the
//! [`TrialMachine`](crate::experiment::TrialMachine) and the session writer)
//! exactly as `sim::drive` feeds them simulated frames and clicks.
//!
//! - A frame event becomes [`Event::FramePresented`] at its rAF time, a
//!   pointer-down [`Event::MouseClicked`], a move [`Event::MouseMoved`], a
//!   key [`Event::KeyPressed`]; the run's clock is the page's
//!   `performance.now()` clock.
//! - Every [`Action::Show`] becomes a numbered [`ScreenMessage`] with a
//!   generic [`View`]; the client echoes the number and id of the screen
//!   each frame drew.
//! - A frame is fed to the machine only when it drew the screen the machine
//!   asked for last: a frame of an earlier screen is the client lagging
//!   behind a transition only the server decides (a hit, a timeout), and is
//!   not a presentation of the new screen. A frame of a screen the server
//!   did not ask for, or an earlier screen still drawn after a transition
//!   the client had to anticipate (the stimulus after an accepted
//!   calibration click), flags the trial under way `client-mismatch`.
//!
//! - The participant fields' form sends the values typed as one event;
//!   they are validated as the lab's `--info` values are
//!   ([`parse_form`]) and given to the session
//!   ([`Session::give_participant`]), or the form is asked again with what
//!   was wrong.
//!
//! Every screen of [`crate::experiment::trial::Screen`] has its view here
//! ([`view_of`]): consent (paragraphs from the scrolled-to one, agree,
//! decline and scroll buttons sending the lab's keys), the participant
//! fields' form, instructions, the
//! target preview (the manifest's `target_preview` image, or the
//! experiment's own `[preview] image` from the server's
//! `/preview-image`), calibration,
//! stimulus, practice feedback, breaks, the pause and the end. When the
//! experiment's flow gains screens, only [`view_of`] and
//! `Replay::on_accept` here change.

use std::collections::BTreeMap;

use serde_json::json;

use super::protocol::{
    ms_to_ns, Button, ClientEvent, ClientInfo, InvalidRequest, ScreenMessage, StreamState, View,
};
use crate::experiment::definition::{
    Experiment, OnlineOutcome, OnlineSettings, ParticipantField, StimulusSet,
};
use crate::experiment::flow::paragraphs;
use crate::experiment::markdown;
use crate::experiment::participant::{form_message, parse_form, InfoError};
use crate::experiment::session::SessionError;
use crate::experiment::texts::{fill, FormWords, Medium, ScreenTexts};
use crate::experiment::trial::{Action, Event, Key, Screen, SessionStatus};
use crate::experiment::Session;

/// The texts and images of the pages around the trials, from the
/// experiment file and its stimulus set: what [`view_of`] needs besides the
/// screen itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Pages {
    instructions: Vec<String>,
    consent: Vec<String>,
    preview_text: Vec<String>,
    break_text: Vec<String>,
    pause: Vec<String>,
    texts: ScreenTexts,
    /// The experiment's participant fields, for the form.
    fields: Vec<ParticipantField>,
    /// The target preview image file of each layout the manifest gives one.
    previews: BTreeMap<String, String>,
    /// Where the experiment's own preview image is fetched, when it names one.
    preview_image: Option<String>,
}

impl Pages {
    /// The pages of `experiment` shown with `stimuli`.
    #[must_use]
    pub fn new(experiment: &Experiment, stimuli: &StimulusSet) -> Pages {
        let texts = ScreenTexts::new(experiment, Medium::Online);
        Pages {
            instructions: paragraphs(&texts.instructions),
            consent: texts.consent.clone(),
            preview_text: paragraphs(&texts.preview),
            break_text: paragraphs(&texts.break_text),
            pause: paragraphs(&texts.pause),
            texts,
            fields: experiment.definition.participant.fields.clone(),
            previews: stimuli
                .manifest
                .layouts
                .iter()
                .filter_map(|l| Some((l.id.clone(), l.target_preview.as_ref()?.file.clone())))
                .collect(),
            preview_image: experiment
                .preview_image
                .as_ref()
                .map(|_| super::server::PREVIEW_IMAGE_ROUTE.to_string()),
        }
    }

    /// Where the page fetches the experiment's own preview image (a route
    /// of the server, starting with `/`), when the experiment names one.
    #[must_use]
    pub fn preview_image(&self) -> Option<&str> {
        self.preview_image.as_deref()
    }

    /// The target preview image file of `layout`, if the set has one.
    #[must_use]
    pub fn preview_file(&self, layout: &str) -> Option<&str> {
        self.previews.get(layout).map(String::as_str)
    }
}

/// The flag word of a trial in which the client and the replay disagreed.
pub const CLIENT_MISMATCH: &str = "client-mismatch";

/// Why a batch could not be replayed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The batch breaks the protocol's bounds; nothing of it was applied.
    #[error(transparent)]
    Invalid(#[from] InvalidRequest),
    /// Writing the session failed.
    #[error(transparent)]
    Session(#[from] SessionError),
}

#[derive(Debug, Clone)]
struct Shown {
    message: ScreenMessage,
    /// The client had to show it by itself on the next frame.
    anticipated: bool,
}

/// What the form says of the values it refused, in the study's words.
fn form_notice(words: &FormWords, e: &InfoError) -> String {
    match e {
        InfoError::Missing(name) => fill(&words.missing, &[("field", name)]),
        InfoError::Invalid { name, message } => {
            fill(&words.invalid, &[("field", name), ("reason", message)])
        }
        other => form_message(other),
    }
}

/// A run of an online session being replayed.
#[derive(Debug)]
pub struct Replay {
    session: Session,
    pages: Pages,
    screens: Vec<Shown>,
    stream: StreamState,
    applied: u64,
    finished: Option<SessionStatus>,
    mismatches: u32,
    /// What was wrong with the participant values sent last.
    form_error: Option<String>,
}

impl Replay {
    /// Begins the run of `session` (started or resumed): logs its start and
    /// asks for its first screen.
    pub fn begin(mut session: Session, pages: &Pages) -> Result<Replay, ReplayError> {
        let g = *session.machine().geometry();
        let actions = session.begin()?;
        let mut replay = Replay {
            session,
            pages: pages.clone(),
            screens: Vec::new(),
            stream: StreamState {
                last_frame_ms: None,
                last_input_ms: None,
                width_px: g.screen_width_px,
                height_px: g.screen_height_px,
            },
            applied: 0,
            finished: None,
            mismatches: 0,
            form_error: None,
        };
        replay.take(actions, false);
        Ok(replay)
    }

    /// The display record of an online run for the session sidecar.
    #[must_use]
    pub fn display_record(
        client: &ClientInfo,
        recruitment: &serde_json::Value,
    ) -> serde_json::Value {
        json!({
            "online": true,
            "user_agent": client.user_agent,
            "screen_css_px": [client.screen_width_css, client.screen_height_css],
            "device_pixel_ratio": client.device_pixel_ratio,
            "canvas_px": [client.canvas_width_px, client.canvas_height_px],
            "refresh_hz_estimate": client.refresh_hz,
            "fullscreen": client.fullscreen,
            "clock": "the page's performance.now(); frame times are requestAnimationFrame callback times",
            "recruitment": recruitment,
        })
    }

    /// Number of the next event expected.
    #[must_use]
    pub fn next_seq(&self) -> u64 {
        self.applied
    }

    /// The screen asked for last.
    #[must_use]
    pub fn screen(&self) -> &ScreenMessage {
        &self
            .screens
            .last()
            .expect("begin asks for a screen")
            .message
    }

    /// How the session finished, once it has.
    #[must_use]
    pub fn finished(&self) -> Option<SessionStatus> {
        self.finished
    }

    /// Where the participant is sent now: the link of how the session
    /// ended ([`OnlineSettings::outcome_url`]; an aborted session as a
    /// declined one), none while it runs.
    #[must_use]
    pub fn outcome_url(&self, online: &OnlineSettings) -> Option<String> {
        outcome_url(online, self.finished)
    }

    /// Frames that disagreed with the replay so far in this run.
    #[must_use]
    pub fn mismatches(&self) -> u32 {
        self.mismatches
    }

    /// The session.
    #[must_use]
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Applies a batch whose first event is number `first`: events already
    /// applied are skipped (a resend); a batch beginning after the next
    /// expected event is refused. The whole new part is validated before any
    /// of it is applied. Returns the next expected event number.
    pub fn apply(&mut self, first: u64, events: &[ClientEvent]) -> Result<u64, ReplayError> {
        if first > self.applied {
            return Err(InvalidRequest::Event {
                seq: first,
                message: format!("the next event expected is {}", self.applied),
            }
            .into());
        }
        let skip = usize::try_from(self.applied - first).unwrap_or(usize::MAX);
        let new = events.get(skip..).unwrap_or(&[]);
        if self.applied + new.len() as u64 > super::protocol::MAX_EVENTS_PER_RUN {
            return Err(InvalidRequest::Event {
                seq: self.applied,
                message: "too many events in one run".into(),
            }
            .into());
        }
        self.stream = super::protocol::validate_batch(self.stream, self.applied, new)?;
        for event in new {
            self.applied += 1;
            // After the end only frames go in, as in the lab: the first one
            // that draws the end screen is its onset.
            if self.finished.is_some() && !matches!(event, ClientEvent::Frame { .. }) {
                continue;
            }
            self.feed(event)?;
        }
        Ok(self.applied)
    }

    fn feed(&mut self, event: &ClientEvent) -> Result<(), ReplayError> {
        let machine_event = match *event {
            ClientEvent::Frame { t, n, ref s } => {
                if !self.frame_matches(n, s) {
                    return Ok(());
                }
                Event::FramePresented { t_ns: ms_to_ns(t) }
            }
            ClientEvent::Move { t, x, y } => Event::MouseMoved {
                x_px: x,
                y_px: y,
                t_ns: ms_to_ns(t),
            },
            ClientEvent::Down { t, x, y } => Event::MouseClicked {
                x_px: x,
                y_px: y,
                t_ns: ms_to_ns(t),
            },
            ClientEvent::Key { t, key } => Event::KeyPressed {
                key,
                t_ns: ms_to_ns(t),
            },
            ClientEvent::Fields { t, ref values } => return self.fields(t, values),
        };
        let is_click = matches!(event, ClientEvent::Down { .. });
        let actions = self.session.handle(machine_event)?;
        self.take(actions, is_click);
        Ok(())
    }

    /// The participant fields' form was sent at `t_ms`: the values, when
    /// they fit the fields, go to the session (which moves on); otherwise
    /// the form is asked again saying what was wrong. Ignored on any other
    /// screen (a resend after the session moved on).
    fn fields(&mut self, t_ms: f64, values: &BTreeMap<String, String>) -> Result<(), ReplayError> {
        if !self.session.awaits_participant() {
            return Ok(());
        }
        let given =
            parse_form(self.session.participant_fields(), values).and_then(|info| {
                match self.session.give_participant(info, ms_to_ns(t_ms)) {
                    Ok(actions) => Ok(Ok(actions)),
                    Err(SessionError::Participant(e)) => Err(e),
                    Err(e) => Ok(Err(e)),
                }
            });
        match given {
            Ok(actions) => {
                self.form_error = None;
                self.take(actions?, false);
            }
            Err(e) => {
                self.form_error = Some(form_notice(&self.pages.texts.form, &e));
                self.take(vec![Action::Show(Screen::ParticipantFields)], false);
            }
        }
        Ok(())
    }

    /// Whether a frame that drew screen `n` (id `id`) is a presentation of
    /// the screen asked for last; flags the trial when client and replay
    /// disagree.
    fn frame_matches(&mut self, n: u32, id: &str) -> bool {
        let current = self.screens.len();
        let n = n as usize;
        // Lagging behind a server-decided transition is fine; lagging behind
        // one the client had to make by itself is not.
        if n < current
            && self.screens[n - 1].message.id == id
            && !self.screens[current - 1].anticipated
        {
            return false;
        }
        let agrees = n == current && self.screens[n - 1].message.id == id;
        if !agrees {
            self.mismatch();
        }
        agrees
    }

    fn mismatch(&mut self) {
        self.mismatches += 1;
        if let Some(trial) = self.session.machine().current_trial().map(|t| t.trial) {
            self.session.flag_trial(trial, CLIENT_MISMATCH);
        }
    }

    fn take(&mut self, actions: Vec<Action>, after_click: bool) {
        // The end screen's text depends on how the session ended, which the
        // machine says right after asking for it.
        if let Some(status) = actions.iter().find_map(|a| match a {
            Action::Finish(status) => Some(*status),
            _ => None,
        }) {
            self.finished = Some(status);
        }
        for action in actions {
            match action {
                Action::Show(screen) => {
                    let anticipated = after_click && matches!(screen, Screen::Stimulus { .. });
                    let n = self.screens.len() as u32 + 1;
                    let message = self.message(n, &screen);
                    self.screens.push(Shown {
                        message,
                        anticipated,
                    });
                }
                Action::Finish(status) => self.finished = Some(status),
                Action::WarpCursor { .. } | Action::Record(_) | Action::Log(_) => {}
            }
        }
    }

    fn message(&self, n: u32, screen: &Screen) -> ScreenMessage {
        let on_accept = match screen {
            Screen::Calibration { trial } => self.on_accept(n, *trial),
            _ => None,
        };
        let mut message = ScreenMessage {
            on_accept,
            ..screen_message(n, screen, &self.pages, self.finished)
        };
        if let View::Form { message: error, .. } = &mut message.view {
            error.clone_from(&self.form_error);
        }
        message
    }

    /// The stimulus an accepted click on calibration screen `n` of `trial`
    /// brings, as the machine will ask for it.
    fn on_accept(&self, n: u32, trial: usize) -> Option<Box<ScreenMessage>> {
        let planned = self
            .session
            .machine()
            .current_trial()
            .filter(|t| t.trial == trial)?;
        let stimulus = Screen::Stimulus {
            trial,
            image: planned.image.clone(),
        };
        Some(Box::new(screen_message(
            n + 1,
            &stimulus,
            &self.pages,
            None,
        )))
    }
}

/// The link for a session that ended `finished` (none while it runs): the
/// completion link only for a complete session; a declined or stopped
/// (aborted) one gets the decline link.
#[must_use]
pub fn outcome_url(online: &OnlineSettings, finished: Option<SessionStatus>) -> Option<String> {
    let outcome = match finished? {
        SessionStatus::Complete => OnlineOutcome::Complete,
        SessionStatus::Declined | SessionStatus::Aborted => OnlineOutcome::Declined,
        SessionStatus::Running | SessionStatus::Interrupted => return None,
    };
    online.outcome_url(outcome).map(str::to_string)
}

/// The id the client echoes for a screen: unique among the screens a run
/// can ask for in a row, so a frame says which one it drew.
#[must_use]
pub fn screen_id(screen: &Screen) -> String {
    match screen {
        Screen::Consent { paragraph } => format!("consent-{paragraph}"),
        Screen::ParticipantFields => "participant-fields".into(),
        Screen::Instructions => "instructions".into(),
        Screen::Preview {
            trial: Some(trial), ..
        } => format!("preview-{trial}"),
        Screen::Preview { trial: None, .. } => "preview".into(),
        Screen::Calibration { trial } => format!("calibration-{trial}"),
        Screen::Stimulus { trial, .. } => format!("stimulus-{trial}"),
        Screen::Feedback { trial, .. } => format!("feedback-{trial}"),
        Screen::Break { after_trial } => format!("break-{after_trial}"),
        Screen::Pause => "pause".into(),
        Screen::End => "end".into(),
    }
}

/// Screen number `n` of a run, `screen`, as the page is asked to show it
/// (with nothing to show by itself after it).
#[must_use]
pub fn screen_message(
    n: u32,
    screen: &Screen,
    pages: &Pages,
    finished: Option<SessionStatus>,
) -> ScreenMessage {
    ScreenMessage {
        n,
        id: screen_id(screen),
        view: view_of(screen, pages, finished),
        input: screen.input(),
        on_accept: None,
    }
}

fn button(label: &str, key: Key) -> Button {
    Button {
        label: label.into(),
        key,
    }
}

/// The generic view of one of the machine's screens.
#[must_use]
pub fn view_of(screen: &Screen, pages: &Pages, finished: Option<SessionStatus>) -> View {
    let words = &pages.texts;
    let labels = &words.buttons;
    let text = |title: &str, paragraphs: Vec<String>| View::Text {
        title: Some(title.to_string()),
        paragraphs,
        blocks: Vec::new(),
        buttons: Vec::new(),
    };
    match screen {
        Screen::Consent { paragraph } => {
            let last = pages.consent.len().saturating_sub(1);
            let mut buttons = Vec::new();
            if *paragraph > 0 {
                buttons.push(button(&labels.back, Key::ScrollUp));
            }
            if *paragraph < last {
                buttons.push(button(&labels.more, Key::ScrollDown));
            }
            buttons.push(button(&labels.agree, Key::Agree));
            buttons.push(button(&labels.decline, Key::Decline));
            let parts: Vec<Vec<markdown::Block>> = pages
                .consent
                .get(*paragraph..)
                .unwrap_or(&[])
                .iter()
                .map(|part| markdown::parse(part))
                .collect();
            View::Text {
                title: Some(words.consent_title.clone()),
                paragraphs: parts
                    .iter()
                    .map(|blocks| {
                        let lines: Vec<String> =
                            blocks.iter().map(markdown::Block::plain_text).collect();
                        lines.join("\n")
                    })
                    .collect(),
                blocks: parts.into_iter().flatten().collect(),
                buttons,
            }
        }
        Screen::ParticipantFields => View::Form {
            title: words.participant_fields.clone(),
            fields: pages.fields.clone(),
            message: None,
            optional: words.field_optional.clone(),
            submit: labels.submit.clone(),
        },
        Screen::Instructions => View::Text {
            title: None,
            paragraphs: pages.instructions.clone(),
            blocks: Vec::new(),
            buttons: Vec::new(),
        },
        Screen::Preview { layout, image, .. } => View::Image {
            image: match (image, layout) {
                (Some(_), _) => pages.preview_image().unwrap_or_default().to_string(),
                (None, Some(layout)) => pages.preview_file(layout).unwrap_or_default().to_string(),
                (None, None) => String::new(),
            },
            paragraphs: pages.preview_text.clone(),
        },
        Screen::Calibration { trial } => View::Calibration { trial: *trial },
        Screen::Stimulus { trial, image } => View::Stimulus {
            trial: *trial,
            image: image.clone(),
        },
        Screen::Feedback { text: t, .. } => text(&words.feedback_title, paragraphs(t)),
        Screen::Break { .. } => text(&words.break_title, pages.break_text.clone()),
        Screen::Pause => View::Text {
            title: Some(words.pause_title.clone()),
            paragraphs: pages.pause.clone(),
            blocks: Vec::new(),
            buttons: vec![
                button(&labels.go_on, Key::Continue),
                button(&labels.stop, Key::Quit),
            ],
        },
        Screen::End => View::End {
            paragraphs: paragraphs(&words.end(finished)),
            link_label: labels.link.clone(),
        },
    }
}
