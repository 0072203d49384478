//! The session's state machine: consent, the participant fields,
//! instructions, target preview, then per trial a calibration dot and a stimulus (practice trials first,
//! with feedback; breaks between main trials), with pause, resume and quit.
//! No window lives here; [`super::flow`] describes the order of screens.
//!
//! The presenter (or a simulated observer, or a test) feeds [`Event`]s —
//! a frame was presented at `t_ns`, the mouse moved or was clicked at screen
//! pixel `(x, y)` at `t_ns`, a key, a timer tick — into
//! [`TrialMachine::handle`] and carries out the [`Action`]s it returns: show a
//! screen, warp the cursor, record a finished trial, log, finish. All times
//! are nanoseconds on one monotonic clock chosen by the caller (the
//! presenter: time since the run started, read as each event arrives); the
//! machine never reads a clock, so tests and simulated observers run it as
//! fast as they like.
//!
//! Timing rules:
//! - A screen's onset is the presentation time of the first frame reported
//!   after the machine asked for that screen; the stimulus onset is the
//!   origin of `rt_s`.
//! - Clicks on the calibration or stimulus screen before its onset are
//!   ignored (logged as `early`): the subject cannot have seen it yet.
//! - Clicks are mapped from screen to stimulus pixels through the rectangle
//!   the stimulus is drawn in ([`Geometry::stimulus_rect`]) and hit-tested
//!   against the manifest's target region plus the hit margin.
//! - A trial with no ending click by `timeout_s` after onset ends with
//!   outcome `timeout`, `hit = 0` and no `rt_s`. Any event carrying a later
//!   time ends it, so a presenter need only send [`Event::Tick`] at
//!   [`TrialMachine::deadline_ns`].
//! - Escape pauses. Resuming restarts the interrupted trial at its
//!   calibration screen (its timing is spoilt; the interruption is logged);
//!   quitting finishes the session as `aborted`.
//!
//! ```
//! use texsearch::experiment::trial::*;
//! # fn demo(mut machine: TrialMachine) {
//! for action in machine.start() {
//!     if let Action::Show(Screen::Instructions) = action { /* draw them */ }
//! }
//! let actions = machine.handle(Event::MouseClicked { x_px: 512.0, y_px: 384.0, t_ns: 1_000 });
//! # }
//! ```

use serde::{Deserialize, Serialize};

use super::definition::{CalibrationSettings, DisplaySettings, Scaling, TrialSettings};
use super::flow::{CursorSample, CursorScreen, FlowPlan};
use crate::condition::Condition;
use crate::stimuli::manifest::Region;

/// An axis-aligned rectangle in screen pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rect {
    /// Left edge.
    pub x_px: f64,
    /// Top edge.
    pub y_px: f64,
    /// Width.
    pub width_px: f64,
    /// Height.
    pub height_px: f64,
}

/// A screen too small to show the stimulus at native size.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the screen is {screen_width_px}×{screen_height_px} px, smaller than the {stimulus_width_px}×{stimulus_height_px} px stimulus; use display.scaling = \"fit\" or a larger screen")]
pub struct ScreenTooSmall {
    /// Screen width.
    pub screen_width_px: u32,
    /// Screen height.
    pub screen_height_px: u32,
    /// Stimulus width.
    pub stimulus_width_px: u32,
    /// Stimulus height.
    pub stimulus_height_px: u32,
}

impl Rect {
    /// Where a `stimulus_width_px × stimulus_height_px` stimulus is drawn on a
    /// screen of the given size: centred on whole pixels, at native size or
    /// scaled down to fit as `display.scaling` says.
    pub fn for_stimulus(
        display: &DisplaySettings,
        screen_width_px: u32,
        screen_height_px: u32,
        stimulus_width_px: u32,
        stimulus_height_px: u32,
    ) -> Result<Rect, ScreenTooSmall> {
        let (sw, sh) = (f64::from(screen_width_px), f64::from(screen_height_px));
        let (w, h) = (f64::from(stimulus_width_px), f64::from(stimulus_height_px));
        let scale = match display.scaling {
            Scaling::Native if w > sw || h > sh => {
                return Err(ScreenTooSmall {
                    screen_width_px,
                    screen_height_px,
                    stimulus_width_px,
                    stimulus_height_px,
                })
            }
            Scaling::Native => 1.0,
            Scaling::Fit => (sw / w).min(sh / h).min(1.0),
        };
        let (width_px, height_px) = (w * scale, h * scale);
        Ok(Rect {
            x_px: ((sw - width_px) / 2.0).floor(),
            y_px: ((sh - height_px) / 2.0).floor(),
            width_px,
            height_px,
        })
    }
}

/// What the presenter tells the machine about the display.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Geometry {
    /// Screen (or window) width in pixels.
    pub screen_width_px: f64,
    /// Screen (or window) height in pixels.
    pub screen_height_px: f64,
    /// Where the stimulus is drawn, in screen pixels.
    pub stimulus_rect: Rect,
    /// Stimulus width in its own pixels.
    pub stimulus_width_px: f64,
    /// Stimulus height in its own pixels.
    pub stimulus_height_px: f64,
    /// Display refresh rate; frame intervals above 1.5 periods count as drops.
    pub refresh_hz: f64,
}

impl Geometry {
    /// The geometry of a `screen_width_px × screen_height_px` screen
    /// showing `stimulus_width_px × stimulus_height_px` stimuli as
    /// `display.scaling` says ([`Rect::for_stimulus`]): the one place the
    /// presenter and the simulated display build it.
    pub fn for_screen(
        display: &DisplaySettings,
        (screen_width_px, screen_height_px): (u32, u32),
        (stimulus_width_px, stimulus_height_px): (u32, u32),
        refresh_hz: f64,
    ) -> Result<Geometry, ScreenTooSmall> {
        let rect = Rect::for_stimulus(
            display,
            screen_width_px,
            screen_height_px,
            stimulus_width_px,
            stimulus_height_px,
        )?;
        Ok(Geometry {
            screen_width_px: f64::from(screen_width_px),
            screen_height_px: f64::from(screen_height_px),
            stimulus_rect: rect,
            stimulus_width_px: f64::from(stimulus_width_px),
            stimulus_height_px: f64::from(stimulus_height_px),
            refresh_hz,
        })
    }

    /// Stimulus pixel `(x, y)` in screen pixels.
    #[must_use]
    pub fn to_screen(&self, x_px: f64, y_px: f64) -> (f64, f64) {
        let r = &self.stimulus_rect;
        (
            r.x_px + x_px * r.width_px / self.stimulus_width_px,
            r.y_px + y_px * r.height_px / self.stimulus_height_px,
        )
    }

    /// Screen pixel `(x, y)` in stimulus pixels (may fall outside the image).
    #[must_use]
    pub fn to_stimulus(&self, x_px: f64, y_px: f64) -> (f64, f64) {
        let r = &self.stimulus_rect;
        (
            (x_px - r.x_px) * self.stimulus_width_px / r.width_px,
            (y_px - r.y_px) * self.stimulus_height_px / r.height_px,
        )
    }

    /// The screen centre, where the calibration dot is.
    #[must_use]
    pub fn centre(&self) -> (f64, f64) {
        (self.screen_width_px / 2.0, self.screen_height_px / 2.0)
    }
}

/// One trial as the machine runs it: the schedule's entry and its image.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedTrial {
    /// 1-based trial number in the session, practice trials first.
    pub trial: usize,
    /// Whether it is a practice trial.
    pub practice: bool,
    /// Layout id.
    pub layout: String,
    /// Condition shown.
    pub condition: Condition,
    /// Image file, relative to the stimulus set folder.
    pub image: String,
    /// The target, in stimulus pixels.
    pub target: Region,
}

/// What a key press means to the experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Key {
    /// Pause (Escape).
    Escape,
    /// Leave the instructions, preview, feedback or break, or resume from
    /// the pause (Space, Enter).
    Continue,
    /// From the pause, end the session as aborted (Q).
    Quit,
    /// On the consent page: agree (A).
    Agree,
    /// On the consent page: decline (D).
    Decline,
    /// Scroll a long text back (Up, Page Up).
    ScrollUp,
    /// Scroll a long text on (Down, Page Down).
    ScrollDown,
    /// Any other key (logged only).
    Other,
}

/// An input to the machine. Times are nanoseconds on the caller's monotonic clock.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// A frame reached the display at `t_ns`. Report every frame drawn
    /// after the latest [`Action::Show`] was carried out (never one drawn
    /// before it): the first such frame is that screen's onset.
    FramePresented {
        /// Presentation time.
        t_ns: u64,
    },
    /// The cursor moved to screen pixel `(x_px, y_px)`.
    MouseMoved {
        /// Screen x.
        x_px: f64,
        /// Screen y.
        y_px: f64,
        /// Time.
        t_ns: u64,
    },
    /// The (primary) mouse button was pressed at screen pixel `(x_px, y_px)`.
    MouseClicked {
        /// Screen x.
        x_px: f64,
        /// Screen y.
        y_px: f64,
        /// Time.
        t_ns: u64,
    },
    /// A key was pressed.
    KeyPressed {
        /// Which key.
        key: Key,
        /// Time.
        t_ns: u64,
    },
    /// Nothing happened, but time has reached `t_ns` (for the timeout).
    Tick {
        /// Time.
        t_ns: u64,
    },
}

impl Event {
    /// The event's time.
    #[must_use]
    pub fn t_ns(&self) -> u64 {
        match *self {
            Event::FramePresented { t_ns }
            | Event::MouseMoved { t_ns, .. }
            | Event::MouseClicked { t_ns, .. }
            | Event::KeyPressed { t_ns, .. }
            | Event::Tick { t_ns } => t_ns,
        }
    }
}

/// A screen the presenter draws.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "screen", rename_all = "snake_case")]
pub enum Screen {
    /// The consent text from paragraph `paragraph` (0-based) on, with the
    /// agree/decline line.
    Consent {
        /// The first paragraph shown (scrolling moves it).
        paragraph: usize,
    },
    /// Waiting for the participant fields (after consent): the driver asks
    /// for them (the lab's terminal prompt, the browser's form) and gives
    /// the validated values to the session
    /// ([`TrialMachine::participant_given`]).
    ParticipantFields,
    /// The instruction text.
    Instructions,
    /// The target of `layout`, or the experiment's own preview image, with
    /// a line of text.
    Preview {
        /// The layout whose target is shown; absent when `image` is shown.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        layout: Option<String>,
        /// The experiment's preview image (`[preview] image` as written),
        /// shown instead of a layout's target (`once` only).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        image: Option<String>,
        /// The trial it precedes (`every-trial`), or `None` (`once`).
        trial: Option<usize>,
    },
    /// The calibration dot at the screen centre before trial `trial`.
    Calibration {
        /// 1-based trial number.
        trial: usize,
    },
    /// The stimulus of trial `trial`.
    Stimulus {
        /// 1-based trial number.
        trial: usize,
        /// Image file, relative to the stimulus set folder.
        image: String,
    },
    /// How practice trial `trial` went.
    Feedback {
        /// The practice trial.
        trial: usize,
        /// What to say.
        text: String,
    },
    /// A break after main trial `after_trial`.
    Break {
        /// The last trial before the break.
        after_trial: usize,
    },
    /// The pause screen (experimenter: continue or quit).
    Pause,
    /// The end screen.
    End,
}

impl Screen {
    /// The screen's name, as the event log writes it.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Screen::Consent { .. } => "consent",
            Screen::ParticipantFields => "participant_fields",
            Screen::Instructions => "instructions",
            Screen::Preview { .. } => "preview",
            Screen::Calibration { .. } => "calibration",
            Screen::Stimulus { .. } => "stimulus",
            Screen::Feedback { .. } => "feedback",
            Screen::Break { .. } => "break",
            Screen::Pause => "pause",
            Screen::End => "end",
        }
    }

    /// What input does on this screen, as [`TrialMachine`] handles it.
    /// Every driver takes input by it: the browser's page gets it with each
    /// view, so a click or key means the same online as in the lab.
    #[must_use]
    pub fn input(&self) -> ScreenInput {
        use ClickMeaning::{Continue, Nothing, Position};
        let (click, keys): (ClickMeaning, &[Key]) = match self {
            Screen::Consent { .. } => (
                Nothing,
                &[Key::ScrollUp, Key::ScrollDown, Key::Agree, Key::Decline],
            ),
            Screen::Instructions
            | Screen::Preview { .. }
            | Screen::Feedback { .. }
            | Screen::Break { .. } => (Continue, &[Key::Continue, Key::Escape]),
            Screen::Calibration { .. } | Screen::Stimulus { .. } => (Position, &[Key::Escape]),
            Screen::Pause => (Nothing, &[Key::Continue, Key::Quit]),
            Screen::ParticipantFields | Screen::End => (Nothing, &[]),
        };
        ScreenInput {
            click,
            keys: keys.to_vec(),
        }
    }
}

/// What input does on a screen ([`Screen::input`]). Input not named here
/// is logged and changes nothing.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScreenInput {
    /// What a click does.
    pub click: ClickMeaning,
    /// The keys that do something.
    pub keys: Vec<Key>,
}

/// What a click does on a screen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClickMeaning {
    /// Nothing (it is logged as ignored).
    Nothing,
    /// The same as [`Key::Continue`] (once the screen was drawn, and for a
    /// break once its `min_s` has passed).
    Continue,
    /// Where it lands matters: the calibration dot, the target.
    Position,
}

/// How a session (or one run of it) ended, or that it has not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SessionStatus {
    /// Started, not finished (or the program died).
    Running,
    /// Every trial recorded.
    Complete,
    /// Quit from the pause screen before the last trial.
    Aborted,
    /// The participant declined consent: no trial was shown.
    Declined,
    /// A run that ended without finishing (crash, closed window): set when
    /// a later run resumes the session.
    Interrupted,
}

impl SessionStatus {
    /// The name written in the sidecar.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            SessionStatus::Running => "running",
            SessionStatus::Complete => "complete",
            SessionStatus::Aborted => "aborted",
            SessionStatus::Declined => "declined",
            SessionStatus::Interrupted => "interrupted",
        }
    }
}

/// How a trial ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The ending click was on the target.
    Hit,
    /// The ending click missed the target (`first-click` policy only).
    Miss,
    /// No ending click before the timeout.
    Timeout,
}

impl Outcome {
    /// The name written in the data files.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Hit => "hit",
            Outcome::Miss => "miss",
            Outcome::Timeout => "timeout",
        }
    }
}

/// How a trial ends given when the subject clicks: the trial rule in one
/// place, for the machine and for simulations that skip it.
/// `first_misclick_s` is the first off-target click after onset,
/// `target_click_s` the first click on the target (seconds after onset).
/// Returns the outcome and the ending time (`None` on timeout).
#[must_use]
pub fn trial_outcome(
    settings: &TrialSettings,
    first_misclick_s: Option<f64>,
    target_click_s: Option<f64>,
) -> (Outcome, Option<f64>) {
    let ending = match (settings.response, first_misclick_s, target_click_s) {
        (super::ResponsePolicy::FirstClick, Some(m), t) if t.is_none_or(|t| m < t) => {
            Some((Outcome::Miss, m))
        }
        (_, _, Some(t)) => Some((Outcome::Hit, t)),
        _ => None,
    };
    match ending {
        Some((outcome, t)) if t < settings.timeout_s => (outcome, Some(t)),
        _ => (Outcome::Timeout, None),
    }
}

/// Everything measured in one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// 1-based trial number.
    pub trial: usize,
    /// Whether it was a practice trial.
    pub practice: bool,
    /// Layout id.
    pub layout: String,
    /// Condition shown.
    pub condition: Condition,
    /// Image file.
    pub image: String,
    /// How the trial ended.
    pub outcome: Outcome,
    /// Search time: ending click minus stimulus onset, seconds; `None` on timeout.
    pub rt_s: Option<f64>,
    /// Clicks on the stimulus that missed the target before the ending click.
    pub misclicks: u32,
    /// The ending click in stimulus pixels.
    pub click_x_px: Option<f64>,
    /// The ending click in stimulus pixels.
    pub click_y_px: Option<f64>,
    /// Calibration screen onset to the accepted calibration click, seconds.
    pub calibration_rt_s: f64,
    /// Calibration clicks outside the tolerance.
    pub calibration_misses: u32,
    /// Stimulus onset on the run's clock, seconds.
    pub onset_s: f64,
    /// Time the trial ended (click or timeout) on the run's clock, seconds.
    pub offset_s: f64,
    /// Frames presented while the stimulus was up, onset frame included.
    pub frames: u32,
    /// Refreshes missed while the stimulus was up: for every frame interval
    /// above 1.5 refresh periods, the interval in periods, rounded, minus one.
    pub dropped_frames: u32,
    /// The longest frame interval while the stimulus was up, seconds.
    pub max_frame_interval_s: Option<f64>,
    /// Accepted calibration click to stimulus onset, seconds.
    pub onset_latency_s: f64,
    /// Mean frame interval while the stimulus was up, seconds.
    pub mean_frame_interval_s: Option<f64>,
    /// First cursor movement after stimulus onset, seconds after onset.
    pub movement_onset_s: Option<f64>,
    /// Cursor path length from onset to the end, stimulus pixels.
    pub path_length_px: Option<f64>,
    /// Straight-line distance over path length.
    pub path_efficiency: Option<f64>,
    /// Words flagging something about the trial (empty in the lab).
    pub flags: Vec<String>,
    /// Every cursor position on the calibration and stimulus screens.
    pub cursor: Vec<CursorSample>,
}

impl TrialRecord {
    /// Whether the target was found.
    #[must_use]
    pub fn hit(&self) -> bool {
        self.outcome == Outcome::Hit
    }
}

/// What a click meant, for the event log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClickKind {
    /// Left the instructions, preview, feedback or break.
    Continue,
    /// On the calibration dot: the stimulus follows.
    CalibrationHit,
    /// Off the calibration dot.
    CalibrationMiss,
    /// On the target.
    Hit,
    /// Off the target.
    Misclick,
    /// Before the screen's onset (or a break's `min_s`): ignored.
    Early,
    /// On a screen that takes no clicks.
    Ignored,
}

/// A line of the event log, produced by the machine.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum LogEntry {
    /// The first frame of a screen was presented.
    ScreenOnset {
        /// The screen.
        #[serde(flatten)]
        screen: Screen,
        /// Presentation time.
        t_ns: u64,
    },
    /// A mouse click.
    Click {
        /// Time.
        t_ns: u64,
        /// Screen x.
        x_px: f64,
        /// Screen y.
        y_px: f64,
        /// In stimulus pixels, on the stimulus screen.
        stimulus_x_px: Option<f64>,
        /// In stimulus pixels, on the stimulus screen.
        stimulus_y_px: Option<f64>,
        /// The trial, if one is under way.
        trial: Option<usize>,
        /// What it meant.
        kind: ClickKind,
    },
    /// A key press.
    Key {
        /// Time.
        t_ns: u64,
        /// Which key.
        key: Key,
    },
    /// The participant agreed to or declined the consent text.
    Consent {
        /// Time of the key.
        t_ns: u64,
        /// Whether they agreed.
        agreed: bool,
    },
    /// The participant fields were given (their values go to the sidecar
    /// only, never to the event log).
    ParticipantFields {
        /// When the driver handed them over.
        t_ns: u64,
    },
    /// A break was ended by the subject.
    BreakEnd {
        /// The last trial before the break.
        after_trial: usize,
        /// Time of the key or click.
        t_ns: u64,
    },
    /// A trial reached its timeout.
    Timeout {
        /// The trial.
        trial: usize,
        /// The deadline.
        t_ns: u64,
    },
    /// The pause screen was asked for.
    Pause {
        /// Time of the key.
        t_ns: u64,
        /// The trial interrupted (it will be run again from calibration).
        interrupted_trial: Option<usize>,
    },
    /// The experimenter continued from the pause.
    Resume {
        /// Time of the key.
        t_ns: u64,
    },
    /// The experimenter quit from the pause.
    Quit {
        /// Time of the key.
        t_ns: u64,
    },
}

/// What the caller must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Draw this screen from the next frame on (until the next `Show`).
    Show(Screen),
    /// Move the cursor to screen pixel `(x_px, y_px)`.
    WarpCursor {
        /// Screen x.
        x_px: f64,
        /// Screen y.
        y_px: f64,
    },
    /// A trial has finished: append it to the session data (boxed: it
    /// carries the trial's cursor path).
    Record(Box<TrialRecord>),
    /// Append this line to the event log.
    Log(LogEntry),
    /// The session is over.
    Finish(SessionStatus),
}

/// What comes after a preview.
#[derive(Debug, Clone, Copy, PartialEq)]
enum AfterPreview {
    /// The next trial's calibration (every-trial).
    Calibration,
    /// The next trial from its start (once).
    NextTrial,
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Consent {
        paragraph: usize,
    },
    ParticipantFields,
    Instructions,
    Preview {
        onset_ns: Option<u64>,
        then: AfterPreview,
    },
    Calibration {
        onset_ns: Option<u64>,
        misses: u32,
        cursor: Vec<CursorSample>,
    },
    Stimulus(StimulusState),
    Feedback {
        onset_ns: Option<u64>,
    },
    Break {
        onset_ns: Option<u64>,
        after_trial: usize,
    },
    Paused {
        before: Box<State>,
        screen: Screen,
    },
    Finished,
}

#[derive(Debug, Clone, PartialEq)]
struct StimulusState {
    calibration_rt_s: f64,
    calibration_misses: u32,
    calibration_click_ns: u64,
    onset_ns: Option<u64>,
    last_frame_ns: u64,
    frames: u32,
    dropped_frames: u32,
    max_interval_ns: Option<u64>,
    misclicks: u32,
    /// Where the cursor was when the stimulus was asked for, stimulus pixels.
    start_px: (f64, f64),
    last_px: (f64, f64),
    cursor: Vec<CursorSample>,
}

/// At most this many cursor samples are kept per trial (10 minutes at 1 kHz);
/// later ones are dropped, so a stuck trial cannot exhaust memory.
pub const MAX_CURSOR_SAMPLES: usize = 600_000;

/// The flow of one session run: consent, instructions, preview, the
/// trials with their feedback and breaks, the end. See the module
/// documentation and [`super::flow`].
#[derive(Debug, Clone)]
pub struct TrialMachine {
    calibration: CalibrationSettings,
    settings: TrialSettings,
    geometry: Geometry,
    flow: FlowPlan,
    trials: Vec<PlannedTrial>,
    /// Index into `trials` of the trial under way or next.
    next: usize,
    /// Ask for consent at the start (not when it was given in an earlier run).
    ask_consent: bool,
    /// Wait for the participant fields after consent (not when they were
    /// given in an earlier run, nor when the experiment has none).
    ask_fields: bool,
    state: State,
    /// A screen asked for whose first frame has not been reported yet.
    awaiting_onset: Option<Screen>,
    /// The last screen shown, for re-showing it after a pause.
    shown: Option<Screen>,
    /// The last cursor position, screen pixels.
    cursor_px: Option<(f64, f64)>,
}

const NS_PER_S: f64 = 1e9;

impl TrialMachine {
    /// A machine that runs `trials[first..]` (`first > 0` when resuming a
    /// session whose earlier trials are recorded), with no consent,
    /// preview, feedback or breaks; see [`TrialMachine::with_flow`].
    #[must_use]
    pub fn new(
        calibration: CalibrationSettings,
        settings: TrialSettings,
        geometry: Geometry,
        trials: Vec<PlannedTrial>,
        first: usize,
    ) -> TrialMachine {
        TrialMachine {
            calibration,
            settings,
            geometry,
            flow: FlowPlan {
                preview: super::definition::PreviewShow::None,
                ..FlowPlan::default()
            },
            next: first.min(trials.len()),
            trials,
            ask_consent: false,
            ask_fields: false,
            state: State::Instructions,
            awaiting_onset: None,
            shown: None,
            cursor_px: None,
        }
    }

    /// The machine with the session flow `flow`; `ask_consent` false skips
    /// the consent page (given in an earlier run). The participant fields
    /// are waited for when `flow.participant_fields` says so; see
    /// [`TrialMachine::with_fields_given`].
    #[must_use]
    pub fn with_flow(mut self, flow: FlowPlan, ask_consent: bool) -> TrialMachine {
        self.ask_consent = ask_consent && flow.consent_paragraphs > 0;
        self.ask_fields = flow.participant_fields;
        self.flow = flow;
        self
    }

    /// The machine that does not wait for the participant fields, when
    /// `given` (an earlier run of the session stored them).
    #[must_use]
    pub fn with_fields_given(mut self, given: bool) -> TrialMachine {
        self.ask_fields &= !given;
        self
    }

    /// The first actions: the consent page, the participant fields or the
    /// instructions (or finish at once when no trial is left).
    pub fn start(&mut self) -> Vec<Action> {
        let mut out = Vec::new();
        if self.next >= self.trials.len() {
            self.finish(SessionStatus::Complete, &mut out);
        } else if self.ask_consent {
            self.state = State::Consent { paragraph: 0 };
            self.show(Screen::Consent { paragraph: 0 }, &mut out);
        } else {
            self.after_consent(&mut out);
        }
        out
    }

    /// What follows consent (or the start, without a consent page): the
    /// participant fields when they are asked, else the instructions.
    fn after_consent(&mut self, out: &mut Vec<Action>) {
        if self.ask_fields {
            self.state = State::ParticipantFields;
            self.show(Screen::ParticipantFields, out);
        } else {
            self.state = State::Instructions;
            self.show(Screen::Instructions, out);
        }
    }

    /// Whether the machine waits for the participant fields now.
    #[must_use]
    pub fn awaits_fields(&self) -> bool {
        self.state == State::ParticipantFields
    }

    /// The participant fields were given at `t_ns` (the values themselves
    /// are the session's, validated by the driver): the instructions
    /// follow. Does nothing on any other screen.
    pub fn participant_given(&mut self, t_ns: u64) -> Vec<Action> {
        let mut out = Vec::new();
        if self.state == State::ParticipantFields {
            self.ask_fields = false;
            out.push(Action::Log(LogEntry::ParticipantFields { t_ns }));
            self.state = State::Instructions;
            self.show(Screen::Instructions, &mut out);
        }
        out
    }

    /// Tells the machine the display changed (window moved or resized).
    pub fn set_geometry(&mut self, geometry: Geometry) {
        self.geometry = geometry;
    }

    /// The display geometry in use.
    #[must_use]
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The trial under way or next, if any is left.
    #[must_use]
    pub fn current_trial(&self) -> Option<&PlannedTrial> {
        self.trials.get(self.next)
    }

    /// Every trial of the session, practice first.
    #[must_use]
    pub fn trials(&self) -> &[PlannedTrial] {
        &self.trials
    }

    /// The session flow.
    #[must_use]
    pub fn flow(&self) -> &FlowPlan {
        &self.flow
    }

    /// Whether the session has finished.
    #[must_use]
    pub fn is_finished(&self) -> bool {
        self.state == State::Finished
    }

    /// When the stimulus now up times out, if one is up.
    #[must_use]
    pub fn deadline_ns(&self) -> Option<u64> {
        match &self.state {
            State::Stimulus(StimulusState {
                onset_ns: Some(onset),
                ..
            }) => Some(onset + self.timeout_ns()),
            _ => None,
        }
    }

    fn timeout_ns(&self) -> u64 {
        (self.settings.timeout_s * NS_PER_S).round() as u64
    }

    /// Feeds one event in and returns what to do, in order.
    pub fn handle(&mut self, event: Event) -> Vec<Action> {
        let mut out = Vec::new();
        let deadline = self.deadline_ns().filter(|&d| event.t_ns() >= d);
        if let Some(deadline) = deadline {
            self.time_out(deadline, &mut out);
        }
        match event {
            // A frame that reached the screen after the deadline still showed
            // the stimulus; it must not count as the next screen's onset.
            Event::FramePresented { .. } if deadline.is_some() => {}
            Event::FramePresented { t_ns } => self.frame(t_ns, &mut out),
            Event::MouseClicked { x_px, y_px, t_ns } => {
                self.cursor_px = Some((x_px, y_px));
                self.click(x_px, y_px, t_ns, &mut out);
            }
            Event::KeyPressed { key, t_ns } => self.key(key, t_ns, &mut out),
            Event::MouseMoved { x_px, y_px, t_ns } => self.moved(x_px, y_px, t_ns),
            Event::Tick { .. } => {}
        }
        out
    }

    fn show(&mut self, screen: Screen, out: &mut Vec<Action>) {
        self.awaiting_onset = Some(screen.clone());
        self.shown = Some(screen.clone());
        out.push(Action::Show(screen));
    }

    fn frame(&mut self, t_ns: u64, out: &mut Vec<Action>) {
        if let Some(screen) = self.awaiting_onset.take() {
            out.push(Action::Log(LogEntry::ScreenOnset { screen, t_ns }));
            match &mut self.state {
                State::Calibration { onset_ns, .. }
                | State::Preview { onset_ns, .. }
                | State::Feedback { onset_ns }
                | State::Break { onset_ns, .. } => *onset_ns = Some(t_ns),
                State::Stimulus(s) => {
                    s.onset_ns = Some(t_ns);
                    s.last_frame_ns = t_ns;
                    s.frames = 1;
                }
                _ => {}
            }
            return;
        }
        let period_ns = NS_PER_S / self.geometry.refresh_hz;
        if let State::Stimulus(s) = &mut self.state {
            if s.onset_ns.is_some() {
                let interval = t_ns.saturating_sub(s.last_frame_ns);
                s.last_frame_ns = t_ns;
                s.frames += 1;
                s.max_interval_ns = Some(s.max_interval_ns.map_or(interval, |m| m.max(interval)));
                let periods = interval as f64 / period_ns;
                if periods > 1.5 {
                    s.dropped_frames += (periods.round() as u32).saturating_sub(1);
                }
            }
        }
    }

    /// Records a cursor position on the calibration and stimulus screens
    /// (after their onset; before it the subject cannot have seen them).
    fn moved(&mut self, x_px: f64, y_px: f64, t_ns: u64) {
        self.cursor_px = Some((x_px, y_px));
        let (sx, sy) = self.geometry.to_stimulus(x_px, y_px);
        let sample = |screen, onset: u64| CursorSample {
            screen,
            t_s: t_ns.saturating_sub(onset) as f64 / NS_PER_S,
            x_px: sx,
            y_px: sy,
        };
        match &mut self.state {
            State::Calibration {
                onset_ns: Some(onset),
                cursor,
                ..
            } if t_ns >= *onset && cursor.len() < MAX_CURSOR_SAMPLES => {
                cursor.push(sample(CursorScreen::Calibration, *onset));
            }
            State::Stimulus(s) => {
                s.last_px = (sx, sy);
                if let Some(onset) = s.onset_ns.filter(|&o| t_ns >= o) {
                    if s.cursor.len() < MAX_CURSOR_SAMPLES {
                        s.cursor.push(sample(CursorScreen::Stimulus, onset));
                    }
                } else {
                    // Before onset the subject cannot have seen it: the path starts here.
                    s.start_px = (sx, sy);
                }
            }
            _ => {}
        }
    }

    fn click(&mut self, x_px: f64, y_px: f64, t_ns: u64, out: &mut Vec<Action>) {
        let trial_number = self.trials.get(self.next).map(|t| t.trial);
        let log = |kind, stimulus: Option<(f64, f64)>, trial| {
            Action::Log(LogEntry::Click {
                t_ns,
                x_px,
                y_px,
                stimulus_x_px: stimulus.map(|s| s.0),
                stimulus_y_px: stimulus.map(|s| s.1),
                trial,
                kind,
            })
        };
        match &mut self.state {
            State::Instructions => {
                out.push(log(ClickKind::Continue, None, None));
                self.after_instructions(out);
            }
            State::Preview { onset_ns, then } => {
                if onset_ns.is_none_or(|o| t_ns < o) {
                    out.push(log(ClickKind::Early, None, trial_number));
                    return;
                }
                let then = *then;
                out.push(log(ClickKind::Continue, None, trial_number));
                self.after_preview(then, out);
            }
            State::Feedback { onset_ns } => {
                if onset_ns.is_none_or(|o| t_ns < o) {
                    out.push(log(ClickKind::Early, None, None));
                    return;
                }
                out.push(log(ClickKind::Continue, None, None));
                self.after_feedback(out);
            }
            State::Calibration {
                onset_ns,
                misses,
                cursor,
            } => {
                let Some(onset) = *onset_ns else {
                    out.push(log(ClickKind::Early, None, trial_number));
                    return;
                };
                let (cx, cy) = self.geometry.centre();
                if (x_px - cx).hypot(y_px - cy) <= self.calibration.click_tolerance_px {
                    out.push(log(ClickKind::CalibrationHit, None, trial_number));
                    let start_px = self.geometry.to_stimulus(x_px, y_px);
                    let state = StimulusState {
                        calibration_rt_s: t_ns.saturating_sub(onset) as f64 / NS_PER_S,
                        calibration_misses: *misses,
                        calibration_click_ns: t_ns,
                        onset_ns: None,
                        last_frame_ns: 0,
                        frames: 0,
                        dropped_frames: 0,
                        max_interval_ns: None,
                        misclicks: 0,
                        start_px,
                        last_px: start_px,
                        cursor: std::mem::take(cursor),
                    };
                    self.state = State::Stimulus(state);
                    let t = &self.trials[self.next];
                    let screen = Screen::Stimulus {
                        trial: t.trial,
                        image: t.image.clone(),
                    };
                    self.show(screen, out);
                } else {
                    *misses += 1;
                    out.push(log(ClickKind::CalibrationMiss, None, trial_number));
                }
            }
            State::Stimulus(s) => {
                let stimulus = self.geometry.to_stimulus(x_px, y_px);
                let onset = match s.onset_ns {
                    Some(onset) if t_ns >= onset => onset,
                    _ => {
                        out.push(log(ClickKind::Early, Some(stimulus), trial_number));
                        return;
                    }
                };
                let t = &self.trials[self.next];
                let hit = t
                    .target
                    .contains(stimulus.0, stimulus.1, self.settings.hit_margin_px);
                let kind = if hit {
                    ClickKind::Hit
                } else {
                    ClickKind::Misclick
                };
                out.push(log(kind, Some(stimulus), trial_number));
                s.last_px = stimulus;
                let since_onset_s = t_ns.saturating_sub(onset) as f64 / NS_PER_S;
                let (outcome, ending) = if hit {
                    trial_outcome(&self.settings, None, Some(since_onset_s))
                } else {
                    trial_outcome(&self.settings, Some(since_onset_s), None)
                };
                if ending.is_none() && outcome == Outcome::Timeout && !hit {
                    // A misclick under until-hit: counted, the trial goes on.
                    s.misclicks += 1;
                    return;
                }
                let record = self.record(outcome, onset, t_ns, Some(stimulus));
                self.end_trial(record, out);
            }
            State::Break { .. } => {
                let kind = if self.break_can_end(t_ns) {
                    ClickKind::Continue
                } else {
                    ClickKind::Early
                };
                out.push(log(kind, None, None));
                self.end_break(t_ns, out);
            }
            State::Consent { .. }
            | State::ParticipantFields
            | State::Paused { .. }
            | State::Finished => {
                out.push(log(ClickKind::Ignored, None, trial_number));
            }
        }
    }

    fn key(&mut self, key: Key, t_ns: u64, out: &mut Vec<Action>) {
        out.push(Action::Log(LogEntry::Key { t_ns, key }));
        match (&mut self.state, key) {
            (State::Consent { paragraph }, Key::ScrollDown | Key::ScrollUp) => {
                let last = self.flow.consent_paragraphs.saturating_sub(1);
                let p = if key == Key::ScrollDown {
                    (*paragraph + 1).min(last)
                } else {
                    paragraph.saturating_sub(1)
                };
                if p != *paragraph {
                    *paragraph = p;
                    self.show(Screen::Consent { paragraph: p }, out);
                }
            }
            (State::Consent { .. }, Key::Agree) => {
                out.push(Action::Log(LogEntry::Consent { t_ns, agreed: true }));
                self.after_consent(out);
            }
            (State::Consent { .. }, Key::Decline) => {
                out.push(Action::Log(LogEntry::Consent {
                    t_ns,
                    agreed: false,
                }));
                self.finish(SessionStatus::Declined, out);
            }
            (State::Instructions, Key::Continue) => self.after_instructions(out),
            (
                State::Preview {
                    onset_ns: Some(o),
                    then,
                },
                Key::Continue,
            ) if t_ns >= *o => {
                let then = *then;
                self.after_preview(then, out);
            }
            (State::Feedback { onset_ns: Some(o) }, Key::Continue) if t_ns >= *o => {
                self.after_feedback(out);
            }
            (State::Break { .. }, Key::Continue) => self.end_break(t_ns, out),
            (
                State::Instructions
                | State::Preview { .. }
                | State::Calibration { .. }
                | State::Stimulus(_)
                | State::Feedback { .. }
                | State::Break { .. },
                Key::Escape,
            ) => {
                let in_trial = matches!(self.state, State::Calibration { .. } | State::Stimulus(_));
                out.push(Action::Log(LogEntry::Pause {
                    t_ns,
                    interrupted_trial: in_trial.then(|| self.trials[self.next].trial),
                }));
                let before = std::mem::replace(&mut self.state, State::Finished);
                let screen = self.shown.clone().unwrap_or(Screen::Instructions);
                self.state = State::Paused {
                    before: Box::new(before),
                    screen,
                };
                self.show(Screen::Pause, out);
            }
            (State::Paused { .. }, Key::Continue) => {
                out.push(Action::Log(LogEntry::Resume { t_ns }));
                let State::Paused { before, screen } =
                    std::mem::replace(&mut self.state, State::Finished)
                else {
                    unreachable!("matched above")
                };
                match *before {
                    State::Calibration { .. } | State::Stimulus(_) => self.begin_trial(out),
                    other => {
                        // Re-shown: its onset is the new screen's first frame.
                        self.state = match other {
                            State::Preview { then, .. } => State::Preview {
                                onset_ns: None,
                                then,
                            },
                            State::Feedback { .. } => State::Feedback { onset_ns: None },
                            State::Break { after_trial, .. } => State::Break {
                                onset_ns: None,
                                after_trial,
                            },
                            other => other,
                        };
                        self.show(screen, out);
                    }
                }
            }
            (State::Paused { .. }, Key::Quit) => {
                out.push(Action::Log(LogEntry::Quit { t_ns }));
                self.finish(SessionStatus::Aborted, out);
            }
            _ => {}
        }
    }

    /// Whether the break under way may end at `t_ns`: it was drawn and
    /// its `min_s` has passed.
    fn break_can_end(&self, t_ns: u64) -> bool {
        matches!(self.state, State::Break { onset_ns: Some(o), .. } if t_ns >= o + self.flow.break_min_ns)
    }

    /// Ends the break under way (a click or Continue), if it may end.
    fn end_break(&mut self, t_ns: u64, out: &mut Vec<Action>) {
        if let State::Break { after_trial, .. } = self.state {
            if self.break_can_end(t_ns) {
                out.push(Action::Log(LogEntry::BreakEnd { after_trial, t_ns }));
                self.begin_next_trial(out);
            }
        }
    }

    fn time_out(&mut self, deadline: u64, out: &mut Vec<Action>) {
        let State::Stimulus(StimulusState {
            onset_ns: Some(onset),
            ..
        }) = self.state
        else {
            return;
        };
        out.push(Action::Log(LogEntry::Timeout {
            trial: self.trials[self.next].trial,
            t_ns: deadline,
        }));
        let record = self.record(Outcome::Timeout, onset, deadline, None);
        self.end_trial(record, out);
    }

    fn record(
        &self,
        outcome: Outcome,
        onset_ns: u64,
        end_ns: u64,
        click: Option<(f64, f64)>,
    ) -> TrialRecord {
        let State::Stimulus(s) = &self.state else {
            unreachable!("a trial is recorded only while its stimulus is up")
        };
        let t = &self.trials[self.next];
        let path = super::flow::path_measures(
            Some(s.start_px),
            &s.cursor,
            Some(click.unwrap_or(s.last_px)),
        );
        TrialRecord {
            trial: t.trial,
            practice: t.practice,
            layout: t.layout.clone(),
            condition: t.condition,
            image: t.image.clone(),
            outcome,
            rt_s: click.map(|_| (end_ns - onset_ns) as f64 / NS_PER_S),
            misclicks: s.misclicks,
            click_x_px: click.map(|c| c.0),
            click_y_px: click.map(|c| c.1),
            calibration_rt_s: s.calibration_rt_s,
            calibration_misses: s.calibration_misses,
            onset_s: onset_ns as f64 / NS_PER_S,
            offset_s: end_ns as f64 / NS_PER_S,
            frames: s.frames,
            dropped_frames: s.dropped_frames,
            max_frame_interval_s: s.max_interval_ns.map(|i| i as f64 / NS_PER_S),
            onset_latency_s: onset_ns.saturating_sub(s.calibration_click_ns) as f64 / NS_PER_S,
            mean_frame_interval_s: (s.frames > 1)
                .then(|| (s.last_frame_ns - onset_ns) as f64 / NS_PER_S / f64::from(s.frames - 1)),
            movement_onset_s: path.movement_onset_s,
            path_length_px: path.path_length_px,
            path_efficiency: path.path_efficiency,
            flags: Vec::new(),
            cursor: s.cursor.clone(),
        }
    }

    fn end_trial(&mut self, record: TrialRecord, out: &mut Vec<Action>) {
        let (practice, trial, rt_s, hit) =
            (record.practice, record.trial, record.rt_s, record.hit());
        out.push(Action::Record(Box::new(record)));
        self.next += 1;
        if practice && self.flow.feedback {
            let last_practice = self.trials.get(self.next).is_none_or(|t| !t.practice);
            self.state = State::Feedback { onset_ns: None };
            let text =
                super::flow::feedback_text(rt_s, hit, last_practice, &self.flow.feedback_words);
            self.show(Screen::Feedback { trial, text }, out);
            return;
        }
        self.after_trial(practice, trial, out);
    }

    fn after_feedback(&mut self, out: &mut Vec<Action>) {
        let trial = self
            .trials
            .get(self.next.wrapping_sub(1))
            .map_or(0, |t| t.trial);
        self.after_trial(true, trial, out);
    }

    /// After a recorded trial (and its feedback): a break or the next trial.
    fn after_trial(&mut self, practice: bool, trial: usize, out: &mut Vec<Action>) {
        let every = self.flow.break_every_trials;
        let main_done = self.trials[..self.next]
            .iter()
            .filter(|t| !t.practice)
            .count();
        let more = self.next < self.trials.len();
        if !practice && every > 0 && more && main_done % every == 0 {
            self.state = State::Break {
                onset_ns: None,
                after_trial: trial,
            };
            self.show(Screen::Break { after_trial: trial }, out);
            return;
        }
        self.begin_next_trial(out);
    }

    fn after_instructions(&mut self, out: &mut Vec<Action>) {
        if self.flow.preview == super::definition::PreviewShow::Once {
            let screen = match &self.flow.preview_image {
                Some(image) => Screen::Preview {
                    layout: None,
                    image: Some(image.clone()),
                    trial: None,
                },
                None => Screen::Preview {
                    layout: Some(
                        self.flow
                            .preview_layout
                            .clone()
                            .unwrap_or_else(|| self.trials[self.next].layout.clone()),
                    ),
                    image: None,
                    trial: None,
                },
            };
            self.state = State::Preview {
                onset_ns: None,
                then: AfterPreview::NextTrial,
            };
            self.show(screen, out);
        } else {
            self.begin_next_trial(out);
        }
    }

    fn after_preview(&mut self, then: AfterPreview, out: &mut Vec<Action>) {
        match then {
            AfterPreview::Calibration => self.begin_trial(out),
            AfterPreview::NextTrial => self.begin_next_trial(out),
        }
    }

    /// The next trial from its start: its preview (every-trial) or its dot;
    /// the end when none is left.
    fn begin_next_trial(&mut self, out: &mut Vec<Action>) {
        let Some(t) = self.trials.get(self.next) else {
            self.finish(SessionStatus::Complete, out);
            return;
        };
        if self.flow.preview == super::definition::PreviewShow::EveryTrial {
            let screen = Screen::Preview {
                layout: Some(t.layout.clone()),
                image: None,
                trial: Some(t.trial),
            };
            self.state = State::Preview {
                onset_ns: None,
                then: AfterPreview::Calibration,
            };
            self.show(screen, out);
        } else {
            self.begin_trial(out);
        }
    }

    fn begin_trial(&mut self, out: &mut Vec<Action>) {
        self.state = State::Calibration {
            onset_ns: None,
            misses: 0,
            cursor: Vec::new(),
        };
        let trial = self.trials[self.next].trial;
        self.show(Screen::Calibration { trial }, out);
        if self.calibration.warp_cursor {
            let (x_px, y_px) = self.geometry.centre();
            self.cursor_px = Some((x_px, y_px));
            out.push(Action::WarpCursor { x_px, y_px });
        }
    }

    fn finish(&mut self, status: SessionStatus, out: &mut Vec<Action>) {
        self.state = State::Finished;
        self.show(Screen::End, out);
        out.push(Action::Finish(status));
    }

    /// Feeds a frame presented after the session finished: logs the end
    /// screen's onset (its first frame) and nothing else.
    pub fn end_frame(&mut self, t_ns: u64) -> Vec<Action> {
        let mut out = Vec::new();
        if self.state == State::Finished {
            if let Some(screen) = self.awaiting_onset.take() {
                out.push(Action::Log(LogEntry::ScreenOnset { screen, t_ns }));
            }
        }
        out
    }
}
