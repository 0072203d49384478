//! The `texsearch` command line: clap's argument structs, turned into the
//! library's requests ([`texsearch::commands`]), whose results are printed.
//! Every default and bound is the library's.

use std::{io::IsTerminal, path::PathBuf};

use clap::{Args, Parser, Subcommand};

use texsearch::analysis::exclusions::{HIT_RATE_RANGE, RT_S_RANGE, TRIM_SD_RANGE};
use texsearch::analysis::{self, anova::SsType};
use texsearch::commands::{self, run::DEFAULT_LISTEN, run::SESSION_RANGE, terminal::Terminal};
use texsearch::experiment::{definition::DEFAULT_EXPERIMENT, SubjectId};
use texsearch::imageio::{self, MEGAPIXELS_RANGE};
use texsearch::present::REFRESH_HZ_RANGE;
use texsearch::sim::{observer::ObserverKind, pilot, power};
use texsearch::stimuli::generate::CLIPPED_FRACTION_RANGE;
use texsearch::stimuli::scene::DEFAULT_SEED;
use texsearch::texture::{self, CLAMP_RANGE, KS_RANGE, SIGMA_PX_RANGE};

/// Visual-search experiments on texture-power-map emphasis (Su 2005).
#[derive(Parser)]
#[command(name = "texsearch", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Increase or decrease the texture variation of an image, or of a masked
    /// region of it (Su 2005, chapters 3 and 4).
    Emphasize(EmphasizeArgs),
    /// Generate a stimulus set: every layout in each condition (the thesis's
    /// five by default), a manifest.json and a contact sheet per layout.
    Generate(GenerateArgs),
    /// Per-condition search-time table and three-way ANOVA (subject, layout,
    /// condition) of trial data; writes report.md, report.json, CSV tables
    /// and a plot.
    Analyze(AnalyzeArgs),
    /// Run a subject's session in a fullscreen window.
    Run(RunArgs),
    /// Export session data in another format.
    #[command(subcommand)]
    Export(Export),
    /// Run simulated subjects through the experiment, then analyse them.
    Pilot(PilotArgs),
    /// Monte-Carlo power and size of the condition test per number of subjects.
    Power(PowerArgs),
    /// Serve the experiment to web browsers (docs/online.md).
    Serve(ServeArgs),
}

#[derive(Args)]
struct ServeArgs {
    /// The experiment file.
    #[arg(default_value = DEFAULT_EXPERIMENT)]
    experiment: PathBuf,
    /// Address and port to listen on (put a TLS reverse proxy in front for
    /// anything but a local test).
    #[arg(long, default_value = DEFAULT_LISTEN)]
    listen: std::net::SocketAddr,
    /// Session number every participant runs.
    #[arg(long, default_value_t = 1, value_parser = SESSION_RANGE.parser())]
    session: u32,
    /// Invite N participants: make their links, print them, then serve.
    #[arg(long, value_name = "N", default_value_t = 0)]
    invite: usize,
    /// The address participants use, for the printed links [default: http://LISTEN].
    #[arg(long, value_name = "URL")]
    public_url: Option<String>,
    #[command(flatten)]
    limits: commands::run::ServeLimitArgs,
}

#[derive(Args)]
struct ObserverArgs {
    /// The experiment file
    #[arg(value_name = "EXPERIMENT", default_value = DEFAULT_EXPERIMENT)]
    experiment: PathBuf,
    /// Simulation seed [default: the experiment's seed]
    #[arg(long)]
    seed: Option<u64>,
    /// Observer model: thesis (Su 2005 Table 5.1 means) or saliency (docs/pilot.md)
    #[arg(long, default_value = "thesis")]
    observer: ObserverKind,
    /// Set an observer parameter, e.g. --param trial_sd_log=0.4 (repeatable)
    #[arg(long = "param", value_name = "NAME=VALUE")]
    params: Vec<String>,
    /// Analyse ln(rt_s) in the ANOVA
    #[arg(long)]
    log_rt: bool,
}

#[derive(Args)]
struct PilotArgs {
    #[command(flatten)]
    observer: ObserverArgs,
    /// Number of simulated subjects
    #[arg(long, default_value_t = pilot::THESIS_SUBJECTS)]
    subjects: usize,
}

#[derive(Args)]
struct PowerArgs {
    #[command(flatten)]
    observer: ObserverArgs,
    /// Numbers of subjects to try, comma-separated
    #[arg(long, default_value_t)]
    subjects: power::SubjectCounts,
    /// Simulated experiments per number of subjects
    #[arg(long, default_value_t = power::DEFAULT_RUNS)]
    runs: usize,
    /// Significance level
    #[arg(long, default_value_t = power::ALPHA)]
    alpha: f64,
    /// Output folder [default: analysis/<experiment>/power-<observer>-seed-<S>/]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The test whose power and size are estimated: anova (ANOVA F) or lmm
    #[arg(long, value_name = "anova|lmm", default_value = "anova")]
    model: analysis::ModelKind,
    /// The mixed model's random part, as for analyze
    #[arg(long, value_name = "STRUCTURE", default_value = "intercepts")]
    random: analysis::lmm::Structure,
}

#[derive(Args)]
struct RunArgs {
    /// The experiment file.
    #[arg(default_value = DEFAULT_EXPERIMENT)]
    experiment: PathBuf,
    /// Subject id (letters and digits, e.g. 01).
    #[arg(long)]
    subject: SubjectId,
    /// Session number.
    #[arg(long, default_value_t = 1, value_parser = SESSION_RANGE.parser())]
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
    #[arg(long, value_name = "HZ", value_parser = REFRESH_HZ_RANGE.parser())]
    refresh_hz: Option<f64>,
    /// Write every presented frame's time to this file (timing checks).
    #[arg(long, value_name = "FILE")]
    frame_log: Option<PathBuf>,
    /// A participant field, e.g. --info age=23 --info sex=F; fields not
    /// given are asked for at the terminal.
    #[arg(long, value_name = "NAME=VALUE")]
    info: Vec<String>,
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
    #[arg(long, value_name = "1|2|3", default_value = "3")]
    ss_type: SsType,
    /// Analyse misses too (by default only hits)
    #[arg(long)]
    include_misses: bool,
    /// Drop trials whose search time exceeds S seconds
    #[arg(long, value_name = "S", value_parser = RT_S_RANGE.parser())]
    max_rt: Option<f64>,
    /// Drop trials whose search time is below S seconds (anticipations)
    #[arg(long, value_name = "S", value_parser = RT_S_RANGE.parser())]
    min_rt: Option<f64>,
    /// Drop trials more than K SDs from their subject's mean, per subject,
    /// after the other exclusions, on the analysed scale (ln s with
    /// --log-rt); 1 to 10
    #[arg(long, value_name = "K", value_parser = TRIM_SD_RANGE.parser())]
    trim_sd: Option<f64>,
    /// Drop every trial of subjects whose hit rate over their main trials (misses included) is below A; 0 to 1
    #[arg(long, value_name = "A", value_parser = HIT_RATE_RANGE.parser())]
    min_accuracy: Option<f64>,
    /// Analyse ln(rt_s) (the per-condition table stays in seconds, with geometric means beside it)
    #[arg(long)]
    log_rt: bool,
    /// Add the condition × layout interaction (needs replicated cells)
    #[arg(long)]
    interaction: bool,
    #[arg(long, value_name = "FACTOR", value_parser = ["mode"], help = "Add where the sessions ran (lab, online, pilot) to the mixed model")]
    by: Option<String>,
    /// Add the target's stimulus value per trial to the mixed model: target-saliency, target-peak-saliency or texture-contrast (docs/analysis.md)
    #[arg(long, value_name = "VALUE")]
    covariate: Option<analysis::covariate::Covariate>,
    /// Also fit a model: lmm (linear mixed model, subjects and layouts
    /// crossed random effects; see docs/analysis.md)
    #[arg(long, value_name = "anova|lmm", default_value = "anova")]
    model: analysis::ModelKind,
    /// The mixed model's random part: intercepts ((1|subject) + (1|layout)),
    /// slopes ((1 + condition|subject) + (1|layout)) or subject-condition
    /// ((1|subject) + (1|subject:condition) + (1|layout))
    #[arg(long, value_name = "STRUCTURE", default_value = "intercepts")]
    random: analysis::lmm::Structure,
    /// Fit the mixed model by maximum likelihood instead of REML
    #[arg(long)]
    ml: bool,
    /// Read column OURS from the file's column THEIRS, e.g. --column
    /// subject=participant --column rt_s=mouse.time (repeatable; OURS is
    /// subject, layout, condition, rt_s, hit, session, trial, practice or
    /// misclicks)
    #[arg(long = "column", value_name = "OURS=THEIRS")]
    columns: Vec<analysis::data::ColumnMapping>,
    /// The unit of the search-time column: s or ms
    #[arg(long, value_name = "s|ms", default_value = "s")]
    rt_unit: analysis::data::RtUnit,
    /// The file's condition labels, e.g. "orig=Original,blur=Blurry"
    #[arg(long, value_name = "LABEL=CONDITION,...")]
    condition_map: Option<analysis::data::ConditionMap>,
    #[command(flatten)]
    figures: commands::analyze::FigureArgs,
}

#[derive(Subcommand)]
enum Export {
    /// Write a BIDS dataset (behavioural data) from a session data folder.
    Bids {
        /// The session data folder, e.g. experiments/texture-search/data.
        data: PathBuf,
        /// The dataset folder to create (must be absent or empty).
        out: PathBuf,
        /// Export practice trials too (left out by default).
        #[arg(long)]
        include_practice: bool,
    },
}

#[derive(Args)]
struct GenerateArgs {
    /// Layouts file (TOML) or LabelMe JSON annotation [default: the 20 built-in scenes].
    layouts: Option<PathBuf>,
    /// Folder of the set [default: stimuli/sets/default, or stimuli/sets/<layouts file stem>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Layouts generated at once [default: one per CPU].
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    jobs: Option<u16>,
    /// Replace an existing set this program wrote (its manifest lists every file in it).
    #[arg(long)]
    force: bool,
    /// Seed of the built-in scenes.
    #[arg(long, default_value_t = DEFAULT_SEED, conflicts_with = "layouts")]
    seed: u64,
    /// Write the set even if a condition equals the Original or the target
    /// contrast does not rise from Blurrier to Sharper.
    #[arg(long)]
    allow_flat: bool,
    /// Largest photograph or mask read, in megapixels.
    #[arg(long, value_name = "MP", default_value_t = imageio::DEFAULT_MAX_MEGAPIXELS, value_parser = MEGAPIXELS_RANGE.parser())]
    max_megapixels: f64,
    /// Refuse the set if, in any condition, more than this fraction (0–1)
    /// of a layout's target pixels are clipped to 0 or 255.
    #[arg(long, value_name = "F", value_parser = CLIPPED_FRACTION_RANGE.parser())]
    max_clipped_fraction: Option<f64>,
    /// Also write saliency maps and the target's saliency (docs/stimuli.md).
    #[arg(long)]
    saliency: bool,
    /// Conditions file (TOML): conditions added to the thesis's five or replacing them (docs/stimuli.md).
    #[arg(long, value_name = "FILE")]
    conditions: Option<PathBuf>,
}

#[derive(Args)]
struct EmphasizeArgs {
    /// Input image (any format the image crate reads; colour is converted
    /// to luma) and output PNG. With --example, only the output.
    #[arg(value_name = "IN OUT", num_args = 1..=2, required = true)]
    paths: Vec<PathBuf>,
    /// Texture scale factor: +1/+2 increase texture variation ("sharpen"),
    /// −1/−2 decrease it ("blur").
    #[arg(long, allow_negative_numbers = true, value_parser = KS_RANGE.parser())]
    ks: f32,
    /// 8-bit grey PNG of the input's size: 255 applies ks fully, 0 not at
    /// all. Without a mask ks applies to the whole image.
    #[arg(long, value_name = "MASK")]
    mask: Option<PathBuf>,
    /// σ of the power-map low-pass, in subband pixels.
    #[arg(long, default_value_t = texture::SIGMA_LOW_PX, allow_negative_numbers = true, value_parser = SIGMA_PX_RANGE.parser())]
    sigma_low: f32,
    /// σ of the log-power high-pass at the finest level, in pixels.
    #[arg(long, default_value_t = texture::SIGMA_HIGH_PX, allow_negative_numbers = true, value_parser = SIGMA_PX_RANGE.parser())]
    sigma_high: f32,
    /// Clamp factor c of kh = c · max(phigh).
    #[arg(long, default_value_t = texture::CLAMP, allow_negative_numbers = true, value_parser = CLAMP_RANGE.parser())]
    clamp: f32,
    /// Pyramid height [default: floor(log2(min side)) − 2].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    height: Option<u32>,
    /// Use the built-in example image (two textures) and its patch as the
    /// mask instead of IN.
    #[arg(long, conflicts_with = "mask")]
    example: bool,
    /// Largest input or mask read, in megapixels.
    #[arg(long, value_name = "MP", default_value_t = imageio::DEFAULT_MAX_MEGAPIXELS, value_parser = MEGAPIXELS_RANGE.parser())]
    max_megapixels: f64,
}

/// The library's request `$request { field, …; local, … }` from the same-named
/// fields of `$args` (and locals): the binary renames and fills in nothing.
macro_rules! request {
    ($args:ident => $($request:ident)::+ { $($field:ident),* $(; $($local:ident),*)? }) => {
        $($request)::+ { $($field: $args.$field,)* $($($local,)*)? }
    };
}

fn main() {
    let terminal = Terminal::stderr();
    if let Err(err) = execute(Cli::parse().command, &|event| terminal.report(event)) {
        eprintln!("texsearch: {err:#}");
        std::process::exit(1);
    }
}

fn execute(command: Command, report: commands::Report<'_>) -> anyhow::Result<()> {
    use commands::{analyze, emphasize, generate, run, simulate};
    match command {
        Command::Emphasize(a) => {
            let request = request!(a => emphasize::EmphasizeRequest {
                paths, ks, mask, sigma_low, sigma_high, clamp, height, example, max_megapixels });
            print!("{}", emphasize::emphasize(&request.plan()?)?);
        }
        Command::Generate(a) => {
            let request = request!(a => generate::GenerateRequest {
                layouts, out, jobs, force, seed, allow_flat, max_megapixels, max_clipped_fraction, saliency,
                conditions });
            let generated = generate::generate(&request.plan()?, report)?;
            print!("{generated}");
            if let Some(warning) = generated.warning {
                eprintln!("warning: {warning}");
            }
        }
        Command::Analyze(a) => {
            let plan = request!(a => analyze::AnalyzeRequest { data, out, ss_type, include_misses,
                max_rt, min_rt, trim_sd, min_accuracy, log_rt, interaction, model, random, ml,
                columns, rt_unit, condition_map, figures, by, covariate })
            .plan()?;
            print!("{}", analysis::report::terminal(&analyze::analyze(&plan)?));
            println!("\nwrote {}", plan.out.display());
        }
        Command::Run(a) => {
            let plan = request!(a => run::RunRequest {
                experiment, subject, session, resume, windowed, monitor, refresh_hz, frame_log, info })
            .plan()?;
            let terminal = std::io::stdin()
                .is_terminal()
                .then(run::PromptTerminal::stdio);
            print!("{}", run::RunSummary(&run::run(plan, terminal, report)?));
        }
        Command::Export(export) => {
            let Export::Bids {
                data,
                out,
                include_practice,
            } = export;
            let options = texsearch::experiment::bids::ExportOptions { include_practice };
            print!("{}", commands::export::bids(&data, &out, &options)?);
        }
        Command::Pilot(a) => {
            let observer = observer(a.observer);
            let request = request!(a => simulate::PilotRequest { subjects; observer });
            print!("{}", simulate::pilot(&request, report)?);
        }
        Command::Power(a) => {
            let observer = observer(a.observer);
            let plan = request!(a => simulate::PowerRequest { subjects, runs, alpha, out,
                model, random; observer })
            .plan(report)?;
            print!("{}", simulate::power(&plan, report)?);
        }
        Command::Serve(a) => {
            let (limits, runs) = (a.limits.limits(), a.limits.runs());
            let options = request!(a => texsearch::online::ServeOptions {
                experiment, listen, session, invite, public_url; limits, runs });
            run::serve(&options, report)?;
        }
    }
    Ok(())
}

fn observer(a: ObserverArgs) -> commands::simulate::ObserverRequest {
    request!(a => commands::simulate::ObserverRequest { experiment, seed, observer, params, log_rt })
}

#[test]
fn the_command_line_is_consistent() {
    use clap::CommandFactory;
    Cli::command().debug_assert();
}
