//! The `texsearch` command line: a thin layer over the library.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};

use texsearch::experiment::bids::export_bids;
use texsearch::experiment::definition::DEFAULT_EXPERIMENT;
use texsearch::experiment::trial::SessionStatus;
use texsearch::experiment::SubjectId;
use texsearch::present::{self, RunOptions};

/// Visual-search experiments on texture-power-map emphasis (Su 2005).
#[derive(Parser)]
#[command(name = "texsearch", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a subject's session in a fullscreen window.
    Run {
        /// The experiment file.
        #[arg(default_value = DEFAULT_EXPERIMENT)]
        experiment: PathBuf,
        /// Subject id (letters and digits, e.g. 01).
        #[arg(long)]
        subject: SubjectId,
        /// Session number.
        #[arg(long, default_value_t = 1)]
        session: u32,
        /// Continue an unfinished session at its first unfinished trial.
        #[arg(long)]
        resume: bool,
        /// Use a window instead of borderless fullscreen (for trying things out).
        #[arg(long)]
        windowed: bool,
        /// The monitor, by index (0, 1, ...); the primary monitor by default.
        #[arg(long)]
        monitor: Option<usize>,
        /// The display's refresh rate in Hz, when the monitor does not report it.
        #[arg(long, value_name = "HZ", value_parser = positive_hz)]
        refresh_hz: Option<f64>,
        /// Write every presented frame's time to this file (timing checks).
        #[arg(long, value_name = "FILE")]
        frame_log: Option<PathBuf>,
    },
    /// Export session data in another format.
    #[command(subcommand)]
    Export(Export),
}

#[derive(Subcommand)]
enum Export {
    /// Write a BIDS dataset (behavioural data) from a session data folder.
    Bids {
        /// The session data folder, e.g. experiments/texture-search/data.
        data: PathBuf,
        /// The dataset folder to create (must be absent or empty).
        out: PathBuf,
    },
}

/// A refresh rate: a finite number of Hz above zero.
fn positive_hz(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(hz) if hz.is_finite() && hz > 0.0 => Ok(hz),
        _ => Err(format!("{text:?} is not a refresh rate in Hz above 0")),
    }
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            experiment,
            subject,
            session,
            resume,
            windowed,
            monitor,
            refresh_hz,
            frame_log,
        } => {
            let options = RunOptions {
                experiment,
                subject,
                session,
                resume,
                windowed,
                monitor,
                refresh_hz,
                frame_log,
            };
            let outcome = present::run(&options).with_context(|| {
                format!(
                    "running subject {} session {} of {}",
                    options.subject,
                    options.session,
                    options.experiment.display()
                )
            })?;
            let csv = outcome.paths.csv.display();
            match outcome.status {
                _ if !outcome.started => {
                    println!("window closed before the session started; no session files written")
                }
                Some(SessionStatus::Complete) => println!("session complete: {csv}"),
                Some(SessionStatus::Aborted) => println!("session aborted (quit): {csv}"),
                Some(SessionStatus::Running) | None => println!(
                    "window closed mid-session after {} trials: {csv}; continue with --resume",
                    outcome.trials_recorded
                ),
            }
            Ok(())
        }
        Command::Export(Export::Bids { data, out }) => {
            let summary = export_bids(&data, &out).with_context(|| {
                format!(
                    "exporting {} as BIDS into {}",
                    data.display(),
                    out.display()
                )
            })?;
            println!(
                "wrote {}: {} subjects, {} sessions, {} trials",
                summary.out.display(),
                summary.subjects,
                summary.sessions,
                summary.trials
            );
            Ok(())
        }
    }
}
