//! Driving a real session with a simulated observer: the same trial state
//! machine and the same session writer as a subject in the lab, fed with
//! simulated frames and clicks on a simulated clock.
//!
//! The simulated display refreshes at [`REFRESH_HZ`]; every frame is
//! reported, so the frame columns of the session file are filled as a
//! presenter would fill them. A screen's onset is the first frame after the
//! machine asked for it, and a click `t` seconds after onset arrives at
//! exactly onset + `t`, so the recorded `rt_s` is the drawn search time to
//! the nanosecond. Clicks land in screen pixels: calibration clicks near the
//! centre (or, for a calibration miss, beside the dot), misclicks anywhere
//! on the stimulus off the target, target clicks uniformly inside the target
//! polygon.

use super::observer::{Observer, SimSubject};
use super::random::Stream;
use super::SimError;
use crate::experiment::definition::{Experiment, StimulusSet};
use crate::experiment::trial::{Action, Event, Geometry, Rect, Screen, SessionStatus};
use crate::experiment::Session;
use crate::stimuli::manifest::Region;

/// Refresh rate of the simulated display.
pub const REFRESH_HZ: f64 = 60.0;
/// Smallest simulated screen; larger stimuli get a screen of their size.
pub const SCREEN_PX: (u32, u32) = (1024, 768);

/// The simulated display: at least [`SCREEN_PX`], the stimulus placed as
/// the experiment's `display.scaling` says.
///
/// # Errors
/// [`SimError::Display`] if [`Rect::for_stimulus`] refuses the screen (it
/// cannot, as the simulated screen is never smaller than the stimulus).
pub fn geometry(experiment: &Experiment, stimuli: &StimulusSet) -> Result<Geometry, SimError> {
    let m = &stimuli.manifest;
    let (sw, sh) = (SCREEN_PX.0.max(m.width_px), SCREEN_PX.1.max(m.height_px));
    let rect = Rect::for_stimulus(
        &experiment.definition.display,
        sw,
        sh,
        m.width_px,
        m.height_px,
    )
    .map_err(|e| SimError::Display(e.to_string()))?;
    Ok(Geometry {
        screen_width_px: f64::from(sw),
        screen_height_px: f64::from(sh),
        stimulus_rect: rect,
        stimulus_width_px: f64::from(m.width_px),
        stimulus_height_px: f64::from(m.height_px),
        refresh_hz: REFRESH_HZ,
    })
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

/// Runs `session` of `experiment` to its end with `subject` of
/// `observer`: instructions, every trial, the end screen. Returns how the
/// session finished.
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
    let guard_ns = ((d.trial.timeout_s + 10.0) * 1e9) as u64;
    let p = observer.params();
    let mut clicks = observer.click_stream(&subject.id);
    let mut driver = Driver {
        session,
        t_ns: 1_000_000_000,
        shown: None,
        finished: None,
    };
    let actions = driver.session.begin()?;
    driver.take(actions);
    let mut draw = None;
    loop {
        if let Some(status) = driver.finished {
            return Ok(status);
        }
        let screen = driver.shown.take().ok_or(SimError::Stuck)?;
        let g = *driver.session.machine().geometry();
        let (cx, cy) = g.centre();
        let to_screen = |(x, y): (f64, f64)| {
            let r = &g.stimulus_rect;
            (
                r.x_px + x * r.width_px / g.stimulus_width_px,
                r.y_px + y * r.height_px / g.stimulus_height_px,
            )
        };
        let trial = driver.session.machine().current_trial().cloned();
        // Clicks as (seconds after onset, screen x, screen y).
        let mut script: Vec<(f64, f64, f64)> = Vec::new();
        match (&screen, trial) {
            (Screen::Instructions, _) => script.push((p.instructions_s, cx, cy)),
            (Screen::Calibration { .. }, Some(trial)) => {
                // The trial's draws happen at its calibration screen, in
                // presentation order, exactly as the in-memory simulation
                // draws them.
                let d = observer.trial(subject, &trial.layout, trial.condition);
                if d.calibration_miss {
                    let angle = clicks.uniform_in(0.0, std::f64::consts::TAU);
                    let r = tolerance_px + clicks.uniform_in(4.0, 40.0);
                    script.push((
                        0.6 * d.calibration_s,
                        cx + r * angle.cos(),
                        cy + r * angle.sin(),
                    ));
                }
                let angle = clicks.uniform_in(0.0, std::f64::consts::TAU);
                let r = 0.5 * tolerance_px * clicks.uniform().sqrt();
                script.push((d.calibration_s, cx + r * angle.cos(), cy + r * angle.sin()));
                draw = Some(d);
            }
            (Screen::Stimulus { .. }, Some(trial)) => {
                let d = draw.take().ok_or(SimError::Stuck)?;
                for &t in &d.misclick_times_s {
                    let (w, h) = (g.stimulus_width_px, g.stimulus_height_px);
                    if let Some(pt) = point_outside(&trial.target, w, h, margin_px, &mut clicks) {
                        let (x, y) = to_screen(pt);
                        script.push((t, x, y));
                    }
                }
                let (x, y) = to_screen(point_inside(&trial.target, &mut clicks));
                script.push((d.search_time_s, x, y));
            }
            // The end screen follows the last trial with `Finish`; a pause
            // never happens without a key.
            _ => return Err(SimError::Stuck),
        }
        driver.present(&script, guard_ns)?;
    }
}

/// Feeds the session frames and clicks on the simulated clock.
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

    fn send(&mut self, event: Event) -> Result<bool, SimError> {
        let actions = self.session.handle(event)?;
        self.take(actions);
        Ok(self.shown.is_some() || self.finished.is_some())
    }

    /// Shows the current screen from the next frame on and clicks as
    /// `script` says (seconds after onset), with a frame every refresh,
    /// until the machine moves on (a click or the timeout).
    fn present(&mut self, script: &[(f64, f64, f64)], guard_ns: u64) -> Result<(), SimError> {
        let period_ns = (1e9 / REFRESH_HZ).round() as u64;
        let onset_ns = self.t_ns;
        let mut frame_ns = onset_ns;
        let mut clicks = script
            .iter()
            .map(|&(t_s, x, y)| (onset_ns + (t_s * 1e9).round() as u64, x, y))
            .peekable();
        loop {
            let event = match clicks.peek() {
                Some(&(t_ns, x_px, y_px)) if t_ns < frame_ns => {
                    clicks.next();
                    Event::MouseClicked { x_px, y_px, t_ns }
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
                return Ok(());
            }
            if t_ns > onset_ns + guard_ns {
                return Err(SimError::Stuck);
            }
        }
    }
}
