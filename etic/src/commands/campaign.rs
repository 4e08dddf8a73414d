//! `etic campaign`: the theorems checked on many random systems, and `etic campaign merge`, which
//! joins the shards' JSON reports into the unsharded run's.

use super::*;
use crate::campaign::draw::{Dims, Family};
use crate::campaign::report::{self, CampaignReport, Definition, Shard};
use crate::campaign::{
    check_certify_boxes, check_horizon, CampaignSpec, Progress, MAX_SYSTEMS, WEAKEN_L1_HOOK,
};
use etic_model::theory::TriggerKind;

/// Flags of `etic campaign`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct CampaignArgs {
    #[command(subcommand)]
    command: Option<CampaignCommand>,
    /// Systems to draw (all shards together).
    #[arg(long, default_value_t = 100)]
    systems: u64,
    /// The seed: system i is drawn from (seed, i) alone, whatever the shard or the threads.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Families to draw from, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "linear,formula"
    )]
    family: Vec<Family>,
    /// Triggers to check every system under, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "etm1,etm2,etm3"
    )]
    trigger: Vec<CampaignTrigger>,
    /// Only plants of these dimensions: D or LO-HI (each family's range cut to it; default all,
    /// linear 1 to 8, formula 1 to 4).
    #[arg(long, value_name = "D|LO-HI")]
    dims: Option<String>,
    /// Boxes per constant the certifier of a formula plant may spend (by boxes only: every
    /// machine certifies a system to the same constants); more, tighter constants.
    #[arg(long, value_name = "BOXES", default_value_t = crate::campaign::draw::DEFAULT_CERTIFY_BOXES)]
    certify_budget: usize,
    /// Worker threads (default: one per CPU).
    #[arg(long)]
    jobs: Option<usize>,
    /// Run only the I-th of N disjoint slices of the draw (systems i with i % N == I, I from 0);
    /// `etic campaign merge` joins the slices' --json reports.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// The base horizon [model s]; doubled (up to 8x) while the decay fit does not find V decaying.
    #[arg(long, default_value_t = 20.0, allow_hyphen_values = true)]
    horizon: f64,
    /// Where counterexample files go (made, mode 0700, at the first one).
    #[arg(long, value_name = "DIR", default_value = "campaign")]
    out: PathBuf,
    /// Find each checked row's empirical boundary: the smallest total delay at which the decay
    /// fit finds the loop growing, by bisection, over tau_max (about ten runs per row).
    #[arg(long)]
    boundary: bool,
    /// Write the histogram of boundary / tau_max per trigger and family to this file: SVG or PNG,
    /// by its extension (implies --boundary).
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    plot: Option<PathBuf>,
    /// Print one JSON document on stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// No progress on stderr (a status line on a terminal; otherwise, as in a batch job's log, a
    /// plain line every --progress-every seconds).
    #[arg(long, short)]
    quiet: bool,
    /// Seconds between two progress lines when stderr is not a terminal (a batch job's log).
    #[arg(
        long,
        value_name = "SECONDS",
        default_value_t = 10.0,
        allow_hyphen_values = true
    )]
    progress_every: f64,
}

/// The longest `--progress-every` [s]: a day.
const MAX_PROGRESS_EVERY: f64 = 86_400.0;

/// `etic campaign merge`.
#[derive(Debug, Subcommand)]
enum CampaignCommand {
    /// Join the --json reports of every shard of one campaign (files, or directories holding
    /// them as *.json) into the report the unsharded run gives.
    Merge(MergeArgs),
}

/// Flags of `etic campaign merge`.
#[derive(Debug, Args)]
struct MergeArgs {
    /// The shards' reports, or directories of them.
    #[arg(required = true, value_name = "FILE|DIR")]
    paths: Vec<PathBuf>,
    /// Print one JSON document on stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// Write the histogram of boundary / tau_max (the shards must have run with --boundary):
    /// SVG or PNG, by its extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    plot: Option<PathBuf>,
}

/// `--trigger` values: the event triggers the theorems cover.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum)]
enum CampaignTrigger {
    Etm1,
    Etm2,
    Etm3,
}

impl From<CampaignTrigger> for TriggerKind {
    fn from(t: CampaignTrigger) -> Self {
        match t {
            CampaignTrigger::Etm1 => Self::Etm1,
            CampaignTrigger::Etm2 => Self::Etm2,
            CampaignTrigger::Etm3 => Self::Etm3,
        }
    }
}

/// `I/N` with `0 <= I < N`.
fn parse_shard(text: &str) -> Result<Shard, CliError> {
    let bad = || {
        CliError::Usage(format!(
            "--shard {text}: expected I/N, the I-th of N slices with 0 <= I < N (e.g. 0/4)"
        ))
    };
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let (index, count): (u64, u64) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if count == 0 || index >= count {
        return Err(bad());
    }
    Ok(Shard { index, count })
}

/// The test hook's factor on `L1`, if its variable is set.
fn planted_bug() -> Result<Option<f64>, CliError> {
    let Some(value) = std::env::var_os(WEAKEN_L1_HOOK) else {
        return Ok(None);
    };
    let text = value.to_string_lossy();
    match text.parse::<f64>() {
        Ok(k) if k > 0.0 && k <= 1.0 => Ok(Some(k)),
        _ => Err(CliError::Usage(format!(
            "{WEAKEN_L1_HOOK}={text}: this test hook takes a factor in (0, 1] to scale L1 by; unset it for a real campaign"
        ))),
    }
}

/// The validated campaign the flags describe.
fn spec_of(args: &CampaignArgs) -> Result<CampaignSpec, CliError> {
    if !(1..=MAX_SYSTEMS).contains(&args.systems) {
        return Err(CliError::Usage(format!(
            "--systems must be between 1 and {MAX_SYSTEMS} (systems to draw), got {}",
            args.systems
        )));
    }
    check_horizon(args.horizon).map_err(CliError::Usage)?;
    if !(args.progress_every > 0.0 && args.progress_every <= MAX_PROGRESS_EVERY) {
        return Err(CliError::Usage(format!(
            "--progress-every must be a number of seconds above 0 and at most {MAX_PROGRESS_EVERY}, got {}",
            args.progress_every
        )));
    }
    let jobs = match args.jobs {
        Some(0) => return Err(CliError::Usage("--jobs must be at least 1, got 0".into())),
        Some(j) => j,
        None => crate::sweep::default_workers(),
    };
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    check_output_dir("out", &args.out)?;
    let mut families = args.family.clone();
    families.sort();
    families.dedup();
    let mut triggers = args.trigger.clone();
    triggers.sort();
    triggers.dedup();
    let dims = (args.dims.as_deref())
        .map(|text| Dims::parse(text, &families).map_err(CliError::Usage))
        .transpose()?;
    check_certify_boxes(args.certify_budget).map_err(CliError::Usage)?;
    Ok(CampaignSpec {
        definition: Definition {
            seed: args.seed,
            systems: args.systems,
            families,
            triggers: triggers.into_iter().map(TriggerKind::from).collect(),
            horizon: args.horizon,
            dims,
            certify_boxes: args.certify_budget,
            planted_bug_l1_factor: planted_bug()?,
            boundary: args.boundary || args.plot.is_some(),
        },
        shard,
        jobs,
        out: args.out.clone(),
    })
}

/// Runs `etic campaign` (or `etic campaign merge`).
pub(super) fn run(args: &CampaignArgs) -> Result<u8, CliError> {
    if let Some(CampaignCommand::Merge(merge)) = &args.command {
        return run_merge(merge);
    }
    let spec = spec_of(args)?;
    if let Some(path) = &args.plot {
        check_output_path("plot", path, FIGURE_EXTENSIONS)?;
    }
    if let Some(k) = spec.definition.planted_bug_l1_factor {
        etic_common::eprintln_whole!(
            "etic: test hook {WEAKEN_L1_HOOK}={k}: every L1 is scaled by {k}, a planted bug the campaign must catch"
        );
    }
    let every = std::time::Duration::from_secs_f64(args.progress_every);
    let mut status = crate::progress::StatusLine::with_log_lines(args.quiet, every);
    let started = std::time::Instant::now();
    let mut last: Option<std::time::Instant> = None;
    let report = crate::campaign::run(&spec, &mut |p: Progress| {
        if last.is_some_and(|t| t.elapsed().as_secs_f64() < 1.0) && p.done < p.total {
            return;
        }
        last = Some(std::time::Instant::now());
        status.update(|| progress_text(p, started.elapsed().as_secs_f64()));
    })?;
    status.finish();
    let figure = write_plot(args.plot.as_deref(), &report)?;
    if args.json {
        print_json(&report)?;
    } else {
        let text = report::text(&report, &spec.out.display().to_string());
        emit(&format!("{text}{figure}"))?;
    }
    Ok(report.exit_code())
}

fn progress_text(p: Progress, elapsed: f64) -> String {
    let rate = p.done as f64 / elapsed.max(1e-9);
    let eta = (p.total - p.done) as f64 / rate.max(1e-9);
    format!(
        "{} {}/{} systems, {rate:.1}/s, {} counterexamples, ETA {eta:.0} s",
        crate::progress::bar(p.done as f64, p.total as f64, 20),
        p.done,
        p.total,
        p.counterexamples
    )
}

/// The largest report file a merge reads [bytes]: a row is under 2 KiB, so this holds a shard of
/// a few hundred thousand systems.
const MAX_REPORT_BYTES: u64 = 1 << 30;

/// The report files `paths` name: each file, and each directory's `*.json` in name order.
fn report_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, CliError> {
    let mut files = Vec::new();
    for path in paths {
        if path.is_dir() {
            let entries = std::fs::read_dir(path)
                .map_err(|e| CliError::Usage(format!("campaign merge: {}: {e}", path.display())))?;
            let mut found: Vec<PathBuf> = entries
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "json") && p.is_file())
                .collect();
            found.sort();
            files.extend(found);
        } else {
            files.push(path.clone());
        }
    }
    Ok(files)
}

fn read_report(path: &Path) -> Result<CampaignReport, CliError> {
    use std::io::Read as _;
    let bad = |reason: String| {
        CliError::Merge(report::MergeError::NotAReport {
            path: path.display().to_string(),
            reason,
        })
    };
    let file = std::fs::File::open(path).map_err(|e| bad(e.to_string()))?;
    if !file.metadata().map_err(|e| bad(e.to_string()))?.is_file() {
        return Err(bad("is not a regular file".into()));
    }
    let mut text = String::new();
    file.take(MAX_REPORT_BYTES)
        .read_to_string(&mut text)
        .map_err(|e| bad(e.to_string()))?;
    let report: CampaignReport = serde_json::from_str(&text).map_err(|e| {
        bad(format!(
            "is not the JSON report of etic campaign --json ({e})"
        ))
    })?;
    if report.format != report::FORMAT {
        return Err(bad(format!(
            "is of report format {}, this etic reads format {}",
            report.format,
            report::FORMAT
        )));
    }
    Ok(report)
}

/// Writes the boundary histogram to `path`, if given; returns the text report's line naming it.
fn write_plot(path: Option<&Path>, report: &CampaignReport) -> Result<String, CliError> {
    let Some(path) = path else {
        return Ok(String::new());
    };
    let svg = crate::figures::campaign_plot::BoundaryFigure::of(report).to_svg();
    let mut figures = FigureWriter::new();
    figures.write(path, &svg)?;
    Ok(figures
        .summary_line()
        .map_or(String::new(), |l| format!("{l}\n")))
}

fn run_merge(args: &MergeArgs) -> Result<u8, CliError> {
    if let Some(path) = &args.plot {
        check_output_path("plot", path, FIGURE_EXTENSIONS)?;
    }
    let mut reports = Vec::new();
    for path in report_files(&args.paths)? {
        reports.push((path.display().to_string(), read_report(&path)?));
    }
    let merged = report::merge(reports)?;
    if args.plot.is_some() && !merged.definition.boundary {
        return Err(CliError::Usage(
            "campaign merge --plot: the shards ran without --boundary, so they hold no boundary to plot (run them with --boundary or --plot)".into(),
        ));
    }
    let figure = write_plot(args.plot.as_deref(), &merged)?;
    if args.json {
        print_json(&merged)?;
    } else {
        emit(&format!("{}{figure}", report::text(&merged, "campaign")))?;
    }
    Ok(merged.exit_code())
}
