//! `etic-bench latency`: one-way latency of a hop, side by side in one run: the shared-memory
//! floor (two threads ping-ponging an atomic), bare iceoryx2 publish/subscribe carrying etic's own
//! state sample, etic's port layer with each wait strategy, and a Unix-domain socket.
//!
//! Every transport is measured twice between two threads pinned to two distinct CPUs, started on
//! a barrier, after 1000 round trips of warm-up:
//! - per round trip: each round trip timed on its own, half of it recorded (percentiles; the two
//!   clock reads of each round trip are inside the figure);
//! - as one batch: N round trips timed together, divided by 2N (the mean one-way hop, with no clock
//!   read inside; this is how iceoryx2's own `benchmark-publish-subscribe` reports its figure).
//!
//! The CPUs each thread was seen on (sampled at the start and the end of each measurement) are
//! reported beside the figures: a hop measured on one shared CPU shows the scheduler tick, not the
//! transport.

use crate::stop::{spin_for, Stopped};
use anyhow::{Context, Result};
use clap::Parser as _;
use etic_common::ipc::clock::{allowed_cpus, cpu_list, monotonic_ns, pin_to_cpu, CpusSeen};
use etic_common::ipc::latency::{LatencyHistogram, LatencySummary};
use etic_common::ipc::ports::{create_node, ChannelQos, Inbox, Outbox, TemplateOutbox, STATE_QOS};
use etic_common::ipc::run::{RunArgs, RunContext, WaitStrategy};
use etic_common::ipc::wire::StateSample;
use etic_spec::scenario::ScenarioArgs;
use iceoryx2::prelude::*;
use serde::Serialize;
use std::io::{IsTerminal as _, Read, Write};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Barrier;

const WARM_UP: usize = 1000;

/// Flags of `etic-bench latency`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Round trips per measurement of each spinning transport (the blocking ones use a fifth).
    #[arg(long, allow_hyphen_values = true, default_value_t = 50_000)]
    round_trips: usize,
    /// Measure every transport (and iceoryx2's own benchmark) this many times, interleaved, and
    /// report medians of the rounds' means and the percentiles of all rounds together: on a
    /// shared VM a figure drifts from one minute to the next (docs/benchmarks.md, "One hop"),
    /// and interleaving puts that drift on every row alike.
    #[arg(
        long,
        allow_hyphen_values = true,
        default_value_t = 1,
        value_name = "N"
    )]
    rounds: usize,
    /// The two CPUs the ping and the pong threads are pinned to, as indices into the CPUs this
    /// process may run on (0 is the first allowed CPU); distinct for the spinning transports.
    #[arg(
        long,
        allow_hyphen_values = true,
        default_value = "0,1",
        value_name = "A,B"
    )]
    cpu: String,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
    /// Write the latency-against-percentile curves of every transport into DIR (latency.svg and
    /// latency.png).
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<std::path::PathBuf>,
    /// Measure only these transports, comma separated (default: all, in this order).
    #[arg(long, value_enum, value_delimiter = ',', value_name = "T,..")]
    transport: Vec<Transport>,
    /// Prefix of the run ids, so of every shared-memory and iceoryx2 file of this run (letters,
    /// digits, - and _; at most 24) [default: a random one].
    #[arg(long, value_name = "PREFIX")]
    run_id_prefix: Option<String>,
    /// iceoryx2's own `benchmark-publish-subscribe` (built from iceoryx2's repository), run
    /// after the rows with the same payload size, CPUs and round trips: its mean one-way hop is
    /// the reference the port layer is held to (at most 1.2x, in place).
    #[arg(long, value_name = "PATH")]
    iceoryx2_benchmark: Option<std::path::PathBuf>,
}

/// A transport the benchmark measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Transport {
    /// Two threads ping-ponging an atomic: the floor of any shared-memory hop.
    Floor,
    /// Bare iceoryx2 publish/subscribe, busy polling, measured as iceoryx2 measures itself (the
    /// payload is neither written nor read inside the hop).
    Iceoryx2,
    /// The same, but each side writes the payload into its sample inside the hop and the
    /// receiver reads it out, as any real use (and etic's ports) must.
    Iceoryx2Payload,
    /// etic's port layer, spin wait.
    Spin,
    /// etic's port layer, spin wait, each side taking the message where it lies
    /// (`receive_in_place_until`) without reading it and replying with a sample written ahead
    /// (`TemplateOutbox`): the work iceoryx2's own benchmark and [`Transport::Iceoryx2`] do, so
    /// the three compare the port layer's own cost.
    SpinUntouched,
    /// The same, each side reading the message's sequence number in place and setting it in its
    /// reply: the least a receiver and a sender that use the message at all must do.
    SpinInPlace,
    /// As [`Transport::SpinInPlace`], over a channel with the loop's state-channel queue and
    /// history (256 and 128 samples): what the deeper queue the loop needs costs a hop.
    SpinStateQos,
    /// etic's port layer, hybrid wait.
    Hybrid,
    /// etic's port layer, block wait.
    Block,
    /// A Unix-domain socket pair, blocking.
    Socket,
}

impl Transport {
    const ALL: [Transport; 10] = [
        Transport::Floor,
        Transport::Iceoryx2,
        Transport::Iceoryx2Payload,
        Transport::Spin,
        Transport::SpinUntouched,
        Transport::SpinInPlace,
        Transport::SpinStateQos,
        Transport::Hybrid,
        Transport::Block,
        Transport::Socket,
    ];

    fn title(self) -> &'static str {
        match self {
            Transport::Floor => "floor: atomic ping-pong, 2 threads",
            Transport::Iceoryx2 => "iceoryx2 pub/sub, busy poll",
            Transport::Iceoryx2Payload => "iceoryx2, payload written + read",
            Transport::Spin => "etic ports, spin",
            Transport::SpinUntouched => "etic ports, spin, payload untouched",
            Transport::SpinInPlace => "etic ports, spin, 1 field in place",
            Transport::SpinStateQos => "etic ports, 1 field, state queue",
            Transport::Hybrid => "etic ports, hybrid",
            Transport::Block => "etic ports, block",
            Transport::Socket => "unix socket pair, blocking",
        }
    }

    /// Both sides busy-wait (at least part of the time), so they need a CPU each.
    fn spins(self) -> bool {
        !matches!(self, Transport::Block | Transport::Socket)
    }

    /// Blocking transports wake through the kernel, far slower than a spin (their rows against
    /// the spin rows): a fifth of the round trips.
    fn blocks(self) -> bool {
        matches!(
            self,
            Transport::Hybrid | Transport::Block | Transport::Socket
        )
    }
}

#[derive(Debug, Serialize)]
struct Row {
    transport: String,
    /// The `--transport` name.
    key: String,
    round_trips: usize,
    /// Half of each round trip, timed one by one.
    one_way_ns: LatencySummary,
    /// `round_trips` round trips timed as one batch, over `2 * round_trips`: the median over
    /// the rounds.
    batch_mean_one_way_ns: f64,
    /// The batch mean of each round, in order.
    batch_mean_one_way_ns_per_round: Vec<f64>,
    p50_ratio_to_floor: f64,
    /// CPUs the ping thread was seen on.
    ping_cpus: CpusSeen,
    /// CPUs the pong thread was seen on.
    pong_cpus: CpusSeen,
}

#[derive(Debug, Serialize)]
struct Report {
    /// The CPUs this process may run on (kernel numbers).
    allowed_cpus: Vec<usize>,
    /// The CPUs ping and pong were pinned to (kernel numbers).
    cpus: [usize; 2],
    payload_bytes: usize,
    /// Times every transport was measured, interleaved.
    rounds: usize,
    rows: Vec<Row>,
    /// etic's port layer (spin, sample copied out) p50 over bare iceoryx2 p50 (null unless both
    /// ran).
    etic_spin_over_bare: Option<f64>,
    /// The same ratio of batch means.
    etic_spin_over_bare_batch_mean: Option<f64>,
    /// etic's port layer (spin, payload untouched) p50 over bare iceoryx2 p50: the layer's own
    /// cost, the same work on both sides; target <= 1.2.
    etic_untouched_over_bare: Option<f64>,
    /// The same ratio of batch means.
    etic_untouched_over_bare_batch_mean: Option<f64>,
    /// etic's port layer (spin) over iceoryx2 with the payload written and read, p50.
    etic_spin_over_bare_with_payload: Option<f64>,
    /// The same ratio of batch means.
    etic_spin_over_bare_with_payload_batch_mean: Option<f64>,
    /// Bare iceoryx2 p50 over the Unix socket p50; target <= 0.5.
    bare_over_socket: Option<f64>,
    /// iceoryx2's own benchmark, run beside the rows (null unless `--iceoryx2-benchmark`).
    iceoryx2_own: Option<OwnBenchmark>,
}

/// What iceoryx2's own `benchmark-publish-subscribe --bench-ipc` printed, and the batch means
/// of etic's rows over it.
#[derive(Debug, Serialize)]
struct OwnBenchmark {
    /// The command run.
    command: String,
    /// Its `Latency:` figure, the mean one-way hop of the zero-copy ipc service: the median over
    /// the rounds.
    mean_one_way_ns: f64,
    /// Its figure in each round, in order.
    mean_one_way_ns_per_round: Vec<f64>,
    /// Bare iceoryx2 (this bench's row) batch mean over it.
    bare_over_own: Option<f64>,
    /// etic's ports (spin, payload untouched) batch mean over it: the same work; target <= 1.2.
    etic_untouched_over_own: Option<f64>,
    /// etic's ports (spin, one field read in place) batch mean over it.
    etic_in_place_over_own: Option<f64>,
    /// etic's ports (spin, sample copied out) batch mean over it.
    etic_spin_over_own: Option<f64>,
}

/// What one transport measured.
struct Measured {
    rtt: LatencyHistogram,
    batch_mean_one_way_ns: f64,
    ping_cpus: CpusSeen,
    pong_cpus: CpusSeen,
}

/// Pins the calling thread to `index` and checks it runs there.
fn pin(index: usize) -> Result<CpusSeen> {
    pin_to_cpu(index)?;
    let mut seen = CpusSeen::default();
    seen.sample();
    Ok(seen)
}

/// Round trips the pong side must echo for `n` measured ones: warm-up, one by one, one batch.
fn echoes(n: usize) -> usize {
    WARM_UP + 2 * n
}

/// Runs `ping` pinned to CPU index `cpus[0]` and `pong` pinned to `cpus[1]`.
///
/// `pong(total, barrier, abandoned)` sets itself up, waits on the barrier and echoes `total`
/// messages; `ping(abandoned)` makes one round trip and returns once the echo is back. Both poll
/// the stop flag (and `abandoned`, set when the other side failed) between polls.
fn ping_pong<P, Q>(cpus: [usize; 2], n: usize, mut ping: P, pong: Q) -> Result<Measured>
where
    P: FnMut(&AtomicBool) -> Result<(), Stopped>,
    Q: FnOnce(usize, &Barrier, &AtomicBool) -> Result<()> + Send,
{
    let barrier = Barrier::new(2);
    let abandoned = AtomicBool::new(false);
    std::thread::scope(|scope| {
        let ponger = scope.spawn(|| {
            let result = pin(cpus[1]).and_then(|mut seen| {
                let r = pong(echoes(n), &barrier, &abandoned);
                seen.sample();
                r.map(|()| seen)
            });
            if result.is_err() {
                abandoned.store(true, Ordering::Relaxed);
            }
            result
        });
        let pinged = pin(cpus[0]).and_then(|mut seen| {
            barrier.wait();
            let m = measure(n, &mut ping, &abandoned);
            seen.sample();
            if m.is_err() {
                abandoned.store(true, Ordering::Relaxed);
            }
            m.map(|m| (m, seen))
        });
        let ponged = ponger
            .join()
            .map_err(|_| anyhow::anyhow!("the pong thread panicked"))?;
        // A failed pong is the cause of a failed ping, except when both saw a stop.
        let (((rtt, batch_mean_one_way_ns), ping_cpus), pong_cpus) = match (pinged, ponged) {
            (Err(e), _)
                if e.downcast_ref::<Stopped>().is_some()
                    && etic_common::ipc::signals::stop_requested() =>
            {
                return Err(e)
            }
            (_, Err(e)) => return Err(e.context("the pong side failed")),
            (Err(e), _) => return Err(e),
            (Ok(p), Ok(q)) => (p, q),
        };
        Ok(Measured {
            rtt,
            batch_mean_one_way_ns,
            ping_cpus,
            pong_cpus,
        })
    })
}

fn measure<P>(n: usize, ping: &mut P, abandoned: &AtomicBool) -> Result<(LatencyHistogram, f64)>
where
    P: FnMut(&AtomicBool) -> Result<(), Stopped>,
{
    for _ in 0..WARM_UP {
        ping(abandoned)?;
    }
    let mut h = LatencyHistogram::new();
    for _ in 0..n {
        let start = monotonic_ns();
        ping(abandoned)?;
        h.record(((monotonic_ns() - start) / 2) as i64);
    }
    let start = monotonic_ns();
    for _ in 0..n {
        ping(abandoned)?;
    }
    let batch = (monotonic_ns() - start) as f64 / (2 * n) as f64;
    Ok((h, batch))
}

fn floor(cpus: [usize; 2], n: usize) -> Result<Measured> {
    let cell = AtomicU64::new(0);
    let mut seq = 0u64;
    let cell = &cell;
    ping_pong(
        cpus,
        n,
        move |abandoned| {
            seq += 2;
            cell.store(seq - 1, Ordering::Release);
            spin_for(abandoned, || {
                (cell.load(Ordering::Acquire) == seq).then_some(())
            })
        },
        move |total, barrier, abandoned| {
            barrier.wait();
            for i in 1..=total as u64 {
                spin_for(abandoned, || {
                    (cell.load(Ordering::Acquire) == 2 * i - 1).then_some(())
                })?;
                cell.store(2 * i, Ordering::Release);
            }
            Ok(())
        },
    )
}

fn bench_context(prefix: &str, wait: WaitStrategy) -> Result<RunContext> {
    #[derive(clap::Parser)]
    struct Flags {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        run: RunArgs,
    }
    let id = format!("{prefix}{}", &wait.as_str()[..1]);
    let flags = Flags::try_parse_from(["bench", "--run-id", &id, "--wait", wait.as_str()])?;
    let scenario = flags.scenario.validate()?;
    let settings = flags.run.validate(&scenario)?;
    Ok(RunContext::new(scenario, settings)?)
}

fn sample() -> StateSample {
    let seg = etic_model::DenseSegment::<3>::point(0.0, etic_model::State::<3>::zeros());
    StateSample::new(&seg, &etic_model::State::<3>::zeros())
}

/// A node of the bench's own run, leaving SIGINT/SIGTERM to the bench's handler.
fn bare_node(ctx: &RunContext) -> Result<Node<ipc::Service>> {
    NodeBuilder::new()
        .config(&ctx.config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .context("node")
}

/// A ping-pong service as iceoryx2's own benchmark sets one up: one slot per subscriber, no
/// history, the newest sample overwrites an unread one (a ping-pong never has two in flight).
fn bare_service(
    node: &Node<ipc::Service>,
    ctx: &RunContext,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, StateSample, ()>,
> {
    node.service_builder(&ServiceName::new(&ctx.service_name(name)).context("name")?)
        .publish_subscribe::<StateSample>()
        .max_publishers(1)
        .max_subscribers(1)
        .history_size(0)
        .subscriber_max_buffer_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .context("service")
}

/// Bare iceoryx2, measured the way iceoryx2 measures itself: each side loans its next sample and
/// writes the payload before it waits, so the hop is a `send` and a busy `receive` loop (no spin
/// hint, as in etic's ports: a `pause` per poll adds to the hop).
fn bare_iceoryx2(prefix: &str, cpus: [usize; 2], n: usize) -> Result<Measured> {
    let ctx = bench_context(&format!("{prefix}i"), WaitStrategy::Spin)?;
    let payload = sample();
    let measured = {
        let node = bare_node(&ctx)?;
        let ping_service = bare_service(&node, &ctx, "ping")?;
        let pong_service = bare_service(&node, &ctx, "pong")?;
        let publisher = ping_service.publisher_builder().create()?;
        let subscriber = pong_service.subscriber_builder().create()?;
        let mut next = Some(publisher.loan_uninit()?.write_payload(payload));
        let ctx2 = ctx.clone();
        ping_pong(
            cpus,
            n,
            |abandoned| {
                let Some(sample) = next.take() else {
                    return Err(Stopped);
                };
                sample.send().map_err(|_| Stopped)?;
                next = publisher
                    .loan_uninit()
                    .ok()
                    .map(|s| s.write_payload(payload));
                spin_for(abandoned, || subscriber.receive().ok().flatten()).map(drop)
            },
            move |total, barrier, abandoned| {
                let node = bare_node(&ctx2)?;
                let sub = bare_service(&node, &ctx2, "ping")?
                    .subscriber_builder()
                    .create()?;
                let publ = bare_service(&node, &ctx2, "pong")?
                    .publisher_builder()
                    .create()?;
                barrier.wait();
                for _ in 0..total {
                    let reply = publ.loan_uninit()?.write_payload(payload);
                    drop(spin_for(abandoned, || sub.receive().ok().flatten())?);
                    reply.send()?;
                }
                Ok(())
            },
        )
    };
    // Nodes and ports are gone: the run's domain segment can go too.
    etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(&ctx);
    measured
}

/// How long a side of the port-layer ping-pong waits for its partner before it gives up (the
/// port's wait reads the clock anyway, so this guard costs nothing in the hop).
const PARTNER_TIMEOUT_NS: u64 = 120_000_000_000;

/// Bare iceoryx2 as [`bare_iceoryx2`], but the hop carries the payload: the sender writes it into
/// the loaned sample after the previous hop came back, the receiver reads it out. The loans stay
/// ahead of the hop, written once when loaned (as etic's ports do), so only the payload that
/// really moves costs. The difference to [`bare_iceoryx2`] is the cost of moving 464 bytes from one
/// CPU's cache to the other's.
fn iceoryx2_with_payload(prefix: &str, cpus: [usize; 2], n: usize) -> Result<Measured> {
    let ctx = bench_context(&format!("{prefix}p"), WaitStrategy::Spin)?;
    let payload = sample();
    let measured = {
        let node = bare_node(&ctx)?;
        let ping_service = bare_service(&node, &ctx, "ping")?;
        let pong_service = bare_service(&node, &ctx, "pong")?;
        let publisher = ping_service.publisher_builder().create()?;
        let subscriber = pong_service.subscriber_builder().create()?;
        let mut next = Some(publisher.loan_uninit()?);
        let mut value = payload;
        let ctx2 = ctx.clone();
        ping_pong(
            cpus,
            n,
            |abandoned| {
                let Some(sample) = next.take() else {
                    return Err(Stopped);
                };
                sample.write_payload(value).send().map_err(|_| Stopped)?;
                // Written at once, so its cache lines are this CPU's again before the next hop.
                next = publisher.loan_uninit().ok().map(|mut s| {
                    s.payload_mut().write(value);
                    s
                });
                value = spin_for(abandoned, || {
                    subscriber.receive().ok().flatten().map(|s| *s.payload())
                })?;
                Ok(())
            },
            move |total, barrier, abandoned| {
                let node = bare_node(&ctx2)?;
                let sub = bare_service(&node, &ctx2, "ping")?
                    .subscriber_builder()
                    .create()?;
                let publ = bare_service(&node, &ctx2, "pong")?
                    .publisher_builder()
                    .create()?;
                barrier.wait();
                for _ in 0..total {
                    let mut reply = publ.loan_uninit()?;
                    reply.payload_mut().write(payload);
                    let v = spin_for(abandoned, || {
                        sub.receive().ok().flatten().map(|s| *s.payload())
                    })?;
                    reply.write_payload(v).send()?;
                }
                Ok(())
            },
        )
    };
    etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(&ctx);
    measured
}

/// Measures transport `t` once, for `trips` round trips.
fn measure_transport(
    t: Transport,
    prefix: &str,
    cpus: [usize; 2],
    trips: usize,
) -> Result<Measured> {
    let ports = |wait, taking, qos| etic_ports(prefix, cpus, trips, wait, taking, qos);
    match t {
        Transport::Floor => floor(cpus, trips),
        Transport::Iceoryx2 => bare_iceoryx2(prefix, cpus, trips),
        Transport::Iceoryx2Payload => iceoryx2_with_payload(prefix, cpus, trips),
        Transport::Spin => ports(WaitStrategy::Spin, Taking::Copy, PING_PONG_QOS),
        Transport::SpinUntouched => ports(WaitStrategy::Spin, Taking::Untouched, PING_PONG_QOS),
        Transport::SpinInPlace => ports(WaitStrategy::Spin, Taking::InPlace, PING_PONG_QOS),
        Transport::SpinStateQos => ports(WaitStrategy::Spin, Taking::InPlace, STATE_QOS),
        Transport::Hybrid => ports(WaitStrategy::Hybrid, Taking::Copy, PING_PONG_QOS),
        Transport::Block => ports(WaitStrategy::Block, Taking::Copy, PING_PONG_QOS),
        Transport::Socket => unix_socket(cpus, trips),
    }
    .with_context(|| t.title())
}

impl Measured {
    /// The rounds of one transport as one: every round trip's histogram together, the median
    /// of the batch means, every CPU seen.
    fn combine(rounds: Vec<Measured>) -> Measured {
        let batch: Vec<f64> = rounds.iter().map(|m| m.batch_mean_one_way_ns).collect();
        let mut all = rounds.into_iter();
        let mut first = all.next().unwrap_or_else(|| Measured {
            rtt: LatencyHistogram::new(),
            batch_mean_one_way_ns: 0.0,
            ping_cpus: CpusSeen::default(),
            pong_cpus: CpusSeen::default(),
        });
        for m in all {
            first.rtt.merge(&m.rtt);
            first.ping_cpus.merge(&m.ping_cpus);
            first.pong_cpus.merge(&m.pong_cpus);
        }
        first.batch_mean_one_way_ns = crate::median(&batch);
        first
    }
}

/// Runs iceoryx2's own benchmark on kernel CPUs `cpus` for `n` round trips of `payload` bytes
/// and returns the command and the mean one-way hop it printed.
fn iceoryx2_own_benchmark(
    path: &std::path::Path,
    cpus: [usize; 2],
    n: usize,
    payload: usize,
) -> Result<(String, f64)> {
    let args = [
        "--bench-ipc".to_string(),
        "--iterations".into(),
        n.to_string(),
        "--payload-size".into(),
        payload.to_string(),
        "--cpu-core-participant-1".into(),
        cpus[0].to_string(),
        "--cpu-core-participant-2".into(),
        cpus[1].to_string(),
    ];
    let command = format!("{} {}", path.display(), args.join(" "));
    let mut child = std::process::Command::new(path);
    child.args(&args).stdin(std::process::Stdio::null());
    // The benchmark dies with this process (it spins on both CPUs until it is done).
    etic::launch::die_with_parent(&mut child);
    let out = child
        .output()
        .with_context(|| format!("cannot run {command}"))?;
    let text = String::from_utf8_lossy(&out.stdout);
    if !out.status.success() {
        anyhow::bail!("{command} failed ({}): {}", out.status, text.trim());
    }
    let latency = own_latency(&text)
        .with_context(|| format!("{command} printed no ipc::Service latency: {}", text.trim()))?;
    Ok((command, latency))
}

/// The `Latency:` figure of the zero-copy inter-process service in the benchmark's output (one
/// line per service type; that one is `...::ipc::Service`, not `ipc_threadsafe` or `local`).
fn own_latency(text: &str) -> Option<f64> {
    text.lines()
        .find(|l| l.contains("::ipc::Service :::"))
        .and_then(|l| l.split("Latency:").nth(1))
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|ns| ns.parse::<f64>().ok())
}

/// The port-layer rows' queue: one message, as the bare rows and iceoryx2's own benchmark have
/// (a ping-pong never has two in flight), so the rows differ by the port layer alone.
const PING_PONG_QOS: ChannelQos = ChannelQos::queue(1);

/// How a side of the port-layer ping-pong takes and sends a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Taking {
    /// The whole sample copied out (`receive_until`) and copied back in (`send_ref`), as the
    /// roles do today.
    Copy,
    /// Zero copy: the sequence number read where the message lies, the reply a template
    /// written ahead with only its sequence number set on the hop (`TemplateOutbox`).
    InPlace,
    /// Zero copy with nothing read or written on the hop, as iceoryx2's own benchmark.
    Untouched,
}

fn etic_ports(
    prefix: &str,
    cpus: [usize; 2],
    n: usize,
    wait: WaitStrategy,
    taking: Taking,
    qos: ChannelQos,
) -> Result<Measured> {
    let tag = format!("{}{}", taking as u8, qos.buffer);
    let ctx = bench_context(&format!("{prefix}{tag}"), wait)?;
    let give_up = monotonic_ns() + PARTNER_TIMEOUT_NS;
    let payload = sample();
    let measured = {
        let node = create_node::<ipc::Service>(&ctx, "bench-ping")?;
        let ping_out = TemplateOutbox::new(
            Outbox::<ipc::Service, StateSample>::open(&node, &ctx, "ping", qos)?,
            payload,
        );
        let pong_in = Inbox::<ipc::Service, StateSample>::open(&node, &ctx, "pong", qos)?;
        let ctx2 = ctx.clone();
        let pong = EticPong {
            qos,
            payload,
            taking,
            give_up,
        };
        ping_pong(
            cpus,
            n,
            |_| {
                let sent = match taking {
                    Taking::Copy => ping_out.outbox().send_ref(&payload),
                    Taking::InPlace => ping_out.send(|s| s.seq += 1),
                    Taking::Untouched => ping_out.send(|_| ()),
                };
                sent.map_err(|_| Stopped)?;
                // None: a stop was requested (the port layer's wait looks at the flag itself).
                let received = match taking {
                    Taking::Copy => pong_in.receive_until(give_up).map(|s| {
                        s.map(|v| {
                            std::hint::black_box(v);
                        })
                    }),
                    Taking::InPlace => pong_in.receive_in_place_until(give_up, |s| {
                        std::hint::black_box(s.seq);
                    }),
                    Taking::Untouched => pong_in.receive_in_place_until(give_up, |_| ()),
                };
                match received {
                    Ok(Some(())) => Ok(()),
                    _ => Err(Stopped),
                }
            },
            move |total, barrier, _| pong.echo(&ctx2, total, barrier),
        )
    };
    etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(&ctx);
    measured
}

/// The pong side of the port-layer ping-pong: the channel's queue, the reply's template, how it
/// takes and sends, and the deadline past which a missing ping is an error.
#[derive(Clone, Copy)]
struct EticPong {
    qos: ChannelQos,
    payload: StateSample,
    taking: Taking,
    give_up: u64,
}

impl EticPong {
    /// Opens its own node and ports, waits on `barrier`, then echoes `total` pings.
    fn echo(self, ctx: &RunContext, total: usize, barrier: &Barrier) -> Result<()> {
        let EticPong {
            qos,
            payload,
            taking,
            give_up,
        } = self;
        let node = create_node::<ipc::Service>(ctx, "bench-pong")?;
        let ping_in = Inbox::<ipc::Service, StateSample>::open(&node, ctx, "ping", qos)?;
        let pong_out = TemplateOutbox::new(
            Outbox::<ipc::Service, StateSample>::open(&node, ctx, "pong", qos)?,
            payload,
        );
        barrier.wait();
        for _ in 0..total {
            let echoed = match taking {
                Taking::Copy => ping_in
                    .receive_until(give_up)?
                    .map(|s| pong_out.outbox().send_ref(&s)),
                Taking::InPlace => ping_in
                    .receive_in_place_until(give_up, |s| s.seq)?
                    .map(|seq| pong_out.send(|s| s.seq = seq)),
                Taking::Untouched => ping_in
                    .receive_in_place_until(give_up, |_| ())?
                    .map(|()| pong_out.send(|_| ())),
            };
            match echoed {
                Some(sent) => sent?,
                None if etic_common::ipc::signals::stop_requested() => return Err(Stopped.into()),
                None => {
                    anyhow::bail!("no ping within {} s", PARTNER_TIMEOUT_NS / 1_000_000_000)
                }
            }
        }
        Ok(())
    }
}

fn unix_socket(cpus: [usize; 2], n: usize) -> Result<Measured> {
    let (mut a, mut b) = std::os::unix::net::UnixStream::pair()?;
    // A blocked read wakes every 50 ms to look at the stop flag.
    let tick = Some(std::time::Duration::from_millis(50));
    a.set_read_timeout(tick)?;
    b.set_read_timeout(tick)?;
    let size = std::mem::size_of::<StateSample>();
    let mut out = vec![7u8; size];
    let mut back = vec![0u8; size];
    fn read_all(
        s: &mut std::os::unix::net::UnixStream,
        buf: &mut [u8],
        abandoned: &AtomicBool,
    ) -> Result<(), Stopped> {
        let mut got = 0;
        while got < buf.len() {
            match s.read(&mut buf[got..]) {
                Ok(0) => return Err(Stopped),
                Ok(k) => got += k,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    if etic_common::ipc::signals::stop_requested()
                        || abandoned.load(Ordering::Relaxed)
                    {
                        return Err(Stopped);
                    }
                }
                Err(_) => return Err(Stopped),
            }
        }
        Ok(())
    }
    ping_pong(
        cpus,
        n,
        move |abandoned| {
            a.write_all(&out).map_err(|_| Stopped)?;
            read_all(&mut a, &mut back, abandoned)?;
            out[0] = out[0].wrapping_add(1);
            Ok(())
        },
        move |total, barrier, abandoned| {
            barrier.wait();
            let mut buf = vec![0u8; size];
            for _ in 0..total {
                read_all(&mut b, &mut buf, abandoned)?;
                b.write_all(&buf)?;
            }
            Ok(())
        },
    )
}

/// The two CPU indices of `--cpu`: below the number of allowed CPUs and, because two spinning
/// threads on one CPU measure the scheduler's time slice instead of the hop, distinct.
fn parse_cpus(text: &str, spinning: bool) -> Result<[usize; 2]> {
    let allowed = allowed_cpus();
    let n = allowed.len();
    let bad = |why: String| crate::BadInput(format!("--cpu {text:?}: {why}"));
    let parts: Vec<usize> = text
        .split(',')
        .map(|p| p.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad("expected two CPU indices A,B, such as 0,1".into()))?;
    let [a, b] = parts[..] else {
        return Err(bad("expected two CPU indices A,B, such as 0,1".into()).into());
    };
    if let Some(&i) = [a, b].iter().find(|&&i| i >= n) {
        return Err(bad(format!(
            "CPU index {i} is not below {n}, the number of CPUs this process may run on ({})",
            cpu_list(allowed)
        ))
        .into());
    }
    if a == b && spinning {
        return Err(bad(format!(
            "ping and pong need two distinct CPUs (both spin; on one CPU they measure the \
             scheduler's time slice), got index {a} twice{}",
            if n < 2 {
                "; this process may run on one CPU only".to_string()
            } else {
                String::new()
            }
        ))
        .into());
    }
    Ok([a, b])
}

/// Runs the benchmark and prints its figures.
pub fn run(args: &Args) -> Result<()> {
    let plan = Plan::check(args)?;
    let rounds = plan.measure_rounds(args)?;
    let report = plan.report(args, rounds);
    if let Some(dir) = &args.plot_dir {
        write_latency_figure(dir, &report)?;
    }
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_text(&report);
    Ok(())
}

/// The checked flags of one run: which transports, on which CPUs, under which run id prefix.
struct Plan {
    transports: Vec<Transport>,
    /// Indices into the allowed CPUs, as `--cpu` gave them.
    cpus: [usize; 2],
    prefix: String,
}

/// Every round's measurements: per transport (in the plan's order) one `Measured` a round, and
/// iceoryx2's own benchmark's command and figure of each round (empty without
/// `--iceoryx2-benchmark`).
struct Rounds {
    per_transport: Vec<Vec<Measured>>,
    own_per_round: Vec<(String, f64)>,
}

impl Plan {
    /// Checks the flags in the order a user reads them, each refusal a `BadInput`.
    fn check(args: &Args) -> Result<Plan> {
        let transports: Vec<Transport> = if args.transport.is_empty() {
            Transport::ALL.to_vec()
        } else {
            Transport::ALL
                .into_iter()
                .filter(|t| args.transport.contains(t))
                .collect()
        };
        let cpus = parse_cpus(&args.cpu, transports.iter().any(|t| t.spins()))?;
        if args.round_trips == 0 {
            return Err(crate::BadInput(
                "--round-trips 0: at least 1 round trip is needed to measure anything".into(),
            )
            .into());
        }
        let prefix = crate::stop::run_id_prefix(args.run_id_prefix.as_deref())?;
        if let Some(path) = &args.iceoryx2_benchmark {
            check_own_benchmark_path(path)?;
        }
        if let Some(dir) = &args.plot_dir {
            crate::check_plot_dir(dir)?;
        }
        if args.rounds == 0 || args.rounds > 1000 {
            return Err(crate::BadInput(format!(
                "--rounds {}: expected 1 to 1000 rounds",
                args.rounds
            ))
            .into());
        }
        Ok(Plan {
            transports,
            cpus,
            prefix,
        })
    }

    /// Round trips of one measurement of `t`: a fifth of `--round-trips` for the blocking ones.
    fn trips(t: Transport, args: &Args) -> usize {
        let n = args.round_trips;
        if t.blocks() {
            (n / 5).max(1)
        } else {
            n
        }
    }

    /// The kernel numbers of the two CPUs ping and pong are pinned to.
    fn kernel_cpus(&self) -> [usize; 2] {
        let allowed = allowed_cpus();
        [allowed[self.cpus[0]], allowed[self.cpus[1]]]
    }

    /// Measures every transport, then iceoryx2's own benchmark, once a round, `--rounds` times.
    fn measure_rounds(&self, args: &Args) -> Result<Rounds> {
        let n = args.round_trips;
        let progress = !args.json && std::io::stderr().is_terminal();
        let payload_bytes = std::mem::size_of::<StateSample>();
        let mut per_transport: Vec<Vec<Measured>> =
            self.transports.iter().map(|_| Vec::new()).collect();
        let mut own_per_round: Vec<(String, f64)> = Vec::new();
        // What benchmarks and runs killed before left, under the configuration the rows use.
        if let Ok(ctx) = bench_context(&self.prefix, WaitStrategy::Spin) {
            etic_common::ipc::dead_runs::sweep_dead_runs(&ctx.config);
        }
        for round in 1..=args.rounds {
            for (i, &t) in self.transports.iter().enumerate() {
                let trips = Plan::trips(t, args);
                if progress {
                    etic_common::eprintln_whole!(
                        "round {round}/{}: measuring {} (2 x {trips} round trips)...",
                        args.rounds,
                        t.title()
                    );
                }
                per_transport[i].push(measure_transport(t, &self.prefix, self.cpus, trips)?);
            }
            if let Some(path) = &args.iceoryx2_benchmark {
                if progress {
                    etic_common::eprintln_whole!(
                        "round {round}/{}: iceoryx2's own benchmark ({n} round trips)...",
                        args.rounds
                    );
                }
                own_per_round.push(iceoryx2_own_benchmark(
                    path,
                    self.kernel_cpus(),
                    n,
                    payload_bytes,
                )?);
            }
        }
        Ok(Rounds {
            per_transport,
            own_per_round,
        })
    }

    /// The rounds combined per transport, the rows and the ratios between them.
    fn report(&self, args: &Args, rounds: Rounds) -> Report {
        let measured: Vec<Combined> = self
            .transports
            .iter()
            .zip(rounds.per_transport)
            .map(|(&t, ms)| Combined {
                transport: t,
                trips: Plan::trips(t, args),
                batch_mean_per_round: ms.iter().map(|m| m.batch_mean_one_way_ns).collect(),
                measured: Measured::combine(ms),
            })
            .collect();
        let figures = Figures(&measured);
        let p50 = |t| figures.p50(t);
        let mean = |t| figures.mean(t);
        let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
        Report {
            allowed_cpus: allowed_cpus().to_vec(),
            cpus: self.kernel_cpus(),
            payload_bytes: std::mem::size_of::<StateSample>(),
            rounds: args.rounds,
            etic_spin_over_bare: ratio(p50(Transport::Spin), p50(Transport::Iceoryx2)),
            etic_spin_over_bare_batch_mean: ratio(mean(Transport::Spin), mean(Transport::Iceoryx2)),
            etic_untouched_over_bare: ratio(
                p50(Transport::SpinUntouched),
                p50(Transport::Iceoryx2),
            ),
            etic_untouched_over_bare_batch_mean: ratio(
                mean(Transport::SpinUntouched),
                mean(Transport::Iceoryx2),
            ),
            etic_spin_over_bare_with_payload: ratio(
                p50(Transport::Spin),
                p50(Transport::Iceoryx2Payload),
            ),
            etic_spin_over_bare_with_payload_batch_mean: ratio(
                mean(Transport::Spin),
                mean(Transport::Iceoryx2Payload),
            ),
            bare_over_socket: ratio(p50(Transport::Iceoryx2), p50(Transport::Socket)),
            iceoryx2_own: own_benchmark(&rounds.own_per_round, &figures),
            rows: figures.rows(),
        }
    }
}

/// `--iceoryx2-benchmark PATH` must name an executable file.
fn check_own_benchmark_path(path: &std::path::Path) -> Result<()> {
    use std::os::unix::fs::PermissionsExt as _;
    let runnable = std::fs::metadata(path)
        .map(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        .unwrap_or(false);
    if !runnable {
        return Err(crate::BadInput(format!(
            "--iceoryx2-benchmark {}: not an executable file (expected iceoryx2's \
             benchmark-publish-subscribe, built from its repository)",
            path.display()
        ))
        .into());
    }
    Ok(())
}

/// One transport's rounds as one.
struct Combined {
    transport: Transport,
    /// Round trips of each of its measurements.
    trips: usize,
    /// The batch mean of each round, in order.
    batch_mean_per_round: Vec<f64>,
    measured: Measured,
}

/// The figures of the transports that ran, looked up by transport.
struct Figures<'a>(&'a [Combined]);

impl Figures<'_> {
    fn of(&self, t: Transport) -> Option<&Measured> {
        self.0
            .iter()
            .find(|c| c.transport == t)
            .map(|c| &c.measured)
    }

    /// The p50 one-way hop of `t` (at least 1 ns, so ratios over it stay finite).
    fn p50(&self, t: Transport) -> Option<f64> {
        self.of(t).map(|m| m.rtt.summary().p50.max(1) as f64)
    }

    /// The batch mean one-way hop of `t` (at least 1 ns).
    fn mean(&self, t: Transport) -> Option<f64> {
        self.of(t).map(|m| m.batch_mean_one_way_ns.max(1.0))
    }

    /// One row per transport, with its p50 over the floor's (NaN without the floor).
    fn rows(&self) -> Vec<Row> {
        let floor_p50 = self.p50(Transport::Floor);
        self.0
            .iter()
            .map(|c| {
                let m = &c.measured;
                Row {
                    transport: c.transport.title().to_string(),
                    key: clap::ValueEnum::to_possible_value(&c.transport)
                        .map_or_else(String::new, |v| v.get_name().to_string()),
                    round_trips: c.trips,
                    one_way_ns: m.rtt.summary(),
                    batch_mean_one_way_ns: m.batch_mean_one_way_ns,
                    batch_mean_one_way_ns_per_round: c.batch_mean_per_round.clone(),
                    p50_ratio_to_floor: floor_p50
                        .map_or(f64::NAN, |f| m.rtt.summary().p50 as f64 / f),
                    ping_cpus: m.ping_cpus.clone(),
                    pong_cpus: m.pong_cpus.clone(),
                }
            })
            .collect()
    }
}

/// iceoryx2's own benchmark over its rounds (its median figure) and etic's rows over it; `None`
/// when it did not run.
fn own_benchmark(own_per_round: &[(String, f64)], figures: &Figures) -> Option<OwnBenchmark> {
    own_per_round.first().map(|(command, _)| {
        let per_round: Vec<f64> = own_per_round.iter().map(|(_, ns)| *ns).collect();
        let own = crate::median(&per_round);
        let over_own = |t| figures.mean(t).map(|m| m / own.max(1.0));
        OwnBenchmark {
            command: command.clone(),
            mean_one_way_ns: own,
            mean_one_way_ns_per_round: per_round,
            bare_over_own: over_own(Transport::Iceoryx2),
            etic_untouched_over_own: over_own(Transport::SpinUntouched),
            etic_in_place_over_own: over_own(Transport::SpinInPlace),
            etic_spin_over_own: over_own(Transport::Spin),
        }
    })
}

/// Writes the latency-against-percentile curves of every row into `dir`.
fn write_latency_figure(dir: &std::path::Path, report: &Report) -> Result<()> {
    let hops: Vec<etic::figures::run_plot::Hop> = report
        .rows
        .iter()
        .map(|r| etic::figures::run_plot::Hop {
            name: &r.transport,
            summary: Some(r.one_way_ns),
        })
        .collect();
    let title = format!(
        "one-way latency, {} byte payload, CPUs {} and {}",
        report.payload_bytes, report.cpus[0], report.cpus[1]
    );
    let svg = etic::figures::run_plot::LatencyFigure {
        title: &title,
        hops: &hops,
    }
    .to_svg();
    crate::write_figure(
        &mut etic::figures::FigureWriter::new(),
        dir,
        "latency",
        &svg,
    )
}

fn print_text(report: &Report) {
    outln!(
        "one-way latency (half round trip), {} byte payload, threads pinned to CPUs {} and {} \
         (this process may run on CPUs {}):",
        report.payload_bytes,
        report.cpus[0],
        report.cpus[1],
        cpu_list(&report.allowed_cpus)
    );
    outln!(
        "  {:<36} {:>8} {:>8} {:>9} {:>9} {:>9} {:>6} {:>9}",
        "transport",
        "p50 ns",
        "p99 ns",
        "p99.9 ns",
        "max ns",
        "mean ns",
        "/floor",
        "ran on"
    );
    for r in &report.rows {
        let s = &r.one_way_ns;
        outln!(
            "  {:<36} {:>8} {:>8} {:>9} {:>9} {:>9.0} {:>6.1} {:>9}",
            r.transport,
            s.p50,
            s.p99,
            s.p999,
            s.max,
            r.batch_mean_one_way_ns,
            r.p50_ratio_to_floor,
            format!("{}|{}", r.ping_cpus, r.pong_cpus)
        );
    }
    outln!(
        "  (p50..max: each round trip timed alone, halved; mean: one batch of round trips timed \
         together over twice their number, as iceoryx2's own benchmark reports; ran on: CPUs the \
         ping|pong thread was seen on)"
    );
    if let (Some(p), Some(m)) = (
        report.etic_spin_over_bare,
        report.etic_spin_over_bare_batch_mean,
    ) {
        outln!(
            "  etic ports (spin, copied out) / bare iceoryx2: {p:.2} at p50, {m:.2} in batch mean"
        );
    }
    if let (Some(p), Some(m)) = (
        report.etic_untouched_over_bare,
        report.etic_untouched_over_bare_batch_mean,
    ) {
        outln!(
            "  etic ports (spin, payload untouched) / bare iceoryx2: {p:.2} at p50, {m:.2} in \
             batch mean (target <= 1.2)"
        );
    }
    if let (Some(p), Some(m)) = (
        report.etic_spin_over_bare_with_payload,
        report.etic_spin_over_bare_with_payload_batch_mean,
    ) {
        outln!(
            "  etic ports (spin) / iceoryx2 with the payload written and read: {p:.2} at p50, \
             {m:.2} in batch mean"
        );
    }
    if let Some(r) = report.bare_over_socket {
        outln!("  bare iceoryx2 / unix socket at p50: {r:.2} (target <= 0.5)");
    }
    if let Some(own) = &report.iceoryx2_own {
        let f = |r: Option<f64>| r.map_or("-".to_string(), |r| format!("{r:.2}"));
        outln!(
            "  iceoryx2's own benchmark: {:.0} ns mean one-way ({}); batch means over it: bare \
             iceoryx2 {}, etic ports untouched {} (target <= 1.2), 1 field in place {}, copied \
             out {}",
            own.mean_one_way_ns,
            own.command,
            f(own.bare_over_own),
            f(own.etic_untouched_over_own),
            f(own.etic_in_place_over_own),
            f(own.etic_spin_over_own)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ipc_figure_is_read_from_the_benchmarks_output() {
        // As benchmark-publish-subscribe --bench-ipc printed it on this machine.
        let text = "iceoryx2::service::ipc::Service ::: Iterations: 1000000, Time: 0.677362246 s, \
                    Latency: 338 ns, Sample Size: 464\n\
                    iceoryx2::service::ipc_threadsafe::Service ::: Iterations: 1000000, Time: \
                    0.8 s, Latency: 401 ns, Sample Size: 464\n";
        assert_eq!(own_latency(text), Some(338.0));
        assert_eq!(own_latency("Please use either '--bench-all'"), None);
    }

    #[test]
    fn medians_of_odd_and_even_counts() {
        assert_eq!(crate::median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(crate::median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert_eq!(crate::median(&[]), 0.0);
    }

    #[test]
    fn the_same_cpu_twice_and_an_index_out_of_range_are_refused() {
        let n = allowed_cpus().len();
        let twice = parse_cpus("0,0", true).unwrap_err().to_string();
        assert!(
            twice.contains("distinct") && twice.contains("\"0,0\""),
            "{twice}"
        );
        let past = format!("0,{n}");
        let out = parse_cpus(&past, true).unwrap_err().to_string();
        assert!(
            out.contains(&format!("index {n} is not below {n}")),
            "{out}"
        );
        assert!(parse_cpus("1", true).is_err());
        assert!(parse_cpus("a,b", true).is_err());
        // Blocking transports alone may share a CPU.
        assert_eq!(parse_cpus("0,0", false).unwrap(), [0, 0]);
        if n >= 2 {
            assert_eq!(parse_cpus("1,0", true).unwrap(), [1, 0]);
        }
    }
}
