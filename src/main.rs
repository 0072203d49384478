//! The `texsearch` command line: a thin layer over the library.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};

use texsearch::experiment::bids::export_bids;

/// Visual-search experiments on texture-power-map emphasis (Su 2005).
#[derive(Parser)]
#[command(name = "texsearch", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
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

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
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
