//! The campaign's report: one row per system and trigger, the counts per family and trigger
//! computed from the rows alone (so a merge of shards counts as the unsharded run does), the
//! wall-clock figures kept apart in `timing`, the text summary, and the merge of shards' JSON.

use super::draw::{Dims, Family};
use super::promises::{Broken, Class, Witness};
use super::shrink::ShrinkSummary;
use etic_model::decay::DecayVerdict;
use etic_model::theory::TriggerKind;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// The version of the report's JSON layout; a merge refuses documents of another. Format 2: formula
/// plants certified within `certify_boxes` boxes per constant and no clock.
pub const FORMAT: u32 = 2;

/// What became of one system under one trigger.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// Simulated and every promise checked.
    Checked,
    /// The certifier refused the system, or no parameters inside the theorem's conditions were
    /// found: the theorem promises nothing, and nothing was checked.
    NoGuarantee,
    /// The run could not be completed (the integrator failed).
    Failed,
}

/// The constants the campaign used.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowConstants {
    /// `L1` (scaled when the test hook plants a bug).
    #[serde(rename = "L1")]
    pub l1: f64,
    /// `L2`.
    #[serde(rename = "L2")]
    pub l2: f64,
    /// `mu`.
    pub mu: f64,
    /// `R` (`null`: infinite).
    #[serde(rename = "R")]
    pub radius: Option<f64>,
}

/// The parameters picked inside the theorem's conditions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowParams {
    /// Height of the threshold line.
    pub a: f64,
    /// Its decay rate.
    pub b: f64,
    /// The delay.
    pub tau: f64,
    /// The sampling period (ETM2, ETM3).
    pub delta: Option<f64>,
    /// `tau_max` for these `a`, `b` (and `delta`).
    pub tau_max: f64,
    /// `tau / tau_max`.
    pub tau_share: f64,
    /// `V(x0) / a`.
    pub x0_share: f64,
}

/// The decay fit's verdict, as a row holds it (read back by a merge).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stability {
    /// The rate's 95 % interval lies below 0.
    Decays,
    /// It lies above 0, or the run diverged or stopped early.
    Grows,
    /// It holds 0, after the horizon's extension.
    Undecided,
}

impl From<DecayVerdict> for Stability {
    fn from(v: DecayVerdict) -> Self {
        match v {
            DecayVerdict::Decays => Self::Decays,
            DecayVerdict::Grows => Self::Grows,
            DecayVerdict::Undecided => Self::Undecided,
        }
    }
}

/// What the run showed against each promise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RowVerdicts {
    /// The horizon the run needed for a convergence verdict [model s].
    pub horizon: f64,
    /// Impulses applied.
    pub impulses: u64,
    /// Largest `V / (a e^{-bt})`.
    pub envelope_ratio: Option<f64>,
    /// The envelope factor it must stay below.
    pub envelope_factor: Option<f64>,
    /// Smallest gap between events.
    pub min_gap: Option<f64>,
    /// The inter-event bound (`Gamma`, with Remarks 2 and 3).
    pub gap_bound: Option<f64>,
    /// The decay fit's verdict.
    pub stability: Stability,
    /// The fitted decay rate of `log V` [1/model s].
    pub decay_rate: Option<f64>,
}

/// One system under one trigger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The system's index in the campaign.
    pub system: u64,
    /// Its family.
    pub family: Family,
    /// Its dimension.
    pub dim: usize,
    /// The trigger.
    pub trigger: TriggerKind,
    /// What became of it.
    pub status: Status,
    /// Why there is no guarantee, or what failed.
    pub reason: Option<String>,
    /// The constants (`null` when the certifier refused the system).
    pub constants: Option<RowConstants>,
    /// The parameters (`null` without a guarantee).
    pub params: Option<RowParams>,
    /// The run's verdicts (`null` when nothing ran).
    pub verdicts: Option<RowVerdicts>,
    /// Every promise the run broke.
    pub broken: Vec<Broken>,
    /// The counterexample's class (`null` when no promise broke).
    pub class: Option<Class>,
    /// For class `certificate`: where the sampled ratio exceeded the constant.
    pub witness: Option<Witness>,
    /// The counterexample's scenario file, relative to `--out`.
    pub file: Option<String>,
    /// The file's horizon [model s]: the shrinker cuts it to just past the latest first break
    /// when every promise broken is the envelope's or the inter-event bound's and the shorter run
    /// still breaks them all; the run's horizon otherwise.
    pub file_horizon: Option<f64>,
    /// What the shrinker made of the counterexample the file holds (`null` without one).
    pub shrunk: Option<ShrinkSummary>,
    /// The empirical boundary over `tau_max` (with `--boundary`, on checked rows).
    #[serde(default)]
    pub boundary: Option<super::boundary::Boundary>,
}

impl Row {
    /// The row of `system` under `trigger` before anything is known of it: no guarantee yet,
    /// every finding empty.
    pub fn unchecked(system: u64, family: Family, dim: usize, trigger: TriggerKind) -> Self {
        Self {
            system,
            family,
            dim,
            trigger,
            status: Status::NoGuarantee,
            reason: None,
            constants: None,
            params: None,
            verdicts: None,
            broken: Vec::new(),
            class: None,
            witness: None,
            file: None,
            file_horizon: None,
            shrunk: None,
            boundary: None,
        }
    }
}

/// Counterexamples by class.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ByClass {
    /// The certificate was wrong.
    pub certificate: u64,
    /// The integrator's tolerance.
    pub tolerance: u64,
    /// The theorem.
    pub theorem: u64,
}

/// The counts of one family and trigger (or of all).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Count {
    /// The family (`all` for the total).
    pub family: String,
    /// The trigger (`all` for the total).
    pub trigger: String,
    /// Systems drawn.
    pub drawn: u64,
    /// Systems whose constants were certified.
    pub certified: u64,
    /// Systems simulated and checked.
    pub checked: u64,
    /// Systems without a guarantee (refused, rho >= 1, no parameters inside the conditions).
    pub no_guarantee: u64,
    /// Runs that failed.
    pub failed: u64,
    /// Checked runs whose convergence the decay fit left undecided after the horizon's
    /// extension.
    pub undecided: u64,
    /// Counterexamples, by class.
    pub counterexamples: ByClass,
}

impl Count {
    fn add(&mut self, row: &Row) {
        self.drawn += 1;
        self.certified += u64::from(row.constants.is_some());
        match row.status {
            Status::Checked => self.checked += 1,
            Status::NoGuarantee => self.no_guarantee += 1,
            Status::Failed => self.failed += 1,
        }
        let undecided =
            (row.verdicts.as_ref()).is_some_and(|v| v.stability == Stability::Undecided);
        self.undecided += u64::from(undecided);
        match row.class {
            Some(Class::Certificate) => self.counterexamples.certificate += 1,
            Some(Class::Tolerance) => self.counterexamples.tolerance += 1,
            Some(Class::Theorem) => self.counterexamples.theorem += 1,
            None => {}
        }
    }
}

/// Which slice of the draw a run covers: systems `i` with `i % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// `I` of `--shard I/N`.
    pub index: u64,
    /// `N`.
    pub count: u64,
}

/// Wall-clock figures: they differ run to run, and a merge's identity test leaves them out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Wall time of the campaign [s] (for a merge: the longest shard's).
    pub wall_seconds: f64,
    /// Systems per second of wall time (for a merge: systems over the summed wall times).
    pub systems_per_second: f64,
    /// Worker threads (for a merge: the largest shard's).
    pub jobs: usize,
    /// Seconds the workers spent in each part of the work, summed over them (and, for a merge,
    /// the shards).
    #[serde(default)]
    pub worker_seconds: super::worktime::WorkerSeconds,
}

/// What defines a campaign: two runs with the same definition draw the same systems.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Definition {
    /// The seed.
    pub seed: u64,
    /// Systems drawn (all shards together).
    pub systems: u64,
    /// Families drawn from.
    pub families: Vec<Family>,
    /// Triggers checked.
    pub triggers: Vec<TriggerKind>,
    /// The base horizon [model s] (doubled while the decay fit is undecided).
    pub horizon: f64,
    /// The dimensions drawn (`--dims`; absent: each family's whole range).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dims: Option<Dims>,
    /// Boxes per constant the certifier of a formula plant spends (`--certify-budget`).
    #[serde(default)]
    pub certify_boxes: usize,
    /// The test hook's factor on `L1` (`null` in every real campaign; see docs/campaign.md).
    pub planted_bug_l1_factor: Option<f64>,
    /// Each checked row's empirical boundary is found (`--boundary`).
    #[serde(default)]
    pub boundary: bool,
}

/// The report of `etic campaign`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignReport {
    /// [`FORMAT`].
    pub format: u32,
    /// The campaign.
    #[serde(flatten)]
    pub definition: Definition,
    /// The slice this report covers (`null`: all of it).
    pub shard: Option<Shard>,
    /// Counts per family and trigger, in the order of `families` and `triggers`.
    pub counts: Vec<Count>,
    /// All rows together.
    pub total: Count,
    /// Every row, by system index, then trigger.
    pub rows: Vec<Row>,
    /// With `--boundary`: the paper's example under each trigger, its boundary found the same
    /// way (computed by the unsharded run and shard 0).
    #[serde(default)]
    pub paper_example: Vec<super::boundary::PaperPoint>,
    /// Wall-clock figures.
    pub timing: Timing,
}

impl CampaignReport {
    /// The report of `rows` (in any order: they are sorted by system, then trigger).
    pub fn new(
        definition: Definition,
        shard: Option<Shard>,
        mut rows: Vec<Row>,
        timing: Timing,
    ) -> Self {
        let order = |t: TriggerKind| definition.triggers.iter().position(|&k| k == t);
        rows.sort_by_key(|r| (r.system, order(r.trigger)));
        let mut counts = Vec::new();
        for &family in &definition.families {
            for &trigger in &definition.triggers {
                let mut c = Count {
                    family: family.as_str().into(),
                    trigger: trigger.as_str().into(),
                    ..Count::default()
                };
                for row in rows
                    .iter()
                    .filter(|r| r.family == family && r.trigger == trigger)
                {
                    c.add(row);
                }
                counts.push(c);
            }
        }
        let mut total = Count {
            family: "all".into(),
            trigger: "all".into(),
            ..Count::default()
        };
        rows.iter().for_each(|r| total.add(r));
        Self {
            format: FORMAT,
            definition,
            shard,
            counts,
            total,
            rows,
            paper_example: Vec::new(),
            timing,
        }
    }

    /// Exit status: 1 with a counterexample of the certificate's or the theorem's kind, else 3
    /// if a run failed, else 0 (tolerance counterexamples are the integrator's, reported only).
    pub fn exit_code(&self) -> u8 {
        let c = &self.total.counterexamples;
        if c.certificate + c.theorem > 0 {
            1
        } else if self.total.failed > 0 {
            3
        } else {
            0
        }
    }
}

/// Why shards' reports cannot be merged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MergeError {
    /// No report was given.
    #[error("campaign merge: no report given (expected the JSON files of every shard, or directories holding them)")]
    Nothing,
    /// A file is not a campaign report.
    #[error("campaign merge: {path}: {reason}")]
    NotAReport {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// Two reports are of different campaigns.
    #[error("campaign merge: {path} is of another campaign than {first} ({what} differs: {theirs} against {ours}); shards of one campaign share seed, systems, families, triggers, dims, certify budget and horizon")]
    Mismatch {
        /// The file that differs.
        path: String,
        /// The first file.
        first: String,
        /// What differs.
        what: &'static str,
        /// Its value.
        theirs: String,
        /// The first file's.
        ours: String,
    },
    /// A report is not a shard, or its shard count differs.
    #[error("campaign merge: {path}: {reason}")]
    BadShard {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
    /// A shard is missing.
    #[error("campaign merge: shard {index}/{count} is missing: a merge joins every shard of the campaign")]
    Missing {
        /// The missing index.
        index: u64,
        /// The shard count.
        count: u64,
    },
}

fn mismatch(definition: &Definition, other: &Definition) -> Option<(&'static str, String, String)> {
    let pair = |what, a: String, b: String| (a != b).then_some((what, b, a));
    pair("seed", definition.seed.to_string(), other.seed.to_string())
        .or_else(|| {
            pair(
                "systems",
                definition.systems.to_string(),
                other.systems.to_string(),
            )
        })
        .or_else(|| {
            pair(
                "families",
                format!("{:?}", definition.families),
                format!("{:?}", other.families),
            )
        })
        .or_else(|| {
            pair(
                "triggers",
                format!("{:?}", definition.triggers),
                format!("{:?}", other.triggers),
            )
        })
        .or_else(|| {
            pair(
                "horizon",
                definition.horizon.to_string(),
                other.horizon.to_string(),
            )
        })
        .or_else(|| {
            pair(
                "boundary",
                definition.boundary.to_string(),
                other.boundary.to_string(),
            )
        })
        .or_else(|| {
            pair(
                "certify budget",
                definition.certify_boxes.to_string(),
                other.certify_boxes.to_string(),
            )
        })
        .or_else(|| {
            let label = |d: Option<Dims>| d.map_or("all".to_string(), Dims::label);
            pair("dims", label(definition.dims), label(other.dims))
        })
        .or_else(|| {
            pair(
                "planted bug",
                format!("{:?}", definition.planted_bug_l1_factor),
                format!("{:?}", other.planted_bug_l1_factor),
            )
        })
}

/// Joins the reports of every shard of one campaign (`(path, report)` pairs) into the report
/// the unsharded run gives (its `timing` aside).
pub fn merge(reports: Vec<(String, CampaignReport)>) -> Result<CampaignReport, MergeError> {
    let Some((first_path, first)) = reports.first() else {
        return Err(MergeError::Nothing);
    };
    let definition = first.definition.clone();
    let count = first
        .shard
        .ok_or_else(|| MergeError::BadShard {
            path: first_path.clone(),
            reason: "is the report of a whole campaign, not of a shard (--shard I/N)".into(),
        })?
        .count;
    let mut seen = vec![None::<&str>; count as usize];
    for (path, r) in &reports {
        if let Some((what, theirs, ours)) = mismatch(&definition, &r.definition) {
            return Err(MergeError::Mismatch {
                path: path.clone(),
                first: first_path.clone(),
                what,
                theirs,
                ours,
            });
        }
        let shard = r.shard.ok_or_else(|| MergeError::BadShard {
            path: path.clone(),
            reason: "is the report of a whole campaign, not of a shard (--shard I/N)".into(),
        })?;
        if shard.count != count {
            return Err(MergeError::BadShard {
                path: path.clone(),
                reason: format!(
                    "is shard {}/{}, but {first_path} is of {count} shards",
                    shard.index, shard.count
                ),
            });
        }
        let slot = &mut seen[shard.index as usize];
        if let Some(earlier) = slot {
            return Err(MergeError::BadShard {
                path: path.clone(),
                reason: format!("is shard {}/{count} again (so is {earlier})", shard.index),
            });
        }
        *slot = Some(path);
    }
    if let Some(index) = seen.iter().position(Option::is_none) {
        return Err(MergeError::Missing {
            index: index as u64,
            count,
        });
    }
    let wall = reports
        .iter()
        .map(|(_, r)| r.timing.wall_seconds)
        .fold(0.0, f64::max);
    let summed: f64 = reports.iter().map(|(_, r)| r.timing.wall_seconds).sum();
    let jobs = reports
        .iter()
        .map(|(_, r)| r.timing.jobs)
        .max()
        .unwrap_or(1);
    let paper_example = (reports.iter())
        .map(|(_, r)| r.paper_example.clone())
        .find(|p| !p.is_empty())
        .unwrap_or_default();
    let worker_seconds = (reports.iter())
        .fold(super::worktime::WorkerSeconds::default(), |sum, (_, r)| {
            sum.plus(&r.timing.worker_seconds)
        });
    let rows = reports.into_iter().flat_map(|(_, r)| r.rows).collect();
    let timing = Timing {
        wall_seconds: wall,
        systems_per_second: if summed > 0.0 {
            definition.systems as f64 / summed
        } else {
            0.0
        },
        jobs,
        worker_seconds,
    };
    let mut merged = CampaignReport::new(definition, None, rows, timing);
    merged.paper_example = paper_example;
    Ok(merged)
}

/// The human summary: the table of counts, each counterexample, the spread of `tau/tau_max`
/// used, and the wall time.
pub fn text(r: &CampaignReport, out_dir: &str) -> String {
    let d = &r.definition;
    let mut out = String::new();
    let families: Vec<&str> = d.families.iter().map(|f| f.as_str()).collect();
    let triggers: Vec<&str> = d.triggers.iter().map(|t| t.as_str()).collect();
    let shard = r.shard.map_or(String::new(), |s| {
        format!(", shard {}/{}", s.index, s.count)
    });
    let mut dims = d
        .dims
        .map_or(String::new(), |x| format!(", dims {}", x.label()));
    if d.certify_boxes != super::draw::DEFAULT_CERTIFY_BOXES {
        let _ = write!(dims, ", certify budget {} boxes", d.certify_boxes);
    }
    let _ = writeln!(
        out,
        "etic campaign: seed {}, {} systems{shard}, families {}, triggers {}{dims}, horizon {} model s",
        d.seed,
        d.systems,
        families.join(","),
        triggers.join(","),
        d.horizon
    );
    if let Some(k) = d.planted_bug_l1_factor {
        let _ = writeln!(
            out,
            "  PLANTED BUG (test hook): every L1 scaled by {k}; these are not etic's constants"
        );
    }
    let _ = writeln!(
        out,
        "  {:<8} {:<7} {:>6} {:>9} {:>7} {:>12} {:>6} {:>9}  counterexamples: certificate tolerance theorem",
        "family", "trigger", "drawn", "certified", "checked", "no guarantee", "failed", "undecided"
    );
    for c in r.counts.iter().chain(std::iter::once(&r.total)) {
        let _ = writeln!(
            out,
            "  {:<8} {:<7} {:>6} {:>9} {:>7} {:>12} {:>6} {:>9}  {:>29} {:>9} {:>7}",
            c.family,
            c.trigger,
            c.drawn,
            c.certified,
            c.checked,
            c.no_guarantee,
            c.failed,
            c.undecided,
            c.counterexamples.certificate,
            c.counterexamples.tolerance,
            c.counterexamples.theorem
        );
    }
    let counterexamples: Vec<&Row> = r.rows.iter().filter(|row| row.class.is_some()).collect();
    if counterexamples.is_empty() {
        let _ = writeln!(
            out,
            "  counterexamples: none (every promise held on every checked system)"
        );
    }
    for row in counterexamples {
        let broken: Vec<&str> = row.broken.iter().map(|b| b.promise.as_str()).collect();
        let class = match row.class {
            Some(Class::Certificate) => "certificate",
            Some(Class::Tolerance) => "tolerance",
            _ => "theorem",
        };
        let file = row
            .file
            .as_deref()
            .map_or(String::new(), |f| format!(": {out_dir}/{f}"));
        let shrunk = (row.shrunk.as_ref())
            .filter(|s| s.dim < row.dim)
            .map_or(String::new(), |s| format!(", shrunk to {}", s.dim));
        let _ = writeln!(
            out,
            "  counterexample ({class}): system {} ({}, dim {}{shrunk}) {}: {} broken{file}",
            row.system,
            row.family.as_str(),
            row.dim,
            row.trigger.as_str(),
            broken.join(", ")
        );
    }
    let mut shares: Vec<f64> = (r.rows.iter())
        .filter_map(|row| row.params.as_ref().map(|p| p.tau_share))
        .collect();
    shares.sort_by(f64::total_cmp);
    if let (Some(lo), Some(hi)) = (shares.first(), shares.last()) {
        let _ = writeln!(
            out,
            "  tau used: {lo:.2} to {hi:.2} of tau_max (median {:.2}) over {} checked runs",
            shares[shares.len() / 2],
            shares.len()
        );
    }
    out.push_str(&super::boundary::text(r));
    let t = &r.timing;
    let _ = writeln!(
        out,
        "  wall time {:.1} s, {:.2} systems/s on {} jobs",
        t.wall_seconds, t.systems_per_second, t.jobs
    );
    out
}
