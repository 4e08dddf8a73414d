//! The report of `etic run`: the three processes' reports merged into the simulate report's shape,
//! plus per-hop latency, the realised delay of every impulse and the verdict against `tau_max`.

use crate::launch::LaunchOutcome;
use crate::report::{
    fmt_opt, theorem_name, time_triggered_comparison, yes_no, Comparison, Params, GAP_TOLERANCE,
};
use etic_common::ipc::bridge_report::{BridgeReport, ClockReport, HostSide};
use etic_common::ipc::clock::ModelClock;
use etic_common::ipc::journal::AppliedImpulse;
use etic_common::ipc::latency::LatencySummary;
use etic_common::ipc::run::RunContext;
use etic_model::theory::{decayed, within_bound, Analysis};
use etic_plant::report::PlantPart;
use etic_role::ProcessStatus;
use etic_spec::faults::Channel;
use etic_spec::role::Role;
use etic_spec::scenario::Scenario;
use etic_spec::settings::HostSplit;
use etic_trigger::report::TriggerPart;
use serde::Serialize;
use std::fmt::Write as _;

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
    fn of(plant: &PlantPart, ctx: &RunContext) -> Option<Self> {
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
            rule: etic_plant::grouping_rule(),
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

/// The network of a run across hosts, as its bridges measured it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NetworkReport {
    /// The transport: `zenoh`.
    pub transport: &'static str,
    /// The endpoint the bridges met on.
    pub endpoint: String,
    /// Which roles shared the plant's host (`plant`, `plant-actuator`, `plant-trigger`); the
    /// others stood on the control host.
    pub split: &'static str,
    /// The control host's bridge's clock exchange with the plant's: the offset of the plant's
    /// host's clock from the control host's, its uncertainty, round trips and one-way latency
    /// each way (`null` if the exchange never completed).
    pub clock: Option<ClockReport>,
    /// One way across the network, the plant's send to the sample's publication on the control
    /// host [wall ns]; uncertain by the clock's uncertainty.
    pub state_hop_ns: Option<LatencySummary>,
    /// One way across the network, the trigger's send to the snapshot's publication on the
    /// actuator's host [wall ns], when they stood apart; uncertain by the clock's uncertainty.
    pub snapshot_hop_ns: Option<LatencySummary>,
    /// One way across the network, the actuator's send to the impulse's publication on the
    /// plant's host [wall ns]; uncertain by the clock's uncertainty.
    pub impulse_hop_ns: Option<LatencySummary>,
    /// Samples the sending host's bridge sent and the other carried in (`null` where the
    /// channel did not cross).
    pub states: [Option<u64>; 2],
    /// Snapshots, likewise.
    pub snapshots: [Option<u64>; 2],
    /// Impulses, likewise.
    pub impulses: [Option<u64>; 2],
    /// Each time the link between the hosts was down after it first came up, as the control
    /// host's bridge saw it (the plant's, if that one saw none), in the run's model time.
    pub link_downs: Vec<LinkDownReport>,
    /// Each bridge, the plant's first.
    pub bridges: Vec<BridgeEntry>,
}

/// A time the link between the hosts was down.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinkDownReport {
    /// When it went down [model s].
    pub from: f64,
    /// When it was up again [model s]; `null` if it never was before the bridge ended.
    pub to: Option<f64>,
    /// How long it was down [wall s].
    pub wall_seconds: Option<f64>,
    /// The host whose bridge saw it.
    pub seen_by: HostSide,
}

/// One bridge process.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BridgeEntry {
    /// `bridge.plant` or `bridge.control`.
    pub name: String,
    /// The host it stood on.
    pub side: HostSide,
    /// Its pid.
    pub pid: u32,
    /// Its exit code (`null` when a signal ended it).
    pub exit_code: Option<i32>,
    /// The signal that ended it.
    pub signal: Option<i32>,
    /// With replicas: the later copies of its host's replicas' messages it left on its host,
    /// the first copy of each having crossed (`null` without its report).
    pub later_copies: Option<u64>,
    /// Which life of its host's bridge: 0, one more after each `--kill bridge.SIDE@T`.
    pub life: u32,
    /// A `--kill` fault ended it (then it printed no report; its successor's counts start
    /// from the restart).
    pub killed_by_fault: bool,
}

impl NetworkReport {
    fn of(
        network: &crate::launch::NetworkOutcome,
        split: HostSplit,
        clock: Option<ModelClock>,
    ) -> Self {
        let crossings = etic_common::ipc::bridge_report::crossings(split);
        // Where `channel` comes in, the report of that host's bridge.
        let into = |channel: Channel| {
            crossings
                .iter()
                .find(|c| c.channel == channel)
                .and_then(|c| network.report_of(c.from.other()))
        };
        // What the sending host's bridge and then the receiving host's counted of `channel`.
        let counts = |channel: Channel, count: fn(&BridgeReport) -> u64| {
            crossings
                .iter()
                .find(|c| c.channel == channel)
                .map_or([None, None], |c| {
                    [
                        network.report_of(c.from).map(count),
                        network.report_of(c.from.other()).map(count),
                    ]
                })
        };
        Self {
            transport: "zenoh",
            endpoint: network.endpoint.clone(),
            split: split.as_str(),
            clock: network
                .report_of(HostSide::Control)
                .and_then(|c| c.clock.clone()),
            state_hop_ns: into(Channel::State).and_then(|r| r.state_hop_ns),
            snapshot_hop_ns: into(Channel::Snapshot).and_then(|r| r.snapshot_hop_ns),
            impulse_hop_ns: into(Channel::Impulse).and_then(|r| r.impulse_hop_ns),
            states: counts(Channel::State, |r| r.states),
            snapshots: counts(Channel::Snapshot, |r| r.snapshots),
            impulses: counts(Channel::Impulse, |r| r.impulses),
            link_downs: link_downs(
                network.report_of(HostSide::Control),
                network.report_of(HostSide::Plant),
                clock,
            ),
            bridges: network
                .bridges
                .iter()
                .map(|b| BridgeEntry {
                    name: b.name.clone(),
                    side: b.side,
                    pid: b.pid,
                    exit_code: b.exit_code,
                    signal: b.signal,
                    later_copies: b.report.as_ref().map(|r| r.later_copies),
                    life: b.life,
                    killed_by_fault: b.killed_by_fault,
                })
                .collect(),
        }
    }
}

/// How uncertain the real delays of a run across hosts are: the plant applies each impulse at
/// the actuator's fire instant carried onto its clock over the measured offset, which is only
/// known to within the exchange's uncertainty, widened by the clocks' drift since. The control
/// host's bridge says, per impulse, how uncertain the offset it carried it with was (measured
/// again every second of the run); an impulse it did not list gets the first exchange's
/// uncertainty widened by the drift since, never less than the one in use was.
#[derive(Debug, Clone)]
struct ClockUncertainty {
    /// At the first exchange [wall ns]; infinite when the exchange never completed.
    at_exchange_ns: f64,
    drift_ppm: f64,
    /// The first exchange's end in model time.
    exchange_t: f64,
    speed: f64,
    /// Each impulse's, by event number [wall ns].
    per_impulse: std::collections::HashMap<u64, f64>,
}

impl ClockUncertainty {
    /// From the control host's bridge's report in `network`, on the run's `clock`.
    fn of(network: &crate::launch::NetworkOutcome, clock: Option<ModelClock>, speed: f64) -> Self {
        let unknown = Self {
            at_exchange_ns: f64::INFINITY,
            drift_ppm: 0.0,
            exchange_t: 0.0,
            speed,
            per_impulse: Default::default(),
        };
        let control = network.report_of(HostSide::Control);
        let (Some((exchange, impulse_clocks)), Some(clock)) = (
            control.and_then(|c| Some((c.clock.as_ref()?, &c.impulse_clocks))),
            clock,
        ) else {
            return unknown;
        };
        // The exchange's end on the plant's clock, the run's: the offset is the plant's host's
        // clock minus the control host's.
        let on_plant_clock = exchange.measured_at_ns as f64 + exchange.offset_ns;
        Self {
            at_exchange_ns: exchange.uncertainty_ns,
            drift_ppm: exchange.drift_ppm,
            exchange_t: clock.model_at(on_plant_clock.max(0.0) as u64),
            speed,
            per_impulse: impulse_clocks
                .iter()
                .map(|c| (c.k, c.uncertainty_ns))
                .collect(),
        }
    }

    /// Of an instant carried with the first exchange's offset at model time `t` [model s].
    fn at(&self, t: f64) -> f64 {
        let elapsed_ns = (t - self.exchange_t).max(0.0) / self.speed * 1e9;
        (self.at_exchange_ns + self.drift_ppm * 1e-6 * elapsed_ns) * 1e-9 * self.speed
    }

    /// Of impulse `k`, applied at model time `t` [model s].
    fn of_impulse(&self, k: u64, t: f64) -> f64 {
        match self.per_impulse.get(&k) {
            Some(ns) => ns * 1e-9 * self.speed,
            None => self.at(t),
        }
    }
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

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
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

/// What the plant and the trigger did over all their lives, from their reports or, where the
/// last life died before printing one, from their journals.
struct Parts {
    plant: Option<PlantPart>,
    trigger: Option<TriggerPart>,
    /// The impulses the plant applied.
    applied: Vec<AppliedImpulse>,
    /// Model time the plant stopped (0 if it never started the clock).
    final_time: f64,
    /// The run's plant replicas.
    plant_replicas: u32,
}

impl Parts {
    fn of(launched: &LaunchOutcome, settings: &etic_common::ipc::run::RunSettings) -> Self {
        let replicas = settings.replicas;
        // A restarted process takes over its predecessors' journal, so its report covers all
        // lives.
        // The plant's shadow (replica 1) applies no impulse: the plant's figures are replica 0's.
        let report_of = |role: Role| {
            launched
                .children
                .iter()
                .rev()
                .find(|c| c.role == role && c.replica == 0 && c.report.is_some())
                .and_then(|c| c.report.as_ref())
        };
        // A role whose last life died before printing its report (killed by a signal, not
        // restarted) left its accounting only in its journal, which every life writes line by
        // line.
        let reported = |role: Role| {
            launched
                .children
                .iter()
                .rev()
                .find(|c| c.role == role && c.replica == 0)
                .is_some_and(|c| c.report.is_some())
        };
        let journal = &launched.journal;
        // A part that is not its role's shape (a binary of another build) counts as none.
        let part_of = |role: Role| {
            report_of(role)
                .and_then(|r| r.part.clone())
                .filter(|_| reported(role))
        };
        let plant: Option<PlantPart> =
            part_of(Role::Plant).and_then(|p| serde_json::from_value(p).ok());
        let trigger_part =
            || part_of(Role::Trigger).and_then(|p| serde_json::from_value::<TriggerPart>(p).ok());
        // A plant of the user's own prints no report etic reads: what the trigger saw in its
        // samples stands for it.
        let plant = match &launched.plant_command {
            Some(_) => trigger_part()
                .map(|t| t.plant_seen)
                .filter(|seen| seen.samples > 0)
                .map(plant_part_of),
            None => plant,
        };
        let from_journal = || {
            (!journal.events.is_empty()).then(|| TriggerPart {
                events: journal.events.clone(),
                samples: 0,
                rule_samples: 0,
                missed_impulses: journal.missed,
                caught_up: 0,
                snapshots_discarded: 0,
                duplicate_samples: 0,
                stale_samples: 0,
                shadow_samples: 0,
                differing_copies: 0,
                observer_drops: 0,
                interpolation: None,
                plant_seen: Default::default(),
                drift: Default::default(),
            })
        };
        // Replicas publish copies of the same events: their journals, merged by event number,
        // hold each once, as first published.
        let trigger = if replicas > 1 {
            from_journal().map(|mut t| {
                t.events.sort_by_key(|e| e.k);
                t
            })
        } else {
            trigger_part().or_else(from_journal)
        };
        let applied = plant
            .as_ref()
            .map_or_else(|| journal.applied.clone(), |p| p.impulses.clone());
        // Where the plant died, an impulse is lost only if its deadline passed while the plant
        // ran.
        let final_time = plant
            .as_ref()
            .map(|p| p.final_time)
            .or(journal.plant_ended_at)
            .unwrap_or(0.0);
        Self {
            plant,
            trigger,
            applied,
            final_time,
            plant_replicas: settings.plant_replicas,
        }
    }
}

/// The plant's part as the trigger saw it in the samples.
fn plant_part_of(seen: etic_trigger::plant_seen::PlantSeen) -> PlantPart {
    PlantPart {
        impulses: seen.impulses,
        final_norm: seen.final_norm,
        final_time: seen.final_time,
        envelope_ratio: seen.envelope_ratio,
        envelope_t: seen.envelope_t,
        half_peaks: seen.half_peaks,
        samples: seen.samples,
        steps: seen.samples,
        diverged: seen.diverged,
        max_lag: seen.max_lag,
        ..PlantPart::empty()
    }
}

/// Every event the trigger detected, matched with the impulse the plant applied for it.
fn run_events(
    s: &Scenario,
    analysis: &Analysis,
    parts: &Parts,
    journal: &crate::launch::JournalAccounting,
    uncertainty: Option<&ClockUncertainty>,
) -> Vec<RunEvent> {
    let deadline = etic_trigger::Trigger::default_impulse_deadline(s.tau, analysis.tau_max);
    let Some(trigger) = &parts.trigger else {
        return Vec::new();
    };
    // Each event's copies, by the time each trigger replica published it: once, not per event.
    let mut copies = std::collections::HashMap::<u64, Vec<(u32, f64)>>::new();
    for (replica, e) in &journal.copies {
        copies
            .entry(e.k)
            .or_default()
            .push((*replica, e.t_published));
    }
    for published in copies.values_mut() {
        published.sort_by(|a, b| a.1.total_cmp(&b.1));
    }
    trigger
        .events
        .iter()
        .map(|e| {
            let imp = parts.applied.iter().find(|a| a.k == e.k);
            let doubt = imp
                .zip(uncertainty)
                .map(|(a, u)| u.of_impulse(a.k, a.t_apply));
            RunEvent {
                clock_uncertainty: doubt,
                event: crate::closed_loop::simulate::EventRecord {
                    k: e.k,
                    t_event: e.t_event,
                    t_impulse: imp.map(|a| a.t_apply),
                    norm_at_event: e.norm_at_event,
                    norm_before_impulse: imp.map(|a| a.norm_before),
                    norm_after_impulse: imp.map(|a| a.norm_after),
                    real_delay: imp.map(|a| a.real_delay),
                },
                t_snapshot: e.t_published,
                replicas: replica_record(copies.get(&e.k), imp).map(|r| ReplicaRecord {
                    plant_replica: (parts.plant_replicas > 1).then_some(e.plant_replica),
                    ..r
                }),
                outcome: match (imp, analysis.tau_max) {
                    (Some(a), Some(tm)) if a.real_delay < tm => {
                        if a.real_delay + doubt.unwrap_or(0.0) < tm {
                            EventOutcome::OnTime
                        } else {
                            EventOutcome::Uncertain
                        }
                    }
                    (Some(_), _) => EventOutcome::Late,
                    // Lost once the trigger would have given up on it inside the run; an
                    // impulse still on its way when the plant stopped is pending.
                    (None, _) if e.t_event + deadline <= parts.final_time => EventOutcome::Lost,
                    (None, _) => EventOutcome::Pending,
                },
            }
        })
        .collect()
}

/// The largest clock uncertainty of the impulses `applied` [model s]; without one, that of an
/// instant carried at the run's end with the first exchange's offset.
fn largest_uncertainty(u: &ClockUncertainty, applied: &[AppliedImpulse], end: f64) -> f64 {
    applied
        .iter()
        .map(|a| u.of_impulse(a.k, a.t_apply))
        .reduce(f64::max)
        .unwrap_or_else(|| u.at(end))
}

/// Which replicas carried an event (`None` without replicas): of its `copies` (trigger replica
/// and publication time, earliest first) the first, and the actuator replica whose impulse
/// `applied` is.
fn replica_record(
    copies: Option<&Vec<(u32, f64)>>,
    applied: Option<&AppliedImpulse>,
) -> Option<ReplicaRecord> {
    let copies = copies?;
    let (first, t_first) = *copies.first()?;
    Some(ReplicaRecord {
        trigger_replica: first,
        trigger_trailed_by: copies
            .iter()
            .find(|(r, _)| *r != first)
            .map(|(_, t)| t - t_first),
        actuator_replica: applied.map(|a| a.replica),
        actuator_trailed_by: applied.and_then(|a| a.other_trailed_by),
        plant_replica: None,
    })
}

/// What the plant's shadow did (`None` without one): its own counts, and from the triggers'
/// reports (every life's) how often its copy came first.
fn shadow_report(launched: &LaunchOutcome, events: &[RunEvent]) -> Option<ShadowReport> {
    let part = |c: &crate::launch::ChildOutcome| c.report.as_ref().and_then(|r| r.part.clone());
    let shadow: PlantPart = launched
        .children
        .iter()
        .rev()
        .filter(|c| c.role == Role::Plant && c.replica == 1)
        .find_map(|c| part(c).and_then(|p| serde_json::from_value(p).ok()))?;
    let triggers: Vec<TriggerPart> = launched
        .children
        .iter()
        .filter(|c| c.role == Role::Trigger)
        .filter_map(|c| part(c).and_then(|p| serde_json::from_value(p).ok()))
        .collect();
    Some(ShadowReport {
        samples: shadow.samples,
        counts: shadow.shadow.unwrap_or_default(),
        samples_first: triggers.iter().map(|t| t.shadow_samples).sum(),
        events_revealed: events
            .iter()
            .filter(|e| e.replicas.and_then(|r| r.plant_replica) == Some(1))
            .count() as u64,
        differing_copies: triggers.iter().map(|t| t.differing_copies).sum(),
        stale_samples: triggers.iter().map(|t| t.stale_samples).sum(),
    })
}

/// The spread of the realised delays (`None` when no impulse was applied).
fn real_delay(applied: &[AppliedImpulse]) -> Option<RealDelay> {
    let mut delays: Vec<f64> = applied.iter().map(|a| a.real_delay).collect();
    delays.sort_by(f64::total_cmp);
    (!delays.is_empty()).then(|| RealDelay {
        min: delays[0],
        p50: quantile(&delays, 0.5),
        p99: quantile(&delays, 0.99),
        max: delays[delays.len() - 1],
    })
}

/// The events counted by outcome.
fn accounting(events: &[RunEvent], trigger: Option<&TriggerPart>) -> Accounting {
    let count = |o: EventOutcome| events.iter().filter(|e| e.outcome == o).count() as u64;
    Accounting {
        events: events.len() as u64,
        on_time: count(EventOutcome::OnTime),
        late: count(EventOutcome::Late),
        uncertain: count(EventOutcome::Uncertain),
        lost: count(EventOutcome::Lost),
        pending: count(EventOutcome::Pending),
        max_late_delay: events
            .iter()
            .filter(|e| e.outcome == EventOutcome::Late)
            .filter_map(|e| e.event.real_delay)
            .reduce(f64::max),
        re_armed: trigger.map_or(0, |t| t.missed_impulses),
    }
}

/// The shortest gap between two events in a row.
fn min_inter_event(events: &[RunEvent]) -> Option<f64> {
    events
        .windows(2)
        .map(|w| w[1].event.t_event - w[0].event.t_event)
        .fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.min(g))))
}

/// Why the run ended: interrupted, failed (naming the process), diverged, or at its horizon.
fn run_stop(launched: &LaunchOutcome, plant: Option<&PlantPart>) -> RunStop {
    if launched.interrupted {
        RunStop::Interrupted {
            signal: launched.stop_signal,
        }
    } else if let Some(f) = &launched.failure {
        RunStop::Failed { message: f.clone() }
    } else if plant.is_some_and(|p| p.diverged) {
        RunStop::Diverged
    } else {
        RunStop::Horizon
    }
}

/// The verdict against the theorem: its premise (every impulse within `tau_max`) and what it
/// promises (no Zeno, the envelope, decay), for a run that completed.
fn verdict(
    s: &Scenario,
    analysis: &Analysis,
    (plant, drift): (
        Option<&PlantPart>,
        Option<&etic_trigger::drift::DriftReport>,
    ),
    events: &[RunEvent],
    accounting: &Accounting,
    stop: &RunStop,
    (max_delay, clock_uncertainty): (Option<f64>, Option<f64>),
) -> RunVerdict {
    // A lost impulse breaks the theorem's premise as much as a late one: both count.
    let violations = accounting.late + accounting.lost;
    let violations_with_late_snapshot = match analysis.tau_max {
        Some(tm) => events
            .iter()
            .filter(|e| {
                e.event.real_delay.is_some_and(|d| d >= tm)
                    && e.t_snapshot > e.event.t_event + s.tau
            })
            .count() as u64,
        None => 0,
    };
    let completed = *stop == RunStop::Horizon;
    let stable =
        completed && plant.is_some_and(|p| decayed(p.half_peaks) && p.final_time >= s.horizon);
    let envelope_ok =
        plant.is_some_and(|p| within_bound(p.envelope_ratio, analysis.envelope_factor));
    let zeno_free = min_inter_event(events)
        .is_none_or(|g| g >= analysis.inter_event_bound * (1.0 - GAP_TOLERANCE));
    let admissible = analysis.admissible && violations == 0 && accounting.uncertain == 0 && stable;
    let follows_declared_f = drift.is_none_or(|d| d.first.is_none());
    RunVerdict {
        admissible,
        violations,
        violations_with_late_snapshot,
        tau_max: analysis.tau_max,
        max_delay,
        slack: analysis.tau_max.zip(max_delay).map(|(t, m)| t - m),
        clock_uncertainty,
        uncertain: accounting.uncertain,
        link_downs: None,
        zeno_free,
        envelope_ok,
        stable,
        completed,
        follows_declared_f,
        guarantee_held: admissible && zeno_free && envelope_ok && completed && follows_declared_f,
    }
}

/// Every latency histogram the processes reported, keyed `process.name` (`trigger.state`, with
/// replicas `trigger.1.state`).
fn histograms(launched: &LaunchOutcome) -> std::collections::BTreeMap<String, LatencySummary> {
    let mut histograms = std::collections::BTreeMap::new();
    for c in &launched.children {
        if let Some(r) = &c.report {
            for (name, summary) in &r.latency {
                histograms.insert(format!("{}.{name}", c.name), *summary);
            }
        }
    }
    histograms
}

impl Latency {
    /// The latency of each hop, from the histograms of the processes that measure it; with
    /// replicas, both replicas' figures together (see [`upper_bound`]).
    fn of(
        histograms: &std::collections::BTreeMap<String, LatencySummary>,
        settings: &etic_common::ipc::run::RunSettings,
    ) -> Self {
        let hist = |role: Role, name: &str| {
            let per_replica: Vec<LatencySummary> = (0..settings.replicas_of(role))
                .filter_map(|i| {
                    let process = settings.process_name(role, i);
                    histograms.get(&format!("{process}.{name}")).copied()
                })
                .collect();
            upper_bound(&per_replica)
        };
        Self {
            state: hist(Role::Trigger, "state"),
            snapshot: hist(Role::Actuator, "snapshot"),
            impulse: hist(Role::Plant, "impulse"),
            fire_error: hist(Role::Actuator, "fire_error"),
            applied_fire_error: hist(Role::Plant, "fire_error"),
            detection_lag: hist(Role::Trigger, "detection_lag"),
            // A plant of the user's own reports none: the trigger's reading of its samples.
            publish_lag: hist(Role::Plant, "publish_lag")
                .or_else(|| hist(Role::Trigger, "plant_publish_lag")),
        }
    }
}

/// Replicas' summaries of one hop as one: counts added, and each quantile the larger of the
/// replicas' (a quantile of the pooled values lies between the replicas' own, so this bounds it
/// from above; the summaries keep no histogram to pool exactly). One summary is itself.
fn upper_bound(summaries: &[LatencySummary]) -> Option<LatencySummary> {
    summaries.iter().copied().reduce(|a, b| LatencySummary {
        count: a.count + b.count,
        p50: a.p50.max(b.p50),
        p90: a.p90.max(b.p90),
        p99: a.p99.max(b.p99),
        p999: a.p999.max(b.p999),
        p9999: a.p9999.max(b.p9999),
        max: a.max.max(b.max),
        min: a.min.min(b.min),
    })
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

/// The network faults planned and the log of those the processes injected, in model time.
fn network_fault_report(
    ctx: &RunContext,
    launched: &LaunchOutcome,
) -> Option<crate::report::FaultReport> {
    (!ctx.faults.is_empty()).then(|| {
        let by_bridges = launched
            .network
            .iter()
            .flat_map(|n| &n.bridges)
            .filter_map(|b| b.report.as_ref())
            .flat_map(|r| r.faults.iter().copied());
        let mut log: Vec<_> = launched
            .children
            .iter()
            .filter_map(|c| c.report.as_ref())
            .flat_map(|r| r.faults.iter().copied())
            .chain(by_bridges)
            .collect();
        log.sort_by(|a, b| a.t.total_cmp(&b.t));
        crate::report::FaultReport {
            plan: ctx.faults,
            log,
            on_network_hop: Channel::ALL
                .into_iter()
                .filter(|c| ctx.faults.channel(*c).is_some() && ctx.faults_on_network_hop(*c))
                .collect(),
        }
    })
}

fn hop(name: &str, s: &Option<LatencySummary>) -> String {
    match s {
        Some(s) => format!(
            "  {name:<11} p50 {:>9.1} us  p99 {:>9.1} us  max {:>9.1} us  ({} messages)",
            s.p50 as f64 / 1e3,
            s.p99 as f64 / 1e3,
            s.max as f64 / 1e3,
            s.count
        ),
        None => format!("  {name:<11} (not measured)"),
    }
}

/// The human text of `etic run`.
pub fn run_text(ctx: &RunContext, r: &RunReport) -> String {
    let mut out = String::new();
    let v = &r.verdict;
    let _ = writeln!(
        out,
        "etic run {}: {} at speed {} ({} wait)",
        ctx.settings.run_id,
        Params::of(&ctx.scenario).summary(),
        ctx.settings.speed,
        ctx.settings.wait.as_str()
    );
    if let Some(w) = &r.lyapunov {
        let _ = writeln!(out, "{}", w.line());
    }
    write_processes(&mut out, r);
    if let Some(command) = &r.plant_command {
        let _ = writeln!(
            out,
            "  plant: `{command}` (yours; its impulses and V as the trigger read them in its \
             samples, by {} detection; {})",
            r.detection.map_or("no", |d| d.as_str()),
            if r.latency.impulse.is_some() {
                "the impulse hop from the report it printed"
            } else {
                "it printed no report, so the impulse hop is not measured"
            }
        );
    }
    write_drift(&mut out, r);
    let a = &r.accounting;
    let _ = writeln!(
        out,
        "  events {}: {} on time, {}{} late{}, {} lost, {} pending at the end; impulses {}",
        a.events,
        a.on_time,
        if a.uncertain > 0 {
            format!("{} uncertain, ", a.uncertain)
        } else {
            String::new()
        },
        a.late,
        a.max_late_delay
            .map_or(String::new(), |d| format!(" (max delay {d:.6})")),
        a.lost,
        a.pending,
        r.impulses
    );
    let _ = writeln!(out, "{}", hop("state", &r.latency.state));
    let _ = writeln!(out, "{}", hop("snapshot", &r.latency.snapshot));
    let _ = writeln!(out, "{}", hop("impulse", &r.latency.impulse));
    let _ = writeln!(out, "{}", hop("fire error", &r.latency.fire_error));
    if ctx.settings.replicas > 1 {
        // Both actuators' every firing above; the copy the plant applied here.
        let _ = writeln!(out, "{}", hop("applied", &r.latency.applied_fire_error));
    }
    if let Some(d) = &r.real_delay {
        let _ = writeln!(
            out,
            "  real delay  min {:.6}  p50 {:.6}  p99 {:.6}  max {:.6} (model s; tau = {})",
            d.min, d.p50, d.p99, d.max, ctx.scenario.tau
        );
    }
    if let Some(n) = &r.network {
        write_network(&mut out, n, v);
    }
    let _ = writeln!(
        out,
        "  {}: tau_max = {}, slack = {}, violations = {} ({} with the snapshot published after t_k + tau)",
        theorem_name(ctx.scenario.trigger),
        fmt_opt(v.tau_max),
        fmt_opt(v.slack),
        v.violations,
        v.violations_with_late_snapshot
    );
    let _ = writeln!(
        out,
        "  final V = {} at t = {}; {}; {}; {}",
        r.final_norm.map_or("-".into(), |v| format!("{v:.4e}")),
        r.final_time.map_or("-".into(), |v| format!("{v:.4}")),
        yes_no(v.stable, "stable", "NOT stable"),
        yes_no(v.zeno_free, "Zeno-free", "inter-event bound VIOLATED"),
        yes_no(v.envelope_ok, "envelope held", "envelope VIOLATED")
    );
    let _ = writeln!(
        out,
        "  CPU {:.2} s over {:.2} s wall = {:.2} cores; left in /dev/shm and iceoryx2's root: {}",
        r.resources.cpu_seconds,
        r.resources.wall_seconds,
        r.resources.cores_used,
        if r.resources.leftover_resources.is_empty() {
            "none".to_string()
        } else {
            r.resources.leftover_resources.join(", ")
        }
    );
    write_stop(&mut out, r);
    let _ = writeln!(
        out,
        "  verdict: {}",
        yes_no(v.guarantee_held, "guarantee held", "guarantee NOT held")
    );
    out
}

/// The drift check's line: the first drift whenever there is one; for a plant of the user's own,
/// what was checked (etic's own plant runs the trigger's `f` itself, so its check is news only
/// if it finds something).
fn write_drift(out: &mut String, r: &RunReport) {
    let Some(d) = &r.plant_drift else {
        return;
    };
    if let Some(first) = &d.first {
        let _ = writeln!(
            out,
            "  {first} ({} of {} intervals drifted)",
            d.drifting, d.checked
        );
    } else if r.plant_command.is_some() {
        let skipped = d.across_impulses + d.after_gaps + d.over_budget + d.not_integrable;
        let alone = match d.drifting {
            0 => String::new(),
            n => format!(
                ", {n} off alone (never {} in a row)",
                etic_trigger::drift::DRIFT_PERSISTENCE
            ),
        };
        let _ = writeln!(
            out,
            "  plant against its declared f ({}): {} intervals checked, none drifted{alone} (at \
             most {:.2} % of the tolerance); {skipped} skipped (impulses, gaps, budget)",
            r.plant,
            d.checked,
            d.worst * 100.0
        );
    }
}

/// The link's times down, from the control host's bridge's report (on its clock, carried onto
/// the plant's by the offset it measured) or else the plant's, in model time.
fn link_downs(
    control: Option<&BridgeReport>,
    plant: Option<&BridgeReport>,
    clock: Option<ModelClock>,
) -> Vec<LinkDownReport> {
    let Some(clock) = clock else {
        return Vec::new();
    };
    let seen = |report: Option<&BridgeReport>, side: HostSide| {
        let report = report?;
        if report.link_downs.is_empty() {
            return None;
        }
        // Onto the plant's clock: the offset is the plant's host's clock minus this one's.
        let shift = report.clock.as_ref().map_or(0.0, |c| c.offset_ns);
        let model = |ns: u64| clock.model_at((ns as f64 + shift).max(0.0) as u64);
        Some(
            report
                .link_downs
                .iter()
                .map(|d| LinkDownReport {
                    from: model(d.from_ns),
                    to: d.to_ns.map(model),
                    wall_seconds: d.to_ns.map(|to| to.saturating_sub(d.from_ns) as f64 / 1e9),
                    seen_by: side,
                })
                .collect(),
        )
    };
    seen(control, HostSide::Control)
        .or_else(|| seen(plant, HostSide::Plant))
        .unwrap_or_default()
}

/// The network's lines of a run across hosts: the clocks, each hop, and what the uncertainty
/// left uncertified.
fn write_network(out: &mut String, n: &NetworkReport, v: &RunVerdict) {
    let us = |ns: f64| ns / 1e3;
    match &n.clock {
        Some(c) => {
            let _ = writeln!(
                out,
                "  network {} on {}: the plant's clock {:+.1} us +- {:.1} us from the control \
                 host's ({} round trips, quickest {:.1} us); one way {:.1} us there, {:.1} us \
                 back at p50",
                n.transport,
                n.endpoint,
                us(c.offset_ns),
                us(c.uncertainty_ns),
                c.round_trips,
                us(c.min_round_trip_ns),
                us(c.one_way_there_ns.p50 as f64),
                us(c.one_way_back_ns.p50 as f64)
            );
        }
        None => {
            let _ = writeln!(
                out,
                "  network {} on {}: the clocks were never compared, so no delay is certified",
                n.transport, n.endpoint
            );
        }
    }
    // The channels that crossed, by the split.
    for (name, summary) in [
        ("net state", &n.state_hop_ns),
        ("net snapshot", &n.snapshot_hop_ns),
        ("net impulse", &n.impulse_hop_ns),
    ] {
        if summary.is_some() {
            let _ = writeln!(out, "{}", hop(name, summary));
        }
    }
    for d in &n.link_downs {
        let _ = writeln!(
            out,
            "  link DOWN at t = {:.4}{} (seen by the {} host's bridge)",
            d.from,
            match (d.to, d.wall_seconds) {
                (Some(to), Some(wall)) => format!(", up again at t = {to:.4} ({wall:.3} wall s)"),
                _ => ", and not up again".to_string(),
            },
            d.seen_by.host_name()
        );
    }
    let (refreshed, inconsistent) = n
        .clock
        .as_ref()
        .map_or((0, 0), |c| (c.refreshed.len(), c.inconsistent));
    let _ = writeln!(
        out,
        "  clock uncertainty of an impulse at most {} model s (offset narrowed {refreshed} times \
         during the run{}); {} impulses on time by less than theirs (not certified)",
        fmt_opt(v.clock_uncertainty),
        if inconsistent > 0 {
            format!(", {inconsistent} measurements INCONSISTENT with 100 ppm of drift")
        } else {
            String::new()
        },
        v.uncertain
    );
}

/// Each process's lines: how each life ended, and what became of each scheduled process fault.
fn write_processes(out: &mut String, r: &RunReport) {
    for p in &r.processes {
        let ended = match (p.exit_code, p.signal) {
            (Some(c), _) => format!("exit {c}"),
            (None, Some(sig)) if p.killed_by_fault => format!("killed (signal {sig}) by --kill"),
            (None, Some(sig)) => format!("signal {sig}"),
            (None, None) => "exit ?".to_string(),
        };
        let life = if p.life > 0 {
            format!("  (restart {})", p.life)
        } else {
            String::new()
        };
        let _ = writeln!(out, "  {:<11} pid {:>7}  {ended}{life}", p.name, p.pid);
    }
    if let Some(pf) = &r.process_faults {
        for f in &pf.log {
            let what = match (&f.skipped, f.done_at, f.back_at) {
                (Some(why), _, _) => format!("not done: {why}"),
                (None, Some(done), Some(back)) => format!(
                    "done at t = {done:.4}, back at t = {back:.4} (pid {} -> {})",
                    f.pid.unwrap_or(0),
                    f.new_pid.or(f.pid).unwrap_or(0)
                ),
                (None, Some(done), None) => format!("done at t = {done:.4}, never back"),
                (None, None, _) => "not done".to_string(),
            };
            let _ = writeln!(out, "  fault {}: {what}", f.fault);
        }
    }
    for c in &r.replica_crashes {
        let _ = writeln!(out, "  crash: {}; {}", c.message, crash_sequel(c));
    }
}

/// What became of a replica killed from outside: its peer carried the loop, and it came back.
pub fn crash_sequel(c: &crate::launch::ReplicaCrash) -> String {
    let back = match (&c.not_restarted, c.new_pid, c.back_at) {
        (Some(why), _, _) => format!("not started again: {why}"),
        (None, Some(pid), Some(t)) => format!("started again as pid {pid} at t = {t:.4}"),
        _ => "not started again".to_string(),
    };
    format!("its peer carried the loop; {back}")
}

/// Why the run stopped, when it did not reach its horizon.
fn write_stop(out: &mut String, r: &RunReport) {
    match &r.stop {
        RunStop::Failed { message } => {
            let _ = writeln!(out, "  FAILED: {message}");
        }
        RunStop::Interrupted { signal } => {
            let by = signal.map_or(String::new(), |s| {
                format!(" by {}", etic_common::ipc::signals::signal_name(s))
            });
            let when = match r.final_time {
                Some(t) if t > 0.0 => format!(" at t = {t:.4}"),
                _ => " while the processes were starting".to_string(),
            };
            let _ = writeln!(out, "  interrupted{by}{when}: the report covers what ran");
        }
        RunStop::Diverged => {
            let _ = writeln!(out, "  the loop diverged");
        }
        RunStop::Horizon => {}
    }
}
