//! Driving a real session with a simulated observer: the same trial state
//! machine and the same session writer as a subject in the lab, fed with
//! simulated frames and clicks on a simulated clock.
//!
//! The simulated display refreshes at [`REFRESH_HZ`]; every frame is
//! reported, so the frame columns of the session file are filled as a
//! presenter would fill them. A screen's onset is the first frame after the
//! machine asked for it, and a click `t` seconds after onset arrives at
//! exactly onset + `t`, so the recorded `rt_s` is the drawn search time to
//! the nanosecond. The observer goes through the whole flow a subject
//! does: it agrees to consent, reads instructions, preview and feedback,
//! rests through breaks, and does the practice trials. Clicks land in screen pixels: calibration clicks near the
//! centre (or, for a calibration miss, beside the dot), misclicks anywhere
//! on the stimulus off the target, target clicks uniformly inside the target
//! polygon.

use super::observer::{Observer, SimSubject};
use super::random::Stream;
use super::SimError;
use crate::experiment::definition::{Experiment, StimulusSet};
use crate::experiment::open::Display;
use crate::experiment::participant::{simulated_values, ParticipantInfo};
use crate::experiment::trial::{Action, Event, Key, Screen, SessionStatus};
use crate::experiment::Session;
use crate::stimuli::manifest::Region;

/// Refresh rate of the simulated display.
pub const REFRESH_HZ: f64 = 60.0;
/// Smallest simulated screen; larger stimuli get a screen of their size.
pub const SCREEN_PX: (u32, u32) = (1024, 768);

/// The simulated display: at least [`SCREEN_PX`], larger for larger
/// stimuli, refreshing at [`REFRESH_HZ`], with `facts` for the sidecar.
#[must_use]
pub fn display(stimuli: &StimulusSet, facts: serde_json::Value) -> Display {
    let m = &stimuli.manifest;
    Display {
        width_px: SCREEN_PX.0.max(m.width_px),
        height_px: SCREEN_PX.1.max(m.height_px),
        refresh_hz: REFRESH_HZ,
        facts,
    }
}

/// A point drawn uniformly inside `region` (rejection sampling in its
/// bounding box; the mean of its vertices if 1000 draws all miss a polygon
/// too thin to hit).
fn point_inside(region: &Region, s: &mut Stream) -> (f64, f64) {
    let b = &region.bbox;
    for _ in 0..1000 {
        let (x, y) = (s.uniform_in(b.x0, b.x1), s.uniform_in(b.y0, b.y1));
        if region.contains(x, y, 0.0) {
            return (x, y);
        }
    }
    let n = region.polygon.len() as f64;
    let (sx, sy) = region
        .polygon
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p[0], b + p[1]));
    (sx / n, sy / n)
}

/// A point on the stimulus at least `margin_px` outside `region`, if one is
/// found in 1000 draws.
fn point_outside(
    region: &Region,
    w: f64,
    h: f64,
    margin_px: f64,
    s: &mut Stream,
) -> Option<(f64, f64)> {
    (0..1000)
        .map(|_| (s.uniform_in(0.0, w), s.uniform_in(0.0, h)))
        .find(|&(x, y)| !region.contains(x, y, margin_px + 1.0))
}

/// One simulated input, at a time after the screen's onset.
#[derive(Debug, Clone, Copy)]
enum Input {
    Click(f64, f64),
    Move(f64, f64),
    Key(Key),
}

/// Runs `session` of `experiment` to its end with `subject` of
/// `observer`: consent (agreed), instructions, preview, practice trials
/// with their feedback, the main trials with their breaks, the end screen.
/// Practice trials draw from a stream of their own (`<id>-practice`, with
/// the subject's effect), so the main trials draw exactly what
/// [`super::memory::simulate`] draws. The cursor moves in a straight line
/// from the centre to the target click over the last 70% of each search.
/// Returns how the session finished.
///
/// # Errors
/// [`SimError::Session`] when a session file cannot be written;
/// [`SimError::Stuck`] if the machine stops advancing (a bug).
pub fn run_session(
    session: &mut Session,
    experiment: &Experiment,
    observer: &Observer,
    subject: &mut SimSubject,
) -> Result<SessionStatus, SimError> {
    let d = &experiment.definition;
    let tolerance_px = d.calibration.click_tolerance_px;
    let margin_px = d.trial.hit_margin_px;
    let guard_ns = ((d.trial.timeout_s + d.breaks.min_s + 10.0) * 1e9) as u64;
    let p = observer.params();
    let mut clicks = observer.click_stream(&subject.id);
    let mut practice_subject = observer.subject(&format!("{}-practice", subject.id));
    practice_subject.effect_log = subject.effect_log;
    let mut driver = Driver {
        session,
        t_ns: 1_000_000_000,
        shown: None,
        finished: None,
    };
    let actions = driver.session.begin()?;
    driver.take(actions);
    let mut draw = None;
    let mut calibration_click = (0.0, 0.0);
    loop {
        if let Some(status) = driver.finished {
            return Ok(status);
        }
        let screen = driver.shown.take().ok_or(SimError::Stuck)?;
        let g = *driver.session.machine().geometry();
        let (cx, cy) = g.centre();
        let trial = driver.session.machine().current_trial().cloned();
        let mut script: Vec<(f64, Input)> = Vec::new();
        match (&screen, trial) {
            (Screen::Consent { .. }, _) => script.push((p.instructions_s, Input::Key(Key::Agree))),
            (Screen::ParticipantFields, _) => {
                // Answered as a person fills in the form: after a while,
                // with the observer's values.
                let values = simulated_values(&d.participant.fields);
                driver.give_fields(values, p.instructions_s)?;
                continue;
            }
            (Screen::Instructions | Screen::Preview { .. } | Screen::Feedback { .. }, _) => {
                script.push((p.instructions_s, Input::Click(cx, cy)));
            }
            (Screen::Break { .. }, _) => {
                script.push((d.breaks.min_s + p.instructions_s, Input::Key(Key::Continue)))
            }
            (Screen::Calibration { .. }, Some(trial)) => {
                // The trial's draws happen at its calibration screen, in
                // presentation order, exactly as the in-memory simulation
                // draws them.
                let who = if trial.practice {
                    &mut practice_subject
                } else {
                    &mut *subject
                };
                let d = observer.trial(who, &trial.layout, trial.condition);
                if d.calibration_miss {
                    let angle = clicks.uniform_in(0.0, std::f64::consts::TAU);
                    let r = tolerance_px + clicks.uniform_in(4.0, 40.0);
                    script.push((
                        0.6 * d.calibration_s,
                        Input::Click(cx + r * angle.cos(), cy + r * angle.sin()),
                    ));
                }
                let angle = clicks.uniform_in(0.0, std::f64::consts::TAU);
                let r = 0.5 * tolerance_px * clicks.uniform().sqrt();
                calibration_click = (cx + r * angle.cos(), cy + r * angle.sin());
                script.push((
                    d.calibration_s,
                    Input::Click(calibration_click.0, calibration_click.1),
                ));
                draw = Some(d);
            }
            (Screen::Stimulus { .. }, Some(trial)) => {
                let d = draw.take().ok_or(SimError::Stuck)?;
                for &t in &d.misclick_times_s {
                    let (w, h) = (g.stimulus_width_px, g.stimulus_height_px);
                    if let Some(pt) = point_outside(&trial.target, w, h, margin_px, &mut clicks) {
                        let (x, y) = g.to_screen(pt.0, pt.1);
                        script.push((t, Input::Click(x, y)));
                    }
                }
                let target = point_inside(&trial.target, &mut clicks);
                let (x, y) = g.to_screen(target.0, target.1);
                let period_s = 1.0 / REFRESH_HZ;
                let (t0, t1) = (0.3 * d.search_time_s, d.search_time_s);
                let steps = ((t1 - t0) / period_s).floor() as usize;
                let (sx, sy) = calibration_click;
                for k in 1..steps {
                    let f = k as f64 / steps as f64;
                    script.push((
                        t0 + k as f64 * period_s,
                        Input::Move(sx + f * (x - sx), sy + f * (y - sy)),
                    ));
                }
                script.push((d.search_time_s, Input::Click(x, y)));
                script.sort_by(|a, b| a.0.total_cmp(&b.0));
            }
            // The end screen follows the last trial with `Finish`; a pause
            // never happens without a key.
            _ => return Err(SimError::Stuck),
        }
        driver.present(&script, guard_ns)?;
    }
}

/// Feeds the session frames and inputs on the simulated clock.
struct Driver<'a> {
    session: &'a mut Session,
    t_ns: u64,
    shown: Option<Screen>,
    finished: Option<SessionStatus>,
}

impl Driver<'_> {
    /// Notes the screen asked for and whether the session finished.
    fn take(&mut self, actions: Vec<Action>) {
        for action in actions {
            match action {
                Action::Show(screen) => self.shown = Some(screen),
                Action::Finish(status) => self.finished = Some(status),
                _ => {}
            }
        }
    }

    /// Shows the participant fields screen (its first frame now) and gives
    /// `values` `after_s` seconds later.
    fn give_fields(&mut self, values: ParticipantInfo, after_s: f64) -> Result<(), SimError> {
        let period_ns = (1e9 / REFRESH_HZ).round() as u64;
        self.send(Event::FramePresented { t_ns: self.t_ns })?;
        let t_ns = self.t_ns + (after_s * 1e9).round() as u64;
        let actions = self.session.give_participant(values, t_ns)?;
        self.take(actions);
        if self.shown.is_none() && self.finished.is_none() {
            return Err(SimError::Stuck);
        }
        self.t_ns = t_ns + period_ns;
        Ok(())
    }

    fn send(&mut self, event: Event) -> Result<bool, SimError> {
        let actions = self.session.handle(event)?;
        self.take(actions);
        Ok(self.shown.is_some() || self.finished.is_some())
    }

    /// Shows the current screen from the next frame on and gives the
    /// inputs of `script` (seconds after onset), with a frame every
    /// refresh, until the machine moves on (an input or the timeout). When
    /// the session finished, the end screen's first frame is still shown.
    fn present(&mut self, script: &[(f64, Input)], guard_ns: u64) -> Result<(), SimError> {
        let period_ns = (1e9 / REFRESH_HZ).round() as u64;
        let onset_ns = self.t_ns;
        let mut frame_ns = onset_ns;
        let mut inputs = script
            .iter()
            .map(|&(t_s, input)| (onset_ns + (t_s * 1e9).round() as u64, input))
            .peekable();
        loop {
            let event = match inputs.peek() {
                Some(&(t_ns, input)) if t_ns < frame_ns => {
                    inputs.next();
                    match input {
                        Input::Click(x_px, y_px) => Event::MouseClicked { x_px, y_px, t_ns },
                        Input::Move(x_px, y_px) => Event::MouseMoved { x_px, y_px, t_ns },
                        Input::Key(key) => Event::KeyPressed { key, t_ns },
                    }
                }
                _ => {
                    let e = Event::FramePresented { t_ns: frame_ns };
                    frame_ns += period_ns;
                    e
                }
            };
            let t_ns = event.t_ns();
            if self.send(event)? {
                // The next screen's first frame is the next refresh.
                self.t_ns = t_ns + period_ns;
                if self.finished.is_some() {
                    self.session
                        .handle(Event::FramePresented { t_ns: self.t_ns })?;
                }
                return Ok(());
            }
            if t_ns > onset_ns + guard_ns {
                return Err(SimError::Stuck);
            }
        }
    }
}
