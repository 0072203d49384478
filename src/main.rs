//! The `texsearch` command line: a thin layer over the library.

use clap::{Parser, Subcommand};

/// Visual-search experiments on texture-power-map emphasis (Su 2005).
#[derive(Parser)]
#[command(name = "texsearch", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {}
}
