//! What a role's process prints when it ends: its report (status, latency summaries, its own
//! part, the faults it injected) and its histograms, also written as `.hgrm` files.

use crate::error::RoleError;
use etic_common::ipc::latency::{LatencyHistogram, LatencySummary};
use etic_spec::role::Role;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// How a process's part of the run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ProcessStatus {
    /// Reached the end of the run.
    Completed,
    /// Stopped by SIGINT/SIGTERM.
    Interrupted,
    /// Failed; the message names the cause.
    Failed {
        /// What went wrong.
        message: String,
    },
}

/// What a process prints when it ends; `P` is its role's own part (the plant's `PlantPart`, ...),
/// which the role's crate defines. The launcher reads every report with `P` a JSON value and the
/// run report takes each part as its role's type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport<P> {
    /// Which role.
    pub role: Role,
    /// Its process id.
    pub pid: u32,
    /// How it ended.
    pub status: ProcessStatus,
    /// Its histograms' summaries, by name.
    pub latency: BTreeMap<String, LatencySummary>,
    /// The role's own figures (absent when it never got to run its loop).
    pub part: Option<P>,
    /// Faults this process injected on the channel it sends on.
    pub faults: Vec<etic_spec::faults::FaultRecord>,
    /// The signal (SIGINT, SIGTERM or SIGHUP) that stopped it, when one did: the launcher tells
    /// a stop it asked for from one nobody in the run asked for.
    #[serde(default)]
    pub stop_signal: Option<i32>,
    /// How its main thread was scheduled while it ran its loop (`fifo 10` under `--realtime`,
    /// `normal nice -10`); absent from a plant of the user's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scheduling: Option<String>,
    /// For a plant written as formulas: the constants this process's own certification gave
    /// (every process of a run certifies the run's formulas, by the same budget of boxes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certified: Option<CertifiedConstants>,
    /// CPU seconds (user and system, every thread) the process used to the end of its part:
    /// what `bench loop` divides into cores per role.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_seconds: Option<f64>,
}

/// The constants of a formula plant's certificate, as one process computed them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CertifiedConstants {
    /// `L1` the theorem is evaluated with.
    #[serde(rename = "L1")]
    pub l1: f64,
    /// `mu` the theorem is evaluated with.
    pub mu: f64,
    /// `L2` the theorem is evaluated with.
    #[serde(rename = "L2")]
    pub l2: f64,
    /// Boxes the branch and bound evaluated for `L1`, `mu`, `L2`.
    pub boxes: [usize; 3],
}

impl CertifiedConstants {
    /// Those of `plant`, if it is written as formulas.
    pub fn of(plant: &etic_model::plants::PlantSpec) -> Option<Self> {
        let etic_model::plants::PlantSpec::Formula(spec) = plant else {
            return None;
        };
        let (used, c) = (spec.constants(), spec.certificate());
        Some(Self {
            l1: used.l1,
            mu: used.mu,
            l2: used.l2,
            boxes: [c.l1.boxes, c.mu.boxes, c.l2.boxes],
        })
    }
}

/// A role's histograms while it runs: name, histogram, and the divisor for `.hgrm` text (1000 for
/// wall nanoseconds shown in microseconds).
pub type NamedHistograms = Vec<(&'static str, LatencyHistogram, f64)>;

impl<P> ProcessReport<P> {
    /// An empty report of `role` for this process.
    pub fn new(role: Role) -> Self {
        Self {
            role,
            pid: std::process::id(),
            status: ProcessStatus::Completed,
            latency: BTreeMap::new(),
            part: None,
            faults: Vec::new(),
            stop_signal: None,
            scheduling: None,
            certified: None,
            cpu_seconds: None,
        }
    }

    /// Records how the loop ended: its status when it ended normally, or the error to report.
    pub fn settle(&mut self, outcome: Result<ProcessStatus, RoleError>) -> Option<RoleError> {
        match outcome {
            Ok(status) => {
                self.status = status;
                None
            }
            Err(e) => Some(e),
        }
    }

    /// Adds the summaries of `histograms`.
    pub fn add_histograms(&mut self, histograms: &NamedHistograms) {
        for (name, h, _) in histograms {
            self.latency.insert((*name).to_string(), h.summary());
        }
    }
}

/// Writes `process-name.hgrm` files (`trigger-state.hgrm`, `trigger.1-state.hgrm`) into `dir`, each through an exclusive temporary file: the names
/// are fixed, so in a shared directory another user could have planted symlinks at them.
pub fn write_histograms(
    dir: &Path,
    process: &str,
    histograms: &NamedHistograms,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (name, h, scale) in histograms {
        let path = dir.join(format!("{process}-{name}.hgrm"));
        etic_spec::output_file::write_atomically(
            &path,
            h.percentile_distribution(*scale).as_bytes(),
        )?;
    }
    Ok(())
}
