//! The report of `etic run`: the three processes' reports merged into the simulate report's shape,
//! plus per-hop latency, the realised delay of every impulse and the verdict against `tau_max`,
//! built once from what the launcher saw ([`merge`]). The parts: the report's sections
//! ([`sections`]), what the plant and trigger did over their lives ([`parts`]), the events and
//! their outcomes ([`events`]), the verdict ([`verdict`]), the hops' latency ([`latency`]), the
//! network across hosts ([`network`]) and the human text ([`text`]).

mod events;
mod latency;
mod network;
mod parts;
mod sections;
mod text;
mod verdict;

pub use network::{BridgeEntry, LinkDownReport, NetworkReport};
pub use sections::*;
pub use text::{crash_sequel, run_text};

use crate::launch::LaunchOutcome;
use crate::report::{time_triggered_comparison, Comparison, Params};
use etic_common::ipc::latency::LatencySummary;
use etic_common::ipc::run::RunContext;
use etic_model::theory::Analysis;
use etic_spec::role::Role;
use etic_spec::scenario::Scenario;
use events::{accounting, min_inter_event, real_delay, run_events, shadow_report};
use latency::histograms;
use network::{largest_uncertainty, network_fault_report, ClockUncertainty};
use parts::Parts;
use serde::Serialize;
use verdict::{run_stop, verdict};

/// The report of `etic run`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunReport {
    /// Trigger name.
    pub trigger: &'static str,
    /// Plant name.
    pub plant: &'static str,
    /// Parameters.
    pub params: RunParams,
    /// The theorem's constants and conditions for the nominal parameters.
    pub bounds: Analysis,
    /// The Lyapunov function `V = sqrt(x' P x)` of a formula plant with a weight (left out for
    /// `V = ||x||`): every `V` of the report, the trigger's, is it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lyapunov: Option<crate::report::certificate::WeightReport>,
    /// Every event.
    pub events: Vec<RunEvent>,
    /// Every event accounted for: on time, late or lost.
    pub accounting: Accounting,
    /// Impulses applied.
    pub impulses: u64,
    /// `V` at the end.
    pub final_norm: Option<f64>,
    /// Model time reached.
    pub final_time: Option<f64>,
    /// Largest `V` in the first and second half.
    pub half_peaks: Option<[f64; 2]>,
    /// Smallest gap between events.
    pub min_inter_event: Option<f64>,
    /// `max V/(a e^{-bt})`.
    pub envelope_ratio: Option<f64>,
    /// Against the time-triggered loop.
    pub comparison: Option<Comparison>,
    /// The processes.
    pub processes: Vec<ProcessEntry>,
    /// Per-hop latency.
    pub latency: Latency,
    /// Every named histogram of every process (wall ns, or model ns for delays and lags).
    pub histograms: std::collections::BTreeMap<String, LatencySummary>,
    /// The realised delays.
    pub real_delay: Option<RealDelay>,
    /// Resource use.
    pub resources: Resources,
    /// Why it stopped.
    pub stop: RunStop,
    /// Injected faults (`null` without `--fault`).
    pub faults: Option<crate::report::FaultReport>,
    /// Process faults (`null` without `--kill` or `--pause`).
    pub process_faults: Option<ProcessFaultReport>,
    /// Replicas a signal from outside the run killed while their peers carried the loop on,
    /// each started again (hot standby; empty without replicas or crashes).
    pub replica_crashes: Vec<crate::launch::ReplicaCrash>,
    /// How the triggers located events: on the plant's dense output (`dense`), or on an
    /// interpolant built from bare samples (`hermite`, `linear`: a plant that sends no dense
    /// output; see docs/wire.md and `etic simulate --detection` for what it costs); the least
    /// exact any trigger used, `null` when no trigger reported.
    pub detection: Option<etic_model::Interpolation>,
    /// The plant's shadow (left out without `--plant-replicas 2`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_shadow: Option<ShadowReport>,
    /// How the plant paced its samples (left out for a plant of the user's own).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pacing: Option<Pacing>,
    /// The command that ran the plant in place of etic's (`--plant-cmd`; left out without):
    /// the plant's figures (impulses, `V`, envelope) are then the trigger's reading of its
    /// samples, and the hops measured at the plant (`impulse`, `applied_fire_error`,
    /// `publish_lag`) come from the report it printed, if it printed one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_command: Option<String>,
    /// The plant's samples checked against its declared `f` by the trigger: how many were
    /// predicted and compared, how many skipped and why, and the first that drifted (`null` when
    /// no trigger reported).
    pub plant_drift: Option<etic_trigger::drift::DriftReport>,
    /// The recording (left out without `--record`): messages written per topic, and what the
    /// recorder missed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<etic_record::RecordingCounts>,
    /// The network between the hosts (left out without `--hosts`): the clocks' offset and its
    /// uncertainty, each hop's one-way latency, and the bridges.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub network: Option<NetworkReport>,
    /// The verdict.
    pub verdict: RunVerdict,
}

impl RunReport {
    /// Exit status: 0 guarantee held, 1 bound violated or unstable, 3 a process failed, 128 +
    /// the signal when interrupted (SIGHUP 129, SIGINT 130, SIGTERM 143).
    pub fn exit_code(&self) -> u8 {
        match self.stop {
            RunStop::Failed { .. } => 3,
            RunStop::Interrupted { signal } => {
                etic_common::ipc::signals::interrupted_exit_code(signal)
            }
            _ if self.verdict.guarantee_held => 0,
            _ => 1,
        }
    }
}

/// Merges what the launcher collected.
pub fn merge(ctx: &RunContext, launched: &LaunchOutcome) -> RunReport {
    let s: &Scenario = &ctx.scenario;
    let analysis = s.analysis();
    let parts = Parts::of(launched, &ctx.settings);
    let plant = parts.plant.as_ref();
    let split = ctx.settings.split;
    let network = launched
        .network
        .as_ref()
        .map(|n| NetworkReport::of(n, split, launched.clock));
    // The plant's host holds the actuator in some splits: then an impulse's fire instant and its
    // application are on one clock, and the offset between the hosts makes no real delay
    // uncertain.
    let impulses_cross = split.crosses(Role::Actuator, Role::Plant);
    let uncertainty = launched
        .network
        .as_ref()
        .filter(|_| impulses_cross)
        .map(|n| ClockUncertainty::of(n, launched.clock, ctx.settings.speed));
    let events = run_events(
        s,
        &analysis,
        &parts,
        &launched.journal,
        uncertainty.as_ref(),
    );
    let real_delay = real_delay(&parts.applied);
    let accounting = accounting(&events, parts.trigger.as_ref());
    let stop = run_stop(launched, plant);
    let plant_drift = plant_drift(launched);
    let verdict = verdict(
        s,
        &analysis,
        (plant, plant_drift.as_ref()),
        &events,
        &accounting,
        &stop,
        (
            real_delay.map(|d| d.max),
            uncertainty
                .as_ref()
                .map(|u| largest_uncertainty(u, &parts.applied, parts.final_time)),
        ),
    );
    let mut verdict = verdict;
    verdict.link_downs = network.as_ref().map(|n| n.link_downs.len() as u64);
    let histograms = histograms(launched);
    let latency = Latency::of(&histograms, &ctx.settings);
    let plant_shadow = shadow_report(launched, &events);
    let impulses = parts.applied.len() as u64;
    RunReport {
        trigger: s.trigger.as_str(),
        plant: s.plant.name(),
        params: RunParams {
            scenario: Params::of(s),
            run: etic_spec::run_spec::RunTable::of(&ctx.settings),
        },
        comparison: time_triggered_comparison(s, &analysis, impulses),
        bounds: analysis,
        lyapunov: crate::report::certificate::WeightReport::of(&s.plant),
        min_inter_event: min_inter_event(&events),
        events,
        accounting,
        impulses,
        final_norm: plant.map(|p| p.final_norm),
        final_time: plant.map(|p| p.final_time),
        half_peaks: plant.map(|p| p.half_peaks),
        envelope_ratio: plant.map(|p| p.envelope_ratio),
        processes: processes(launched),
        latency,
        histograms,
        real_delay,
        resources: Resources {
            wall_seconds: launched.wall_seconds,
            cpu_seconds: launched.cpu_seconds,
            cores_used: launched.cpu_seconds / launched.wall_seconds.max(1e-9),
            cleaned_dead_nodes: launched.cleaned_dead_nodes,
            leftover_resources: launched.leftover_resources.clone(),
            launcher_cpu_seconds: launched.launcher_cpu_seconds,
        },
        stop,
        faults: network_fault_report(ctx, launched),
        process_faults: (!ctx.process_faults.is_empty()).then(|| ProcessFaultReport {
            plan: ctx.process_faults.clone(),
            log: launched.process_faults.clone(),
        }),
        replica_crashes: launched.replica_crashes.clone(),
        detection: detection(launched),
        plant_shadow,
        pacing: plant
            .filter(|_| launched.plant_command.is_none())
            .and_then(|p| Pacing::of(p, ctx)),
        plant_command: launched.plant_command.clone(),
        plant_drift,
        recording: None,
        network,
        verdict,
    }
}

/// The least exact interpolation any trigger process reported using.
fn detection(launched: &LaunchOutcome) -> Option<etic_model::Interpolation> {
    launched
        .children
        .iter()
        .filter(|c| c.role == Role::Trigger)
        .filter_map(|c| {
            c.report
                .as_ref()?
                .part
                .as_ref()?
                .get("interpolation")
                .cloned()
        })
        .filter_map(|v| serde_json::from_value::<etic_model::Interpolation>(v).ok())
        .max()
}

/// The drift check of the trigger that found the earliest drift, else of the one that checked
/// the most samples (the replicas see the same samples).
fn plant_drift(launched: &LaunchOutcome) -> Option<etic_trigger::drift::DriftReport> {
    use etic_trigger::drift::DriftReport;
    let reports = launched
        .children
        .iter()
        .filter(|c| c.role == Role::Trigger)
        .filter_map(|c| c.report.as_ref()?.part.as_ref()?.get("drift").cloned())
        .filter_map(|v| serde_json::from_value::<DriftReport>(v).ok());
    let first_drift = |r: &DriftReport| r.first.as_ref().map_or(f64::INFINITY, |d| d.t);
    reports.min_by(|a, b| {
        first_drift(a)
            .total_cmp(&first_drift(b))
            .then(b.checked.cmp(&a.checked))
    })
}

/// What the loop's senders dropped for a full observer, over every process's report.
pub fn observer_drops(launched: &LaunchOutcome) -> u64 {
    launched
        .children
        .iter()
        .filter_map(|c| {
            c.report
                .as_ref()?
                .part
                .as_ref()?
                .get("observer_drops")?
                .as_u64()
        })
        .sum()
}

/// Each life of each process: how it ended and what it reported.
fn processes(launched: &LaunchOutcome) -> Vec<ProcessEntry> {
    launched
        .children
        .iter()
        .map(|c| ProcessEntry {
            role: c.role,
            name: c.name.clone(),
            pid: c.pid,
            exit_code: c.exit_code,
            status: c.report.as_ref().map(|r| r.status.clone()),
            signal: c.signal,
            stop_signal: c.report.as_ref().and_then(|r| r.stop_signal),
            life: c.life,
            killed_by_fault: c.killed_by_fault,
            scheduling: c.report.as_ref().and_then(|r| r.scheduling.clone()),
            output_dropped: c.output_dropped,
            certified: c.report.as_ref().and_then(|r| r.certified.clone()),
            cpu_seconds: c.report.as_ref().and_then(|r| r.cpu_seconds),
        })
        .collect()
}
