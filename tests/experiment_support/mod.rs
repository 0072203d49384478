//! Fixtures shared by the experiment tests: a tiny stimulus set on disk, an
//! experiment file pointing at it, and a scripted subject that drives a
//! session by answering the screens it is shown.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use texsearch::experiment::definition::{Experiment, StimulusSet};
use texsearch::experiment::trial::{Action, Event, Geometry, Key, Rect, Screen};
use texsearch::experiment::Session;
use texsearch::stimuli::manifest::{Manifest, Region};

/// Stimulus width of the fixture set.
pub const WIDTH_PX: u32 = 64;
/// Stimulus height of the fixture set.
pub const HEIGHT_PX: u32 = 48;

/// The target of layout `i`: a 10×10 square whose place depends on `i`.
pub fn target(i: usize) -> Region {
    let x0 = 5.0 + (i % 4) as f64 * 12.0;
    let y0 = 5.0 + (i % 3) as f64 * 10.0;
    Region::from_polygon(vec![
        [x0, y0],
        [x0 + 10.0, y0],
        [x0 + 10.0, y0 + 10.0],
        [x0, y0 + 10.0],
    ])
}

#[path = "../fake_set/mod.rs"]
mod fake_set;
#[allow(unused_imports)]
pub use fake_set::{sha256, FakeSet};

/// Writes a stimulus set of `layouts` layouts (ids `L01`, `L02`, ...) with
/// tiny uniformly grey PNGs (a grey of its own per image) and a manifest
/// into `dir`.
pub fn write_stimulus_set(dir: &Path, layouts: usize) -> Manifest {
    fake_set::FakeSet {
        width_px: WIDTH_PX,
        height_px: HEIGHT_PX,
        generator: "texsearch tests",
        target,
        grey: |i, k, _, _| (i * 5 + k) as u8,
        preview_margin_px: None,
    }
    .write(dir, layouts)
}

/// A temporary lab: a stimulus set and an experiment file beside it.
pub struct Lab {
    pub dir: tempfile::TempDir,
    pub experiment_path: PathBuf,
}

impl Lab {
    /// A lab with `layouts` layouts and the given extra TOML (appended).
    pub fn new(layouts: usize, extra_toml: &str) -> Lab {
        let dir = tempfile::tempdir().unwrap();
        write_stimulus_set(&dir.path().join("set"), layouts);
        let experiment_path = dir.path().join("exp.toml");
        std::fs::write(
            &experiment_path,
            format!("name = \"texture-search\"\nstimulus_set = \"set\"\nseed = 99\n{extra_toml}"),
        )
        .unwrap();
        Lab {
            dir,
            experiment_path,
        }
    }

    pub fn experiment(&self) -> Experiment {
        Experiment::read(&self.experiment_path).unwrap()
    }

    pub fn stimuli(&self) -> StimulusSet {
        self.experiment().load_stimuli().unwrap()
    }

    pub fn data_dir(&self) -> PathBuf {
        self.experiment().data_dir()
    }
}

/// A 200×100 screen with the 64×48 stimulus drawn 1:1 at (68, 26), 60 Hz.
pub fn geometry() -> Geometry {
    Geometry {
        screen_width_px: 200.0,
        screen_height_px: 100.0,
        stimulus_rect: Rect {
            x_px: 68.0,
            y_px: 26.0,
            width_px: f64::from(WIDTH_PX),
            height_px: f64::from(HEIGHT_PX),
        },
        stimulus_width_px: f64::from(WIDTH_PX),
        stimulus_height_px: f64::from(HEIGHT_PX),
        refresh_hz: 60.0,
    }
}

/// Screen position of the centre of a stimulus-pixel region.
pub fn screen_centre_of(region: &Region) -> (f64, f64) {
    let g = geometry();
    let b = &region.bbox;
    (
        g.stimulus_rect.x_px + (b.x0 + b.x1) / 2.0,
        g.stimulus_rect.y_px + (b.y0 + b.y1) / 2.0,
    )
}

/// A scripted subject: answers each screen after fixed delays, on a clock
/// that it advances itself.
pub struct Subject {
    pub t_ns: u64,
    /// Search time before clicking the target, nanoseconds.
    pub search_ns: u64,
    /// The participant fields' values, given at their screen.
    pub participant: texsearch::experiment::participant::ParticipantInfo,
}

impl Subject {
    pub fn new() -> Subject {
        Subject {
            t_ns: 1_000_000_000,
            search_ns: 700_000_000,
            participant: Default::default(),
        }
    }

    /// Answers `actions` until the session asks for nothing more that this
    /// subject answers, or `stop` says so for a screen (then returns it).
    /// Returns every action the session handed back.
    pub fn run(
        &mut self,
        session: &mut Session,
        mut actions: Vec<Action>,
        mut stop: impl FnMut(&Screen) -> bool,
    ) -> Vec<Action> {
        let mut all = Vec::new();
        loop {
            let Some(screen) = actions.iter().find_map(|a| match a {
                Action::Show(s) => Some(s.clone()),
                _ => None,
            }) else {
                all.extend(actions);
                return all;
            };
            all.extend(actions);
            if stop(&screen) {
                return all;
            }
            actions = self.answer(session, &screen);
        }
    }

    fn answer(&mut self, session: &mut Session, screen: &Screen) -> Vec<Action> {
        let mut out = session
            .handle(Event::FramePresented { t_ns: self.t_ns })
            .unwrap();
        let key = match screen {
            Screen::Consent { .. } => Some(Key::Agree),
            Screen::Break { .. } => Some(Key::Continue),
            _ => None,
        };
        let (x_px, y_px, delay_ns) = match screen {
            Screen::ParticipantFields => {
                // Typed in a while after the screen came up.
                self.t_ns += 4_000_000_000;
                let given = session
                    .give_participant(self.participant.clone(), self.t_ns)
                    .unwrap();
                out.extend(given);
                self.t_ns += 50_000_000;
                return out;
            }
            Screen::Instructions => (10.0, 10.0, 2_000_000_000),
            Screen::Preview { .. } | Screen::Feedback { .. } => (10.0, 10.0, 1_000_000_000),
            // Longer than any break's min_s the tests set.
            Screen::Consent { .. } | Screen::Break { .. } => (0.0, 0.0, 3_000_000_000),
            Screen::Calibration { .. } => (100.0, 50.0, 300_000_000),
            Screen::Stimulus { .. } => {
                let trial = session.machine().current_trial().unwrap();
                let (x, y) = screen_centre_of(&trial.target);
                (x, y, self.search_ns)
            }
            Screen::Pause | Screen::End => return out,
        };
        // Frames at 60 Hz while the subject looks.
        let period_ns = 16_666_667;
        let mut t = self.t_ns;
        while t + period_ns < self.t_ns + delay_ns {
            t += period_ns;
            out.extend(session.handle(Event::FramePresented { t_ns: t }).unwrap());
        }
        self.t_ns += delay_ns;
        let event = match key {
            Some(key) => Event::KeyPressed {
                key,
                t_ns: self.t_ns,
            },
            None => Event::MouseClicked {
                x_px,
                y_px,
                t_ns: self.t_ns,
            },
        };
        out.extend(session.handle(event).unwrap());
        self.t_ns += 50_000_000;
        out
    }
}

/// The rows of a session CSV as (header, rows).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let header = reader.headers().unwrap().iter().map(String::from).collect();
    let rows = reader
        .records()
        .map(|r| r.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

/// The screens among `actions`, in order.
pub fn shows(actions: &[Action]) -> Vec<Screen> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Show(s) => Some(s.clone()),
            _ => None,
        })
        .collect()
}
