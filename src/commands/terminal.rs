//! How a command's [`Event`]s look on the standard error: progress bars
//! when it is a terminal, one plain line per step otherwise (a log file
//! stays readable).

use std::io::IsTerminal;
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};

use super::Event;
use crate::stimuli::generate::Progress;

/// Shows [`Event`]s on the standard error.
#[derive(Debug)]
pub struct Terminal {
    interactive: bool,
    bar: Mutex<Option<ProgressBar>>,
}

/// The generation bar's layout.
const GENERATE_BAR: &str = "{bar:40} {pos}/{len} layouts {msg} [{elapsed}]";
/// The power analysis bar's layout.
const POWER_BAR: &str = "{bar:40} {pos}/{len} experiments, {elapsed} elapsed, ETA {eta}";

impl Terminal {
    /// Bars if the standard error is a terminal, lines otherwise.
    #[must_use]
    pub fn stderr() -> Terminal {
        Terminal {
            interactive: std::io::stderr().is_terminal(),
            bar: Mutex::new(None),
        }
    }

    /// Shows `event`.
    pub fn report(&self, event: Event<'_>) {
        match event {
            Event::GeneratingMissingSet { dir } => eprintln!(
                "stimulus set {} not found: generating it from the built-in scenes",
                dir.display()
            ),
            Event::Generate(Progress::RemovedStale { path }) => eprintln!(
                "removed stale staging folder {} (left by a run that was stopped)",
                path.display()
            ),
            Event::Generate(Progress::Started { layouts }) if self.interactive => {
                self.with_bar(layouts as u64, GENERATE_BAR, |_| ());
            }
            Event::Generate(Progress::Started { layouts }) => {
                eprintln!("generating {layouts} layouts");
            }
            Event::Generate(Progress::LayoutDone { id, done, total }) if self.interactive => {
                self.with_bar(total as u64, GENERATE_BAR, |bar| {
                    bar.set_position(done as u64);
                    bar.set_message(id.to_string());
                });
            }
            Event::Generate(Progress::LayoutDone { id, done, total }) => {
                eprintln!("layout {done}/{total} {id} done");
            }
            Event::Trial(crate::present::RunProgress::Trial {
                trial,
                practice,
                layout,
                condition,
                outcome,
                rt_s,
            }) => eprintln!(
                "trial {trial}{}: {layout} {condition} {}{}",
                if practice { " (practice)" } else { "" },
                outcome.name(),
                rt_s.map_or(String::new(), |rt| format!(" {rt:.3} s"))
            ),
            Event::SimulatedExperiment { total } if self.interactive => {
                self.with_bar(total, POWER_BAR, |bar| bar.inc(1));
            }
            Event::SimulatedExperiment { .. } => {}
        }
    }

    /// Calls `f` with the bar of `len` steps (made with `template` if there
    /// is none), and clears the bar once it is full.
    fn with_bar(&self, len: u64, template: &str, f: impl FnOnce(&ProgressBar)) {
        let mut bar = self
            .bar
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let current = bar.get_or_insert_with(|| {
            ProgressBar::new(len)
                .with_style(ProgressStyle::with_template(template).expect("a valid template"))
        });
        f(current);
        if current.position() >= len {
            current.finish_and_clear();
            *bar = None;
        }
    }
}
