//! The `texsearch` command line: a thin layer over the library.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use texsearch::analysis::{self, anova::SsType};

/// Visual-search experiments on texture-power-map emphasis (Su 2005).
#[derive(Parser)]
#[command(name = "texsearch", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Per-condition search-time table and three-way ANOVA (subject, layout,
    /// condition) of trial data; writes report.md, report.json, CSV tables
    /// and a plot.
    Analyze(AnalyzeArgs),
}

#[derive(Args)]
struct AnalyzeArgs {
    /// Trial CSV files or folders of them (any CSV with the columns subject,
    /// layout, condition, rt_s, hit) [default: experiments/texture-search/data]
    data: Vec<PathBuf>,
    /// Output folder [default: analysis/<experiment>/]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Sums of squares: 1 (sequential), 2, or 3 (sum-to-zero contrasts)
    #[arg(long, value_name = "1|2|3", default_value_t = 3, value_parser = clap::value_parser!(u8).range(1..=3))]
    ss_type: u8,
    /// Analyse misses too (by default only hits)
    #[arg(long)]
    include_misses: bool,
    /// Drop trials whose search time exceeds S seconds
    #[arg(long, value_name = "S")]
    max_rt: Option<f64>,
    /// Analyse ln(rt_s) (the per-condition table stays in seconds)
    #[arg(long)]
    log_rt: bool,
    /// Add the condition × layout interaction (needs replicated cells)
    #[arg(long)]
    interaction: bool,
}

fn analyze(args: AnalyzeArgs) -> anyhow::Result<()> {
    let data = if args.data.is_empty() {
        vec![analysis::default_data_dir(analysis::DEFAULT_EXPERIMENT)]
    } else {
        args.data
    };
    if let Some(max) = args.max_rt {
        anyhow::ensure!(
            max > 0.0,
            "--max-rt must be a positive number of seconds, not {max}"
        );
    }
    let out = args.out.unwrap_or_else(|| analysis::default_out_dir(&data));
    let options = analysis::Options {
        ss_type: SsType::from_number(args.ss_type).context("--ss-type must be 1, 2 or 3")?,
        include_misses: args.include_misses,
        max_rt_s: args.max_rt,
        log_rt: args.log_rt,
        interaction: args.interaction,
        published: analysis::experiment_of(&data[0]).as_deref()
            == Some(analysis::DEFAULT_EXPERIMENT),
    };
    // The library's errors already name file and line; no extra context.
    let result = analysis::run(&data, &options, &out)?;
    print!("{}", analysis::report::terminal(&result));
    println!("\nwrote {}", out.display());
    Ok(())
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Analyze(args) => analyze(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // One line: the whole cause chain, colon-separated.
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
