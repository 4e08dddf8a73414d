//! `etic campaign`: the theorems tested on many random systems. System `i` is drawn from a stream
//! of the seed and `i` alone ([`rng`], [`draw`]), so any thread or shard draws the same one; for
//! each trigger, parameters are picked inside the theorem's conditions ([`params`]), the loop is
//! simulated in virtual time with the exact delay, and every promise is checked ([`promises`]). A
//! broken promise is a counterexample: classified, shrunk ([`shrink`]), and written as a scenario
//! file that `etic simulate --scenario` reproduces. The report ([`report`]) counts per family and trigger
//! from the rows alone, so shards (`--shard I/N`, systems `i % N == I`) merge into the report of
//! the unsharded run.
//!
//! The parts are pure: [`run`] takes a validated [`CampaignSpec`] and returns the report; the
//! command (`commands/campaign.rs`) parses flags, shows progress and prints.

pub mod boundary;
pub mod draw;
pub mod params;
pub mod promises;
pub mod report;
pub mod rng;
pub mod shrink;
pub mod worktime;

use draw::Family;
use etic_model::theory::TriggerKind;
use etic_spec::run_spec::RunSpec;
use etic_spec::scenario::Scenario;
use params::Constants;
use promises::{Broken, Class};
use report::{
    CampaignReport, Definition, Row, RowConstants, RowParams, RowVerdicts, Shard, Status, Timing,
};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{mpsc, Mutex};
use worktime::{charged, Part, WorkerSeconds};

/// The environment variable of the test hook that plants a bug: `L1` scaled by its value (in
/// (0, 1]) wherever the campaign uses it, so that the campaign must find counterexamples of class
/// `certificate`. For etic's own tests; a campaign run with it says so in its report and on stderr.
pub const WEAKEN_L1_HOOK: &str = "ETIC_TEST_HOOK_CAMPAIGN_WEAKEN_L1";

/// Most systems one campaign draws.
pub const MAX_SYSTEMS: u64 = 100_000_000;

/// `--horizon`'s limits, as `etic campaign` and `etic bench campaign` check them: the message of a
/// refusal, naming the bad value.
pub fn check_horizon(horizon: f64) -> Result<(), String> {
    if horizon.is_finite() && horizon > 0.0 && horizon <= 1000.0 {
        return Ok(());
    }
    Err(format!(
        "--horizon must be a positive number of model seconds up to 1000, got {horizon}"
    ))
}

/// `--certify-budget`'s limits (boxes per constant), as [`check_horizon`].
pub fn check_certify_boxes(boxes: usize) -> Result<(), String> {
    let top = etic_model::formula_plant::MAX_CERTIFY_BOXES;
    if (1..=top).contains(&boxes) {
        return Ok(());
    }
    Err(format!(
        "--certify-budget must be between 1 and {top} boxes per constant, got {boxes}"
    ))
}

/// A validated campaign.
#[derive(Debug, Clone, PartialEq)]
pub struct CampaignSpec {
    /// What the campaign is.
    pub definition: Definition,
    /// The slice this run covers.
    pub shard: Option<Shard>,
    /// Worker threads.
    pub jobs: usize,
    /// Where counterexample files go (created, mode 0700, at the first one).
    pub out: PathBuf,
}

impl CampaignSpec {
    /// The systems this run draws, in order.
    pub fn indices(&self) -> Vec<u64> {
        let (index, count) = self.shard.map_or((0, 1), |s| (s.index, s.count));
        (index..self.definition.systems)
            .step_by(count as usize)
            .collect()
    }

    fn constants(&self) -> Constants {
        Constants {
            weaken_l1: self.definition.planted_bug_l1_factor,
        }
    }

    /// The horizon the formula plants' certificates cover: the longest a run may reach.
    fn certified_horizon(&self) -> f64 {
        self.definition.horizon * f64::from(1u32 << promises::MAX_HORIZON_DOUBLINGS)
    }
}

/// Progress of a running campaign, for the status line.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Progress {
    /// Systems done.
    pub done: usize,
    /// Systems this run draws.
    pub total: usize,
    /// Counterexamples so far.
    pub counterexamples: usize,
}

/// Why a campaign could not finish.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// A counterexample file could not be written.
    #[error("writing {path}: {source}")]
    Write {
        /// The file or directory.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A worker thread stopped (it panicked) before its system was done.
    #[error("system {index} did not finish: its worker thread failed")]
    Lost {
        /// The system.
        index: u64,
    },
}

/// Runs the campaign on `spec.jobs` threads; `on_progress` is called on the calling thread after
/// each system.
pub fn run(
    spec: &CampaignSpec,
    on_progress: &mut dyn FnMut(Progress),
) -> Result<CampaignReport, CampaignError> {
    let started = std::time::Instant::now();
    let indices = spec.indices();
    let next = AtomicUsize::new(0);
    let writer = Writer::new(&spec.out);
    let mut slots: Vec<Option<Result<Vec<Row>, CampaignError>>> = Vec::new();
    slots.resize_with(indices.len(), || None);
    let mut worker_seconds = WorkerSeconds::default();
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel();
        let workers: Vec<_> = (0..spec.jobs.clamp(1, indices.len().max(1)))
            .map(|_| {
                let (tx, next, indices, writer) = (tx.clone(), &next, &indices, &writer);
                scope.spawn(move || {
                    loop {
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&index) = indices.get(k) else { break };
                        if tx.send((k, check_system(spec, index, writer))).is_err() {
                            break;
                        }
                    }
                    worktime::take()
                })
            })
            .collect();
        drop(tx);
        let mut progress = Progress {
            total: indices.len(),
            ..Progress::default()
        };
        for (k, rows) in rx {
            progress.done += 1;
            if let Ok(rows) = &rows {
                progress.counterexamples += rows.iter().filter(|r| r.class.is_some()).count();
            }
            slots[k] = Some(rows);
            on_progress(progress);
        }
        for worker in workers {
            // Joined here, a worker that panicked shows below as its system without rows (exit
            // 3), instead of the scope panicking.
            if let Ok(split) = worker.join() {
                worker_seconds = worker_seconds.plus(&split);
            }
        }
    });
    let mut rows = Vec::new();
    for (slot, &index) in slots.into_iter().zip(&indices) {
        rows.extend(slot.ok_or(CampaignError::Lost { index })??);
    }
    let paper_example = boundary::paper_example(spec);
    let wall = started.elapsed().as_secs_f64();
    let timing = Timing {
        wall_seconds: wall,
        systems_per_second: if wall > 0.0 {
            indices.len() as f64 / wall
        } else {
            0.0
        },
        jobs: spec.jobs,
        worker_seconds,
    };
    let mut report = CampaignReport::new(spec.definition.clone(), spec.shard, rows, timing);
    report.paper_example = paper_example;
    Ok(report)
}

/// Draws system `index` and checks it under every trigger.
fn check_system(
    spec: &CampaignSpec,
    index: u64,
    writer: &Writer,
) -> Result<Vec<Row>, CampaignError> {
    let d = &spec.definition;
    let system = charged(Part::Certification, || {
        let certify = draw::Certify {
            horizon: spec.certified_horizon(),
            boxes: d.certify_boxes,
        };
        draw::draw_within(d.seed, index, &d.families, d.dims, certify)
    });
    let mut rows = Vec::new();
    for &trigger in &d.triggers {
        let mut row = Row::unchecked(index, system.family, system.dim, trigger);
        match &system.plant {
            Err(refusal) => row.reason = Some(format!("the certifier refused it: {refusal}")),
            Ok(plant) => {
                let picked = charged(Part::Parameters, || {
                    params::pick((d.seed, index), plant, trigger, d.horizon, spec.constants())
                });
                match picked {
                    Err(reason) => {
                        row.constants = Some(constants_of(&spec.constants(), plant, trigger));
                        row.reason = Some(reason);
                    }
                    Ok(p) => check_run(spec, &p, &mut row, writer)?,
                }
            }
        }
        rows.push(row);
    }
    Ok(rows)
}

/// The constants of `plant` as the campaign takes them (for a row without parameters).
fn constants_of(
    c: &Constants,
    plant: &etic_model::plants::PlantSpec,
    trigger: TriggerKind,
) -> RowConstants {
    let s = Scenario {
        plant: plant.clone(),
        trigger,
        line: etic_model::theory::ThresholdLine { a: 1.0, b: 0.1 },
        tau: 0.0,
        delta: matches!(trigger, TriggerKind::Etm2 | TriggerKind::Etm3).then_some(0.01),
        period: None,
        horizon: 1.0,
        x0: vec![0.0; plant.dim()],
        tolerances: Default::default(),
        constants: etic_model::plants::ConstantSet::Certified,
        method: etic_model::Method::default(),
    };
    let a = c.analysis(&s);
    RowConstants {
        l1: a.l1,
        l2: a.l2,
        mu: a.mu,
        radius: promises::finite(a.radius),
    }
}

/// Simulates the picked scenario, checks every promise, and classifies and writes a
/// counterexample.
fn check_run(
    spec: &CampaignSpec,
    p: &params::Picked,
    row: &mut Row,
    writer: &Writer,
) -> Result<(), CampaignError> {
    let s = &p.scenario;
    let a = &p.analysis;
    row.constants = Some(RowConstants {
        l1: a.l1,
        l2: a.l2,
        mu: a.mu,
        radius: promises::finite(a.radius),
    });
    let v0 = s.x0.iter().map(|v| v * v).sum::<f64>().sqrt();
    row.params = Some(RowParams {
        a: s.line.a,
        b: s.line.b,
        tau: s.tau,
        delta: s.delta,
        tau_max: p.tau_max,
        tau_share: s.tau / p.tau_max,
        x0_share: v0 / s.line.a,
    });
    let (r, _, ran) = promises::judged(s, false);
    if let crate::closed_loop::simulate::StopReason::IntegratorFailed { .. } = r.stop {
        row.status = Status::Failed;
        row.reason = Some(r.stop.to_string());
        return Ok(());
    }
    row.status = Status::Checked;
    row.verdicts = Some(RowVerdicts {
        horizon: ran.horizon,
        impulses: r.impulses,
        envelope_ratio: promises::finite(r.envelope.ratio),
        envelope_factor: promises::finite(a.envelope_factor),
        min_gap: r.min_inter_event.and_then(promises::finite),
        gap_bound: promises::finite(a.inter_event_bound),
        stability: promises::stability(&r).into(),
        decay_rate: r.decay.map(|d| d.rate).and_then(promises::finite),
    });
    row.broken = promises::broken_promises(a, &r);
    if spec.definition.boundary {
        row.boundary = charged(Part::Boundary, || boundary::of_row(row, s));
    }
    if row.broken.is_empty() {
        return Ok(());
    }
    let d = &spec.definition;
    let mut rng =
        rng::SplitMix64::for_system(d.seed, row.system, params::trigger_stream(ran.trigger));
    let (class, witness) = charged(Part::Classification, || {
        promises::classify(&ran, a, &row.broken, &mut rng)
    });
    row.class = Some(class);
    row.witness = witness.clone();
    let found = shrink::Counterexample {
        scenario: ran,
        analysis: a.clone(),
        broken: row.broken.clone(),
        class,
        witness,
        file_verdict: shrink::FileVerdict::of(&r),
    };
    let shrunk = charged(Part::Classification, || {
        shrink::shrink(found, spec.constants(), (d.seed, row.system))
    });
    row.file_horizon = Some(shrunk.counterexample.scenario.horizon);
    row.shrunk = Some(shrunk.summary.clone());
    let name = format!(
        "counterexample-{}-{}-{}.toml",
        d.seed,
        row.system,
        row.trigger.as_str()
    );
    charged(Part::Files, || {
        writer.write(&name, &counterexample_file(d, row, &shrunk))
    })?;
    row.file = Some(name);
    Ok(())
}

/// The counterexample as a scenario file: what was shrunk and what the file's scenario breaks,
/// in comments, over the scenario as `etic scenario show` writes it.
fn counterexample_file(d: &Definition, row: &Row, shrunk: &shrink::Shrunk) -> String {
    let c = &shrunk.counterexample;
    let mut text = format!(
        "# etic campaign counterexample: seed {}, system {} ({}, dim {}), trigger {}\n",
        d.seed,
        row.system,
        row.family.as_str(),
        row.dim,
        row.trigger.as_str()
    );
    let class = match c.class {
        Class::Certificate => "certificate (a sampled ratio exceeds the certified constant)",
        Class::Tolerance => "tolerance (the promise holds at rtol 1e-13)",
        Class::Theorem => "theorem (the promise breaks at rtol 1e-13 too, and no sampled ratio exceeds its constant)",
    };
    text.push_str(&format!("# class: {class}\n"));
    for line in shrunk.header() {
        text.push_str(&format!("{line}\n"));
    }
    for b in &c.broken {
        text.push_str(&format!("# broken: {}\n", describe(b)));
    }
    if let Some(w) = &c.witness {
        text.push_str(&format!(
            "# witness: {} ratio {} > {} at x = {:?}, t = {}\n",
            w.constant, w.value, w.bound, w.x, w.t
        ));
    }
    text.push_str(&format!(
        "# the campaign's constants for this plant: L1 = {}, L2 = {}, mu = {}\n",
        c.analysis.l1, c.analysis.l2, c.analysis.mu
    ));
    if let Some(k) = d.planted_bug_l1_factor {
        text.push_str(&format!(
            "# PLANTED BUG: L1 scaled by {k} ({WEAKEN_L1_HOOK}); etic simulate uses the true constants\n"
        ));
    }
    text.push_str("# reproduce: etic simulate --scenario THIS_FILE\n\n");
    text.push_str(&RunSpec::of_scenario(&c.scenario).to_toml_for_reading());
    text
}

fn describe(b: &Broken) -> String {
    let num = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v}"));
    let at =
        b.at.map_or(String::new(), |t| format!(" (first at t = {t})"));
    match b.promise {
        promises::Promise::Envelope => format!(
            "envelope: V/(a e^(-bt)) reached {} > factor {}{at}",
            num(b.measured),
            num(b.bound)
        ),
        promises::Promise::InterEvent => format!(
            "inter-event time: smallest gap {} < bound {}{at}",
            num(b.measured),
            num(b.bound)
        ),
        promises::Promise::NoZeno => format!("no Zeno: events piled up{at}"),
        promises::Promise::Convergence => {
            format!(
                "convergence: the decay fit finds V growing (rate {}){at}",
                num(b.measured)
            )
        }
    }
}

/// Writes counterexample files into the output directory, made (mode 0700) at the first one, so
/// a campaign without counterexamples leaves nothing behind.
struct Writer {
    dir: PathBuf,
    made: Mutex<bool>,
}

impl Writer {
    fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_path_buf(),
            made: Mutex::new(false),
        }
    }

    fn write(&self, name: &str, text: &str) -> Result<(), CampaignError> {
        let failed = |path: &Path| {
            let path = path.display().to_string();
            move |source| CampaignError::Write { path, source }
        };
        {
            let mut made = self.made.lock().unwrap_or_else(|e| e.into_inner());
            if !*made {
                use std::os::unix::fs::DirBuilderExt;
                std::fs::DirBuilder::new()
                    .recursive(true)
                    .mode(0o700)
                    .create(&self.dir)
                    .map_err(failed(&self.dir))?;
                *made = true;
            }
        }
        let path = self.dir.join(name);
        etic_spec::output_file::write_atomically(&path, text.as_bytes()).map_err(failed(&path))
    }
}

/// The triggers the campaign can check, in report order.
pub const TRIGGERS: [TriggerKind; 3] = [TriggerKind::Etm1, TriggerKind::Etm2, TriggerKind::Etm3];

/// The families, in report order.
pub const FAMILIES: [Family; 2] = [Family::Linear, Family::Formula];
