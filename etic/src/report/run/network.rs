//! The network of a run across hosts in the report: the bridges' figures and link downs, the
//! clock uncertainty each impulse's real delay carries, and the message faults planned and
//! injected.

use crate::launch::LaunchOutcome;
use etic_common::ipc::bridge_report::{BridgeReport, ClockReport, HostSide};
use etic_common::ipc::clock::ModelClock;
use etic_common::ipc::journal::AppliedImpulse;
use etic_common::ipc::latency::LatencySummary;
use etic_common::ipc::run::RunContext;
use etic_spec::faults::Channel;
use etic_spec::settings::HostSplit;
use serde::Serialize;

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
    pub(super) fn of(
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
pub(super) struct ClockUncertainty {
    /// At the first exchange [wall ns]; infinite when the exchange never completed.
    pub(super) at_exchange_ns: f64,
    pub(super) drift_ppm: f64,
    /// The first exchange's end in model time.
    pub(super) exchange_t: f64,
    pub(super) speed: f64,
    /// Each impulse's, by event number [wall ns].
    pub(super) per_impulse: std::collections::HashMap<u64, f64>,
}

impl ClockUncertainty {
    /// From the control host's bridge's report in `network`, on the run's `clock`.
    pub(super) fn of(
        network: &crate::launch::NetworkOutcome,
        clock: Option<ModelClock>,
        speed: f64,
    ) -> Self {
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
    pub(super) fn at(&self, t: f64) -> f64 {
        let elapsed_ns = (t - self.exchange_t).max(0.0) / self.speed * 1e9;
        (self.at_exchange_ns + self.drift_ppm * 1e-6 * elapsed_ns) * 1e-9 * self.speed
    }

    /// Of impulse `k`, applied at model time `t` [model s].
    pub(super) fn of_impulse(&self, k: u64, t: f64) -> f64 {
        match self.per_impulse.get(&k) {
            Some(ns) => ns * 1e-9 * self.speed,
            None => self.at(t),
        }
    }
}

/// The largest clock uncertainty of the impulses `applied` [model s]; without one, that of an
/// instant carried at the run's end with the first exchange's offset.
pub(super) fn largest_uncertainty(
    u: &ClockUncertainty,
    applied: &[AppliedImpulse],
    end: f64,
) -> f64 {
    applied
        .iter()
        .map(|a| u.of_impulse(a.k, a.t_apply))
        .reduce(f64::max)
        .unwrap_or_else(|| u.at(end))
}

/// The network faults planned and the log of those the processes injected, in model time.
pub(super) fn network_fault_report(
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

/// The link's times down, from the control host's bridge's report (on its clock, carried onto
/// the plant's by the offset it measured) or else the plant's, in model time.
pub(super) fn link_downs(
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
