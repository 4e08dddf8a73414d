//! The run's channels carried between two hosts over Zenoh: the plant's host and the control
//! host, which roles stand on which by the run's split. Every channel between a role of one host
//! and a role of the other crosses: on the host of its sender the bridge stands in for the
//! receiver (reads the channel and puts each message on Zenoh), on the host of its receiver for
//! the sender (takes each message off Zenoh and publishes it). The control host's bridge
//! measures the other host's clock first and carries every instant across it: messages onto its
//! own clock as they come in, onto the plant's as they go out, so each host's processes see
//! instants of their own clock only. Before anything of the run crosses (a clock probe, a
//! sample), the two bridges prove to each other that they hold the run's secret and were
//! started with its spec ([`crate::handshake`]).

use crate::clock_sync;
use crate::handshake::{Handshake, HandshakeError, Party};
use crate::link::{self, Subscriber};
use etic_common::ipc::bridge_report::{
    crossings, BridgeReport, ClockPoint, Crossing, HostSide, ImpulseClock, LinkDown,
};
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_common::ipc::clock_offset::{ClockOffset, RoundTrip};
use etic_common::ipc::host_stamps::HostMessage;
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::ports::{
    create_node, ChannelQos, ConnectError, Inbox, Outbox, TransferError, WallFaults, IMPULSE_QOS,
    SNAPSHOT_QOS, STATE_QOS,
};
use etic_common::ipc::run::RunContext;
use etic_common::ipc::signals::stop_requested;
use etic_common::ipc::wire::{
    ControllerSnapshot, Impulse, StateSample, IMPULSE_ANNOUNCE, SAMPLE_FINAL, SNAPSHOT_END,
};
use etic_common::secret::LinkSecret;
use etic_spec::faults::{Channel, FaultRecord};
use iceoryx2::prelude::{ipc, Node, ZeroCopySend};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Duration;
use zenoh::Wait;

/// Carries the run on the host of `side` ([`run_plant_side`] or [`run_control_side`]), once
/// the other host's bridge has proved it holds `secret` and the run's spec.
pub fn carry(
    side: HostSide,
    session: &zenoh::Session,
    ctx: &RunContext,
    secret: &LinkSecret,
) -> Result<BridgeReport, BridgeError> {
    let party = Party {
        side,
        run_id: ctx.settings.run_id.to_string(),
        fingerprint: ctx.fingerprint.clone(),
        summary: ctx.spec().summary(),
    };
    let handshake = Handshake::new(session, party, secret)?;
    // Nothing of the run is there to read before the proof: no clock answer, no sample.
    handshake.prove()?;
    let carried = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let answers = scope.spawn(|| handshake.answer_until(&|| carried.load(Ordering::Relaxed)));
        let report = match side {
            HostSide::Plant => run_plant_side(session, ctx),
            HostSide::Control => run_control_side(session, ctx),
        };
        carried.store(true, Ordering::Relaxed);
        let answered = answers.join().expect("the handshake thread panicked");
        let report = report?;
        answered?;
        Ok(report)
    })
}

/// How long a bridge waits for the other host's bridge and processes to be there.
pub const JOIN_TIMEOUT: Duration = Duration::from_secs(30);

/// Round trips timed before the run, back to back: a moment of the run's start (`etic-bridge
/// clock --rounds 200 --interval-ms 0` times such an exchange: docs/benchmarks.md).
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

/// How often the control host's bridge says its processes are there before the other host's
/// has joined, and after: a bridge started again on the plant's host mid-run rejoins within
/// this.
const READY_FIRST: Duration = Duration::from_millis(20);
const READY_AGAIN: Duration = Duration::from_millis(100);

/// How long a bridge waits at once for a message, between two looks at who is there.
const LOOK_AROUND: Duration = Duration::from_millis(50);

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
    /// The other host's bridge did not prove it belongs to the run.
    #[error(transparent)]
    Handshake(#[from] HandshakeError),
    /// The other side did not do its part in time.
    #[error("{what} within {waited_s} s")]
    Silent {
        /// What did not come.
        what: &'static str,
        /// How long was waited [s].
        waited_s: f64,
    },
    /// A process this bridge stands in for the other host's peer of left before the run's end.
    #[error("the {who} left before the end of the run (its last {what})")]
    Left {
        /// `plant`, `trigger` or `actuator`.
        who: &'static str,
        /// What did not happen.
        what: &'static str,
    },
    /// A stop was requested.
    #[error("stopped")]
    Stopped,
}

impl BridgeError {
    /// Whether what the user gave is what failed: the other host's bridge has another spec.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Self::Handshake(e) if e.is_bad_input())
    }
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

/// A message of the loop as a bridge carries it.
trait Carried: HostMessage + std::fmt::Debug + ZeroCopySend + 'static {
    /// Its channel.
    const CHANNEL: Channel;
    /// The channel's quality of service, as its roles open it.
    const QOS: ChannelQos;
    /// Whether its sender marks its last message (the final sample, the end of the snapshots):
    /// then a sender gone without it, or a receiver gone before it, has left the run unfinished.
    /// The actuator marks none: it leaves when the trigger has ended, and the plant at its
    /// horizon.
    const MARKS_ITS_LAST: bool;
    /// Whether it is its sender's last.
    fn is_last(&self) -> bool;
    /// Whether it stays on its host (see [`Impulse`]'s).
    fn stays_home(&self) -> bool {
        false
    }
    /// Its sender's stamp [ns].
    fn send_ns(&self) -> u64;
    /// Stamps it as sent at `ns`.
    fn restamp_send(&mut self, ns: u64);
    /// Its model time, as a fault log records it: the sample's end, the event's time.
    fn model_t(&self) -> f64;
    /// Its place in its sender's order: a sample's sequence number, an event's number.
    fn order(&self) -> u64;
    /// On the plant's host, puts the plant's epoch in place of the one carried back and forth
    /// across the offset (exact where the other is uncertain).
    fn restamp_epoch(&mut self, _plant_epoch_ns: u64) {}
    /// The plant's epoch, for messages that carry it from the plant.
    fn plant_epoch_ns(&self) -> Option<u64> {
        None
    }
}

impl Carried for StateSample {
    const CHANNEL: Channel = Channel::State;
    const QOS: ChannelQos = STATE_QOS;
    const MARKS_ITS_LAST: bool = true;
    fn restamp_send(&mut self, ns: u64) {
        self.send_ns = ns;
    }
    fn model_t(&self) -> f64 {
        self.t1
    }
    fn is_last(&self) -> bool {
        self.flags & SAMPLE_FINAL != 0
    }
    fn send_ns(&self) -> u64 {
        self.send_ns
    }
    fn plant_epoch_ns(&self) -> Option<u64> {
        Some(self.epoch_ns)
    }
    fn order(&self) -> u64 {
        self.seq
    }
}

impl Carried for ControllerSnapshot {
    const CHANNEL: Channel = Channel::Snapshot;
    const QOS: ChannelQos = SNAPSHOT_QOS;
    const MARKS_ITS_LAST: bool = true;
    fn restamp_send(&mut self, ns: u64) {
        self.send_ns = ns;
    }
    fn model_t(&self) -> f64 {
        self.t_event
    }
    fn plant_epoch_ns(&self) -> Option<u64> {
        Some(self.epoch_ns)
    }
    fn is_last(&self) -> bool {
        self.flags & SNAPSHOT_END != 0
    }
    fn send_ns(&self) -> u64 {
        self.send_ns
    }
    fn order(&self) -> u64 {
        self.k
    }
    fn restamp_epoch(&mut self, plant_epoch_ns: u64) {
        if plant_epoch_ns != 0 {
            self.epoch_ns = plant_epoch_ns;
        }
    }
}

impl Carried for Impulse {
    const CHANNEL: Channel = Channel::Impulse;
    const QOS: ChannelQos = IMPULSE_QOS;
    const MARKS_ITS_LAST: bool = false;
    fn restamp_send(&mut self, ns: u64) {
        self.send_ns = ns;
    }
    fn model_t(&self) -> f64 {
        self.t_event
    }
    fn is_last(&self) -> bool {
        false
    }
    /// The notice that an impulse is due makes the plant spin from 1 ms before it, to apply it
    /// within microseconds of its send; across the network it comes hundreds of microseconds
    /// later anyway, and the spinning plant holds the CPU the bridges need to carry it
    /// (measured at speed 10 with and without the notices, alternated in `bench/bridge-ab.sh`:
    /// docs/benchmarks.md).
    fn stays_home(&self) -> bool {
        self.flags & IMPULSE_ANNOUNCE != 0
    }
    fn send_ns(&self) -> u64 {
        self.send_ns
    }
    fn order(&self) -> u64 {
        self.k
    }
}

/// What this host's bridge shares between the threads that carry the channels.
struct Host<'a> {
    ctx: &'a RunContext,
    session: &'a zenoh::Session,
    side: HostSide,
    /// The offset to the plant's host's clock: the control host's bridge only.
    offset: Option<&'a LiveOffset>,
    /// The plant's epoch on this host's clock, once a message has shown it (0 before): on the
    /// plant's host from its own samples (exact), on the control host carried in.
    plant_epoch_ns: AtomicU64,
    /// Messages that came in from the other host, all channels together.
    came_in: AtomicU64,
    /// Per crossing channel (in [`crossings`]' order), whether this host's role of it is there.
    there: Vec<AtomicBool>,
}

impl<'a> Host<'a> {
    fn new(
        ctx: &'a RunContext,
        session: &'a zenoh::Session,
        side: HostSide,
        offset: Option<&'a LiveOffset>,
    ) -> Self {
        Self {
            ctx,
            session,
            side,
            offset,
            plant_epoch_ns: AtomicU64::new(0),
            came_in: AtomicU64::new(0),
            there: crossings(ctx.settings.split)
                .iter()
                .map(|_| AtomicBool::new(false))
                .collect(),
        }
    }

    /// Whether every role of this host that a crossing channel has is there.
    fn all_there(&self) -> bool {
        self.there.iter().all(|t| t.load(Ordering::Relaxed))
    }
}

/// What one channel's carrier did.
#[derive(Debug, Default)]
struct Leg {
    carried: u64,
    /// Coming in: messages carried already, read again by a bridge started again over there.
    repeated: u64,
    /// Going out, with replicas: the later copies of messages the first of which crossed.
    later_copies: u64,
    /// Coming in: from the sender's stamp to the publication here.
    hop: Option<LatencyHistogram>,
    /// Impulses going out to the plant's host: the clock uncertainty of each.
    clocks: Vec<ImpulseClock>,
    /// Going out: the faults injected on the network hop.
    faults: Vec<FaultRecord>,
}

/// The faults of one channel on the network hop, injected by the bridge of the sending host as
/// the roles' faulty ends inject theirs (the same [`WallFaults`]): a message released later is
/// stamped as sent then.
struct NetworkFaults<T> {
    faults: WallFaults<T>,
}

impl<T: Carried> NetworkFaults<T> {
    /// The network hop's faults of `channel` in `ctx`'s run, if it has any.
    fn of(ctx: &RunContext, channel: Channel) -> Self {
        let spec = ctx
            .faults_on_network_hop(channel)
            .then(|| ctx.faults.channel(channel))
            .flatten();
        Self {
            faults: WallFaults::new(channel, spec),
        }
    }

    /// Offers `message` on the model clock of `epoch_ns` (this host's clock) at `speed`: what
    /// goes now, or `None` without faults (or before the epoch is known).
    fn offer(&mut self, message: T, epoch_ns: u64, speed: f64) -> Option<Vec<T>> {
        if !self.faults.is_active() || epoch_ns == 0 {
            return None;
        }
        let clock = ModelClock { epoch_ns, speed };
        self.faults
            .offer(message, message.order(), message.model_t(), &clock);
        Some(self.due(monotonic_ns()))
    }

    /// The messages whose instant has come by `now_ns`, in order, stamped as sent now.
    fn due(&mut self, now_ns: u64) -> Vec<T> {
        let mut due = self.faults.take_due(now_ns);
        for m in &mut due {
            m.restamp_send(monotonic_ns());
        }
        due
    }

    /// When the next waiting message is due.
    fn next_release(&self) -> Option<u64> {
        self.faults.next_release()
    }

    /// Every waiting message, each at its instant (waited for here).
    fn drain_waiting(&mut self) -> Result<Vec<T>, BridgeError> {
        let mut out = Vec::new();
        while let Some(at) = self.next_release() {
            if stop_requested() {
                return Err(BridgeError::Stopped);
            }
            let now = monotonic_ns();
            if at > now {
                std::thread::sleep(Duration::from_nanos(at - now));
            }
            out.extend(self.due(monotonic_ns()));
        }
        Ok(out)
    }

    fn log(&self) -> Vec<FaultRecord> {
        self.faults.log().to_vec()
    }
}

/// The node of this host's bridge that carries `channel`: one per channel, each on a thread of
/// its own (iceoryx2's ports stay on the thread that made them).
fn bridge_node(ctx: &RunContext, channel: Channel) -> Result<Node<ipc::Service>, BridgeError> {
    let name = format!("etic-{}-bridge-{}", ctx.settings.run_id, channel.as_str());
    Ok(create_node::<ipc::Service>(ctx, &name)?)
}

/// The next message on `from`, within [`LOOK_AROUND`], decoded; `None` when nothing came (or a
/// message of another length, which no bridge of this version sends).
fn next_message<T: HostMessage>(from: &Subscriber) -> Result<Option<T>, BridgeError> {
    Ok(from
        .recv_timeout(LOOK_AROUND)
        .map_err(zenoh_error)?
        .and_then(|sample| T::from_bytes(&sample.payload().to_bytes())))
}

/// Waits for one message on `from`, or fails with `what` after `timeout`.
fn wait_for(from: &Subscriber, timeout: Duration, what: &'static str) -> Result<(), BridgeError> {
    let give_up = std::time::Instant::now() + timeout;
    loop {
        if stop_requested() {
            return Err(BridgeError::Stopped);
        }
        if from
            .recv_timeout(LOOK_AROUND)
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

impl Host<'_> {
    /// Carries `crossing` on this host until its end, saying in `there` whether the role this
    /// host holds of it is there.
    fn carry(&self, crossing: Crossing, there: &AtomicBool) -> Result<Leg, BridgeError> {
        match (crossing.channel, crossing.from == self.side) {
            (Channel::State, true) => self.carry_out::<StateSample>(there),
            (Channel::State, false) => self.carry_in::<StateSample>(there),
            (Channel::Snapshot, true) => self.carry_out::<ControllerSnapshot>(there),
            (Channel::Snapshot, false) => self.carry_in::<ControllerSnapshot>(there),
            (Channel::Impulse, true) => self.carry_out::<Impulse>(there),
            (Channel::Impulse, false) => self.carry_in::<Impulse>(there),
        }
    }

    /// Reads the channel of `T` here as its receiver would and puts each message on Zenoh, until
    /// its sender's last; then stays, as the receiver, until the real one on the other host has
    /// left (a sender may wait for its receivers to go).
    fn carry_out<T: Carried>(&self, there: &AtomicBool) -> Result<Leg, BridgeError> {
        let (ctx, channel) = (self.ctx, T::CHANNEL);
        let node = bridge_node(ctx, channel)?;
        let inbox = Inbox::<ipc::Service, T>::open(&node, ctx, channel.as_str(), T::QOS)?;
        let out = publisher(self.session, key(ctx, channel.as_str()))?;
        let done = subscriber(
            self.session,
            key(ctx, &format!("{}-done", channel.as_str())),
        )?;
        let mut faults = NetworkFaults::<T>::of(ctx, channel);
        let (mut leg, mut seen) = (Leg::default(), false);
        // Two replicas of the sender number their messages alike (the plant and its shadow
        // their samples, two triggers or two actuators their events): the first copy of each
        // goes across, as the receivers over there would keep it, and the later one stays, so
        // the network carries each message once.
        let replicated = ctx.settings.replicas_of(channel.sender()) > 1;
        let mut newest_carried: Option<u64> = None;
        loop {
            if stop_requested() {
                return Err(BridgeError::Stopped);
            }
            let deadline = faults
                .next_release()
                .map_or(monotonic_ns() + 50_000_000, |r| {
                    r.min(monotonic_ns() + 50_000_000)
                });
            let received = inbox.receive_until(deadline)?;
            for released in faults.due(monotonic_ns()) {
                self.put_out(&out, released, &mut leg)?;
            }
            let Some(mut message) = received else {
                // Gone without its last message (killed, interrupted): nothing more will come.
                // A message says the sender is there, so its presence is looked up only in a
                // silence.
                let sender_there = inbox.senders() > 0;
                there.store(sender_there, Ordering::Relaxed);
                let gone = (seen || leg.carried > 0) && !sender_there;
                seen |= sender_there;
                if gone && T::MARKS_ITS_LAST {
                    return Err(BridgeError::Left {
                        who: channel.sender().as_str(),
                        what: "message not sent",
                    });
                }
                if gone {
                    break;
                }
                continue;
            };
            there.store(true, Ordering::Relaxed);
            if message.stays_home() {
                continue;
            }
            if replicated && !message.is_last() {
                let order = message.order();
                if newest_carried.is_some_and(|newest| order <= newest) {
                    leg.later_copies += 1;
                    continue;
                }
                newest_carried = Some(order);
            }
            if let Some(epoch) = message.plant_epoch_ns() {
                self.plant_epoch_ns.store(epoch, Ordering::Relaxed);
            }
            if message.is_last() {
                // The last goes behind everything a fault still holds, as the roles' own
                // faulty ends send theirs.
                for held in faults.drain_waiting()? {
                    self.put_out(&out, held, &mut leg)?;
                }
                message.restamp_send(monotonic_ns());
                self.put_out(&out, message, &mut leg)?;
                wait_for(
                    &done,
                    Duration::from_nanos(ctx.settings.stall_timeout_ns) + JOIN_TIMEOUT,
                    "the other host's bridge did not say the last message was read there",
                )?;
                break;
            }
            let epoch = self.plant_epoch_ns.load(Ordering::Relaxed);
            match faults.offer(message, epoch, ctx.settings.speed) {
                Some(released) => {
                    for m in released {
                        self.put_out(&out, m, &mut leg)?;
                    }
                }
                None => self.put_out(&out, message, &mut leg)?,
            }
        }
        leg.faults = faults.log();
        Ok(leg)
    }

    /// Puts `message` on Zenoh, its instants carried onto the other host's clock on the control
    /// host (an impulse's uncertainty noted).
    fn put_out<T: Carried>(
        &self,
        out: &zenoh::pubsub::Publisher<'_>,
        mut message: T,
        leg: &mut Leg,
    ) -> Result<(), BridgeError> {
        if let Some(offset) = self.offset {
            let offset = offset.now();
            message.map_instants(|here| offset.to_remote(here));
            if T::CHANNEL == Channel::Impulse {
                leg.clocks.push(ImpulseClock {
                    k: message.order(),
                    uncertainty_ns: offset.uncertainty_at(monotonic_ns(), clock_sync::DRIFT_PPM),
                });
            }
        }
        out.put(message.to_bytes()).wait().map_err(zenoh_error)?;
        leg.carried += 1;
        Ok(())
    }

    /// Takes the channel of `T` off Zenoh and publishes each message here as its sender would,
    /// until the sender's last (then waits for its receivers to leave and says so to the other
    /// host) or, on a channel without a last, until its receiver has left.
    fn carry_in<T: Carried>(&self, there: &AtomicBool) -> Result<Leg, BridgeError> {
        let (ctx, channel) = (self.ctx, T::CHANNEL);
        let node = bridge_node(ctx, channel)?;
        let outbox = Outbox::<ipc::Service, T>::open(&node, ctx, channel.as_str(), T::QOS)?;
        let from = subscriber(self.session, key(ctx, channel.as_str()))?;
        let done = publisher(
            self.session,
            key(ctx, &format!("{}-done", channel.as_str())),
        )?;
        let (mut leg, mut seen) = (Leg::default(), false);
        let mut hop = LatencyHistogram::new();
        // A bridge started again on the other host reads the channel's history (the state
        // channel's last 128 samples, kept for a trigger that restarts): those this one has
        // carried already are dropped, the rest (the gap's) go on. A replay is behind the last
        // carried both in order and in its send stamp; a copy or a reordering a fault made was
        // stamped when it was released, later, and goes on.
        let mut last: Option<(u64, u64)> = None;
        loop {
            if stop_requested() {
                return Err(BridgeError::Stopped);
            }
            let receiver_there = outbox.receivers() > 0;
            there.store(receiver_there, Ordering::Relaxed);
            seen |= receiver_there;
            if seen && !receiver_there {
                // A receiver gone before the last message gave up (on a silent peer, or was
                // stopped): no one here reads the rest. The plant, the impulses' receiver,
                // leaves at its horizon.
                if T::MARKS_ITS_LAST {
                    return Err(BridgeError::Left {
                        who: channel.receiver().as_str(),
                        what: "message not read",
                    });
                }
                break;
            }
            let Some(mut message) = next_message::<T>(&from)? else {
                continue;
            };
            let (order, sent) = (message.order(), message.send_ns());
            if replayed(last, order, sent) && !message.is_last() {
                leg.repeated += 1;
                continue;
            }
            last = Some(last.map_or((order, sent), |(o, s)| (o.max(order), s.max(sent))));
            if let Some(offset) = self.offset {
                let offset = offset.now();
                message.map_instants(|there| offset.to_local(there));
                if let Some(epoch) = message.plant_epoch_ns() {
                    self.plant_epoch_ns.store(epoch, Ordering::Relaxed);
                }
            } else {
                message.restamp_epoch(self.plant_epoch_ns.load(Ordering::Relaxed));
            }
            hop.record(monotonic_ns() as i64 - message.send_ns() as i64);
            outbox.send(message)?;
            leg.carried += 1;
            if self.came_in.fetch_add(1, Ordering::Relaxed) == 0 {
                etic_common::eprintln_whole!(
                    "etic-bridge: the first message crossed: the run is under way"
                );
            }
            if message.is_last() {
                outbox.wait_for_receivers_to_leave(&node, ctx.settings.stall_timeout_ns);
                done.put(Vec::<u8>::new()).wait().map_err(zenoh_error)?;
                break;
            }
        }
        leg.hop = Some(hop);
        Ok(leg)
    }

    /// Carries every channel that crosses, a thread each, until each has ended, saying in
    /// `there` whether each channel's role on this host is there.
    fn carry_all(&self) -> Result<BridgeReport, BridgeError> {
        let crossings = crossings(self.ctx.settings.split);
        let carried = AtomicBool::new(false);
        // Each bridge says it is leaving when its carriers are done: a link that drops after
        // the other's notice is the run's end, not a drop.
        let leaving = |side: HostSide| key(self.ctx, &format!("leaving-{}", side.as_str()));
        let other_leaves = subscriber(self.session, leaving(self.side.other()))?;
        let (legs, link_downs): (Vec<Result<Leg, BridgeError>>, _) = std::thread::scope(|scope| {
            let watcher = scope.spawn(|| watch_the_link(self.session, &other_leaves, &carried));
            let carriers: Vec<_> = crossings
                .iter()
                .zip(&self.there)
                .map(|(crossing, there)| scope.spawn(move || self.carry(*crossing, there)))
                .collect();
            let legs = carriers
                .into_iter()
                .map(|c| c.join().expect("a carrier thread panicked"))
                .collect();
            carried.store(true, Ordering::Relaxed);
            (legs, watcher.join().expect("the link watcher panicked"))
        });
        publisher(self.session, leaving(self.side))?
            .put(Vec::<u8>::new())
            .wait()
            .map_err(zenoh_error)?;
        let mut report = BridgeReport {
            side: self.side,
            clock: None,
            states: 0,
            snapshots: 0,
            impulses: 0,
            state_hop_ns: None,
            snapshot_hop_ns: None,
            impulse_hop_ns: None,
            repeated: 0,
            later_copies: 0,
            link_downs,
            faults: Vec::new(),
            impulse_clocks: Vec::new(),
        };
        for (crossing, leg) in crossings.iter().zip(legs) {
            let leg = leg?;
            let hop = leg.hop.map(|h| h.summary());
            match crossing.channel {
                Channel::State => (report.states, report.state_hop_ns) = (leg.carried, hop),
                Channel::Snapshot => {
                    (report.snapshots, report.snapshot_hop_ns) = (leg.carried, hop)
                }
                Channel::Impulse => (report.impulses, report.impulse_hop_ns) = (leg.carried, hop),
            }
            report.impulse_clocks.extend(leg.clocks);
            report.repeated += leg.repeated;
            report.later_copies += leg.later_copies;
            report.faults.extend(leg.faults);
        }
        Ok(report)
    }
}

/// Carries the run on the plant's host until its processes have finished: answers the other
/// host's clock probes, waits for it to say its processes are there, then stands in for them.
/// Only after the handshake ([`carry`]).
fn run_plant_side(session: &zenoh::Session, ctx: &RunContext) -> Result<BridgeReport, BridgeError> {
    let run_id = ctx.settings.run_id.to_string();
    let finished = AtomicBool::new(false);
    let ready = subscriber(session, key(ctx, "ready"))?;
    let joined = publisher(session, key(ctx, "joined"))?;
    let host = Host::new(ctx, session, HostSide::Plant, None);
    std::thread::scope(|scope| {
        let clock = scope
            .spawn(|| clock_sync::serve(session, &run_id, &|| finished.load(Ordering::Relaxed)));
        let outcome = (|| {
            wait_for(
                &ready,
                JOIN_TIMEOUT,
                "the control host's bridge did not say its processes are there",
            )?;
            // The other host says it every 100 ms to the end: a subscriber left declared fills
            // its queue in 26 s, and a full queue blocks Zenoh's receiving thread, every
            // channel's messages with it (measured: at speed 10, from 26 s of wall time on,
            // every impulse lost).
            drop(ready);
            joined.put(Vec::<u8>::new()).wait().map_err(zenoh_error)?;
            host.carry_all()
        })();
        finished.store(true, Ordering::Relaxed);
        clock.join().expect("the clock thread panicked")?;
        outcome
    })
}

/// Carries the run on the control host: measures the plant host's clock, stands in for the
/// plant's host's processes once its own are there, and says so to the other host, until every
/// channel that crosses has ended. Only after the handshake ([`carry`]).
fn run_control_side(
    session: &zenoh::Session,
    ctx: &RunContext,
) -> Result<BridgeReport, BridgeError> {
    let run_id = ctx.settings.run_id.to_string();
    let mut clock = clock_sync::measure(session, &run_id, CLOCK_ROUNDS, Duration::ZERO)?;
    let offset = LiveOffset(Mutex::new(clock.offset));
    let ready = publisher(session, key(ctx, "ready"))?;
    let joined = subscriber(session, key(ctx, "joined"))?;
    let host = Host::new(ctx, session, HostSide::Control, Some(&offset));
    let carried_all = AtomicBool::new(false);
    let first_trips = std::mem::take(&mut clock.trips);
    std::thread::scope(|scope| {
        let keeper =
            scope.spawn(|| keep_the_clock(session, &run_id, &offset, first_trips, &carried_all));
        let carriers = scope.spawn(|| {
            let report = host.carry_all();
            carried_all.store(true, Ordering::Relaxed);
            report
        });
        // Say the processes are there, often until the other host's bridge says it heard it,
        // then now and then until the run's end: a bridge started again there mid-run (after
        // a crash, or the link dropped) hears it and takes up the run.
        let give_up = std::time::Instant::now() + JOIN_TIMEOUT;
        let said = (|| {
            let mut heard = false;
            let mut next_say = std::time::Instant::now();
            while !carried_all.load(Ordering::Relaxed) {
                if stop_requested() {
                    return Err(BridgeError::Stopped);
                }
                let now = std::time::Instant::now();
                if !heard && now > give_up {
                    return Err(BridgeError::Silent {
                        what: "the plant's host's bridge did not join",
                        waited_s: JOIN_TIMEOUT.as_secs_f64(),
                    });
                }
                if now >= next_say && host.all_there() {
                    ready.put(Vec::<u8>::new()).wait().map_err(zenoh_error)?;
                    next_say = now + if heard { READY_AGAIN } else { READY_FIRST };
                }
                if joined
                    .recv_timeout(Duration::from_millis(20))
                    .map_err(zenoh_error)?
                    .is_some()
                {
                    heard = true;
                }
            }
            Ok(())
        })();
        let report = carriers.join().expect("the carrier threads panicked");
        carried_all.store(true, Ordering::Relaxed);
        let (refreshed, inconsistent) = keeper.join().expect("the clock thread panicked");
        let mut report = report?;
        said?;
        let mut clock_report = clock.report;
        clock_report.refreshed = refreshed;
        clock_report.inconsistent = inconsistent;
        report.clock = Some(clock_report);
        Ok(report)
    })
}

/// Whether a message of `order` sent at `sent` [ns] is a replay of the channel's history, given
/// the highest order and send stamp carried so far: behind both. A copy or a reordering a fault
/// made was stamped when it was released, later, and is not.
fn replayed(last: Option<(u64, u64)>, order: u64, sent: u64) -> bool {
    last.is_some_and(|(o, s)| order <= o && sent <= s)
}

/// How often a bridge looks whether the other host's bridge is connected.
const LINK_LOOK: Duration = Duration::from_millis(10);

/// Watches the session's peers every [`LINK_LOOK`] until `done` or the other host's bridge
/// says on `other_leaves` that it is leaving: each time the other host's bridge is gone, until
/// it is back (or to the end). The watch starts on a link the handshake has just proved up, so
/// a drop before its first look counts; and a bridge of another identity than the last one
/// seen is a restart between two looks (a busy machine can delay a look past a short drop),
/// counted as a drop at the look that saw it.
fn watch_the_link(
    session: &zenoh::Session,
    other_leaves: &Subscriber,
    done: &AtomicBool,
) -> Vec<LinkDown> {
    let (mut downs, mut down_since) = (Vec::new(), None);
    let mut last_peer = None;
    while !done.load(Ordering::Relaxed) {
        if matches!(other_leaves.try_recv(), Ok(Some(_))) {
            // Down since a moment before its notice came: the notice came first.
            down_since = None;
            break;
        }
        let peer = session.info().peers_zid().wait().next();
        let now = monotonic_ns();
        let replaced = peer.is_some() && last_peer.is_some() && peer != last_peer;
        match (peer.is_some(), down_since) {
            (true, Some(from_ns)) => {
                downs.push(LinkDown {
                    from_ns,
                    to_ns: Some(now),
                });
                down_since = None;
            }
            (true, None) if replaced => downs.push(LinkDown {
                from_ns: now,
                to_ns: Some(now),
            }),
            (false, None) => down_since = Some(now),
            _ => {}
        }
        last_peer = peer.or(last_peer);
        std::thread::sleep(LINK_LOOK);
    }
    if let Some(from_ns) = down_since {
        downs.push(LinkDown {
            from_ns,
            to_ns: None,
        });
    }
    downs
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
/// no offset.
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
        // No answer: the other host's bridge is gone, for good as the run ends, or for a while
        // (restarted, the link dropped); the offset in use stays, widening with the drift.
        let Ok(more) = prober.exchange(REFRESH_ROUNDS, Duration::ZERO, REFRESH_PATIENCE) else {
            continue;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn across_hosts(flags: &[&str]) -> RunContext {
        let mut all = vec!["--run-id", "tnetfaults", "--hosts"];
        all.extend_from_slice(flags);
        RunContext::from_flags(&all).unwrap()
    }

    fn impulse(k: u64) -> Impulse {
        let mut i = Impulse::from_bytes(&vec![0; std::mem::size_of::<Impulse>()]).unwrap();
        i.k = k;
        i.t_event = k as f64;
        i
    }

    #[test]
    fn a_replay_is_behind_the_last_carried_in_order_and_stamp_and_a_late_copy_is_not() {
        assert!(
            !replayed(None, 1, 10),
            "nothing carried yet: nothing replayed"
        );
        let last = Some((5, 50));
        assert!(replayed(last, 5, 50), "the last carried, again");
        assert!(replayed(last, 3, 30), "an older one of the history");
        assert!(!replayed(last, 6, 60), "the next one");
        assert!(
            !replayed(last, 4, 70),
            "a reordering a fault released later goes on"
        );
    }

    #[test]
    fn a_crossing_channels_faults_are_the_network_hops_and_the_role_injects_none() {
        let ctx = across_hosts(&["--fault", "impulse:drop=1", "--fault", "snapshot:dup=1"]);
        // The plant split: the impulses cross, the snapshots stay on the control host.
        assert!(ctx.faults_on_network_hop(Channel::Impulse));
        assert_eq!(ctx.faults_sent_by_role(Channel::Impulse), None);
        assert!(!ctx.faults_on_network_hop(Channel::Snapshot));
        assert!(ctx.faults_sent_by_role(Channel::Snapshot).is_some());
        let mut dropped = NetworkFaults::<Impulse>::of(&ctx, Channel::Impulse);
        let epoch = monotonic_ns();
        assert_eq!(
            dropped.offer(impulse(1), epoch, 1.0).map(|v| v.len()),
            Some(0)
        );
        assert_eq!(dropped.log().len(), 1);
        assert!(dropped.log()[0].decision.dropped);
        // No faults on the network hop for a channel that does not cross.
        let none = NetworkFaults::<ControllerSnapshot>::of(&ctx, Channel::Snapshot);
        assert!(!none.faults.is_active());
    }

    #[test]
    fn a_delayed_message_waits_for_its_instant_and_is_stamped_as_sent_then() {
        let ctx = across_hosts(&["--fault", "impulse:delay=0.02,dup=1"]);
        let mut faults = NetworkFaults::<Impulse>::of(&ctx, Channel::Impulse);
        let epoch = monotonic_ns();
        let offered_at = monotonic_ns();
        assert_eq!(
            faults.offer(impulse(1), epoch, 1.0).map(|v| v.len()),
            Some(0)
        );
        // 20 ms of model time at speed 1: both copies due 20 ms after the offer.
        let release = faults.next_release().unwrap();
        assert!(
            release >= offered_at + 19_000_000,
            "{}",
            release - offered_at
        );
        assert!(faults.due(release - 1).is_empty());
        let out = faults.drain_waiting().unwrap();
        assert_eq!(out.len(), 2);
        assert!(out.iter().all(|i| i.k == 1 && i.send_ns >= release));
        assert_eq!(faults.log().len(), 1);
    }
}
