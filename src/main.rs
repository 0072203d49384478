//! The `texsearch` command line: a thin layer over the library.

use std::fmt::Display;
use std::io::IsTerminal;
use std::ops::{Bound, RangeBounds};
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};

use texsearch::analysis::{self, anova::SsType};
use texsearch::experiment::bids::export_bids;
use texsearch::experiment::definition::{
    DefinitionError, Experiment, StimulusSet, DEFAULT_EXPERIMENT,
};
use texsearch::experiment::trial::SessionStatus;
use texsearch::experiment::SubjectId;
use texsearch::imageio;
use texsearch::present::{self, RunOptions};
use texsearch::sim::observer::{ObserverKind, ObserverParams};
use texsearch::sim::{pilot, power};
use texsearch::stimuli::generate::{self, GenerateOptions, LayoutSource, Progress};
use texsearch::stimuli::manifest::Manifest;
use texsearch::stimuli::scene::DEFAULT_SEED;
use texsearch::texture::{self, EmphasisParams, Plane, PowerMapAnalysis};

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
    /// Generate a stimulus set: every layout in the five conditions, a
    /// manifest.json and a contact sheet per layout.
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
    /// Run simulated subjects through the experiment (pilot data folder),
    /// then analyse them: the per-condition table and the ANOVA.
    Pilot(PilotArgs),
    /// Monte-Carlo power of the condition effect per number of subjects,
    /// under a simulated observer; writes power.csv/json/png/svg.
    Power(PowerArgs),
    /// Serve the experiment to web browsers: online sessions recorded like
    /// lab sessions (docs/online.md).
    Serve(ServeArgs),
}

#[derive(Args)]
struct ServeArgs {
    /// The experiment file.
    #[arg(default_value = DEFAULT_EXPERIMENT)]
    experiment: PathBuf,
    /// Address and port to listen on (put a TLS reverse proxy in front for
    /// anything but a local test).
    #[arg(long, default_value = "127.0.0.1:8080")]
    listen: std::net::SocketAddr,
    /// Session number every participant runs.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    session: u32,
    /// Invite N participants: make their links, print them, then serve.
    #[arg(long, value_name = "N", default_value_t = 0)]
    invite: usize,
    /// The address participants use (e.g. https://study.example.org), for
    /// the printed links [default: http://LISTEN].
    #[arg(long, value_name = "URL")]
    public_url: Option<String>,
    /// Close a connection whose request head is not complete within S
    /// seconds of its opening or of its previous response.
    #[arg(long, value_name = "S", default_value_t = texsearch::online::listener::HEADER_TIMEOUT.as_secs_f64(), value_parser = TIMEOUT_S.parser())]
    header_timeout_s: f64,
    /// Refuse a request whose body has not arrived S seconds after its head.
    #[arg(long, value_name = "S", default_value_t = texsearch::online::listener::BODY_TIMEOUT.as_secs_f64(), value_parser = TIMEOUT_S.parser())]
    body_timeout_s: f64,
    /// Connections open at once, over all clients; more are closed at once.
    #[arg(long, value_name = "N", default_value_t = texsearch::online::listener::MAX_CONNECTIONS, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    max_connections: usize,
    /// Connections open at once from one client address (an IPv6 /64);
    /// more are closed at once. Behind a reverse proxy every connection
    /// comes from the proxy: set it to --max-connections.
    #[arg(long, value_name = "N", default_value_t = texsearch::online::listener::MAX_CONNECTIONS_PER_ADDRESS, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..))]
    max_connections_per_address: usize,
    /// On Ctrl-C or SIGTERM, wait at most S seconds for requests in flight.
    #[arg(long, value_name = "S", default_value_t = texsearch::online::listener::SHUTDOWN_TIMEOUT.as_secs_f64(), value_parser = TIMEOUT_S.parser())]
    shutdown_timeout_s: f64,
}

#[derive(Args)]
struct ObserverArgs {
    /// The experiment file
    #[arg(value_name = "EXPERIMENT", default_value = DEFAULT_EXPERIMENT)]
    experiment: PathBuf,
    /// Simulation seed [default: the experiment's seed]
    #[arg(long)]
    seed: Option<u64>,
    /// Observer model: thesis (Su 2005 Table 5.1 means) or saliency (search
    /// time falls with the target's texture contrast in the manifest)
    #[arg(long, default_value = "thesis", value_parser = parse_observer)]
    observer: ObserverKind,
    /// Set an observer parameter, e.g. --param trial_sd_log=0.4 (repeatable;
    /// see docs/pilot.md)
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
    #[arg(long, value_delimiter = ',', default_value = "10,21,40")]
    subjects: Vec<usize>,
    /// Simulated experiments per number of subjects
    #[arg(long, default_value_t = 1000)]
    runs: usize,
    /// Significance level
    #[arg(long, default_value_t = power::ALPHA)]
    alpha: f64,
    /// Output folder [default: analysis/<experiment>/power-<observer>-seed-<S>/]
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// The test whose power is estimated: anova (the three-way ANOVA's F)
    /// or lmm (the mixed model's Satterthwaite F of condition)
    #[arg(long, value_name = "anova|lmm", default_value = "anova", value_parser = parse_model)]
    model: analysis::ModelKind,
}

fn parse_observer(s: &str) -> Result<ObserverKind, String> {
    s.parse()
        .map_err(|e: texsearch::sim::SimError| e.to_string())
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
    #[arg(long, value_name = "HZ", value_parser = REFRESH_HZ.parser())]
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
    #[arg(long, value_name = "1|2|3", default_value = "3", value_parser = parse_ss_type)]
    ss_type: SsType,
    /// Analyse misses too (by default only hits)
    #[arg(long)]
    include_misses: bool,
    /// Drop trials whose search time exceeds S seconds
    #[arg(long, value_name = "S", value_parser = RT_S.parser())]
    max_rt: Option<f64>,
    /// Drop trials whose search time is below S seconds (anticipations)
    #[arg(long, value_name = "S", value_parser = RT_S.parser())]
    min_rt: Option<f64>,
    /// Drop trials more than K SDs from their subject's mean, per subject,
    /// after the other exclusions, on the analysed scale (ln s with
    /// --log-rt); 1 to 10
    #[arg(long, value_name = "K", value_parser = TRIM_SD.parser())]
    trim_sd: Option<f64>,
    /// Drop every trial of subjects whose hit rate over their main trials
    /// (misses included) is below A; 0 to 1
    #[arg(long, value_name = "A", value_parser = HIT_RATE.parser())]
    min_accuracy: Option<f64>,
    /// Analyse ln(rt_s) (the per-condition table stays in seconds, with
    /// geometric means beside it)
    #[arg(long)]
    log_rt: bool,
    /// Add the condition × layout interaction (needs replicated cells)
    #[arg(long)]
    interaction: bool,
    /// Also fit a model: lmm (linear mixed model, subjects and layouts
    /// crossed random effects; see docs/analysis.md)
    #[arg(long, value_name = "anova|lmm", default_value = "anova", value_parser = parse_model)]
    model: analysis::ModelKind,
    /// The mixed model's random part: intercepts ((1|subject) + (1|layout)),
    /// slopes ((1 + condition|subject) + (1|layout)) or subject-condition
    /// ((1|subject) + (1|subject:condition) + (1|layout))
    #[arg(long, value_name = "STRUCTURE", default_value = "intercepts", value_parser = parse_random)]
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
    /// The condition plot's 95% intervals: between (the mean over the
    /// pooled trials, as the table) or within (Cousineau–Morey
    /// within-subject intervals)
    #[arg(long, value_name = "between|within", default_value = "between")]
    ci: analysis::figures::CiKind,
}

fn parse_ss_type(s: &str) -> Result<SsType, String> {
    s.parse::<u8>()
        .ok()
        .and_then(SsType::from_number)
        .ok_or_else(|| format!("expected 1, 2 or 3, got {s:?}"))
}

fn parse_model(s: &str) -> Result<analysis::ModelKind, String> {
    match s {
        "anova" => Ok(analysis::ModelKind::Anova),
        "lmm" => Ok(analysis::ModelKind::Lmm),
        _ => Err(format!("expected anova or lmm, got {s:?}")),
    }
}

fn parse_random(s: &str) -> Result<analysis::lmm::Structure, String> {
    s.parse()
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
    /// Layouts file (TOML) or a LabelMe JSON annotation; without it, the 20
    /// built-in scenes.
    layouts: Option<PathBuf>,
    /// Folder of the set [default: stimuli/sets/default, or
    /// stimuli/sets/<name of the layouts file>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Layouts generated at once [default: one per CPU].
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    jobs: Option<u16>,
    /// Replace an existing set (only a folder this program wrote: its
    /// manifest lists every file in it).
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
    #[arg(long, value_name = "MP", default_value_t = imageio::DEFAULT_MAX_MEGAPIXELS, value_parser = MEGAPIXELS.parser())]
    max_megapixels: f64,
    /// Refuse the set if, in any condition, more than this fraction (0–1)
    /// of a layout's target pixels are clipped to 0 or 255.
    #[arg(long, value_name = "F", value_parser = FRACTION.parser())]
    max_clipped_fraction: Option<f64>,
}

#[derive(Args)]
struct EmphasizeArgs {
    /// Input image (any format the image crate reads; colour is converted
    /// to luma) and output PNG. With --example, only the output.
    #[arg(value_name = "IN OUT", num_args = 1..=2, required = true)]
    paths: Vec<PathBuf>,
    /// Texture scale factor: +1/+2 increase texture variation ("sharpen"),
    /// −1/−2 decrease it ("blur").
    #[arg(long, allow_negative_numbers = true, value_parser = KS.parser())]
    ks: f32,
    /// 8-bit grey PNG of the input's size: 255 applies ks fully, 0 not at
    /// all. Without a mask ks applies to the whole image.
    #[arg(long, value_name = "MASK")]
    mask: Option<PathBuf>,
    /// σ of the power-map low-pass, in subband pixels.
    #[arg(long, default_value_t = texture::SIGMA_LOW_PX, allow_negative_numbers = true, value_parser = SIGMA_PX.parser())]
    sigma_low: f32,
    /// σ of the log-power high-pass at the finest level, in pixels.
    #[arg(long, default_value_t = texture::SIGMA_HIGH_PX, allow_negative_numbers = true, value_parser = SIGMA_PX.parser())]
    sigma_high: f32,
    /// Clamp factor c of kh = c · max(phigh).
    #[arg(long, default_value_t = texture::CLAMP, allow_negative_numbers = true, value_parser = CLAMP.parser())]
    clamp: f32,
    /// Pyramid height [default: floor(log2(min side)) − 2].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    height: Option<u32>,
    /// Use the built-in example image (two textures) and its patch as the
    /// mask instead of IN.
    #[arg(long, conflicts_with = "mask")]
    example: bool,
    /// Largest input or mask read, in megapixels.
    #[arg(long, value_name = "MP", default_value_t = imageio::DEFAULT_MAX_MEGAPIXELS, value_parser = MEGAPIXELS.parser())]
    max_megapixels: f64,
}

/// A number from the command line checked against a range; its error
/// names the quantity (with its unit) and the range, e.g. "expected a
/// refresh rate in Hz > 0, got \"0\"". The one parser of every bounded
/// floating-point option.
#[derive(Debug, Clone, Copy)]
struct InRange<T> {
    low: Bound<T>,
    high: Bound<T>,
    /// What the number is, with its unit ("σ in pixels").
    quantity: &'static str,
}

/// The floating-point types an [`InRange`] reads.
trait Finite: FromStr + PartialOrd + Copy + Display + std::fmt::Debug + Send + Sync + 'static {
    fn is_finite(self) -> bool;
}

impl Finite for f32 {
    fn is_finite(self) -> bool {
        f32::is_finite(self)
    }
}

impl Finite for f64 {
    fn is_finite(self) -> bool {
        f64::is_finite(self)
    }
}

impl<T: Finite> InRange<T> {
    /// `low` or more.
    const fn at_least(low: T, quantity: &'static str) -> Self {
        InRange {
            low: Bound::Included(low),
            high: Bound::Unbounded,
            quantity,
        }
    }

    /// More than `low`.
    const fn above(low: T, quantity: &'static str) -> Self {
        InRange {
            low: Bound::Excluded(low),
            high: Bound::Unbounded,
            quantity,
        }
    }

    /// From `low` to `high`, both included.
    const fn from_to(low: T, high: T, quantity: &'static str) -> Self {
        InRange {
            low: Bound::Included(low),
            high: Bound::Included(high),
            quantity,
        }
    }

    /// The range in words: "≥ 0", "> 0", "from 0.01 to 1000".
    fn describe(&self) -> String {
        match (self.low, self.high) {
            (Bound::Included(l), Bound::Included(h)) => format!("from {l} to {h}"),
            (Bound::Included(l), Bound::Unbounded) => format!("≥ {l}"),
            (Bound::Excluded(l), Bound::Unbounded) => format!("> {l}"),
            (low, high) => format!("in {low:?}..{high:?}"),
        }
    }

    /// `text` as a finite number in the range.
    fn parse(&self, text: &str) -> Result<T, String> {
        match text.parse::<T>() {
            Ok(v) if v.is_finite() && (self.low, self.high).contains(&v) => Ok(v),
            _ => Err(format!(
                "expected {} {}, got {text:?}",
                self.quantity,
                self.describe()
            )),
        }
    }

    /// The parser clap calls.
    fn parser(self) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
        move |text| self.parse(text)
    }
}

/// `--ks`: exp(8 · kh) already scales band amplitudes by orders of
/// magnitude; the thesis uses |ks| ≤ 2.
const KS: InRange<f32> = InRange::from_to(-8.0, 8.0, "ks");
/// `--sigma-low`, `--sigma-high`.
const SIGMA_PX: InRange<f32> = InRange::at_least(0.0, "a σ in pixels");
/// `--clamp`.
const CLAMP: InRange<f32> = InRange::above(0.0, "a clamp factor");
/// `--max-megapixels`.
const MEGAPIXELS: InRange<f64> = InRange::from_to(0.01, 1000.0, "megapixels");
/// `--max-clipped-fraction`.
const FRACTION: InRange<f64> = InRange::from_to(0.0, 1.0, "a fraction");
/// `--refresh-hz`.
const REFRESH_HZ: InRange<f64> = InRange::above(0.0, "a refresh rate in Hz");
/// `--header-timeout-s`, `--body-timeout-s`, `--shutdown-timeout-s`.
const TIMEOUT_S: InRange<f64> = InRange::from_to(0.001, 86_400.0, "a time in seconds");
/// `--max-rt`.
const RT_S: InRange<f64> = InRange::above(0.0, "a search time in seconds");
/// `--trim-sd`: the range of `analysis::exclusions::TRIM_SD_RANGE`.
const TRIM_SD: InRange<f64> = InRange::from_to(1.0, 10.0, "a number of SDs");
/// `--min-accuracy`.
const HIT_RATE: InRange<f64> = InRange::from_to(0.0, 1.0, "a hit rate");

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Emphasize(args) => emphasize(&args),
        Command::Generate(args) => run_generate(args),
        Command::Analyze(args) => analyze(args),
        Command::Run(args) => run(args),
        Command::Export(Export::Bids {
            data,
            out,
            include_practice,
        }) => export(&data, &out, include_practice),
        Command::Pilot(args) => run_pilot(&args),
        Command::Power(args) => run_power(&args),
        Command::Serve(args) => serve(args),
    };
    if let Err(err) = result {
        eprintln!("texsearch: {err:#}");
        std::process::exit(1);
    }
}

/// The run's options; the participant information, which needs the
/// experiment's fields, is filled in by [`run`].
impl From<RunArgs> for RunOptions {
    fn from(args: RunArgs) -> RunOptions {
        RunOptions {
            subject: args.subject,
            session: args.session,
            resume: args.resume,
            windowed: args.windowed,
            monitor: args.monitor,
            refresh_hz: args.refresh_hz,
            frame_log: args.frame_log,
            participant: Default::default(),
        }
    }
}

fn run(args: RunArgs) -> Result<()> {
    let experiment_path = args.experiment.clone();
    let experiment = Experiment::read(&experiment_path)?;
    let stimuli = ensure_stimuli(&experiment)?;
    let participant = if args.resume {
        // Stored when the session started; a resume asks nothing.
        if !args.info.is_empty() {
            bail!("--info is given when a session starts; the resumed session keeps its participant information");
        }
        Default::default()
    } else {
        participant_info(&experiment, &args.info)?
    };
    let options = RunOptions {
        participant,
        ..RunOptions::from(args)
    };
    let mut progress = |p: present::RunProgress| match p {
        present::RunProgress::Trial {
            trial,
            practice,
            layout,
            condition,
            outcome,
            rt_s,
        } => eprintln!(
            "trial {trial}{}: {layout} {condition} {}{}",
            if practice { " (practice)" } else { "" },
            outcome.name(),
            rt_s.map_or(String::new(), |rt| format!(" {rt:.3} s"))
        ),
    };
    let outcome = present::run_with_progress(&experiment, &stimuli, &options, &mut progress)
        .with_context(|| {
            format!(
                "running subject {} session {} of {}",
                options.subject,
                options.session,
                experiment_path.display()
            )
        })?;
    let csv = outcome.paths.csv.display();
    match outcome.status {
        _ if !outcome.started => {
            println!("window closed before the session started; no session files written")
        }
        Some(SessionStatus::Complete) => println!("session complete: {csv}"),
        Some(SessionStatus::Aborted) => println!("session aborted (quit): {csv}"),
        Some(SessionStatus::Declined) => println!(
            "consent declined: no trial was shown or recorded ({})",
            outcome.paths.sidecar.display()
        ),
        Some(SessionStatus::Running | SessionStatus::Interrupted) | None => println!(
            "window closed mid-session after {} trials: {csv}; continue with --resume",
            outcome.trials_recorded
        ),
    }
    if let Some(timing) = outcome.timing.filter(|_| outcome.started) {
        println!("timing of this run:");
        for line in timing.lines() {
            println!("  {line}");
        }
    }
    Ok(())
}

fn serve(args: ServeArgs) -> Result<()> {
    ensure_stimuli(&Experiment::read(&args.experiment)?)?;
    let options = texsearch::online::ServeOptions {
        experiment: args.experiment,
        listen: args.listen,
        session: args.session,
        invite: args.invite,
        public_url: args.public_url,
        limits: texsearch::online::Limits {
            header_timeout: Duration::from_secs_f64(args.header_timeout_s),
            body_timeout: Duration::from_secs_f64(args.body_timeout_s),
            max_connections: args.max_connections,
            max_connections_per_address: args.max_connections_per_address,
            shutdown_timeout: Duration::from_secs_f64(args.shutdown_timeout_s),
        },
    };
    texsearch::online::serve(&options)
        .with_context(|| format!("serving {}", options.experiment.display()))
}

/// The participant fields: those given with `--info`, the rest asked at
/// the terminal (required ones until valid), validated.
fn participant_info(
    experiment: &Experiment,
    pairs: &[String],
) -> Result<texsearch::experiment::participant::ParticipantInfo> {
    use std::io::BufRead;
    use texsearch::experiment::participant::{check_complete, parse_pairs, parse_value, prompt};
    let fields = &experiment.definition.participant.fields;
    let mut info = parse_pairs(fields, pairs)?;
    let missing: Vec<_> = fields
        .iter()
        .filter(|f| !info.contains_key(&f.name))
        .collect();
    if !missing.is_empty() && !std::io::stdin().is_terminal() {
        // Nobody to ask: only optional fields may be missing.
        check_complete(fields, &info)?;
        return Ok(info);
    }
    let stdin = std::io::stdin();
    let mut lines = stdin.lock().lines();
    for field in missing {
        loop {
            eprint!("{}", prompt(field));
            let line = match lines.next() {
                Some(line) => line.context("reading the participant information")?,
                None => bail!("participant field {}: no answer (end of input)", field.name),
            };
            if line.trim().is_empty() && !field.required {
                break;
            }
            match parse_value(field, &line) {
                Ok(value) => {
                    info.insert(field.name.clone(), value);
                    break;
                }
                Err(message) => eprintln!("  {message}"),
            }
        }
    }
    check_complete(fields, &info)?;
    Ok(info)
}

fn analyze(args: AnalyzeArgs) -> Result<()> {
    let data = if args.data.is_empty() {
        vec![Experiment::read(Path::new(DEFAULT_EXPERIMENT))?.data_dir()]
    } else {
        args.data
    };
    let out = args.out.unwrap_or_else(|| analysis::default_out_dir(&data));
    let options = analysis::Options {
        ss_type: args.ss_type,
        include_misses: args.include_misses,
        max_rt_s: args.max_rt,
        min_rt_s: args.min_rt,
        trim_sd: args.trim_sd,
        min_accuracy: args.min_accuracy,
        log_rt: args.log_rt,
        interaction: args.interaction,
        published: analysis::options_for_data(&data).published,
        model: args.model,
        random: args.random,
        reml: !args.ml,
        read: analysis::data::ReadOptions {
            columns: args.columns,
            rt_unit: args.rt_unit,
            conditions: args.condition_map.unwrap_or_default(),
        },
        ci: args.ci,
    };
    // The library's errors already name file and line; no extra context.
    let result = analysis::run(&data, &options, &out)?;
    print!("{}", analysis::report::terminal(&result));
    println!("\nwrote {}", out.display());
    Ok(())
}

/// The experiment's stimulus set, generated from the built-in scenes first
/// if it does not exist yet and the experiment uses them
/// ([`Experiment::uses_builtin_stimuli`]).
fn ensure_stimuli(experiment: &Experiment) -> Result<StimulusSet> {
    match experiment.load_stimuli() {
        Err(DefinitionError::StimulusSetMissing { dir, .. })
            if experiment.uses_builtin_stimuli() =>
        {
            eprintln!(
                "stimulus set {} not found: generating it from the built-in scenes",
                dir.display()
            );
            let options = GenerateOptions::new(dir);
            generate_set(&LayoutSource::Builtin { seed: DEFAULT_SEED }, &options)?;
            Ok(experiment.load_stimuli()?)
        }
        other => Ok(other?),
    }
}

fn read_observer(args: &ObserverArgs) -> Result<(Experiment, StimulusSet, ObserverParams)> {
    let experiment = Experiment::read(&args.experiment)?;
    let stimuli = ensure_stimuli(&experiment)?;
    let mut params = ObserverParams::new(args.observer);
    params.apply(&args.params)?;
    Ok((experiment, stimuli, params))
}

fn run_pilot(args: &PilotArgs) -> Result<()> {
    let (experiment, stimuli, params) = read_observer(&args.observer)?;
    let options = pilot::PilotOptions {
        params,
        subjects: args.subjects,
        seed: args.observer.seed,
        analysis: analysis::options_for(&experiment.definition.name, args.observer.log_rt),
        report_dir: None,
    };
    let started = std::time::Instant::now();
    let result = pilot::run_pilot(&experiment, &stimuli, &options)?;
    print!("{}", analysis::report::terminal(&result.analysis));
    println!(
        "\n{} simulated subjects ({} observer, seed {}) in {:.1} s\nsessions: {}\nreport:   {}",
        args.subjects,
        args.observer.observer,
        result.seed,
        started.elapsed().as_secs_f64(),
        result.data_dir.display(),
        result.analysis_dir.display()
    );
    Ok(())
}

fn run_power(args: &PowerArgs) -> Result<()> {
    let (experiment, stimuli, params) = read_observer(&args.observer)?;
    let options = power::PowerOptions {
        params,
        sizes: args.subjects.clone(),
        runs: args.runs,
        seed: args.observer.seed.unwrap_or(experiment.definition.seed),
        alpha: args.alpha,
        analysis: analysis::Options {
            model: args.model,
            ..analysis::options_for(&experiment.definition.name, args.observer.log_rt)
        },
    };
    let total = (options.sizes.len() * options.runs) as u64;
    let bar = if std::io::stderr().is_terminal() {
        indicatif::ProgressBar::new(total).with_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} experiments, {elapsed} elapsed, ETA {eta}",
            )
            .expect("a valid template"),
        )
    } else {
        indicatif::ProgressBar::hidden()
    };
    let started = std::time::Instant::now();
    let result = power::power(&experiment, &stimuli, &options, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let elapsed_s = started.elapsed().as_secs_f64();
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| power::default_out_dir(&experiment, &options));
    power::write_all(&result, &out)?;
    print!("{}", power::terminal(&result));
    println!(
        "\n{total} simulated experiments in {elapsed_s:.1} s\nwrote {}",
        out.display()
    );
    Ok(())
}

fn export(data: &Path, out: &Path, include_practice: bool) -> Result<()> {
    let options = texsearch::experiment::bids::ExportOptions { include_practice };
    let summary = export_bids(data, out, &options).with_context(|| {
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

/// Generates a stimulus set with a progress bar on a terminal, plain lines
/// otherwise.
fn generate_set(source: &LayoutSource, options: &GenerateOptions) -> Result<Manifest> {
    let out = &options.out;
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(0);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} layouts {msg} [{elapsed}]",
            )
            .expect("a valid template"),
        );
        bar
    });
    let report = |p: Progress<'_>| match (&bar, p) {
        (_, Progress::RemovedStale { path }) => {
            eprintln!(
                "removed stale staging folder {} (left by a run that was stopped)",
                path.display()
            );
        }
        (Some(bar), Progress::Started { layouts }) => bar.set_length(layouts as u64),
        (Some(bar), Progress::LayoutDone { id, done, .. }) => {
            bar.set_position(done as u64);
            bar.set_message(id.to_string());
        }
        (None, Progress::Started { layouts }) => eprintln!("generating {layouts} layouts"),
        (None, Progress::LayoutDone { id, done, total }) => {
            eprintln!("layout {done}/{total} {id} done");
        }
    };
    let manifest = generate::generate(source, options, &report)
        .with_context(|| format!("generating the stimulus set {}", out.display()))?;
    if let Some(bar) = &bar {
        bar.finish_and_clear();
    }
    Ok(manifest)
}

fn run_generate(args: GenerateArgs) -> Result<()> {
    let GenerateArgs {
        layouts,
        out,
        jobs,
        force,
        seed,
        allow_flat,
        max_megapixels,
        max_clipped_fraction,
    } = args;
    let source = match layouts {
        None => LayoutSource::Builtin { seed },
        Some(path) => LayoutSource::File(path),
    };
    let out = out.unwrap_or_else(|| source.default_out_dir());
    let options = GenerateOptions {
        out: out.clone(),
        jobs: jobs.map_or(0, usize::from),
        force,
        allow_flat,
        read_limits: imageio::ReadLimits::from_megapixels(max_megapixels),
        max_clipped_fraction,
    };
    let started = std::time::Instant::now();
    let manifest = generate_set(&source, &options)?;
    println!(
        "wrote {} images of {} layouts to {} in {:.1} s",
        manifest.images.len(),
        manifest.layouts.len(),
        out.display(),
        started.elapsed().as_secs_f64()
    );
    print!("{}", generate::contrast_table(&manifest));
    let clipped = generate::clipped_layouts(&manifest, generate::CLIPPED_WARNING_FRACTION);
    if !clipped.is_empty() {
        let named: Vec<String> = clipped
            .iter()
            .map(|(layout, condition, f)| format!("{layout} ({condition} {:.1} %)", f * 100.0))
            .collect();
        eprintln!(
            "warning: more than {:.0} % of the target's pixels are clipped to 0 or 255 in: {} \
             (refuse such layouts with --max-clipped-fraction)",
            generate::CLIPPED_WARNING_FRACTION * 100.0,
            named.join(", ")
        );
    }
    Ok(())
}

/// Reads the mask at `path` as a ks weight map (0–1) of the given size.
fn read_mask(path: &Path, size: (usize, usize), limits: &imageio::ReadLimits) -> Result<Plane> {
    let mut mask = imageio::read_luma(path, limits)?;
    if mask.size() != size {
        bail!(
            "--mask {}: the mask is {}×{}, expected the input's size {}×{}",
            path.display(),
            mask.width(),
            mask.height(),
            size.0,
            size.1
        );
    }
    mask.data_mut().iter_mut().for_each(|v| *v /= 255.0);
    Ok(mask)
}

/// Whether `a` and `b` name the same file (`b` need not exist yet).
fn same_file(a: &Path, b: &Path) -> bool {
    let canonical = |p: &Path| {
        p.canonicalize().ok().or_else(|| {
            let parent = p.parent().filter(|d| !d.as_os_str().is_empty());
            let dir = parent.unwrap_or(Path::new(".")).canonicalize().ok()?;
            Some(dir.join(p.file_name()?))
        })
    };
    match (canonical(a), canonical(b)) {
        (Some(a), Some(b)) => a == b,
        _ => a == b,
    }
}

fn emphasize(args: &EmphasizeArgs) -> Result<()> {
    let (image, weights, input_name, output) = match (args.example, args.paths.as_slice()) {
        (true, [output]) => {
            let (image, mask) = texture::example::two_textures(1024, 768);
            (
                image,
                Some(mask),
                "the built-in example".to_string(),
                output,
            )
        }
        (true, _) => bail!("with --example give only OUT (the example is the input)"),
        (false, [input, output]) => {
            if same_file(input, output) {
                bail!(
                    "OUT {} is the input: write the result to another file",
                    output.display()
                );
            }
            if let Some(folder) = output.parent().filter(|p| !p.as_os_str().is_empty()) {
                if !folder.is_dir() {
                    bail!(
                        "OUT {}: the folder {} does not exist",
                        output.display(),
                        folder.display()
                    );
                }
            }
            let limits = imageio::ReadLimits::from_megapixels(args.max_megapixels);
            let image = imageio::read_luma(input, &limits)?;
            let weights = args
                .mask
                .as_deref()
                .map(|m| read_mask(m, image.size(), &limits))
                .transpose()?;
            (image, weights, input.display().to_string(), output)
        }
        (false, _) => bail!("expected IN and OUT (or --example OUT)"),
    };
    let params = EmphasisParams {
        sigma_low_px: args.sigma_low,
        sigma_high_px: args.sigma_high,
        clamp: args.clamp,
        height: args.height.map(|h| h as usize),
        ..EmphasisParams::default()
    };
    let (w, h) = image.size();
    let analysis = PowerMapAnalysis::new(&image, &params)
        .with_context(|| format!("analysing {input_name} ({w}×{h})"))?;
    let ks = match weights {
        Some(mut weights) => {
            weights.data_mut().iter_mut().for_each(|v| *v *= args.ks);
            weights
        }
        None => Plane::filled(w, h, args.ks),
    };
    let out = texture::quantize_u8(&analysis.synthesize(&ks)?);
    imageio::write_gray_png(output, w, h, &out.pixels)?;
    let percent = 100.0 * out.clipped as f64 / (w * h) as f64;
    println!(
        "{}: {w}×{h}, ks {}, {} pixels clipped to 0–255 ({percent:.2}%)",
        output.display(),
        args.ks,
        out.clipped
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_numbers_name_the_quantity_and_the_range() {
        assert_eq!(KS.parse("-2"), Ok(-2.0));
        assert_eq!(KS.parse("8"), Ok(8.0));
        assert_eq!(
            KS.parse("8.5").unwrap_err(),
            "expected ks from -8 to 8, got \"8.5\""
        );
        assert_eq!(SIGMA_PX.parse("0"), Ok(0.0));
        assert_eq!(
            SIGMA_PX.parse("-1").unwrap_err(),
            "expected a σ in pixels ≥ 0, got \"-1\""
        );
        assert!(CLAMP.parse("0").is_err());
        assert_eq!(CLAMP.parse("0.25"), Ok(0.25));
        assert_eq!(
            REFRESH_HZ.parse("0").unwrap_err(),
            "expected a refresh rate in Hz > 0, got \"0\""
        );
        assert_eq!(MEGAPIXELS.parse("0.01"), Ok(0.01));
        assert!(MEGAPIXELS.parse("1000.5").is_err());
        for bad in ["inf", "NaN", "", "1e400", "x"] {
            let err = RT_S.parse(bad).unwrap_err();
            assert!(
                err.starts_with("expected a search time in seconds > 0"),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn the_command_line_is_consistent() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }

    #[test]
    fn run_options_carry_every_run_argument() {
        let Command::Run(args) = Cli::parse_from([
            "texsearch",
            "run",
            "--subject",
            "07",
            "--session",
            "2",
            "--resume",
            "--windowed",
            "--monitor",
            "1",
            "--refresh-hz",
            "59.94",
            "--frame-log",
            "f.log",
        ])
        .command
        else {
            panic!("not the run command");
        };
        let options = RunOptions::from(args);
        assert_eq!(options.subject.to_string(), "07");
        assert_eq!(options.session, 2);
        assert!(options.resume && options.windowed);
        assert_eq!(options.monitor, Some(1));
        assert_eq!(options.refresh_hz, Some(59.94));
        assert_eq!(options.frame_log.as_deref(), Some(Path::new("f.log")));
        assert!(options.participant.is_empty());
    }
}
