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
use etic_common::ipc::ports::{create_node, ChannelQos, Inbox, Outbox};
use etic_common::ipc::run::{RunArgs, RunContext, WaitStrategy};
use etic_common::ipc::wire::StateSample;
use etic_common::scenario::ScenarioArgs;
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
    #[arg(long, default_value_t = 50_000)]
    round_trips: usize,
    /// The two CPUs the ping and the pong threads are pinned to, as indices into the CPUs this
    /// process may run on (0 is the first allowed CPU); distinct for the spinning transports.
    #[arg(long, default_value = "0,1", value_name = "A,B")]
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
    /// etic's port layer, hybrid wait.
    Hybrid,
    /// etic's port layer, block wait.
    Block,
    /// A Unix-domain socket pair, blocking.
    Socket,
}

impl Transport {
    const ALL: [Transport; 7] = [
        Transport::Floor,
        Transport::Iceoryx2,
        Transport::Iceoryx2Payload,
        Transport::Spin,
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
            Transport::Hybrid => "etic ports, hybrid",
            Transport::Block => "etic ports, block",
            Transport::Socket => "unix socket pair, blocking",
        }
    }

    /// Both sides busy-wait (at least part of the time), so they need a CPU each.
    fn spins(self) -> bool {
        !matches!(self, Transport::Block | Transport::Socket)
    }

    /// Blocking transports wake through the kernel (30-70 us a hop): a fifth of the round trips.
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
    /// `round_trips` round trips timed as one batch, over `2 * round_trips`.
    batch_mean_one_way_ns: f64,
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
    rows: Vec<Row>,
    /// etic's port layer (spin) p50 over bare iceoryx2 p50; target <= 1.2 (null unless both ran).
    etic_spin_over_bare: Option<f64>,
    /// The same ratio of batch means.
    etic_spin_over_bare_batch_mean: Option<f64>,
    /// etic's port layer (spin) over iceoryx2 with the payload written and read, p50.
    etic_spin_over_bare_with_payload: Option<f64>,
    /// The same ratio of batch means.
    etic_spin_over_bare_with_payload_batch_mean: Option<f64>,
    /// Bare iceoryx2 p50 over the Unix socket p50; target <= 0.5.
    bare_over_socket: Option<f64>,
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
    Ok(RunContext::new(scenario, settings))
}

fn sample() -> StateSample {
    let seg = etic_common::DenseSegment::<3>::point(0.0, etic_common::State::<3>::zeros());
    StateSample::new(&seg, &etic_common::State::<3>::zeros())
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
/// hint: on this VM a `pause` per poll adds to the hop).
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

fn etic_ports(prefix: &str, cpus: [usize; 2], n: usize, wait: WaitStrategy) -> Result<Measured> {
    let ctx = bench_context(prefix, wait)?;
    let give_up = monotonic_ns() + PARTNER_TIMEOUT_NS;
    let qos = ChannelQos::queue(4);
    let payload = sample();
    let measured = {
        let node = create_node::<ipc::Service>(&ctx, "bench-ping")?;
        let ping_out = Outbox::<ipc::Service, StateSample>::open(&node, &ctx, "ping", qos)?;
        let pong_in = Inbox::<ipc::Service, StateSample>::open(&node, &ctx, "pong", qos)?;
        let ctx2 = ctx.clone();
        ping_pong(
            cpus,
            n,
            |_| {
                ping_out.send(payload).map_err(|_| Stopped)?;
                // None: a stop was requested (the port layer's wait looks at the flag itself).
                match pong_in.receive_until(give_up) {
                    Ok(Some(_)) => Ok(()),
                    _ => Err(Stopped),
                }
            },
            move |total, barrier, _| {
                let node = create_node::<ipc::Service>(&ctx2, "bench-pong")?;
                let ping_in = Inbox::<ipc::Service, StateSample>::open(&node, &ctx2, "ping", qos)?;
                let pong_out =
                    Outbox::<ipc::Service, StateSample>::open(&node, &ctx2, "pong", qos)?;
                barrier.wait();
                for _ in 0..total {
                    match ping_in.receive_until(give_up)? {
                        Some(s) => pong_out.send(s)?,
                        None if etic_common::ipc::signals::stop_requested() => {
                            return Err(Stopped.into())
                        }
                        None => {
                            anyhow::bail!("no ping within {} s", PARTNER_TIMEOUT_NS / 1_000_000_000)
                        }
                    }
                }
                Ok(())
            },
        )
    };
    etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(&ctx);
    measured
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
    if let Some(dir) = &args.plot_dir {
        crate::check_plot_dir(dir)?;
    }
    let n = args.round_trips;
    let slow = (n / 5).max(1);
    let progress = !args.json && std::io::stderr().is_terminal();
    let mut measured: Vec<(Transport, usize, Measured)> = Vec::new();
    for &t in &transports {
        let rounds = if t.blocks() { slow } else { n };
        if progress {
            eprintln!("measuring {} (2 x {rounds} round trips)...", t.title());
        }
        let m = match t {
            Transport::Floor => floor(cpus, rounds),
            Transport::Iceoryx2 => bare_iceoryx2(&prefix, cpus, rounds),
            Transport::Iceoryx2Payload => iceoryx2_with_payload(&prefix, cpus, rounds),
            Transport::Spin => etic_ports(&prefix, cpus, rounds, WaitStrategy::Spin),
            Transport::Hybrid => etic_ports(&prefix, cpus, rounds, WaitStrategy::Hybrid),
            Transport::Block => etic_ports(&prefix, cpus, rounds, WaitStrategy::Block),
            Transport::Socket => unix_socket(cpus, rounds),
        }
        .with_context(|| t.title())?;
        measured.push((t, rounds, m));
    }
    let floor_p50 = measured
        .iter()
        .find(|(t, _, _)| *t == Transport::Floor)
        .map(|(_, _, m)| m.rtt.summary().p50.max(1) as f64);
    let rows: Vec<Row> = measured
        .iter()
        .map(|(t, rounds, m)| Row {
            transport: t.title().to_string(),
            key: clap::ValueEnum::to_possible_value(t)
                .map_or_else(String::new, |v| v.get_name().to_string()),
            round_trips: *rounds,
            one_way_ns: m.rtt.summary(),
            batch_mean_one_way_ns: m.batch_mean_one_way_ns,
            p50_ratio_to_floor: floor_p50.map_or(f64::NAN, |f| m.rtt.summary().p50 as f64 / f),
            ping_cpus: m.ping_cpus.clone(),
            pong_cpus: m.pong_cpus.clone(),
        })
        .collect();
    let of = |t: Transport| measured.iter().find(|(x, _, _)| *x == t).map(|(_, _, m)| m);
    let p50 = |t: Transport| of(t).map(|m| m.rtt.summary().p50.max(1) as f64);
    let mean = |t: Transport| of(t).map(|m| m.batch_mean_one_way_ns.max(1.0));
    let ratio = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
    let allowed = allowed_cpus();
    let report = Report {
        allowed_cpus: allowed.to_vec(),
        cpus: [allowed[cpus[0]], allowed[cpus[1]]],
        payload_bytes: std::mem::size_of::<StateSample>(),
        etic_spin_over_bare: ratio(p50(Transport::Spin), p50(Transport::Iceoryx2)),
        etic_spin_over_bare_batch_mean: ratio(mean(Transport::Spin), mean(Transport::Iceoryx2)),
        etic_spin_over_bare_with_payload: ratio(
            p50(Transport::Spin),
            p50(Transport::Iceoryx2Payload),
        ),
        etic_spin_over_bare_with_payload_batch_mean: ratio(
            mean(Transport::Spin),
            mean(Transport::Iceoryx2Payload),
        ),
        bare_over_socket: ratio(p50(Transport::Iceoryx2), p50(Transport::Socket)),
        rows,
    };
    if let Some(dir) = &args.plot_dir {
        let hops: Vec<etic::run_plot::Hop> = report
            .rows
            .iter()
            .map(|r| etic::run_plot::Hop {
                name: &r.transport,
                summary: Some(r.one_way_ns),
            })
            .collect();
        let title = format!(
            "one-way latency, {} byte payload, CPUs {} and {}",
            report.payload_bytes, report.cpus[0], report.cpus[1]
        );
        let svg = etic::run_plot::LatencyFigure {
            title: &title,
            hops: &hops,
        }
        .to_svg();
        crate::write_figure(&mut etic::cli::FigureWriter::new(), dir, "latency", &svg)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_text(&report);
    Ok(())
}

fn print_text(report: &Report) {
    println!(
        "one-way latency (half round trip), {} byte payload, threads pinned to CPUs {} and {} \
         (this process may run on CPUs {}):",
        report.payload_bytes,
        report.cpus[0],
        report.cpus[1],
        cpu_list(&report.allowed_cpus)
    );
    println!(
        "  {:<36} {:>8} {:>8} {:>9} {:>9} {:>9} {:>6} {:>9}",
        "transport", "p50 ns", "p99 ns", "p99.9 ns", "max ns", "mean ns", "/floor", "ran on"
    );
    for r in &report.rows {
        let s = &r.one_way_ns;
        println!(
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
    println!(
        "  (p50..max: each round trip timed alone, halved; mean: one batch of round trips timed \
         together over twice their number, as iceoryx2's own benchmark reports; ran on: CPUs the \
         ping|pong thread was seen on)"
    );
    if let (Some(p), Some(m)) = (
        report.etic_spin_over_bare,
        report.etic_spin_over_bare_batch_mean,
    ) {
        println!(
            "  etic ports (spin) / bare iceoryx2: {p:.2} at p50, {m:.2} in batch mean (target <= 1.2)"
        );
    }
    if let (Some(p), Some(m)) = (
        report.etic_spin_over_bare_with_payload,
        report.etic_spin_over_bare_with_payload_batch_mean,
    ) {
        println!(
            "  etic ports (spin) / iceoryx2 with the payload written and read: {p:.2} at p50, \
             {m:.2} in batch mean"
        );
    }
    if let Some(r) = report.bare_over_socket {
        println!("  bare iceoryx2 / unix socket at p50: {r:.2} (target <= 0.5)");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
