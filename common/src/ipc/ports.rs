//! etic's port layer over iceoryx2: a publish/subscribe service paired with an event service of
//! the same name, opened with the run's scenario as a required attribute, and waits that block,
//! spin, or block then spin.

use super::clock::{monotonic_ns, sleep_until_ns, spin_until_ns};
use super::run::{RunContext, WaitStrategy};
use super::signals::stop_requested;
use super::wire::PROTOCOL_VERSION;
use iceoryx2::port::listener::ListenerCreateError;
use iceoryx2::port::notifier::NotifierCreateError;
use iceoryx2::port::publisher::PublisherCreateError;
use iceoryx2::port::subscriber::SubscriberCreateError;
use iceoryx2::port::{BackpressureAction, BackpressureInfo};
use iceoryx2::prelude::*;
use iceoryx2::service::attribute::{AttributeKey, AttributeVerifier};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use std::fmt::Debug;
use std::time::Duration;

/// The iceoryx2 service types etic runs over: those whose event listener is a socket, so a wait
/// can poll its file descriptor with a nanosecond timeout (the listener's own timed wait is a
/// socket timeout, rounded to kernel ticks of milliseconds: docs/real-loop.md, "Wait
/// strategies").
pub trait LoopService: Service + 'static {
    /// The listener's file descriptor.
    fn listener_fd(listener: &iceoryx2::port::listener::Listener<Self>) -> i32;
}

impl LoopService for ipc::Service {
    fn listener_fd(listener: &iceoryx2::port::listener::Listener<Self>) -> i32 {
        // SAFETY: the descriptor stays valid for the listener's lifetime; it is only polled.
        unsafe { listener.file_descriptor().native_handle() }
    }
}

impl LoopService for local::Service {
    fn listener_fd(listener: &iceoryx2::port::listener::Listener<Self>) -> i32 {
        // SAFETY: as above.
        unsafe { listener.file_descriptor().native_handle() }
    }
}

/// Polls of an empty queue between two clock reads while spinning (a deadline is seen at most
/// this many polls late: microseconds, part of the fire error `etic bench loop` measures).
const SPIN_BURST: usize = 64;

/// Attribute key under which a service records the scenario of the run that created it.
const SCENARIO_KEY: &str = "etic.scenario";
/// A line a person can read of what the run runs, beside the fingerprint: what a refused process
/// shows of the run it was refused by.
pub(crate) const SUMMARY_KEY: &str = "etic.summary";
/// Attribute key of every publish/subscribe service: the wire protocol version it speaks
/// ([`PROTOCOL_VERSION`], docs/wire.md).
pub(crate) const PROTOCOL_KEY: &str = "etic.protocol";
/// Hybrid waits start spinning this long before a deadline or an announced impulse. Wake-ups from
/// a sleep are usually tens of microseconds late, but now and then a millisecond (a busy core,
/// the hypervisor: `etic bench jitter`'s sleeps, bench/RESULTS.md): a 1 ms lead absorbs those at
/// a cost of 1 ms of CPU per impulse.
pub const HYBRID_SPIN_NS: u64 = 1_000_000;

/// The port name of an observer's receivers (a recorder, a watcher): the loop's senders never wait
/// for them, drop what a full observer cannot take and count it, and leave them out of the
/// receivers they count as the loop's.
pub const OBSERVER_PORT: &str = "etic.observer";

/// Observers a channel has room for beside the loop's own receivers: a recorder and two watchers.
pub const OBSERVER_ROOM: usize = 3;

/// iceoryx2's error behind one of ours, kept whole as its `source()`.
pub type TransportCause = Box<dyn std::error::Error + Send + Sync + 'static>;

pub(crate) fn cause(e: impl std::error::Error + Send + Sync + 'static) -> TransportCause {
    Box::new(e)
}

/// Why a channel could not be opened. iceoryx2's error is the `source()`; print the chain
/// (`etic_common::causes::with_causes`) to see it.
#[derive(Debug, thiserror::Error)]
pub enum ConnectError {
    /// The node could not be created.
    #[error("cannot create node {name}")]
    Node {
        /// Node name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: TransportCause,
    },
    /// The service could not be opened or created.
    #[error("cannot open service {name}")]
    Service {
        /// Service name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: TransportCause,
    },
    /// The run was started with another scenario.
    #[error(
        "refused to join run: its run spec ({theirs}) is not this process's ({ours}); start every \
         process of a run with the same scenario, settings and faults (one --spec FILE)"
    )]
    ScenarioMismatch {
        /// This process's scenario.
        ours: String,
        /// The run's scenario.
        theirs: String,
    },
    /// The run's service carries another payload than this process's: a process of the user's
    /// own whose type has another name or size (docs/wire.md gives both).
    #[error(
        "refused to join run: its service {service} carries {theirs}, this process's payload is \
         {ours} (docs/wire.md gives every payload's type name and size)"
    )]
    PayloadMismatch {
        /// The service.
        service: String,
        /// What it carries.
        theirs: String,
        /// What this process sends or takes.
        ours: String,
    },
    /// The run's services speak another version of the wire protocol (docs/wire.md).
    #[error(
        "refused to join run: its service {service} speaks etic wire protocol {theirs}, this \
         process speaks {ours}; run processes of one etic release together (docs/wire.md names \
         what each version changed)"
    )]
    ProtocolMismatch {
        /// The service whose version differs.
        service: String,
        /// This process's version.
        ours: u32,
        /// The service's version (0 when its attribute is not a number).
        theirs: u32,
    },
}

/// Why a message could not be moved. iceoryx2's error, where there is one, is the `source()`.
#[derive(Debug, thiserror::Error)]
pub enum TransferError {
    /// The receiver took no message for the stall timeout: it is hung, stopped or gone.
    #[error(
        "sending on {name} failed: the receiver took no message for the stall timeout (hung, \
         stopped or gone)"
    )]
    Stalled {
        /// Service name.
        name: String,
    },
    /// Sending failed.
    #[error("sending on {name} failed")]
    Send {
        /// Service name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: TransportCause,
    },
    /// Receiving failed.
    #[error("receiving on {name} failed")]
    Receive {
        /// Service name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: TransportCause,
    },
}

/// Queue depths and limits of a channel.
#[derive(Debug, Clone, Copy)]
pub struct ChannelQos {
    /// Samples a subscriber can hold before the publisher has to wait.
    pub buffer: usize,
    /// The last samples a subscriber that joins late receives at once (at most `buffer`).
    pub history: usize,
}

/// The state channel: a queue deep enough for a paused trigger, and a history, so a trigger
/// restarted after a kill receives the samples it missed while it was dead and finds a crossing
/// there at its true time (128 samples: 0.64 model s at the default cadence at speed 1, more
/// than a restart takes at any speed the loop holds).
pub const STATE_QOS: ChannelQos = ChannelQos {
    buffer: 256,
    history: 128,
};

/// The snapshot channel: a queue of 64, far more than the events pending at once.
pub const SNAPSHOT_QOS: ChannelQos = ChannelQos::queue(64);

/// The impulse channel: as the snapshot channel (announcements and impulses).
pub const IMPULSE_QOS: ChannelQos = ChannelQos::queue(64);

impl ChannelQos {
    /// A queue of `buffer` samples and no history.
    pub const fn queue(buffer: usize) -> Self {
        Self { buffer, history: 0 }
    }
}

/// Removes what dead processes of the run left behind (their nodes and ports), from a thread of
/// its own at idle priority, every [`JANITOR_INTERVAL_NS`].
///
/// Only then do a dead peer's port counts drop, which is how a process notices the peer is gone.
/// On the loop's own thread a scan landed every 100 ms inside some impulse's window and ate the
/// whole wall slack at speed 100 (78 us; violations in `etic bench loop --speeds 100`:
/// docs/benchmarks.md, "What the loop itself added").
/// Under SCHED_IDLE it runs only on time the loop leaves free.
#[derive(Debug)]
pub struct Janitor {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Janitor {
    /// Starts cleaning for the run of `ctx`.
    pub fn start<S: LoopService>(ctx: &RunContext) -> Self {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let config = ctx.config.clone();
        let stopping = stop.clone();
        let handle = std::thread::Builder::new()
            .name("etic-janitor".into())
            .spawn(move || {
                // SAFETY: sets the calling thread's own policy from an initialised struct.
                unsafe {
                    let param = libc::sched_param { sched_priority: 0 };
                    libc::sched_setscheduler(0, libc::SCHED_IDLE, &param);
                }
                while !stopping.load(Ordering::Relaxed) {
                    remove_dead_nodes::<S>(&config);
                    std::thread::park_timeout(Duration::from_nanos(JANITOR_INTERVAL_NS));
                }
            })
            .ok();
        Self { stop, handle }
    }
}

/// How often the janitor scans. Every 100 ms, the three janitors of a run took most of what the
/// loop costs at speed 1 (docs/real-loop.md, "Peers that fail"; `etic bench loop --speeds 1`
/// gives the cores per process); a dead peer must be noticed within the stall timeout (0.5 s at
/// least), and a restarted role removes the dead before it opens its ports, so neither needs a
/// faster scan.
pub const JANITOR_INTERVAL_NS: u64 = 400_000_000;

/// How long a port waits for a dead process's port to be removed before it gives up.
const LINGERING_PORT_TIMEOUT_NS: u64 = 5_000_000_000;

/// Creates a port with `create`, which reports whether a failure is a service full of ports:
/// then a dead process of the run (a role just killed, being restarted) may still hold its port,
/// so the dead are removed and the port tried again, until [`LINGERING_PORT_TIMEOUT_NS`].
fn while_the_dead_linger<S: Service, P, E>(
    ctx: &RunContext,
    mut create: impl FnMut() -> Result<P, (bool, E)>,
) -> Result<P, E> {
    let give_up = monotonic_ns() + LINGERING_PORT_TIMEOUT_NS;
    loop {
        match create() {
            Ok(port) => return Ok(port),
            Err((true, _)) if monotonic_ns() < give_up && !stop_requested() => {
                remove_dead_nodes::<S>(&ctx.config);
                std::thread::sleep(Duration::from_millis(2));
            }
            Err((_, e)) => return Err(e),
        }
    }
}

/// Removes every dead node of the run of `config` with what it left behind (its ports among it),
/// at once, on the calling thread.
pub fn remove_dead_nodes<S: Service>(config: &Config) {
    let _ = Node::<S>::list(config, |state| {
        if let NodeState::Dead(view) = state {
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
}

impl Drop for Janitor {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

/// Creates the node of a role.
pub fn create_node<S: LoopService>(ctx: &RunContext, name: &str) -> Result<Node<S>, ConnectError> {
    let err = |source: TransportCause| ConnectError::Node {
        name: name.to_string(),
        source,
    };
    let node_name = NodeName::new(name).map_err(|e| err(cause(e)))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&ctx.config)
        // etic's own handler turns SIGINT/SIGTERM into a flag every loop checks.
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| err(cause(e)))
}

fn scenario_value(ctx: &RunContext) -> String {
    // Attribute values hold at most 256 bytes; a longer fingerprint is compared by its hash.
    if ctx.fingerprint.len() <= 256 {
        ctx.fingerprint.clone()
    } else {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        ctx.fingerprint.hash(&mut h);
        format!("hash:{:016x}", h.finish())
    }
}

/// The run's summary line, cut to what an attribute value holds.
fn summary_value(ctx: &RunContext) -> String {
    let mut line = ctx.spec().summary();
    if line.len() > 256 {
        let mut cut = 253;
        while !line.is_char_boundary(cut) {
            cut -= 1;
        }
        line.truncate(cut);
        line.push_str("...");
    }
    line
}

pub(crate) struct Services<S: Service, T: Debug + ZeroCopySend + 'static> {
    pub(crate) name: String,
    pub(crate) pubsub: PubSubFactory<S, T, ()>,
    event: iceoryx2::service::port_factory::event::PortFactory<S>,
}

/// The limits every channel's services are created with (docs/wire.md): a process of another
/// language must ask for exactly these.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct ServiceLimits {
    /// Senders: one per replica of the sending role.
    pub max_publishers: usize,
    /// Receivers: one per replica, one more while a restarted process takes its dead self's
    /// place, and [`OBSERVER_ROOM`] observers.
    pub max_subscribers: usize,
    /// Nodes: the senders and receivers above.
    pub max_nodes: usize,
    /// Samples a receiver may hold at once.
    pub max_borrowed_samples: usize,
    /// The event service's notifiers: the senders and one restarting.
    pub max_notifiers: usize,
    /// The event service's listeners: the receivers and one restarting (observers have none).
    pub max_listeners: usize,
}

impl ServiceLimits {
    /// The limits of a run with `replicas` trigger and actuator replicas.
    pub fn of(replicas: u32) -> Self {
        // Every channel has at most one sender and one receiver per replica (the plant is one:
        // the state channel's one sender, the impulse channel's one receiver), and room for one
        // more of each while a restarted process takes its dead self's place.
        let replicas = replicas as usize;
        Self {
            max_publishers: replicas,
            max_subscribers: replicas + 1 + OBSERVER_ROOM,
            max_nodes: 2 * replicas + 2 + OBSERVER_ROOM,
            max_borrowed_samples: 2,
            max_notifiers: replicas + 1,
            max_listeners: replicas + 1,
        }
    }
}

/// The attributes every publish/subscribe service of the run carries and requires of those who
/// open it, as (key, value): the protocol version, the run's fingerprint and its summary line.
pub fn service_attributes(ctx: &RunContext) -> [(&'static str, String); 3] {
    [
        (PROTOCOL_KEY, PROTOCOL_VERSION.to_string()),
        (SCENARIO_KEY, scenario_value(ctx)),
        (SUMMARY_KEY, summary_value(ctx)),
    ]
}

pub(crate) fn open_services<S: Service, T: Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<S>,
    ctx: &RunContext,
    channel: &str,
    qos: ChannelQos,
) -> Result<Services<S, T>, ConnectError> {
    let name = ctx.service_name(channel);
    let err = |source: TransportCause| ConnectError::Service {
        name: name.clone(),
        source,
    };
    let service_name = ServiceName::new(&name).map_err(|e| err(cause(e)))?;
    check_protocol::<S>(ctx, &name, &service_name)?;
    let key = AttributeKey::new(SCENARIO_KEY.as_bytes()).map_err(|e| err(cause(e)))?;
    let summary_key = AttributeKey::new(SUMMARY_KEY.as_bytes()).map_err(|e| err(cause(e)))?;
    let mut verifier = AttributeVerifier::new();
    for (k, value) in service_attributes(ctx) {
        let k = AttributeKey::new(k.as_bytes()).map_err(|e| err(cause(e)))?;
        let value = iceoryx2::service::attribute::AttributeValue::new(value.as_bytes())
            .map_err(|e| err(cause(e)))?;
        verifier = verifier.require(&k, &value).map_err(|e| err(cause(e)))?;
    }
    let limits = ServiceLimits::of(ctx.settings.replicas);
    let builder = || {
        node.service_builder(&service_name)
            .publish_subscribe::<T>()
            // Nothing of the loop may be lost silently: a full queue makes the sender wait.
            .enable_safe_overflow(false)
            .history_size(qos.history)
            .subscriber_max_buffer_size(qos.buffer)
            .subscriber_max_borrowed_samples(limits.max_borrowed_samples)
            .max_publishers(limits.max_publishers)
            .max_subscribers(limits.max_subscribers)
            .max_nodes(limits.max_nodes)
    };
    let pubsub = match builder().open_or_create_with_attributes(&verifier) {
        Ok(f) => f,
        Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            PublishSubscribeOpenError::IncompatibleAttributes,
        )) => {
            let theirs = builder()
                .open()
                .ok()
                .and_then(|f| {
                    let value = |k| f.attributes().key_value(k, 0).map(|v| v.to_string());
                    Some(format!("{} [{}]", value(&summary_key)?, value(&key)?))
                })
                .unwrap_or_else(|| "an unknown scenario".to_string());
            let ours = format!("{} [{}]", summary_value(ctx), scenario_value(ctx));
            return Err(ConnectError::ScenarioMismatch { ours, theirs });
        }
        Err(PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
            PublishSubscribeOpenError::IncompatibleTypes,
        )) => {
            return Err(ConnectError::PayloadMismatch {
                service: name.clone(),
                theirs: payload_of::<S>(ctx, &service_name)
                    .unwrap_or_else(|| "an unknown payload".into()),
                ours: format!(
                    "{} of {} bytes",
                    super::wire::type_name_of::<T>(),
                    core::mem::size_of::<T>()
                ),
            });
        }
        Err(e) => return Err(err(cause(e))),
    };
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(limits.max_notifiers)
        .max_listeners(limits.max_listeners)
        .open_or_create()
        .map_err(|e| err(cause(e)))?;
    Ok(Services {
        name,
        pubsub,
        event,
    })
}

/// The payload an existing publish/subscribe service carries, as "TYPE of SIZE bytes".
fn payload_of<S: Service>(ctx: &RunContext, service_name: &ServiceName) -> Option<String> {
    let details = S::details(
        service_name,
        &ctx.config,
        MessagingPattern::PublishSubscribe,
    )
    .ok()??;
    let iceoryx2::service::static_config::messaging_pattern::MessagingPattern::PublishSubscribe(
        config,
    ) = details.static_details.messaging_pattern()
    else {
        return None;
    };
    let payload = &config.message_type_details().payload;
    Some(format!(
        "{} of {} bytes",
        payload.type_name(),
        payload.size()
    ))
}

/// Refuses a publish/subscribe service that exists with another wire protocol version than
/// ours, naming both: checked on the service's static attributes before opening it, since
/// another version's payload may differ in size too, which iceoryx2 would report only as
/// incompatible types.
fn check_protocol<S: Service>(
    ctx: &RunContext,
    name: &str,
    service_name: &ServiceName,
) -> Result<(), ConnectError> {
    let Ok(Some(details)) = S::details(
        service_name,
        &ctx.config,
        MessagingPattern::PublishSubscribe,
    ) else {
        // Not there yet (we create it), or unreadable: opening it says why.
        return Ok(());
    };
    let Ok(key) = AttributeKey::new(PROTOCOL_KEY.as_bytes()) else {
        return Ok(());
    };
    let theirs = details
        .static_details
        .attributes()
        .key_value(&key, 0)
        .map(|v| v.to_string());
    // No attribute: an etic of version 1, before the attribute existed.
    let theirs: u32 = match theirs {
        None => 1,
        Some(v) => v.parse().unwrap_or(0),
    };
    if theirs == PROTOCOL_VERSION {
        return Ok(());
    }
    Err(ConnectError::ProtocolMismatch {
        service: name.to_string(),
        ours: PROTOCOL_VERSION,
        theirs,
    })
}

/// Opens the publish/subscribe service `name` as it is, whatever its settings.
pub(crate) fn reopen<S: Service, T: Debug + ZeroCopySend + 'static>(
    node: &Node<S>,
    name: &str,
) -> Result<PubSubFactory<S, T, ()>, TransportCause> {
    let service_name = ServiceName::new(name).map_err(cause)?;
    node.service_builder(&service_name)
        .publish_subscribe::<T>()
        .open()
        .map_err(cause)
}

/// The service's receivers: the loop's and the observers'.
pub(crate) fn count_receivers<S: Service, T: Debug + ZeroCopySend + 'static>(
    factory: &PubSubFactory<S, T, ()>,
) -> (usize, usize) {
    let (mut loop_receivers, mut observers) = (0, 0);
    factory.dynamic_config().list_subscribers(|details| {
        if details.subscriber_name.as_str() == OBSERVER_PORT {
            observers += 1;
        } else {
            loop_receivers += 1;
        }
        CallbackProgression::Continue
    });
    (loop_receivers, observers)
}

/// Whether the receiver `port_id` of the service is an observer's.
fn is_observer<S: Service, T: Debug + ZeroCopySend + 'static>(
    directory: &PubSubFactory<S, T, ()>,
    port_id: u128,
) -> bool {
    let mut observer = false;
    directory.dynamic_config().list_subscribers(|details| {
        if details.subscriber_id.value() == port_id {
            observer = details.subscriber_name.as_str() == OBSERVER_PORT;
            return CallbackProgression::Stop;
        }
        CallbackProgression::Continue
    });
    observer
}

/// A received message, still in the sender's shared memory until dropped.
type Sample<S, T> = iceoryx2::sample::Sample<S, T, ()>;

/// A sample loaned from the publisher ahead of the send that fills it.
type Loan<S, T> = iceoryx2::sample_mut_uninit::SampleMutUninit<S, std::mem::MaybeUninit<T>, ()>;

/// The sending end of a channel.
pub struct Outbox<S: Service, T: Debug + ZeroCopySend + Copy + 'static> {
    /// The sample the next `send` fills: loaned right after the previous send, while the message
    /// is in flight, so the loan (a walk over returned samples and a pool allocation, a large
    /// share of the spinning hop `etic bench latency` times) is not on the sender's path.
    /// Declared first: it goes back to the publisher before the publisher goes.
    next: std::cell::RefCell<Option<Loan<S, T>>>,
    /// Whether `next` is written with the value the last send gave as ahead (not so for the
    /// first loan, taken at open).
    next_holds_ahead: std::cell::Cell<bool>,
    services: Services<S, T>,
    publisher: iceoryx2::port::publisher::Publisher<S, T, ()>,
    notifier: iceoryx2::port::notifier::Notifier<S>,
    notify: bool,
    /// Messages not delivered to a receiver whose queue was full (replicated runs only).
    discarded: std::sync::Arc<std::sync::atomic::AtomicU64>,
    /// Messages not delivered to an observer whose queue was full.
    dropped_for_observers: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static> Outbox<S, T> {
    /// Opens `channel` for sending. A receiver that does not drain its queue within
    /// `stall_timeout_ns` makes `send` fail instead of blocking forever. With replicas, a full
    /// queue is a stalled replica: the message is discarded for it alone, at once, and counted
    /// ([`Outbox::discarded`]), so that no one replica can hold up the loop.
    pub fn open(
        node: &Node<S>,
        ctx: &RunContext,
        channel: &str,
        qos: ChannelQos,
    ) -> Result<Self, ConnectError>
    where
        S: 'static,
    {
        let services = open_services::<S, T>(node, ctx, channel, qos)?;
        let err = |source: TransportCause| ConnectError::Service {
            name: services.name.clone(),
            source,
        };
        let stall = Duration::from_nanos(ctx.settings.stall_timeout_ns);
        let replicated = ctx.settings.replicas > 1;
        let discarded = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let dropped_for_observers = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
        let publisher = while_the_dead_linger::<S, _, _>(ctx, || {
            let discarded = discarded.clone();
            let dropped_for_observers = dropped_for_observers.clone();
            // The handler's own view of the service: it looks up who a full receiver is.
            let directory = reopen::<S, T>(node, &services.name).map_err(|e| (false, e))?;
            services
                .pubsub
                .publisher_builder()
                .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
                .set_backpressure_handler(move |info: &BackpressureInfo| {
                    // Asked once per message and full receiver on the first try, again on every
                    // retry: an observer is never retried, so later tries are the loop's own.
                    if info.retries == 0 && is_observer(&directory, info.receiver_port_id) {
                        dropped_for_observers.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        BackpressureAction::DiscardData
                    } else if replicated {
                        // Called once per message and full receiver, on the first try.
                        discarded.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        BackpressureAction::DiscardData
                    } else if info.elapsed_time > stall || stop_requested() {
                        BackpressureAction::DiscardDataAndFail
                    } else {
                        BackpressureAction::Retry
                    }
                })
                .create()
                .map_err(|e| {
                    let lingering =
                        matches!(e, PublisherCreateError::ExceedsMaxSupportedPublishers);
                    (lingering, cause(e))
                })
        })
        .map_err(err)?;
        let notifier = while_the_dead_linger::<S, _, _>(ctx, || {
            services.event.notifier_builder().create().map_err(|e| {
                let lingering = matches!(e, NotifierCreateError::ExceedsMaxSupportedNotifiers);
                (lingering, e)
            })
        })
        .map_err(|e| err(cause(e)))?;
        let next = std::cell::RefCell::new(publisher.loan_uninit().ok());
        Ok(Self {
            next,
            next_holds_ahead: std::cell::Cell::new(false),
            services,
            publisher,
            notifier,
            // Spinning receivers never sleep, so waking them would cost a syscall for nothing.
            notify: ctx.settings.wait != WaitStrategy::Spin,
            discarded,
            dropped_for_observers,
        })
    }

    /// Messages a replicated run discarded for a receiver whose queue was full.
    pub fn discarded(&self) -> u64 {
        self.discarded.load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Messages an observer (a recorder, a watcher) missed because its queue was full.
    pub fn dropped_for_observers(&self) -> u64 {
        self.dropped_for_observers
            .load(std::sync::atomic::Ordering::Relaxed)
    }

    /// Sends a copy of `value` and wakes a blocked receiver.
    pub fn send(&self, value: T) -> Result<(), TransferError> {
        self.send_ref(&value)
    }

    /// As [`Self::send`], copying `value` straight from where it lies into shared memory: one
    /// copy of the message on the sender's path, not one per call frame it is passed through.
    pub fn send_ref(&self, value: &T) -> Result<(), TransferError> {
        self.send_loaned(
            |payload, _| {
                payload.write(*value);
            },
            value,
        )
    }

    /// Sends the sample loaned ahead once `fill` has initialised its payload; `fill` is told
    /// whether the payload already holds `ahead`. The next sample is loaned right after and
    /// written with `ahead`.
    fn send_loaned(
        &self,
        fill: impl FnOnce(&mut std::mem::MaybeUninit<T>, bool),
        ahead: &T,
    ) -> Result<(), TransferError> {
        let err = |source: TransportCause| TransferError::Send {
            name: self.services.name.clone(),
            source,
        };
        // Without a loan ready (the pool was short the last time), loan now: the same as a
        // send_copy.
        let taken = self.next.borrow_mut().take();
        let (mut loan, holds_ahead) = match taken {
            Some(loan) => (loan, self.next_holds_ahead.get()),
            None => (
                self.publisher.loan_uninit().map_err(|e| err(cause(e)))?,
                false,
            ),
        };
        fill(loan.payload_mut(), holds_ahead);
        // SAFETY: `fill` initialises the payload (both callers write it whole, or find it
        // written with `ahead`).
        let sent = unsafe { loan.assume_init() }.send();
        // Loaned even when the send failed, so a retry finds one; a failed loan is retried at
        // the next send. The loaned sample is written at once: its cache lines, last read by the
        // receiver's CPU, come back to this one now, while the message is in flight, and not
        // inside the next send.
        *self.next.borrow_mut() = self.publisher.loan_uninit().ok().map(|mut loan| {
            loan.payload_mut().write(*ahead);
            loan
        });
        self.next_holds_ahead.set(true);
        sent.map_err(|e| match e {
            iceoryx2::port::SendError::UnableToDeliver => TransferError::Stalled {
                name: self.services.name.clone(),
            },
            e => err(cause(e)),
        })?;
        if self.notify {
            self.notifier.notify().map_err(|e| err(cause(e)))?;
        }
        Ok(())
    }

    /// The loop's receivers connected (observers left out).
    pub fn receivers(&self) -> usize {
        count_receivers(&self.services.pubsub).0
    }

    /// Waits (at most `timeout_ns`) until every receiver has left, so the last messages are read
    /// before this sender goes; dead receivers are cleaned up on the way.
    pub fn wait_for_receivers_to_leave(&self, node: &Node<S>, timeout_ns: u64) {
        let give_up = monotonic_ns() + timeout_ns;
        while self.receivers() > 0 && monotonic_ns() < give_up {
            std::thread::sleep(Duration::from_millis(1));
            node.try_cleanup_dead_nodes();
        }
    }
}

/// A sending end whose messages are one template with a few fields changed each time (a
/// sequence number, a time stamp): each sample is loaned and written with the template ahead,
/// while the previous message is in flight, so a send writes only what `update` changes. Writing
/// a whole state sample on the sender's path was most of the port layer's cost over bare
/// iceoryx2 (`etic bench latency`: docs/benchmarks.md, "Targets, and where the cost went").
pub struct TemplateOutbox<S: Service, T: Debug + ZeroCopySend + Copy + 'static> {
    outbox: Outbox<S, T>,
    template: T,
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static> TemplateOutbox<S, T> {
    /// Sends through `outbox` messages made from `template`.
    pub fn new(outbox: Outbox<S, T>, template: T) -> Self {
        Self { outbox, template }
    }

    /// Sends the template as `update` leaves it (`update` sees the template, never an earlier
    /// message) and wakes a blocked receiver.
    pub fn send(&self, update: impl FnOnce(&mut T)) -> Result<(), TransferError> {
        self.outbox.send_loaned(
            |payload, holds_template| {
                let message = if holds_template {
                    // SAFETY: the loan was written with the template when it was taken.
                    unsafe { payload.assume_init_mut() }
                } else {
                    payload.write(self.template)
                };
                update(message);
            },
            &self.template,
        )
    }

    /// The underlying sending end.
    pub fn outbox(&self) -> &Outbox<S, T> {
        &self.outbox
    }
}

/// The receiving end of a channel.
pub struct Inbox<S: LoopService, T: Debug + ZeroCopySend + Copy + 'static> {
    services: Services<S, T>,
    subscriber: iceoryx2::port::subscriber::Subscriber<S, T, ()>,
    listener: iceoryx2::port::listener::Listener<S>,
    wait: WaitStrategy,
    fd: i32,
}

impl<S: LoopService, T: Debug + ZeroCopySend + Copy + 'static> Inbox<S, T> {
    /// Opens `channel` for receiving.
    pub fn open(
        node: &Node<S>,
        ctx: &RunContext,
        channel: &str,
        qos: ChannelQos,
    ) -> Result<Self, ConnectError> {
        let services = open_services::<S, T>(node, ctx, channel, qos)?;
        let err = |source: TransportCause| ConnectError::Service {
            name: services.name.clone(),
            source,
        };
        let subscriber = while_the_dead_linger::<S, _, _>(ctx, || {
            services
                .pubsub
                .subscriber_builder()
                .buffer_size(qos.buffer)
                .create()
                .map_err(|e| {
                    let lingering =
                        matches!(e, SubscriberCreateError::ExceedsMaxSupportedSubscribers);
                    (lingering, e)
                })
        })
        .map_err(|e| err(cause(e)))?;
        let listener = while_the_dead_linger::<S, _, _>(ctx, || {
            services.event.listener_builder().create().map_err(|e| {
                let lingering = matches!(e, ListenerCreateError::ExceedsMaxSupportedListeners);
                (lingering, e)
            })
        })
        .map_err(|e| err(cause(e)))?;
        let fd = S::listener_fd(&listener);
        Ok(Self {
            services,
            subscriber,
            listener,
            wait: ctx.settings.wait,
            fd,
        })
    }

    /// Senders connected.
    pub fn senders(&self) -> usize {
        self.services.pubsub.dynamic_config().number_of_publishers()
    }

    /// The next message, if one is waiting, still in shared memory.
    fn try_receive_sample(&self) -> Result<Option<Sample<S, T>>, TransferError> {
        self.subscriber
            .receive()
            .map_err(|e| TransferError::Receive {
                name: self.services.name.clone(),
                source: cause(e),
            })
    }

    /// The next message, if one is waiting.
    pub fn try_receive(&self) -> Result<Option<T>, TransferError> {
        Ok(self.try_receive_sample()?.map(|sample| *sample.payload()))
    }

    /// Sleeps until a notification arrives or monotonic time `deadline_ns`, whichever is first.
    fn block_until(&self, deadline_ns: u64) -> Result<(), TransferError> {
        let now = monotonic_ns();
        if now >= deadline_ns {
            return Ok(());
        }
        let wait = deadline_ns - now;
        let timeout = libc::timespec {
            tv_sec: (wait / 1_000_000_000) as libc::time_t,
            tv_nsec: (wait % 1_000_000_000) as libc::c_long,
        };
        let mut pfd = libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd and a valid timespec; a signal ends the poll early (EINTR),
        // which the caller's loop tolerates.
        let ready = unsafe { libc::ppoll(&mut pfd, 1, &timeout, std::ptr::null()) };
        if ready > 0 {
            // Consume the notifications, or the descriptor stays readable and polls spin.
            self.consume_notifications()?;
        }
        Ok(())
    }

    /// Takes every notification waiting on the listener.
    fn consume_notifications(&self) -> Result<(), TransferError> {
        self.listener
            .try_wait(|_| {})
            .map(|_| ())
            .map_err(|e| TransferError::Receive {
                name: self.services.name.clone(),
                source: cause(e),
            })
    }

    /// Waits for the next message until monotonic time `deadline_ns`; `None` when the deadline
    /// passed (or a stop was requested) first.
    ///
    /// A blocking wait polls the listener's descriptor with a nanosecond timeout: the sender's
    /// notification wakes it at once, the deadline within the timer slack. A hybrid wait spins
    /// the last [`HYBRID_SPIN_NS`] before the deadline.
    pub fn receive_until(&self, deadline_ns: u64) -> Result<Option<T>, TransferError> {
        self.receive_until_spinning_from(deadline_ns, deadline_ns.saturating_sub(HYBRID_SPIN_NS))
    }

    /// As [`Self::receive_until`], but a hybrid wait spins from `spin_from_ns` on (a moment the
    /// caller expects a message around) instead of shortly before the deadline.
    pub fn receive_until_spinning_from(
        &self,
        deadline_ns: u64,
        spin_from_ns: u64,
    ) -> Result<Option<T>, TransferError> {
        Ok(self
            .wait_for_sample(deadline_ns, spin_from_ns)?
            .map(|sample| *sample.payload()))
    }

    /// As [`Self::receive_until`], but `read` looks at the message where the sender wrote it,
    /// in shared memory, and only what it returns leaves the port: a receiver that needs a few
    /// fields of a large message does not pay for copying the rest across CPUs (a state sample
    /// is several cache lines: `etic bench latency`'s `1 field in place` row against `spin`).
    pub fn receive_in_place_until<R>(
        &self,
        deadline_ns: u64,
        read: impl FnOnce(&T) -> R,
    ) -> Result<Option<R>, TransferError> {
        Ok(self
            .wait_for_sample(deadline_ns, deadline_ns.saturating_sub(HYBRID_SPIN_NS))?
            .map(|sample| read(sample.payload())))
    }

    /// Waits for the next message as [`Self::receive_until_spinning_from`] and hands it over
    /// still loaned from shared memory.
    fn wait_for_sample(
        &self,
        deadline_ns: u64,
        spin_from_ns: u64,
    ) -> Result<Option<Sample<S, T>>, TransferError> {
        // While spinning, poll a burst of times between two clock reads: on this VM a clock read
        // costs more than a poll of an empty queue.
        let mut spinning = self.wait == WaitStrategy::Spin;
        loop {
            let polls = if spinning { SPIN_BURST } else { 1 };
            // No spin hint between polls: on many x86 CPUs a `pause` takes a large share of a
            // spinning hop (`etic bench latency`), and the poll itself already waits on the cache
            // line.
            for _ in 0..polls {
                if let Some(sample) = self.try_receive_sample()? {
                    return Ok(Some(sample));
                }
            }
            let now = monotonic_ns();
            if now >= deadline_ns || stop_requested() {
                return Ok(None);
            }
            spinning = match self.wait {
                WaitStrategy::Spin => true,
                WaitStrategy::Hybrid => now >= spin_from_ns,
                WaitStrategy::Block => false,
            };
            if spinning {
                continue;
            }
            // iceoryx2 0.10's listener can be left marked as notified with nothing in its
            // socket: a notification that lands between `try_wait`'s reset of the mark and its
            // draining of the socket is drained unseen, and every later notification, finding
            // the mark set, sends nothing. A sleep would then last to its deadline, and every
            // later one too (seen: state hops of 50 ms for the rest of a run, most often with two
            // senders notifying at the same instant). Taking the notifications before each sleep
            // clears the mark, and a message whose notification it took is caught by a last
            // look at the queue.
            self.consume_notifications()?;
            if let Some(sample) = self.try_receive_sample()? {
                return Ok(Some(sample));
            }
            // Sleep toward the deadline, or toward the spin window if that comes first, and at
            // least every 50 ms to see a stop request.
            let until = match self.wait {
                WaitStrategy::Hybrid => deadline_ns.min(spin_from_ns),
                _ => deadline_ns,
            };
            self.block_until(until.min(now + 50_000_000))?;
        }
    }
}

/// Waits until monotonic time `target_ns` as precisely as the strategy allows: an absolute sleep
/// (block), a spin (spin), or an absolute sleep to shortly before and a spin for the rest (hybrid).
pub fn wait_precisely_until(target_ns: u64, wait: WaitStrategy) {
    match wait {
        WaitStrategy::Block => sleep_until_ns(target_ns),
        WaitStrategy::Spin => spin_until_ns(target_ns),
        WaitStrategy::Hybrid => {
            sleep_until_ns(target_ns.saturating_sub(HYBRID_SPIN_NS));
            spin_until_ns(target_ns);
        }
    }
}

/// Removes the run's iceoryx2 domain segment (a node counter iceoryx2 keeps per prefix and never
/// deletes) once no node of the run is left, alive or dead, so a finished run leaves nothing in
/// /dev/shm. Returns whether it was removed.
pub fn remove_domain_if_unused<S: LoopService>(ctx: &RunContext) -> bool {
    let mut nodes = 0usize;
    let listed = Node::<S>::list(&ctx.config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    });
    if listed.is_err() || nodes > 0 {
        return false;
    }
    // SAFETY: the domain is this run's own prefix and no node of it exists any more, so no
    // process uses the segment.
    unsafe { iceoryx2::testing::remove_global_mgmt_segment::<S>(&ctx.config) }.unwrap_or(false)
}

/// A channel's message faults on the wall clock: each message offered goes through the
/// channel's [`ReleaseQueue`](etic_spec::faults::ReleaseQueue) (dropped, delayed, duplicated or
/// held back behind the next), and what it releases waits here for its wall instant. The roles'
/// faulty sending ends and the bridge's network hop both send through one.
#[derive(Debug)]
pub struct WallFaults<T> {
    /// What the faults release and when (model time); `None` without faults.
    queue: Option<etic_spec::faults::ReleaseQueue<T>>,
    /// Released messages waiting for their wall instant [ns].
    waiting: Vec<(u64, T)>,
}

impl<T: Copy> WallFaults<T> {
    /// The faults of `channel` under `spec` (none: every message goes as sent).
    pub fn new(
        channel: etic_spec::faults::Channel,
        spec: Option<etic_spec::faults::FaultSpec>,
    ) -> Self {
        Self {
            queue: spec.map(|spec| etic_spec::faults::ReleaseQueue::new(channel, Some(spec))),
            waiting: Vec::new(),
        }
    }

    /// Whether the channel has faults at all.
    pub fn is_active(&self) -> bool {
        self.queue.is_some()
    }

    /// Offers `value` (message number `message`, model time `t`), sent now by `clock`: what
    /// the faults release waits for its instant ([`Self::take_due`]). Without faults, nothing.
    pub fn offer(&mut self, value: T, message: u64, t: f64, clock: &super::clock::ModelClock) {
        let Some(queue) = self.queue.as_mut() else {
            return;
        };
        let sent_at = clock.model_at(monotonic_ns());
        for released in queue.offer(value, message, t, sent_at) {
            self.waiting
                .push((clock.wall_ns_at(released.at), released.value));
        }
    }

    /// The waiting messages whose instant has come by `now_ns`, in release order.
    pub fn take_due(&mut self, now_ns: u64) -> Vec<T> {
        if self.waiting.is_empty() {
            return Vec::new();
        }
        self.waiting.sort_by_key(|(at, _)| *at);
        let due = self.waiting.partition_point(|(at, _)| *at <= now_ns);
        self.waiting.drain(..due).map(|(_, v)| v).collect()
    }

    /// When the next waiting message is due.
    pub fn next_release(&self) -> Option<u64> {
        self.waiting.iter().map(|(at, _)| *at).min()
    }

    /// Every fault injected so far.
    pub fn log(&self) -> &[etic_spec::faults::FaultRecord] {
        self.queue.as_ref().map_or(&[], |q| q.log())
    }
}

/// A sending end with message faults: each message goes through the channel's
/// [`WallFaults`] and is sent at once, later, twice, after the next one, or not at all. Without
/// a fault plan for the channel it sends directly.
pub struct FaultyOutbox<S: Service, T: Debug + ZeroCopySend + Copy + 'static> {
    outbox: Outbox<S, T>,
    faults: WallFaults<T>,
}

impl<S: Service, T: Debug + ZeroCopySend + Copy + 'static> FaultyOutbox<S, T> {
    /// Wraps `outbox`; `spec` is the plan for `channel`, if any.
    pub fn new(
        outbox: Outbox<S, T>,
        channel: etic_spec::faults::Channel,
        spec: Option<etic_spec::faults::FaultSpec>,
    ) -> Self {
        Self {
            outbox,
            faults: WallFaults::new(channel, spec),
        }
    }

    /// The plain outbox.
    pub fn outbox(&self) -> &Outbox<S, T> {
        &self.outbox
    }

    /// Sends `value` (message number `message`, model time `t`) through the faults; a delay is
    /// measured on `clock` from now. `stamp` sets the send stamp just before the message really
    /// goes.
    pub fn send(
        &mut self,
        value: T,
        message: u64,
        t: f64,
        clock: &super::clock::ModelClock,
        stamp: impl Fn(&mut T),
    ) -> Result<(), TransferError> {
        if !self.faults.is_active() {
            let mut v = value;
            stamp(&mut v);
            return self.outbox.send(v);
        }
        self.faults.offer(value, message, t, clock);
        self.flush(stamp)
    }

    /// Sends every delayed message whose time has come, in order.
    pub fn flush(&mut self, stamp: impl Fn(&mut T)) -> Result<(), TransferError> {
        for mut v in self.faults.take_due(monotonic_ns()) {
            stamp(&mut v);
            self.outbox.send(v)?;
        }
        Ok(())
    }

    /// When the next delayed message is due.
    pub fn next_release(&self) -> Option<u64> {
        self.faults.next_release()
    }

    /// Ends the channel: the delayed messages still held go out at their release times, then
    /// `end` (never faulted), each stamped by `stamp` as it goes; then waits, up to
    /// `timeout_ns`, for the receivers to read it and leave, so it is not lost with this port.
    pub fn close_with(
        &mut self,
        mut end: T,
        node: &Node<S>,
        timeout_ns: u64,
        stamp: impl Fn(&mut T),
    ) {
        while let Some(release) = self.next_release() {
            crate::ipc::clock::sleep_until_ns(release);
            if self.flush(&stamp).is_err() {
                break;
            }
        }
        stamp(&mut end);
        if self.outbox.send(end).is_ok() {
            self.outbox.wait_for_receivers_to_leave(node, timeout_ns);
        }
    }

    /// Every fault injected so far.
    pub fn log(&self) -> &[etic_spec::faults::FaultRecord] {
        self.faults.log()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::run::resource_prefix;

    fn test_context(args: &[&str]) -> RunContext {
        RunContext::from_flags(args).unwrap()
    }

    fn context(id: &str) -> RunContext {
        test_context(&["--run-id", id])
    }

    fn shm_files(ctx: &RunContext) -> Vec<String> {
        let prefix = resource_prefix(&ctx.settings.run_id);
        std::fs::read_dir("/dev/shm")
            .unwrap()
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with(&prefix))
            .collect()
    }

    #[test]
    fn a_finished_run_leaves_no_domain_segment() {
        let ctx = context(&format!("dom{}", std::process::id()));
        {
            let node = create_node::<ipc::Service>(&ctx, "etic-test-node").unwrap();
            let _out =
                Outbox::<ipc::Service, u64>::open(&node, &ctx, "x", ChannelQos::queue(4)).unwrap();
            assert!(!shm_files(&ctx).is_empty());
            assert!(
                !remove_domain_if_unused::<ipc::Service>(&ctx),
                "a node is alive"
            );
        }
        assert!(remove_domain_if_unused::<ipc::Service>(&ctx));
        assert!(shm_files(&ctx).is_empty(), "{:?}", shm_files(&ctx));
    }

    /// Two hosts that one machine plays are two domains: a channel opened on host a is not
    /// there for host b, which opens its own under the same service name, and neither's
    /// messages reach the other; on one host two nodes meet as always. Every file of either
    /// domain starts with the run's prefix, so the launcher's cleanup of the run covers both.
    #[test]
    fn two_hosts_of_one_run_do_not_see_each_others_channels() {
        use crate::ipc::run::HostTag;
        let ctx = context(&format!("hosts{}", std::process::id()));
        let on = |tag: &str| ctx.clone().on_host(Some(HostTag::new(tag).unwrap()));
        let (a, b) = (on("a"), on("b"));
        let qos = ChannelQos::queue(4);
        let node_a = create_node::<ipc::Service>(&a, "etic-host-a").unwrap();
        let out_a = Outbox::<ipc::Service, u64>::open(&node_a, &a, "x", qos).unwrap();
        let node_a2 = create_node::<ipc::Service>(&a, "etic-host-a2").unwrap();
        let in_a = Inbox::<ipc::Service, u64>::open(&node_a2, &a, "x", qos).unwrap();
        let node_b = create_node::<ipc::Service>(&b, "etic-host-b").unwrap();
        let in_b = Inbox::<ipc::Service, u64>::open(&node_b, &b, "x", qos).unwrap();
        assert_eq!(
            out_a.receivers(),
            1,
            "host b's inbox joined host a's channel"
        );
        out_a.send(7).unwrap();
        assert_eq!(
            in_a.receive_until(monotonic_ns() + 1_000_000_000).unwrap(),
            Some(7)
        );
        assert_eq!(in_b.try_receive().unwrap(), None);
        assert!(a
            .config
            .global
            .prefix
            .as_string()
            .to_string()
            .starts_with(&resource_prefix(&ctx.settings.run_id)));
        assert_ne!(a.config.global.prefix, b.config.global.prefix);
        assert!(!shm_files(&ctx).is_empty());
        drop((out_a, in_a, in_b, node_a, node_a2, node_b));
        assert!(remove_domain_if_unused::<ipc::Service>(&a));
        assert!(remove_domain_if_unused::<ipc::Service>(&b));
        assert!(shm_files(&ctx).is_empty(), "{:?}", shm_files(&ctx));
        for bad in ["", "A", "a-b", "toolonghost"] {
            let e = HostTag::new(bad).unwrap_err().to_string();
            assert!(
                e.contains("expected 1 to 8 lowercase letters and digits"),
                "{e}"
            );
        }
    }

    /// Both ends of one channel (a queue of 4) of a fresh run named `tag`, on one node.
    fn loopback<S: LoopService, T: Debug + ZeroCopySend + Copy + 'static>(
        tag: &str,
    ) -> (RunContext, Node<S>, Outbox<S, T>, Inbox<S, T>) {
        let ctx = context(&format!("{tag}{}", std::process::id()));
        let node = create_node::<S>(&ctx, "etic-loopback").unwrap();
        let qos = ChannelQos::queue(4);
        let out = Outbox::<S, T>::open(&node, &ctx, "x", qos).unwrap();
        let inbox = Inbox::<S, T>::open(&node, &ctx, "x", qos).unwrap();
        (ctx, node, out, inbox)
    }

    /// The loan taken ahead of each send (and written with the previous value) must never leak
    /// into what is received: every value arrives once, in order, including after the queue was
    /// filled to its depth.
    fn each_value_arrives_once_in_order_with_the_loan_taken_ahead<S: LoopService>(tag: &str) {
        let (ctx, node, out, inbox) = loopback::<S, u64>(&format!("ord{tag}"));
        for i in 0..100u64 {
            out.send(i).unwrap();
            assert_eq!(inbox.try_receive().unwrap(), Some(i));
        }
        for i in 100..104u64 {
            out.send(i).unwrap();
        }
        for i in 100..104u64 {
            assert_eq!(inbox.receive_until(u64::MAX).unwrap(), Some(i));
        }
        assert_eq!(inbox.try_receive().unwrap(), None);
        drop((out, inbox, node));
        remove_domain_if_unused::<S>(&ctx);
    }

    #[test]
    fn each_value_arrives_once_in_order_with_the_loan_taken_ahead_ipc() {
        each_value_arrives_once_in_order_with_the_loan_taken_ahead::<ipc::Service>("i");
    }

    #[test]
    fn each_value_arrives_once_in_order_with_the_loan_taken_ahead_local() {
        each_value_arrives_once_in_order_with_the_loan_taken_ahead::<local::Service>("l");
    }

    fn a_template_send_carries_the_template_with_only_the_update_applied<S: LoopService>(
        tag: &str,
    ) {
        let (ctx, node, out, inbox) = loopback::<S, [u64; 8]>(&format!("tpl{tag}"));
        let out = TemplateOutbox::new(out, [7; 8]);
        // The first send finds a loan not yet written; later ones one written ahead. The update
        // of one message never shows in the next.
        for i in 0..10u64 {
            out.send(|m| m[i as usize % 8] = i).unwrap();
            let mut expected = [7; 8];
            expected[i as usize % 8] = i;
            assert_eq!(inbox.try_receive().unwrap(), Some(expected));
        }
        assert_eq!(out.outbox().receivers(), 1);
        drop((out, inbox, node));
        remove_domain_if_unused::<S>(&ctx);
    }

    #[test]
    fn a_template_send_carries_the_template_with_only_the_update_applied_ipc() {
        a_template_send_carries_the_template_with_only_the_update_applied::<ipc::Service>("i");
    }

    #[test]
    fn a_template_send_carries_the_template_with_only_the_update_applied_local() {
        a_template_send_carries_the_template_with_only_the_update_applied::<local::Service>("l");
    }

    fn an_in_place_read_sees_each_message_once_and_returns_none_at_the_deadline<S: LoopService>(
        tag: &str,
    ) {
        let (ctx, node, out, inbox) = loopback::<S, [u64; 8]>(&format!("inp{tag}"));
        for i in 0..10u64 {
            out.send([i; 8]).unwrap();
            let read = inbox.receive_in_place_until(u64::MAX, |m| m[0] + m[7]);
            assert_eq!(read.unwrap(), Some(2 * i));
        }
        // Nothing is waiting: a deadline already past returns at once, and read is not called.
        let read = inbox.receive_in_place_until(monotonic_ns(), |_| unreachable!());
        assert_eq!(read.unwrap(), None::<()>);
        drop((out, inbox, node));
        remove_domain_if_unused::<S>(&ctx);
    }

    #[test]
    fn an_in_place_read_sees_each_message_once_and_returns_none_at_the_deadline_ipc() {
        an_in_place_read_sees_each_message_once_and_returns_none_at_the_deadline::<ipc::Service>(
            "i",
        );
    }

    #[test]
    fn an_in_place_read_sees_each_message_once_and_returns_none_at_the_deadline_local() {
        an_in_place_read_sees_each_message_once_and_returns_none_at_the_deadline::<local::Service>(
            "l",
        );
    }

    /// Every wait strategy returns a message another process-like peer (a thread with its own
    /// node) sends while it waits, and returns `None` no earlier than the deadline when nothing
    /// comes. Only ordering is asserted, never how quickly: the suite runs on 2 busy cores.
    fn each_wait_strategy_receives_and_honours_its_deadline(wait: WaitStrategy) {
        let tag = &wait.as_str()[..2];
        let ctx = test_context(&[
            "--run-id",
            &format!("wt{tag}{}", std::process::id()),
            "--wait",
            wait.as_str(),
        ]);
        let node = create_node::<ipc::Service>(&ctx, "etic-wait-rx").unwrap();
        let qos = ChannelQos::queue(4);
        let inbox = Inbox::<ipc::Service, u64>::open(&node, &ctx, "w", qos).unwrap();
        let deadline = monotonic_ns() + 20_000_000;
        assert_eq!(inbox.receive_until(deadline).unwrap(), None);
        assert!(monotonic_ns() >= deadline, "returned before its deadline");
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (go_tx, go_rx) = std::sync::mpsc::channel::<()>();
        let peer_ctx = ctx.clone();
        let sender = std::thread::spawn(move || {
            let node = create_node::<ipc::Service>(&peer_ctx, "etic-wait-tx").unwrap();
            let out = Outbox::<ipc::Service, u64>::open(&node, &peer_ctx, "w", qos).unwrap();
            ready_tx.send(()).unwrap();
            // Sent as the receiver starts to wait (or just before): either way the wait returns it.
            go_rx.recv().unwrap();
            out.send(42).unwrap();
            // Kept open until the message is taken: a gone sender's samples go with it.
            go_rx.recv().ok();
        });
        ready_rx.recv().unwrap();
        go_tx.send(()).unwrap();
        let got = inbox
            .receive_until(monotonic_ns() + 30_000_000_000)
            .unwrap();
        drop(go_tx);
        sender.join().unwrap();
        assert_eq!(got, Some(42), "{wait:?} missed the message");
        drop((inbox, node));
        assert!(remove_domain_if_unused::<ipc::Service>(&ctx));
        assert!(shm_files(&ctx).is_empty(), "{:?}", shm_files(&ctx));
    }

    /// Two senders notifying at once (two plants publishing the same step) used to leave the
    /// receiver's listener marked as notified with nothing in its socket, after which no
    /// notification woke it and every wait ran to its 50 ms cap (iceoryx2 0.10; see
    /// `wait_for_sample`). The race that leads there is a window of a few microseconds, too
    /// rare to meet on demand, so the test puts the listener in that state itself: a message
    /// is taken from the queue and its notification read straight off the listener's socket,
    /// which leaves the mark set. Then, once the receiver is asleep, a message is sent. A wait
    /// that clears the mark before it sleeps wakes for it; one that does not sleeps to the cap.
    /// The verdict is on the median of the rounds, so a host stall in one round (CI met 48 ms)
    /// does not decide it: the bug makes every round last about 50 ms, a wake-up here takes
    /// about 0.1 ms.
    #[test]
    fn a_listener_left_marked_without_a_notification_still_wakes_the_receiver() {
        const ROUNDS: usize = 9;
        let ctx = test_context(&[
            "--run-id",
            &format!("mark{}", std::process::id()),
            "--wait",
            "block",
        ]);
        let node = create_node::<ipc::Service>(&ctx, "etic-mark-rx").unwrap();
        let qos = ChannelQos::queue(16);
        let inbox = Inbox::<ipc::Service, u64>::open(&node, &ctx, "mark", qos).unwrap();
        let (send_tx, send_rx) = std::sync::mpsc::channel::<u64>();
        let (sent_tx, sent_rx) = std::sync::mpsc::channel::<u64>();
        let sender = {
            let ctx = ctx.clone();
            std::thread::spawn(move || {
                let node = create_node::<ipc::Service>(&ctx, "etic-mark-tx").unwrap();
                let out = Outbox::<ipc::Service, u64>::open(&node, &ctx, "mark", qos).unwrap();
                while let Ok(value) = send_rx.recv() {
                    out.send(value).unwrap();
                    sent_tx.send(monotonic_ns()).unwrap();
                }
            })
        };
        let receiver_tid = unsafe { libc::gettid() };
        let mut wake_ups = Vec::with_capacity(ROUNDS);
        for round in 0..ROUNDS as u64 {
            // The mark set, the socket empty: the state the race leaves behind.
            send_tx.send(round * 2).unwrap();
            sent_rx.recv().unwrap();
            let deadline = monotonic_ns() + 5_000_000_000;
            while inbox.try_receive().unwrap().is_none() {
                assert!(monotonic_ns() < deadline, "the first message never came");
            }
            // A send either writes to the socket and sets the mark, or finds the mark set and
            // writes nothing (a receiver that never clears it), so with the socket emptied the
            // mark is set and the socket empty either way.
            let mut byte = [0u8; 64];
            // SAFETY: a valid descriptor and buffer; MSG_DONTWAIT keeps it from blocking.
            while unsafe {
                libc::recv(
                    inbox.fd,
                    byte.as_mut_ptr().cast(),
                    byte.len(),
                    libc::MSG_DONTWAIT,
                )
            } > 0
            {}
            // The second message goes once this thread sleeps in its wait, seen in /proc.
            let watcher = {
                let send_tx = send_tx.clone();
                std::thread::spawn(move || {
                    let deadline = monotonic_ns() + 5_000_000_000;
                    while !thread_is_asleep(receiver_tid) {
                        assert!(monotonic_ns() < deadline, "the receiver never slept");
                        std::thread::yield_now();
                    }
                    send_tx.send(round * 2 + 1).unwrap();
                })
            };
            let got = inbox.receive_until(monotonic_ns() + 5_000_000_000).unwrap();
            let received = monotonic_ns();
            watcher.join().unwrap();
            let sent = sent_rx.recv().unwrap();
            assert_eq!(got, Some(round * 2 + 1));
            wake_ups.push(received.saturating_sub(sent));
        }
        drop(send_tx);
        sender.join().unwrap();
        // Cleaned up before the verdict, so a failure leaves nothing in /dev/shm.
        drop((inbox, node));
        remove_domain_if_unused::<ipc::Service>(&ctx);
        wake_ups.sort_unstable();
        let median = wake_ups[ROUNDS / 2];
        assert!(
            median < 25_000_000,
            "the median wake-up took {} us (all: {:?} us): the receiver sleeps to the cap",
            median / 1_000,
            wake_ups.iter().map(|ns| ns / 1_000).collect::<Vec<_>>()
        );
    }

    /// Whether thread `tid` of this process is in an interruptible sleep.
    fn thread_is_asleep(tid: i32) -> bool {
        std::fs::read_to_string(format!("/proc/self/task/{tid}/stat"))
            .ok()
            .and_then(|stat| {
                // The state follows the command name, which is in parentheses and may hold spaces.
                let after_name = &stat[stat.rfind(')')? + 1..];
                after_name
                    .split_whitespace()
                    .next()
                    .map(|state| state == "S")
            })
            .unwrap_or(false)
    }

    #[test]
    fn a_blocking_wait_receives_and_honours_its_deadline() {
        each_wait_strategy_receives_and_honours_its_deadline(WaitStrategy::Block);
    }

    #[test]
    fn a_spinning_wait_receives_and_honours_its_deadline() {
        each_wait_strategy_receives_and_honours_its_deadline(WaitStrategy::Spin);
    }

    #[test]
    fn a_hybrid_wait_receives_and_honours_its_deadline() {
        each_wait_strategy_receives_and_honours_its_deadline(WaitStrategy::Hybrid);
    }

    #[test]
    fn a_transport_error_keeps_iceoryx2s_error_as_its_source() {
        use std::error::Error as _;
        let ctx = context(&format!("src{}", std::process::id()));
        // iceoryx2 refuses a node name this long; the refusal travels as the source.
        let too_long = "n".repeat(4096);
        let Err(e) = create_node::<local::Service>(&ctx, &too_long) else {
            panic!("a 4096-byte node name was accepted");
        };
        assert!(matches!(e, ConnectError::Node { .. }), "{e:?}");
        let source = e.source().expect("the cause is kept");
        let text = crate::causes::with_causes(&e);
        assert!(text.starts_with("cannot create node nnn"), "{text}");
        assert!(text.ends_with(&source.to_string()), "{text}");
        assert!(text.len() > e.to_string().len() + 2, "{text}");
    }

    /// The real sending end applies the release queue: what arrives is what the queue released
    /// (drops gone, duplicates twice), each delayed message no earlier than its release, and the
    /// fault log is the queue's.
    fn a_faulty_outbox_delivers_what_its_faults_release<S: LoopService>(tag: &str) {
        use etic_spec::faults::{Channel, FaultPlan};
        // A queue deep enough for every message: this one thread sends and receives.
        let ctx = context(&format!("fo{tag}{}", std::process::id()));
        let node = create_node::<S>(&ctx, "etic-faulty").unwrap();
        let out = Outbox::<S, u64>::open(&node, &ctx, "x", ChannelQos::queue(64)).unwrap();
        let inbox = Inbox::<S, u64>::open(&node, &ctx, "x", ChannelQos::queue(64)).unwrap();
        let plan =
            FaultPlan::parse(&["snapshot:delay=1.0,drop=0.2,dup=0.3,seed=5".to_string()]).unwrap();
        let mut out = FaultyOutbox::new(out, Channel::Snapshot, plan.snapshot);
        // At speed 1000, a model second is a wall millisecond.
        let clock = super::super::clock::ModelClock {
            epoch_ns: monotonic_ns(),
            speed: 1000.0,
        };
        let (mut received, mut sent_ns) = (Vec::new(), Vec::new());
        for k in 1..=20u64 {
            sent_ns.push(monotonic_ns());
            out.send(k, k, clock.now(), &clock, |_| {}).unwrap();
            while let Some(v) = inbox.try_receive().unwrap() {
                received.push((v, monotonic_ns()));
            }
        }
        let give_up = monotonic_ns() + 10_000_000_000;
        while out.next_release().is_some() && monotonic_ns() < give_up {
            out.flush(|_| {}).unwrap();
            while let Some(v) = inbox.try_receive().unwrap() {
                received.push((v, monotonic_ns()));
            }
        }
        while let Some(v) = inbox.try_receive().unwrap() {
            received.push((v, monotonic_ns()));
        }
        let log = out.log();
        let dropped = log.iter().filter(|r| r.decision.dropped).count();
        let duplicated = log.iter().filter(|r| r.decision.duplicated).count();
        assert_eq!(received.len(), 20 - dropped + duplicated, "{received:?}");
        assert!(dropped > 0 && duplicated > 0, "seed 5 draws both: {log:?}");
        for (v, at) in &received {
            // 1 model s of delay at speed 1000: at least 1 ms after it was sent.
            assert!(
                *at >= sent_ns[*v as usize - 1] + 1_000_000,
                "message {v} early"
            );
            assert!(!log.iter().any(|r| r.message == *v && r.decision.dropped));
        }
        drop((out, inbox, node));
        remove_domain_if_unused::<S>(&ctx);
    }

    #[test]
    fn a_faulty_outbox_delivers_what_its_faults_release_ipc() {
        a_faulty_outbox_delivers_what_its_faults_release::<ipc::Service>("i");
    }

    #[test]
    fn a_faulty_outbox_delivers_what_its_faults_release_local() {
        a_faulty_outbox_delivers_what_its_faults_release::<local::Service>("l");
    }

    /// A service made the way a process of wire protocol `version` would (`None`: version 1,
    /// which had no protocol attribute), with this run's scenario attributes.
    fn service_of_version<T: Debug + ZeroCopySend + 'static>(
        node: &Node<local::Service>,
        ctx: &RunContext,
        version: Option<&str>,
    ) -> PubSubFactory<local::Service, T, ()> {
        use iceoryx2::service::attribute::{AttributeSpecifier, AttributeValue};
        let mut attributes = AttributeSpecifier::new();
        for (key, value) in service_attributes(ctx) {
            let value = if key == PROTOCOL_KEY {
                match version {
                    Some(v) => v.to_string(),
                    None => continue,
                }
            } else {
                value
            };
            attributes = attributes
                .define(
                    &AttributeKey::new(key.as_bytes()).unwrap(),
                    &AttributeValue::new(value.as_bytes()).unwrap(),
                )
                .unwrap();
        }
        node.service_builder(&ServiceName::new(&ctx.service_name("x")).unwrap())
            .publish_subscribe::<T>()
            .create_with_attributes(&attributes)
            .unwrap()
    }

    #[test]
    fn a_process_of_another_protocol_version_is_refused_naming_both() {
        for (version, theirs) in [(None, 1), (Some("7"), 7), (Some("two"), 0)] {
            let ctx = context(&format!("ver{}{theirs}", std::process::id()));
            let node = create_node::<local::Service>(&ctx, "etic-old").unwrap();
            let _old = service_of_version::<u64>(&node, &ctx, version);
            let refused =
                Inbox::<local::Service, u64>::open(&node, &ctx, "x", ChannelQos::queue(4));
            match refused {
                Err(e @ ConnectError::ProtocolMismatch { .. }) => {
                    let text = e.to_string();
                    assert!(
                        text.contains(&format!("speaks etic wire protocol {theirs}, this process speaks {PROTOCOL_VERSION}")),
                        "{text}"
                    );
                    assert!(text.contains(&ctx.service_name("x")), "{text}");
                }
                Err(e) => panic!("wrong error: {e}"),
                Ok(_) => panic!("a service of version {version:?} was accepted"),
            }
        }
        // Its own version it takes: the check passes and opening goes on.
        let ctx = context(&format!("ver{}ok", std::process::id()));
        let node = create_node::<local::Service>(&ctx, "etic-new").unwrap();
        let name = ServiceName::new(&ctx.service_name("x")).unwrap();
        let _ours = service_of_version::<u64>(&node, &ctx, Some(&PROTOCOL_VERSION.to_string()));
        assert!(check_protocol::<local::Service>(&ctx, "x", &name).is_ok());
    }

    #[test]
    fn a_service_of_another_payload_is_refused_naming_both() {
        // A process of this version whose payload type differs (a plant of the user's own with
        // a field too many would differ in size).
        let ctx = context(&format!("pay{}", std::process::id()));
        let node = create_node::<local::Service>(&ctx, "etic-other").unwrap();
        let version = PROTOCOL_VERSION.to_string();
        let _theirs = service_of_version::<u32>(&node, &ctx, Some(&version));
        match Inbox::<local::Service, u64>::open(&node, &ctx, "x", ChannelQos::queue(4)) {
            Err(e @ ConnectError::PayloadMismatch { .. }) => {
                let text = e.to_string();
                assert!(
                    text.contains(
                        "carries u32 of 4 bytes, this process's payload is u64 of 8 bytes"
                    ),
                    "{text}"
                );
            }
            Err(e) => panic!("wrong error: {e}"),
            Ok(_) => panic!("a service of another payload was accepted"),
        }
    }

    #[test]
    fn a_different_scenario_is_refused_naming_both() {
        let ctx = context(&format!("ref{}", std::process::id()));
        let mut other = ctx.clone();
        other.fingerprint.push_str(" changed");
        let node = create_node::<local::Service>(&ctx, "etic-a").unwrap();
        let _a =
            Outbox::<local::Service, u64>::open(&node, &ctx, "x", ChannelQos::queue(4)).unwrap();
        let node_b = create_node::<local::Service>(&other, "etic-b").unwrap();
        let refused =
            Inbox::<local::Service, u64>::open(&node_b, &other, "x", ChannelQos::queue(4));
        match refused {
            Err(ConnectError::ScenarioMismatch { ours, theirs }) => {
                assert!(ours.ends_with(" changed]"), "{ours}");
                assert!(
                    theirs.ends_with(&format!("[{}]", ctx.fingerprint)),
                    "{theirs}"
                );
                assert!(theirs.starts_with("etm1: a = 0.294"), "{theirs}");
            }
            Err(e) => panic!("wrong error: {e}"),
            Ok(_) => panic!("a different scenario was accepted"),
        }
    }
}
