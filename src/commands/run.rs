//! `texsearch run` (a subject's session in a window) and `texsearch serve`
//! (sessions in web browsers): both present the experiment, and both take
//! a session number with the same bound.

use std::io::{BufRead, Write};
use std::path::PathBuf;

use super::{ensure_stimuli, CommandError, Event, Report};
use crate::experiment::participant;
use crate::experiment::subjects::{Holder, Ledger};
use crate::experiment::trial::SessionStatus;
use crate::experiment::{Experiment, SubjectId};
use crate::online::listener::Limits;
use crate::online::server::{self as online_server, RunLimits};
use crate::online::ServeOptions;
use crate::present::{self, FieldsPrompt, PresentError, RunOptions, RunOutcome, REFRESH_HZ_RANGE};
use crate::range::InRange;

/// The session numbers `--session` takes.
pub const SESSION_RANGE: InRange<u32> = InRange::at_least(1, "a session number");

/// The address `texsearch serve` listens on unless told.
pub const DEFAULT_LISTEN: &str = "127.0.0.1:8080";

/// `texsearch serve`'s connection limits as the command line gives them
/// (docs/online.md, "Limits").
#[derive(Debug, Clone, Copy, PartialEq, clap::Args)]
pub struct ServeLimitArgs {
    /// Close a connection whose request head is not complete within S
    /// seconds of its opening or of its previous response.
    #[arg(long, value_name = "S", default_value_t = crate::online::listener::HEADER_TIMEOUT.as_secs_f64(), value_parser = crate::online::listener::TIMEOUT_S_RANGE.parser())]
    pub header_timeout_s: f64,
    /// Refuse a request whose body has not arrived S seconds after its head.
    #[arg(long, value_name = "S", default_value_t = crate::online::listener::BODY_TIMEOUT.as_secs_f64(), value_parser = crate::online::listener::TIMEOUT_S_RANGE.parser())]
    pub body_timeout_s: f64,
    /// Connections open at once, over all clients; more are closed at once.
    #[arg(long, value_name = "N", default_value_t = crate::online::listener::MAX_CONNECTIONS, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub max_connections: usize,
    /// Connections open at once from one client address (an IPv6 /64);
    /// more are closed at once. Behind a reverse proxy every connection
    /// comes from the proxy: set it to --max-connections.
    #[arg(long, value_name = "N", default_value_t = crate::online::listener::MAX_CONNECTIONS_PER_ADDRESS, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    pub max_connections_per_address: usize,
    /// On Ctrl-C or SIGTERM, wait at most S seconds for requests in flight.
    #[arg(long, value_name = "S", default_value_t = crate::online::listener::SHUTDOWN_TIMEOUT.as_secs_f64(), value_parser = crate::online::listener::TIMEOUT_S_RANGE.parser())]
    pub shutdown_timeout_s: f64,
    /// Close the session files of a run whose page sent nothing for S
    /// seconds; its next request opens the session again.
    #[arg(long, value_name = "S", default_value_t = online_server::RUN_IDLE_TIMEOUT.as_secs_f64(), value_parser = crate::online::listener::TIMEOUT_S_RANGE.parser())]
    pub run_idle_timeout_s: f64,
    /// Runs whose session files (four each) are open at once; opening one
    /// more closes those of the run idle longest.
    #[arg(long, value_name = "N", default_value_t = online_server::MAX_OPEN_RUNS, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=1_000_000))]
    pub max_open_runs: usize,
    /// MiB one participant's session files may hold, over all their runs;
    /// then their requests are refused (HTTP 413).
    #[arg(long, value_name = "MIB", default_value_t = online_server::PARTICIPANT_BUDGET_MIB, value_parser = PARTICIPANT_MIB_RANGE.parser())]
    pub participant_budget_mib: f64,
    /// Events one participant may send, over all their runs; then their
    /// requests are refused (HTTP 413).
    #[arg(long, value_name = "N", default_value_t = online_server::PARTICIPANT_BUDGET_EVENTS, value_parser = clap::builder::RangedU64ValueParser::<u64>::new().range(1..=10_000_000_000))]
    pub participant_budget_events: u64,
}

/// The sizes `serve --participant-budget-mib` takes.
pub const PARTICIPANT_MIB_RANGE: InRange<f64> =
    InRange::from_to(0.001, 1_048_576.0, "a size in MiB");

impl ServeLimitArgs {
    /// The limits the server holds connections to.
    #[must_use]
    pub fn limits(&self) -> Limits {
        let secs = std::time::Duration::from_secs_f64;
        Limits {
            header_timeout: secs(self.header_timeout_s),
            body_timeout: secs(self.body_timeout_s),
            max_connections: self.max_connections,
            max_connections_per_address: self.max_connections_per_address,
            shutdown_timeout: secs(self.shutdown_timeout_s),
        }
    }

    /// The bounds on open runs and on what one participant may write.
    #[must_use]
    pub fn runs(&self) -> RunLimits {
        RunLimits {
            idle_timeout: std::time::Duration::from_secs_f64(self.run_idle_timeout_s),
            max_open_runs: self.max_open_runs,
            participant_bytes: online_server::mib_to_bytes(self.participant_budget_mib),
            participant_events: self.participant_budget_events,
        }
    }
}

/// What `texsearch run` was asked.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRequest {
    /// The experiment file.
    pub experiment: PathBuf,
    /// The subject.
    pub subject: SubjectId,
    /// The session number ([`SESSION_RANGE`]).
    pub session: u32,
    /// Continue an unfinished session.
    pub resume: bool,
    /// A window instead of borderless fullscreen.
    pub windowed: bool,
    /// The monitor by index; the primary one when absent.
    pub monitor: Option<usize>,
    /// The refresh rate when the monitor does not report it
    /// ([`REFRESH_HZ_RANGE`]).
    pub refresh_hz: Option<f64>,
    /// Where every presented frame's time is written.
    pub frame_log: Option<PathBuf>,
    /// Participant fields as `name=value` (`--info`).
    pub info: Vec<String>,
}

/// A resolved `run`: the presenter's options, the participant information
/// still to be gathered (it needs the experiment's fields).
#[derive(Debug, Clone, PartialEq)]
pub struct RunPlan {
    /// The experiment file.
    pub experiment: PathBuf,
    /// The presenter's options.
    pub options: RunOptions,
    /// The `--info` pairs; none on a resume, which keeps the stored ones.
    pub info: Vec<String>,
}

/// The terminal the participant fields are asked on: the experimenter's
/// answers read from `input`, prompts and refusals written to `output`.
/// Owned, because the prompt runs on a thread of its own while the window
/// shows the session.
pub struct PromptTerminal {
    /// Where the answers are read.
    pub input: Box<dyn BufRead + Send>,
    /// Where the prompts go.
    pub output: Box<dyn Write + Send>,
}

impl PromptTerminal {
    /// The standard input and the standard error.
    #[must_use]
    pub fn stdio() -> PromptTerminal {
        PromptTerminal {
            input: Box::new(std::io::BufReader::new(std::io::stdin())),
            output: Box::new(std::io::stderr()),
        }
    }
}

impl std::fmt::Debug for PromptTerminal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("PromptTerminal")
    }
}

impl RunRequest {
    /// Checks the bounds and that the arguments go together.
    ///
    /// # Errors
    /// [`CommandError::Range`] for `--session` or `--refresh-hz` outside
    /// its range; [`CommandError::Usage`] for `--info` with `--resume`.
    pub fn plan(self) -> Result<RunPlan, CommandError> {
        SESSION_RANGE.check("--session", self.session)?;
        if let Some(hz) = self.refresh_hz {
            REFRESH_HZ_RANGE.check("--refresh-hz", hz)?;
        }
        if self.resume && !self.info.is_empty() {
            return Err(CommandError::Usage(
                "--info is given when a session starts; the resumed session keeps its participant information".into(),
            ));
        }
        Ok(RunPlan {
            experiment: self.experiment,
            options: RunOptions {
                subject: self.subject,
                session: self.session,
                resume: self.resume,
                windowed: self.windowed,
                monitor: self.monitor,
                refresh_hz: self.refresh_hz,
                frame_log: self.frame_log,
            },
            info: self.info,
        })
    }
}

/// Runs the planned session: reads the experiment, makes a missing
/// built-in stimulus set and presents the session. The participant
/// information is gathered after consent, when the window reaches the
/// participant fields (the `--info` pairs, and the fields not given asked
/// on `terminal`, when there is one); `--info` pairs are checked before
/// the window opens, and without a terminal so is that every required
/// field has one.
///
/// # Errors
/// The experiment, its stimuli or the participant information cannot be
/// had, the presenter failed, or the window was closed mid-session
/// ([`CommandError::Run`] with [`PresentError::ClosedMidSession`], which
/// says how to resume).
pub fn run(
    plan: RunPlan,
    terminal: Option<PromptTerminal>,
    report: Report<'_>,
) -> Result<RunOutcome, CommandError> {
    let experiment = Experiment::read(&plan.experiment)?;
    let stimuli = ensure_stimuli(&experiment, report)?;
    let options = plan.options;
    // Refused before anyone is asked anything: the id or its number is
    // another subject's (an online participant's, say).
    Ledger::check(
        &experiment.data_dir(),
        &options.subject,
        &Holder::lab(&options.subject),
    )
    .map_err(|source| CommandError::Run {
        subject: options.subject.clone(),
        session: options.session,
        experiment: plan.experiment.clone(),
        source: Box::new(source.into()),
    })?;
    let fields = experiment.definition.participant.fields.clone();
    let given = participant::parse_pairs(&fields, &plan.info)?;
    if terminal.is_none() && !options.resume {
        participant::check_complete(&fields, &given)?;
    }
    let pairs = plan.info.clone();
    let prompt: FieldsPrompt = Box::new(move || {
        let mut terminal = terminal;
        let io = terminal.as_mut().map(|t| {
            (
                &mut *t.input as &mut dyn BufRead,
                &mut *t.output as &mut dyn Write,
            )
        });
        participant::gather(&fields, &pairs, io).map_err(|e| e.to_string())
    });
    let failed = |source| CommandError::Run {
        subject: options.subject.clone(),
        session: options.session,
        experiment: plan.experiment.clone(),
        source: Box::new(source),
    };
    let outcome =
        present::run_with_progress(&experiment, &stimuli, &options, Some(prompt), &mut |p| {
            report(Event::Trial(p));
        })
        .map_err(failed)?;
    let mid_session = matches!(
        outcome.status,
        None | Some(SessionStatus::Running | SessionStatus::Interrupted)
    );
    if outcome.started && mid_session {
        return Err(failed(PresentError::ClosedMidSession {
            trials: outcome.trials_recorded,
            csv: outcome.paths.csv.clone(),
            resume: resume_command(&plan.experiment, &options),
        }));
    }
    Ok(outcome)
}

/// The command line that resumes the session of `options`.
fn resume_command(experiment: &std::path::Path, options: &RunOptions) -> String {
    format!(
        "texsearch run {} --subject {} --session {} --resume",
        experiment.display(),
        options.subject,
        options.session
    )
}

/// What to print after a run: how it ended and its timing.
#[derive(Debug)]
pub struct RunSummary<'a>(pub &'a RunOutcome);

impl std::fmt::Display for RunSummary<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let outcome = self.0;
        let csv = outcome.paths.csv.display();
        match outcome.status {
            _ if !outcome.started => writeln!(
                f,
                "window closed before the session started; no session files written"
            )?,
            Some(SessionStatus::Complete) => writeln!(f, "session complete: {csv}")?,
            Some(SessionStatus::Aborted) => writeln!(f, "session aborted (quit): {csv}")?,
            Some(SessionStatus::Declined) => writeln!(
                f,
                "consent declined: no trial was shown or recorded ({})",
                outcome.paths.sidecar.display()
            )?,
            Some(SessionStatus::Running | SessionStatus::Interrupted) | None => writeln!(
                f,
                "window closed mid-session after {} trials: {csv}; continue with --resume",
                outcome.trials_recorded
            )?,
        }
        if let Some(timing) = outcome.timing.as_ref().filter(|_| outcome.started) {
            writeln!(f, "timing of this run:")?;
            for line in timing.lines() {
                writeln!(f, "  {line}")?;
            }
        }
        Ok(())
    }
}

/// Serves the experiment: checks the session number, makes a missing
/// built-in stimulus set, then serves until stopped.
///
/// # Errors
/// [`CommandError::Range`] for a session number outside its range; the
/// experiment or its stimuli cannot be had; the server failed
/// ([`CommandError::Serve`]).
pub fn serve(options: &ServeOptions, report: Report<'_>) -> Result<(), CommandError> {
    SESSION_RANGE.check("--session", options.session)?;
    let experiment = Experiment::read(&options.experiment)?;
    let stimuli = ensure_stimuli(&experiment, report)?;
    crate::online::serve_loaded(options, experiment, stimuli).map_err(|source| {
        CommandError::Serve {
            experiment: options.experiment.clone(),
            source,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request() -> RunRequest {
        RunRequest {
            experiment: "experiments/texture-search.toml".into(),
            subject: "07".parse().unwrap(),
            session: 2,
            resume: true,
            windowed: true,
            monitor: Some(1),
            refresh_hz: Some(59.94),
            frame_log: Some("f.log".into()),
            info: vec![],
        }
    }

    #[test]
    fn the_plan_carries_every_run_argument() {
        let plan = request().plan().unwrap();
        let o = &plan.options;
        assert_eq!(o.subject.to_string(), "07");
        assert_eq!(o.session, 2);
        assert!(o.resume && o.windowed);
        assert_eq!(o.monitor, Some(1));
        assert_eq!(o.refresh_hz, Some(59.94));
        assert_eq!(o.frame_log.as_deref(), Some(std::path::Path::new("f.log")));
    }

    #[test]
    fn session_0_and_a_refresh_rate_of_0_are_refused_naming_the_flag() {
        let err = RunRequest {
            session: 0,
            ..request()
        }
        .plan()
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            "--session 0: expected a session number ≥ 1"
        );
        let err = RunRequest {
            refresh_hz: Some(0.0),
            ..request()
        }
        .plan()
        .unwrap_err();
        assert_eq!(
            err.to_string(),
            "--refresh-hz 0: expected a refresh rate in Hz > 0"
        );
    }

    #[test]
    fn a_resume_takes_no_participant_information() {
        let err = RunRequest {
            info: vec!["age=30".into()],
            ..request()
        }
        .plan()
        .unwrap_err();
        assert!(err
            .to_string()
            .starts_with("--info is given when a session starts"));
        let plan = RunRequest {
            resume: false,
            info: vec!["age=30".into()],
            ..request()
        }
        .plan()
        .unwrap();
        assert_eq!(plan.info, ["age=30"]);
    }

    #[test]
    fn serve_refuses_session_0_before_reading_anything() {
        let options = ServeOptions {
            experiment: "no-such.toml".into(),
            listen: DEFAULT_LISTEN.parse().unwrap(),
            session: 0,
            invite: 0,
            public_url: None,
            limits: Default::default(),
            runs: Default::default(),
        };
        let err = serve(&options, &|_| {}).unwrap_err();
        assert_eq!(
            err.to_string(),
            "--session 0: expected a session number ≥ 1"
        );
    }
}
