//! The trial state machine: instructions, then per trial a calibration dot
//! and a stimulus, with pause, resume and quit. No window lives here.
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
    /// 1-based trial number.
    pub trial: usize,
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
    /// Leave the instructions, or resume from the pause (Space, Enter).
    Continue,
    /// From the pause, end the session as aborted (Q).
    Quit,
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
    /// The instruction text.
    Instructions,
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
    /// The pause screen (experimenter: continue or quit).
    Pause,
    /// The end screen.
    End,
}

/// How a session ended, or that it has not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SessionStatus {
    /// Started, not finished (or the program died).
    Running,
    /// Every trial recorded.
    Complete,
    /// Quit from the pause screen before the last trial.
    Aborted,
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

/// Everything measured in one trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// 1-based trial number.
    pub trial: usize,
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
    /// Left the instructions.
    Continue,
    /// On the calibration dot: the stimulus follows.
    CalibrationHit,
    /// Off the calibration dot.
    CalibrationMiss,
    /// On the target.
    Hit,
    /// Off the target.
    Misclick,
    /// Before the screen's onset: ignored.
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
    /// A trial has finished: append it to the session data.
    Record(TrialRecord),
    /// Append this line to the event log.
    Log(LogEntry),
    /// The session is over.
    Finish(SessionStatus),
}

#[derive(Debug, Clone, PartialEq)]
enum State {
    Instructions,
    Calibration { onset_ns: Option<u64>, misses: u32 },
    Stimulus(StimulusState),
    Paused { interrupted_trial: bool },
    Finished,
}

#[derive(Debug, Clone, PartialEq)]
struct StimulusState {
    calibration_rt_s: f64,
    calibration_misses: u32,
    onset_ns: Option<u64>,
    last_frame_ns: u64,
    frames: u32,
    dropped_frames: u32,
    max_interval_ns: Option<u64>,
    misclicks: u32,
}

/// The trial flow of one session run. See the module documentation.
#[derive(Debug, Clone)]
pub struct TrialMachine {
    calibration: CalibrationSettings,
    settings: TrialSettings,
    geometry: Geometry,
    trials: Vec<PlannedTrial>,
    /// Index into `trials` of the trial under way or next.
    next: usize,
    state: State,
    /// A screen asked for whose first frame has not been reported yet.
    awaiting_onset: Option<Screen>,
}

const NS_PER_S: f64 = 1e9;

impl TrialMachine {
    /// A machine that runs `trials[first..]` (`first > 0` when resuming a
    /// session whose earlier trials are recorded).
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
            next: first.min(trials.len()),
            trials,
            state: State::Instructions,
            awaiting_onset: None,
        }
    }

    /// The first actions: show the instructions (or finish at once when no
    /// trial is left).
    pub fn start(&mut self) -> Vec<Action> {
        let mut out = Vec::new();
        if self.next >= self.trials.len() {
            self.finish(SessionStatus::Complete, &mut out);
        } else {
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
            Event::MouseClicked { x_px, y_px, t_ns } => self.click(x_px, y_px, t_ns, &mut out),
            Event::KeyPressed { key, t_ns } => self.key(key, t_ns, &mut out),
            Event::MouseMoved { .. } | Event::Tick { .. } => {}
        }
        out
    }

    fn show(&mut self, screen: Screen, out: &mut Vec<Action>) {
        self.awaiting_onset = Some(screen.clone());
        out.push(Action::Show(screen));
    }

    fn frame(&mut self, t_ns: u64, out: &mut Vec<Action>) {
        if let Some(screen) = self.awaiting_onset.take() {
            out.push(Action::Log(LogEntry::ScreenOnset { screen, t_ns }));
            match &mut self.state {
                State::Calibration { onset_ns, .. } => *onset_ns = Some(t_ns),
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
                self.begin_trial(out);
            }
            State::Calibration { onset_ns, misses } => {
                let Some(onset) = *onset_ns else {
                    out.push(log(ClickKind::Early, None, trial_number));
                    return;
                };
                let (cx, cy) = self.geometry.centre();
                if (x_px - cx).hypot(y_px - cy) <= self.calibration.click_tolerance_px {
                    out.push(log(ClickKind::CalibrationHit, None, trial_number));
                    let state = StimulusState {
                        calibration_rt_s: t_ns.saturating_sub(onset) as f64 / NS_PER_S,
                        calibration_misses: *misses,
                        onset_ns: None,
                        last_frame_ns: 0,
                        frames: 0,
                        dropped_frames: 0,
                        max_interval_ns: None,
                        misclicks: 0,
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
                let ends = hit || self.settings.response == super::ResponsePolicy::FirstClick;
                if !ends {
                    s.misclicks += 1;
                    return;
                }
                let outcome = if hit { Outcome::Hit } else { Outcome::Miss };
                let record = self.record(outcome, onset, t_ns, Some(stimulus));
                self.end_trial(record, out);
            }
            State::Paused { .. } | State::Finished => {
                out.push(log(ClickKind::Ignored, None, trial_number))
            }
        }
    }

    fn key(&mut self, key: Key, t_ns: u64, out: &mut Vec<Action>) {
        out.push(Action::Log(LogEntry::Key { t_ns, key }));
        match (&self.state, key) {
            (State::Instructions, Key::Continue) => self.begin_trial(out),
            (State::Instructions | State::Calibration { .. } | State::Stimulus(_), Key::Escape) => {
                let interrupted_trial = !matches!(self.state, State::Instructions);
                out.push(Action::Log(LogEntry::Pause {
                    t_ns,
                    interrupted_trial: interrupted_trial.then(|| self.trials[self.next].trial),
                }));
                self.state = State::Paused { interrupted_trial };
                self.show(Screen::Pause, out);
            }
            (State::Paused { interrupted_trial }, Key::Continue) => {
                let interrupted_trial = *interrupted_trial;
                out.push(Action::Log(LogEntry::Resume { t_ns }));
                if interrupted_trial {
                    self.begin_trial(out);
                } else {
                    self.state = State::Instructions;
                    self.show(Screen::Instructions, out);
                }
            }
            (State::Paused { .. }, Key::Quit) => {
                out.push(Action::Log(LogEntry::Quit { t_ns }));
                self.finish(SessionStatus::Aborted, out);
            }
            _ => {}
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
        TrialRecord {
            trial: t.trial,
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
        }
    }

    fn end_trial(&mut self, record: TrialRecord, out: &mut Vec<Action>) {
        out.push(Action::Record(record));
        self.next += 1;
        if self.next >= self.trials.len() {
            self.finish(SessionStatus::Complete, out);
        } else {
            self.begin_trial(out);
        }
    }

    fn begin_trial(&mut self, out: &mut Vec<Action>) {
        self.state = State::Calibration {
            onset_ns: None,
            misses: 0,
        };
        let trial = self.trials[self.next].trial;
        self.show(Screen::Calibration { trial }, out);
        if self.calibration.warp_cursor {
            let (x_px, y_px) = self.geometry.centre();
            out.push(Action::WarpCursor { x_px, y_px });
        }
    }

    fn finish(&mut self, status: SessionStatus, out: &mut Vec<Action>) {
        self.state = State::Finished;
        self.show(Screen::End, out);
        out.push(Action::Finish(status));
    }
}
