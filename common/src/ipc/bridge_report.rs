//! What an `etic-bridge run` process reports of the run it carried between two hosts: the clock
//! exchange and each network hop. The bridge writes it and `etic run --hosts` reads it into the
//! run's report, so its shape is defined once, here, outside the Zenoh crate.

use crate::ipc::latency::LatencySummary;
use etic_spec::faults::Channel;
use etic_spec::settings::HostSplit;
use serde::{Deserialize, Serialize};

pub use etic_spec::settings::HostSide;

/// A channel of the loop that crosses between the hosts of a split, leaving the host `from`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crossing {
    /// The channel.
    pub channel: Channel,
    /// The host of its sender.
    pub from: HostSide,
}

/// The channels that cross between the hosts of `split`, in the loop's order. (The plant's
/// shadow, which reads the snapshots too, runs only in splits that bring them to its host:
/// `RunArgsError::ShadowAcrossHosts`.)
pub fn crossings(split: HostSplit) -> Vec<Crossing> {
    Channel::ALL
        .into_iter()
        .filter(|c| split.crosses(c.sender(), c.receiver()))
        .map(|channel| Crossing {
            channel,
            from: HostSide::of(channel.sender(), split),
        })
        .collect()
}

/// The figures of one clock exchange (NTP's four timestamps, round trip after round trip).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClockReport {
    /// The run id the probes carried.
    pub run_id: String,
    /// Round trips timed.
    pub round_trips: usize,
    /// The other host's clock minus this one's [ns], the middle of the bounds.
    pub offset_ns: f64,
    /// The true offset is within this of `offset_ns` [ns] (half the bounds' width, with the
    /// clocks' drift over the exchange).
    pub uncertainty_ns: f64,
    /// The quickest round trip, the other host's turnaround left out [ns].
    pub min_round_trip_ns: f64,
    /// Round trips, the turnaround left out [ns].
    pub round_trip_ns: LatencySummary,
    /// One way, this host to the other, on the offset found [ns]; uncertain by `uncertainty_ns`.
    pub one_way_there_ns: LatencySummary,
    /// One way, the other host to this one [ns]; uncertain by `uncertainty_ns`.
    pub one_way_back_ns: LatencySummary,
    /// When the exchange ended, on this host's monotonic clock [ns]: from here the clocks'
    /// drift widens the uncertainty.
    pub measured_at_ns: u64,
    /// How far apart the two clocks may run [parts per million].
    pub drift_ppm: f64,
    /// The offset measured again during the run, each time it came out narrower than the one
    /// in use had become with the drift (the first exchange is the fields above).
    #[serde(default)]
    pub refreshed: Vec<ClockPoint>,
    /// Measurements during the run whose round trips bound no offset together with the ones
    /// before (the clocks drifted apart faster than `drift_ppm`, or a stamp was wrong): each
    /// one makes every certification after it suspect.
    #[serde(default)]
    pub inconsistent: u64,
}

/// One estimate of the offset during the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ClockPoint {
    /// When it was made, on the measuring host's clock [ns].
    pub measured_at_ns: u64,
    /// The other host's clock minus this one's [ns].
    pub offset_ns: f64,
    /// Its uncertainty then [ns].
    pub uncertainty_ns: f64,
}

/// How uncertain one impulse's instants were when the control host's bridge carried them onto
/// the plant's clock: the offset in use, widened by the drift since it was measured.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImpulseClock {
    /// The impulse's event number.
    pub k: u64,
    /// The uncertainty of its instants on the plant's clock [ns].
    pub uncertainty_ns: f64,
}

impl ClockReport {
    /// How uncertain an instant mapped across `elapsed_ns` of wall time after the exchange is
    /// [ns]: the exchange's own uncertainty, widened by the drift since.
    pub fn uncertainty_after_ns(&self, elapsed_ns: f64) -> f64 {
        self.uncertainty_ns + self.drift_ppm * 1e-6 * elapsed_ns.max(0.0)
    }
}

/// A time the link to the other host was down, as one bridge saw it (on its host's clock).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinkDown {
    /// When the other host's bridge was last seen connected [ns].
    pub from_ns: u64,
    /// When it was connected again (`None`: never, before this bridge ended) [ns].
    pub to_ns: Option<u64>,
}

/// What one bridge did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BridgeReport {
    /// Which host it stood on.
    pub side: HostSide,
    /// The clock exchange (the control host's bridge only).
    pub clock: Option<ClockReport>,
    /// State samples carried.
    pub states: u64,
    /// Controller snapshots carried (the split's trigger and actuator on different hosts).
    #[serde(default)]
    pub snapshots: u64,
    /// Impulses carried.
    pub impulses: u64,
    /// On the host the samples come into: from the plant's send to the sample's publication
    /// here [wall ns], uncertain by the clock's uncertainty.
    pub state_hop_ns: Option<LatencySummary>,
    /// On the host the snapshots come into: from the trigger's send to the snapshot's
    /// publication here [wall ns].
    #[serde(default)]
    pub snapshot_hop_ns: Option<LatencySummary>,
    /// On the plant's host: from the actuator's send to the impulse's publication here [wall ns].
    pub impulse_hop_ns: Option<LatencySummary>,
    /// Messages that came in a second time and were dropped: carried already, and read again
    /// from a channel's history by the other host's bridge started again mid-run.
    #[serde(default)]
    pub repeated: u64,
    /// With replicas: the later copies of messages two replicas sent alike (the plant and its
    /// shadow's samples, both triggers' snapshots, both actuators' impulses), left on this host:
    /// the first copy crossed, as the receivers keep the first.
    #[serde(default)]
    pub later_copies: u64,
    /// The times the link to the other host's bridge was down after it had first come up (the
    /// other bridge died or restarted, the network dropped), on this host's clock.
    #[serde(default)]
    pub link_downs: Vec<LinkDown>,
    /// The faults this bridge injected on the network hop, on the channels it sent out.
    #[serde(default)]
    pub faults: Vec<etic_spec::faults::FaultRecord>,
    /// On the control host: each impulse's clock uncertainty as it was carried.
    #[serde(default)]
    pub impulse_clocks: Vec<ImpulseClock>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use etic_spec::role::Role;

    #[test]
    fn each_split_sends_across_the_channels_between_its_hosts() {
        let of = |split| {
            crossings(split)
                .into_iter()
                .map(|c| (c.channel, c.from))
                .collect::<Vec<_>>()
        };
        assert_eq!(
            of(HostSplit::Plant),
            [
                (Channel::State, HostSide::Plant),
                (Channel::Impulse, HostSide::Control)
            ]
        );
        assert_eq!(
            of(HostSplit::PlantActuator),
            [
                (Channel::State, HostSide::Plant),
                (Channel::Snapshot, HostSide::Control)
            ]
        );
        assert_eq!(
            of(HostSplit::PlantTrigger),
            [
                (Channel::Snapshot, HostSide::Plant),
                (Channel::Impulse, HostSide::Control)
            ]
        );
        for split in HostSplit::ALL {
            assert_eq!(HostSide::of(Role::Plant, split), HostSide::Plant);
            // Every role of the control host has a channel that crosses: its bridge sees it
            // there by the channel's port.
            for role in [Role::Trigger, Role::Actuator] {
                if HostSide::of(role, split) == HostSide::Control {
                    assert!(crossings(split)
                        .iter()
                        .any(|c| c.channel.sender() == role || c.channel.receiver() == role));
                }
            }
        }
    }

    #[test]
    fn the_uncertainty_grows_with_the_drift_from_the_exchange_on() {
        let summary = crate::ipc::latency::LatencyHistogram::new().summary();
        let clock = ClockReport {
            run_id: "r".into(),
            round_trips: 1,
            offset_ns: 0.0,
            uncertainty_ns: 40_000.0,
            min_round_trip_ns: 80_000.0,
            round_trip_ns: summary,
            one_way_there_ns: summary,
            one_way_back_ns: summary,
            measured_at_ns: 0,
            drift_ppm: 100.0,
            refreshed: Vec::new(),
            inconsistent: 0,
        };
        assert_eq!(clock.uncertainty_after_ns(-5.0), 40_000.0);
        // 100 ppm of 10 s is 1 ms.
        assert!((clock.uncertainty_after_ns(10e9) - 1_040_000.0).abs() < 1e-6);
    }
}
