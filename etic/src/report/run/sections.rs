//! The run report's sections, each a type: the run's parameters, its events and their
//! outcomes, the accounting, the processes, the latency of each hop, the real delays, the
//! verdict, the resources and why the run stopped.

use crate::report::Params;
use etic_common::ipc::latency::LatencySummary;
use etic_common::ipc::run::RunContext;
use etic_plant::report::PlantPart;
use etic_role::ProcessStatus;
use etic_spec::role::Role;
use serde::Serialize;

/// The run's own parameters beside the scenario's: the run spec's `[trigger]`, `[simulation]`
/// and `[run]` tables, flattened.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunParams {
    /// The scenario.
    #[serde(flatten)]
    pub scenario: Params,
    /// Run id, speed, wait strategy, sample interval, stall timeout.
    #[serde(flatten)]
    pub run: etic_spec::run_spec::RunTable,
}

/// One event of the real loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunEvent {
    /// The event and its impulse, as in the simulate report (`t_impulse` null if the plant never
    /// applied it; `real_delay` in model time).
    #[serde(flatten)]
    pub event: crate::closed_loop::simulate::EventRecord,
    /// Model time the trigger published the snapshot.
    pub t_snapshot: f64,
    /// What became of it.
    pub outcome: EventOutcome,
    /// Across hosts: how uncertain its real delay is for the clocks' offset [model s] (left out
    /// on one host).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clock_uncertainty: Option<f64>,
    /// With replicas: which replica of each hop was first, and by how much the other trailed.
    #[serde(flatten)]
    pub replicas: Option<ReplicaRecord>,
}

/// Which trigger replica published an event's snapshot first and which actuator replica's
/// impulse the plant applied, with how far the other replica trailed on each hop (model s;
/// `null` when the other never delivered: dead, paused, or its copy dropped).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ReplicaRecord {
    /// The trigger replica whose snapshot of the event went out first.
    pub trigger_replica: u32,
    /// How much later the other trigger replica published its snapshot of the event.
    pub trigger_trailed_by: Option<f64>,
    /// The actuator replica whose impulse the plant applied (`null` if none was).
    pub actuator_replica: Option<u32>,
    /// How much later the other actuator replica's impulse reached the plant.
    pub actuator_trailed_by: Option<f64>,
    /// With plant replicas: the plant replica whose sample revealed the event (1: the shadow).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_replica: Option<u32>,
}

/// What the plant's shadow (`--plant-replicas 2`) did for the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShadowReport {
    /// Samples it published.
    pub samples: u64,
    /// Its holds, follows and overruns.
    #[serde(flatten)]
    pub counts: etic_plant::report::ShadowCounts,
    /// Samples whose first copy to reach a trigger was the shadow's (over both triggers).
    pub samples_first: u64,
    /// Events found in a sample of the shadow.
    pub events_revealed: u64,
    /// Later copies of a sample that differed from its first copy (over both triggers; the two
    /// plants take the same steps bit for bit, so 0 unless something is wrong).
    pub differing_copies: u64,
    /// Samples the triggers dropped for coming after a newer one (over both triggers).
    pub stale_samples: u64,
}

/// How the plant paced its samples (etic's own plant; left out for a plant of the user's own).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pacing {
    /// The longest step, hence the longest time between two samples [model s].
    pub sample_interval: f64,
    /// Why the interval is what it is: the default's deciding term (tau, delta, the wall floor
    /// at the run's speed, the stall timeout), or given.
    pub sample_interval_reason: String,
    /// Samples the plant published, one per integrator step.
    pub samples: u64,
    /// Groups of steps it published together, at the last one's due: one sleep and one wake each.
    pub groups: u64,
    /// The most steps in one group.
    pub longest_group_steps: u64,
    /// The wall time the longest group covered, at the run's speed [s].
    pub longest_group_wall_s: f64,
    /// Why the groups end where they do.
    pub rule: String,
}

impl Pacing {
    pub(super) fn of(plant: &PlantPart, ctx: &RunContext) -> Option<Self> {
        (plant.groups > 0).then(|| Pacing {
            sample_interval: ctx.settings.sample_interval,
            sample_interval_reason: etic_spec::settings::sample_interval_reason(
                &ctx.scenario,
                &ctx.settings,
            ),
            samples: plant.samples,
            groups: plant.groups,
            longest_group_steps: plant.longest_group,
            longest_group_wall_s: plant.longest_group_span / ctx.settings.speed,
            rule: etic_plant::grouping_rule(ctx),
        })
    }
}

/// What became of an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EventOutcome {
    /// Its impulse was applied with a real delay below `tau_max`.
    OnTime,
    /// Its impulse was applied, but with a real delay at or past `tau_max`.
    Late,
    /// Its impulse was applied below `tau_max`, but by no more than the clocks' uncertainty (a
    /// run across hosts): on time only perhaps, so not certified.
    Uncertain,
    /// Its impulse was never applied, and the trigger's deadline for it passed inside the run.
    Lost,
    /// Its impulse was not applied, and its deadline had not passed when the run ended.
    Pending,
}

/// Every event, accounted for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Accounting {
    /// Events the trigger published, over all its lives.
    pub events: u64,
    /// Applied with a real delay below `tau_max`.
    pub on_time: u64,
    /// Applied at or past `tau_max`.
    pub late: u64,
    /// Applied below `tau_max` by no more than the clocks' uncertainty (runs across hosts).
    pub uncertain: u64,
    /// Never applied, though the trigger's deadline for it (`2 max(tau, tau_max)` after the
    /// event) passed inside the run.
    pub lost: u64,
    /// Not applied, and still within that deadline when the run ended.
    pub pending: u64,
    /// The largest real delay of a late impulse.
    pub max_late_delay: Option<f64>,
    /// Impulses the trigger gave up waiting for and re-armed (lost, or late past its deadline).
    pub re_armed: u64,
}

/// A process of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProcessEntry {
    /// Its role.
    pub role: Role,
    /// Its name: the role, or with replicas `trigger.1`.
    pub name: String,
    /// Its pid.
    pub pid: u32,
    /// Its exit code (`null` when a signal ended it).
    pub exit_code: Option<i32>,
    /// How its part ended.
    pub status: Option<ProcessStatus>,
    /// The signal that ended it.
    pub signal: Option<i32>,
    /// The signal it caught and stopped on (SIGINT, SIGTERM, SIGHUP), whoever sent it.
    pub stop_signal: Option<i32>,
    /// Which life of its role: 0 first, 1 after the first restart, ...
    pub life: u32,
    /// A scheduled `--kill` ended it.
    pub killed_by_fault: bool,
    /// How its loop was scheduled, as it reported (`fifo 10` under `--realtime`, `normal nice
    /// -10`); `null` for a process that reported none (a plant of the user's own).
    pub scheduling: Option<String>,
    /// Bytes of its stdout and stderr the launcher dropped: it keeps the end of each stream and
    /// the report, so that a process writing without end costs no memory.
    pub output_dropped: crate::launch::OutputDropped,
    /// For a plant written as formulas: the constants the process's own certification gave
    /// (`null` for other plants, and for a process that reported none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certified: Option<etic_role::report::CertifiedConstants>,
    /// CPU seconds it used, as it reported (`null` for a process that reported none: killed,
    /// or a plant of the user's own).
    pub cpu_seconds: Option<f64>,
}

/// The process faults of the run and what the launcher did about each.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ProcessFaultReport {
    /// As scheduled.
    pub plan: etic_spec::process_faults::ProcessFaultPlan,
    /// As carried out.
    pub log: Vec<crate::launch::ProcessFaultRecord>,
}

/// Per-hop latency in wall nanoseconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Latency {
    /// Plant to trigger.
    pub state: Option<LatencySummary>,
    /// Trigger to actuator.
    pub snapshot: Option<LatencySummary>,
    /// Actuator to plant.
    pub impulse: Option<LatencySummary>,
    /// Actuator's send minus its target.
    pub fire_error: Option<LatencySummary>,
    /// The same for the impulses the plant applied: with replicas, the copy that came first
    /// (what the loop got), where `fire_error` holds both actuators' every firing.
    pub applied_fire_error: Option<LatencySummary>,
    /// From the true crossing `t_k` to the trigger's publication of its snapshot [model ns]: the
    /// state path's share of a late impulse (the plant's publish lag, the state hop, the wait for
    /// the sample that shows the crossing).
    pub detection_lag: Option<LatencySummary>,
    /// How far the plant published each sample behind the model clock [model ns].
    pub publish_lag: Option<LatencySummary>,
}

/// The realised delays in model seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RealDelay {
    /// Smallest.
    pub min: f64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

/// Did the guarantee hold under real timing?
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunVerdict {
    /// Every realised delay stayed below `tau_max`, the other conditions hold, and the loop
    /// stayed stable.
    pub admissible: bool,
    /// Impulses whose realised delay reached `tau_max`, plus impulses lost.
    pub violations: u64,
    /// Of those, the ones whose snapshot the trigger published only after `t_k + tau` (the state
    /// path was late, not the actuator).
    pub violations_with_late_snapshot: u64,
    /// The theorem's admissible delay bound.
    pub tau_max: Option<f64>,
    /// The largest realised delay.
    pub max_delay: Option<f64>,
    /// `tau_max - max_delay`.
    pub slack: Option<f64>,
    /// Across hosts: how uncertain the real delays are for the clocks' offset [model s], the
    /// largest of any impulse (`null` on one host). An impulse is certified on time only if it
    /// is by more than its own (`events[].clock_uncertainty`).
    pub clock_uncertainty: Option<f64>,
    /// Impulses applied below `tau_max` by no more than the clock uncertainty.
    pub uncertain: u64,
    /// Across hosts: the times the link between them was down during the run (`null` on one
    /// host; `network.link_downs` says when). What a drop cost shows in the impulses: late
    /// or lost ones count among the violations.
    pub link_downs: Option<u64>,
    /// Every gap between events respects the inter-event bound.
    pub zeno_free: bool,
    /// `V` stayed inside the theorem's envelope at every checked point.
    pub envelope_ok: bool,
    /// The horizon was reached with `V` peaking lower in the second half than in the first.
    pub stable: bool,
    /// All processes completed.
    pub completed: bool,
    /// No sample the trigger checked drifted from the plant's declared `f` (see `plant_drift`):
    /// the certificate is of that `f`, so it says nothing of a plant that runs another.
    pub follows_declared_f: bool,
    /// All of the above.
    pub guarantee_held: bool,
}

/// Resource use of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Resources {
    /// Wall seconds from launch to reap.
    pub wall_seconds: f64,
    /// CPU seconds of the three processes together.
    pub cpu_seconds: f64,
    /// `cpu_seconds / wall_seconds`: cores used on average.
    pub cores_used: f64,
    /// Dead nodes the launcher cleaned up.
    pub cleaned_dead_nodes: u64,
    /// The run's files still in /dev/shm or under iceoryx2's root (the user's private one,
    /// `etic_common::ipc::run::iceoryx2_root`) after cleanup (should be empty).
    pub leftover_resources: Vec<String>,
    /// CPU seconds of the launcher itself (its supervision, and the recorder's threads with
    /// `--record`), apart from `cpu_seconds`.
    pub launcher_cpu_seconds: f64,
}

/// Why the run stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum RunStop {
    /// The plant reached the horizon.
    Horizon,
    /// `V` diverged and the plant stopped.
    Diverged,
    /// Ctrl-C, SIGTERM or SIGHUP to the launcher.
    Interrupted {
        /// The signal (`null` when the stop came from inside).
        signal: Option<i32>,
    },
    /// A process failed.
    Failed {
        /// What failed, naming the process.
        message: String,
    },
}
