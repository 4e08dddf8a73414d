//! The run's channels carried between two hosts over Zenoh: the plant's host (its domain holds
//! the plant) and the control host (the trigger and the actuator). Each side's bridge stands in,
//! in its own host's domain, for the processes of the other: on the plant's host it subscribes
//! to the state channel as the trigger would and publishes impulses as the actuator; on the
//! control host it publishes states as the plant and subscribes to impulses. The control host's
//! bridge measures the other host's clock first and carries every instant across it: samples
//! onto its own clock as they come in, impulses onto the plant's as they go out, so each host's
//! processes see instants of their own clock only.

use crate::clock_sync;
use crate::link::{self, Subscriber};
use etic_common::ipc::bridge_report::{BridgeReport, ClockPoint, HostSide, ImpulseClock};
use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::clock_offset::{ClockOffset, RoundTrip};
use etic_common::ipc::host_stamps::HostMessage;
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::ports::{
    create_node, ConnectError, Inbox, Outbox, TransferError, IMPULSE_QOS, STATE_QOS,
};
use etic_common::ipc::run::{RunContext, IMPULSE_CHANNEL, STATE_CHANNEL};
use etic_common::ipc::signals::stop_requested;
use etic_common::ipc::wire::{Impulse, StateSample, IMPULSE_ANNOUNCE, SAMPLE_FINAL};
use iceoryx2::prelude::ipc;
use iceoryx2::prelude::Node;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Duration;
use zenoh::Wait;

/// Carries the run on the host of `side` ([`run_plant_side`] or [`run_control_side`]).
pub fn carry(
    side: HostSide,
    session: &zenoh::Session,
    ctx: &RunContext,
) -> Result<BridgeReport, BridgeError> {
    match side {
        HostSide::Plant => run_plant_side(session, ctx),
        HostSide::Control => run_control_side(session, ctx),
    }
}

/// How long a bridge waits for the other host's bridge and processes to be there.
pub const JOIN_TIMEOUT: Duration = Duration::from_secs(30);

/// Round trips timed before the run (back to back: about 20 ms on loopback).
pub const CLOCK_ROUNDS: usize = 200;

/// Wall time between two measurements of the offset during the run: 100 ppm of drift widens the
/// uncertainty by 0.1 ms a second, as much as the whole exchange's own on loopback, and past the
/// slack at speed 10 (0.78 ms of wall time) within 8 s.
pub const CLOCK_REFRESH: Duration = Duration::from_secs(1);

/// Round trips of each measurement during the run, back to back.
const REFRESH_ROUNDS: usize = 10;

/// The newest round trips an estimate during the run is made from (each widened by the drift to
/// the newest): 20 s of refreshes after the first exchange's 200.
const CLOCK_WINDOW: usize = 400;

/// How long a measurement during the run waits for its first answer: past it, the other host's
/// bridge has stopped answering, which happens only as the run ends.
const REFRESH_PATIENCE: Duration = Duration::from_millis(300);

/// Why a bridge could not carry the run.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// Zenoh failed to declare or move a message.
    #[error("Zenoh: {0}")]
    Zenoh(String),
    /// The host's domain could not be joined.
    #[error(transparent)]
    Connect(#[from] ConnectError),
    /// A message could not be moved in the host's domain.
    #[error(transparent)]
    Transfer(#[from] TransferError),
    /// The clock exchange failed.
    #[error(transparent)]
    Clock(#[from] clock_sync::ClockSyncError),
    /// The other side did not do its part in time.
    #[error("{what} within {waited_s} s")]
    Silent {
        /// What did not come.
        what: &'static str,
        /// How long was waited [s].
        waited_s: f64,
    },
    /// A process this bridge stands in for the other host's peer of left before the run's end.
    #[error("the {who} left before the end of the run (its last sample not {what})")]
    Left {
        /// `plant` or `trigger`.
        who: &'static str,
        /// What did not happen.
        what: &'static str,
    },
    /// A stop was requested.
    #[error("stopped")]
    Stopped,
}

fn zenoh_error(e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Zenoh(e.to_string())
}

fn key(ctx: &RunContext, what: &str) -> String {
    format!("etic/{}/bridge/{what}", ctx.settings.run_id)
}

fn publisher<'a>(
    session: &'a zenoh::Session,
    key: String,
) -> Result<zenoh::pubsub::Publisher<'a>, BridgeError> {
    link::publisher(session, key).map_err(zenoh_error)
}

fn subscriber(session: &zenoh::Session, key: String) -> Result<Subscriber, BridgeError> {
    link::subscriber(session, key, 256).map_err(zenoh_error)
}

/// The node of this host's bridge that carries `channel`: one per channel, each on a thread of
/// its own (iceoryx2's ports stay on the thread that made them).
fn bridge_node(ctx: &RunContext, channel: &str) -> Result<Node<ipc::Service>, BridgeError> {
    let name = format!("etic-{}-bridge-{channel}", ctx.settings.run_id);
    Ok(create_node::<ipc::Service>(ctx, &name)?)
}

/// The next message on `from`, within 50 ms, decoded; `None` when nothing came (or a message of
/// another length, which no bridge of this version sends).
fn next_message<T: HostMessage>(from: &Subscriber) -> Result<Option<T>, BridgeError> {
    Ok(from
        .recv_timeout(Duration::from_millis(50))
        .map_err(zenoh_error)?
        .and_then(|sample| T::from_bytes(&sample.payload().to_bytes())))
}

/// Carries the run on the plant's host until its plant has finished: answers the other host's
/// clock probes, waits for it to say its trigger and actuator are there, then stands in for them.
pub fn run_plant_side(
    session: &zenoh::Session,
    ctx: &RunContext,
) -> Result<BridgeReport, BridgeError> {
    let run_id = ctx.settings.run_id.to_string();
    let finished = AtomicBool::new(false);
    let ready = subscriber(session, key(ctx, "ready"))?;
    let state_done = subscriber(session, key(ctx, "state-done"))?;
    std::thread::scope(|scope| {
        let clock = scope
            .spawn(|| clock_sync::serve(session, &run_id, &|| finished.load(Ordering::Relaxed)));
        let outcome = (|| {
            wait_for(
                &ready,
                JOIN_TIMEOUT,
                "the control host's bridge did not say its processes are there",
            )?;
            let impulses = scope.spawn(|| impulses_into_plant_host(session, ctx, &finished));
            let states = states_out_of_plant_host(session, ctx, &state_done);
            finished.store(true, Ordering::Relaxed);
            let (impulses, impulse_hop) = impulses.join().expect("the impulse thread panicked")?;
            let states = states?;
            Ok(BridgeReport {
                side: HostSide::Plant,
                clock: None,
                states,
                impulses,
                state_hop_ns: None,
                impulse_hop_ns: Some(impulse_hop.summary()),
                impulse_clocks: Vec::new(),
            })
        })();
        finished.store(true, Ordering::Relaxed);
        clock.join().expect("the clock thread panicked")?;
        outcome
    })
}

/// Waits for one message on `from`, or fails with `what` after `timeout`.
fn wait_for(from: &Subscriber, timeout: Duration, what: &'static str) -> Result<(), BridgeError> {
    let give_up = std::time::Instant::now() + timeout;
    loop {
        if stop_requested() {
            return Err(BridgeError::Stopped);
        }
        if from
            .recv_timeout(Duration::from_millis(50))
            .map_err(zenoh_error)?
            .is_some()
        {
            return Ok(());
        }
        if std::time::Instant::now() > give_up {
            return Err(BridgeError::Silent {
                what,
                waited_s: timeout.as_secs_f64(),
            });
        }
    }
}

/// The plant's samples, out to the control host, until the last one has been read there.
fn states_out_of_plant_host(
    session: &zenoh::Session,
    ctx: &RunContext,
    state_done: &Subscriber,
) -> Result<u64, BridgeError> {
    let node = bridge_node(ctx, STATE_CHANNEL)?;
    let states = Inbox::<ipc::Service, StateSample>::open(&node, ctx, STATE_CHANNEL, STATE_QOS)?;
    let out = publisher(session, key(ctx, "state"))?;
    let (mut carried, mut plant_seen) = (0, false);
    loop {
        if stop_requested() {
            return Err(BridgeError::Stopped);
        }
        let Some(sample) = states.receive_until(monotonic_ns() + 50_000_000)? else {
            // Gone without its last sample (killed, interrupted): nothing more will come. A
            // sample says the plant is there, so its presence is looked up only in a silence.
            let plant_there = states.senders() > 0;
            let gone = (plant_seen || carried > 0) && !plant_there;
            plant_seen |= plant_there;
            if gone {
                return Err(BridgeError::Left {
                    who: "plant",
                    what: "sent",
                });
            }
            continue;
        };
        out.put(sample.to_bytes()).wait().map_err(zenoh_error)?;
        carried += 1;
        if sample.flags & SAMPLE_FINAL != 0 {
            break;
        }
    }
    // The plant stays until its trigger has read the last sample and left: this inbox is that
    // trigger here, so it stays until the real one has left on the other host.
    wait_for(
        state_done,
        Duration::from_nanos(ctx.settings.stall_timeout_ns) + JOIN_TIMEOUT,
        "the control host's trigger did not finish reading the last sample",
    )?;
    Ok(carried)
}

/// The control host's impulses, published to the plant, until the plant has left.
fn impulses_into_plant_host(
    session: &zenoh::Session,
    ctx: &RunContext,
    finished: &AtomicBool,
) -> Result<(u64, LatencyHistogram), BridgeError> {
    let node = bridge_node(ctx, IMPULSE_CHANNEL)?;
    let impulses = Outbox::<ipc::Service, Impulse>::open(&node, ctx, IMPULSE_CHANNEL, IMPULSE_QOS)?;
    let from = subscriber(session, key(ctx, "impulse"))?;
    let (mut carried, mut hop, mut plant_seen) = (0, LatencyHistogram::new(), false);
    while !stop_requested() {
        let plant_there = impulses.receivers() > 0;
        plant_seen |= plant_there;
        if plant_seen && !plant_there && finished.load(Ordering::Relaxed) {
            break;
        }
        if let Some(impulse) = next_message::<Impulse>(&from)? {
            hop.record(monotonic_ns() as i64 - impulse.send_ns as i64);
            impulses.send(impulse)?;
            carried += 1;
        } else if finished.load(Ordering::Relaxed) && !plant_there {
            break;
        }
    }
    Ok((carried, hop))
}

/// Carries the run on the control host: measures the plant host's clock, stands in for the plant
/// once its trigger and actuator are there, and says so to the other host, until the trigger has
/// read the last sample and the actuator has left.
pub fn run_control_side(
    session: &zenoh::Session,
    ctx: &RunContext,
) -> Result<BridgeReport, BridgeError> {
    let run_id = ctx.settings.run_id.to_string();
    let mut clock = clock_sync::measure(session, &run_id, CLOCK_ROUNDS, Duration::ZERO)?;
    let offset = LiveOffset(Mutex::new(clock.offset));
    let ready = publisher(session, key(ctx, "ready"))?;
    let (trigger_there, actuator_there) = (AtomicBool::new(false), AtomicBool::new(false));
    let states_carried = AtomicU64::new(0);
    let states_done = AtomicBool::new(false);
    let carried_all = AtomicBool::new(false);
    let first_trips = std::mem::take(&mut clock.trips);
    std::thread::scope(|scope| {
        let keeper =
            scope.spawn(|| keep_the_clock(session, &run_id, &offset, first_trips, &carried_all));
        let states = scope.spawn(|| {
            let result =
                states_into_control_host(session, ctx, &offset, &trigger_there, &states_carried);
            states_done.store(true, Ordering::Relaxed);
            result
        });
        let impulses = scope.spawn(|| {
            impulses_out_of_control_host(session, ctx, &offset, &actuator_there, &states_done)
        });
        // Say the processes are there until the first sample shows the other side heard it.
        let give_up = std::time::Instant::now() + JOIN_TIMEOUT;
        let said = (|| {
            while states_carried.load(Ordering::Relaxed) == 0
                && !states_done.load(Ordering::Relaxed)
            {
                if stop_requested() {
                    return Err(BridgeError::Stopped);
                }
                if std::time::Instant::now() > give_up {
                    return Err(BridgeError::Silent {
                        what: "no state sample came from the plant's host",
                        waited_s: JOIN_TIMEOUT.as_secs_f64(),
                    });
                }
                if trigger_there.load(Ordering::Relaxed) && actuator_there.load(Ordering::Relaxed) {
                    ready.put(Vec::<u8>::new()).wait().map_err(zenoh_error)?;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            Ok(())
        })();
        let states = states.join().expect("the state thread panicked");
        let impulses = impulses.join().expect("the impulse thread panicked");
        carried_all.store(true, Ordering::Relaxed);
        let (refreshed, inconsistent) = keeper.join().expect("the clock thread panicked");
        let (states, state_hop) = states?;
        let (impulses, impulse_clocks) = impulses?;
        said?;
        let mut report = clock.report;
        report.refreshed = refreshed;
        report.inconsistent = inconsistent;
        Ok(BridgeReport {
            side: HostSide::Control,
            clock: Some(report),
            states,
            impulses,
            state_hop_ns: Some(state_hop.summary()),
            impulse_hop_ns: None,
            impulse_clocks,
        })
    })
}

/// The offset the control host's bridge carries instants with: measured again every
/// [`CLOCK_REFRESH`] of the run, and replaced whenever the new estimate is narrower than the one
/// in use has become with the drift.
struct LiveOffset(Mutex<ClockOffset>);

impl LiveOffset {
    fn now(&self) -> ClockOffset {
        *self
            .0
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner())
    }
}

/// Measures the offset every [`CLOCK_REFRESH`] until `done`, from the newest [`CLOCK_WINDOW`]
/// round trips (the first exchange's `trips` among them at first), and puts each estimate that
/// beats the one in use into `offset`; returns the estimates put, and how many measurements bound
/// no offset. Ends early, quietly, when the other host's bridge stops answering: the run is
/// ending.
fn keep_the_clock(
    session: &zenoh::Session,
    run_id: &str,
    offset: &LiveOffset,
    mut trips: Vec<RoundTrip>,
    done: &AtomicBool,
) -> (Vec<ClockPoint>, u64) {
    let (mut points, mut inconsistent) = (Vec::new(), 0);
    let Ok(mut prober) = clock_sync::Prober::new(session, run_id) else {
        return (points, inconsistent);
    };
    let mut next = std::time::Instant::now() + CLOCK_REFRESH;
    while !done.load(Ordering::Relaxed) && !stop_requested() {
        let now = std::time::Instant::now();
        if now < next {
            std::thread::sleep((next - now).min(Duration::from_millis(50)));
            continue;
        }
        next += CLOCK_REFRESH;
        let Ok(more) = prober.exchange(REFRESH_ROUNDS, Duration::ZERO, REFRESH_PATIENCE) else {
            break;
        };
        trips.extend(more);
        let old = trips.len().saturating_sub(CLOCK_WINDOW);
        trips.drain(..old);
        let Ok(estimate) = ClockOffset::estimate(&trips, clock_sync::DRIFT_PPM) else {
            inconsistent += 1;
            continue;
        };
        let mut in_use = offset
            .0
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        if estimate.uncertainty_ns
            <= in_use.uncertainty_at(estimate.at_local_ns, clock_sync::DRIFT_PPM)
        {
            *in_use = estimate;
            points.push(ClockPoint {
                measured_at_ns: estimate.at_local_ns,
                offset_ns: estimate.offset_ns,
                uncertainty_ns: estimate.uncertainty_ns,
            });
        }
    }
    (points, inconsistent)
}

/// The plant host's samples, published here with their instants on this host's clock, until
/// the trigger has read the last one and left; then says so to the plant's host.
fn states_into_control_host(
    session: &zenoh::Session,
    ctx: &RunContext,
    offset: &LiveOffset,
    trigger_there: &AtomicBool,
    carried: &AtomicU64,
) -> Result<(u64, LatencyHistogram), BridgeError> {
    let node = bridge_node(ctx, STATE_CHANNEL)?;
    let states = Outbox::<ipc::Service, StateSample>::open(&node, ctx, STATE_CHANNEL, STATE_QOS)?;
    let from = subscriber(session, key(ctx, "state"))?;
    let done = publisher(session, key(ctx, "state-done"))?;
    let (mut hop, mut trigger_seen) = (LatencyHistogram::new(), false);
    loop {
        if stop_requested() {
            return Err(BridgeError::Stopped);
        }
        let there = states.receivers() > 0;
        trigger_there.store(there, Ordering::Relaxed);
        trigger_seen |= there;
        // Gone before the last sample (it gave up on a silent plant, or was stopped): no one
        // here reads the rest.
        if trigger_seen && !there {
            return Err(BridgeError::Left {
                who: "trigger",
                what: "read",
            });
        }
        let Some(mut sample) = next_message::<StateSample>(&from)? else {
            continue;
        };
        let offset = offset.now();
        sample.map_instants(|there| offset.to_local(there));
        hop.record(monotonic_ns() as i64 - sample.send_ns as i64);
        states.send(sample)?;
        if carried.fetch_add(1, Ordering::Relaxed) == 0 {
            eprintln!("etic-bridge: the first sample crossed: the run is under way");
        }
        if sample.flags & SAMPLE_FINAL != 0 {
            break;
        }
    }
    states.wait_for_receivers_to_leave(&node, ctx.settings.stall_timeout_ns);
    done.put(Vec::<u8>::new()).wait().map_err(zenoh_error)?;
    Ok((carried.load(Ordering::Relaxed), hop))
}

/// The actuator's impulses, sent to the plant's host with their instants on its clock, until the
/// actuator has left after the last sample; with the uncertainty each was carried with.
fn impulses_out_of_control_host(
    session: &zenoh::Session,
    ctx: &RunContext,
    offset: &LiveOffset,
    actuator_there: &AtomicBool,
    states_done: &AtomicBool,
) -> Result<(u64, Vec<ImpulseClock>), BridgeError> {
    let node = bridge_node(ctx, IMPULSE_CHANNEL)?;
    let impulses = Inbox::<ipc::Service, Impulse>::open(&node, ctx, IMPULSE_CHANNEL, IMPULSE_QOS)?;
    let out = publisher(session, key(ctx, "impulse"))?;
    let (mut carried, mut seen, mut clocks) = (0, false, Vec::new());
    while !stop_requested() {
        let there = impulses.senders() > 0;
        actuator_there.store(there, Ordering::Relaxed);
        seen |= there;
        if let Some(mut impulse) = impulses.receive_until(monotonic_ns() + 50_000_000)? {
            // The notice that an impulse is due makes the plant spin from 1 ms before it, to
            // apply it within microseconds of its send; across the network it comes hundreds of
            // microseconds later anyway, and the spinning plant holds the CPU the bridges need
            // to carry it (measured at speed 10: 34-48 of 75 impulses late with the notices,
            // the plant's hop p50 0.9-1.3 ms; 2 of 78 and 0.29 ms with every process blocking).
            if impulse.flags & IMPULSE_ANNOUNCE != 0 {
                continue;
            }
            let offset = offset.now();
            impulse.map_instants(|here| offset.to_remote(here));
            out.put(impulse.to_bytes()).wait().map_err(zenoh_error)?;
            clocks.push(ImpulseClock {
                k: impulse.k,
                uncertainty_ns: offset.uncertainty_at(monotonic_ns(), clock_sync::DRIFT_PPM),
            });
            carried += 1;
        } else if seen && !there && states_done.load(Ordering::Relaxed) {
            break;
        }
    }
    Ok((carried, clocks))
}
