//! `etic-bench latency`: one-way latency of a hop, side by side in one run: the shared-memory
//! floor (two threads ping-ponging an atomic), bare iceoryx2 publish/subscribe carrying etic's own
//! state sample, etic's port layer with each wait strategy, and a Unix-domain socket.
//!
//! Every figure is half a measured round trip between two threads pinned to two CPUs, started on a
//! barrier; the first 1000 round trips of each warm up and are not counted.

use anyhow::{Context, Result};
use clap::Parser as _;
use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::latency::{LatencyHistogram, LatencySummary};
use etic_common::ipc::ports::{create_node, ChannelQos, Inbox, Outbox};
use etic_common::ipc::run::{RunArgs, RunContext, WaitStrategy};
use etic_common::ipc::wire::StateSample;
use etic_common::scenario::ScenarioArgs;
use iceoryx2::prelude::*;
use serde::Serialize;
use std::io::{Read, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Barrier};

const WARM_UP: usize = 1000;

/// Flags of `etic-bench latency`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Round trips per transport (the blocking ones use a fifth of it).
    #[arg(long, default_value_t = 50_000)]
    round_trips: usize,
    /// The two CPUs the ping and the pong threads are pinned to.
    #[arg(long, default_value = "0,1", value_name = "A,B")]
    cpu: String,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
    /// Write the latency-against-percentile curves of every transport into DIR (latency.svg and
    /// latency.png).
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<std::path::PathBuf>,
}

#[derive(Debug, Serialize)]
struct Row {
    transport: String,
    round_trips: usize,
    one_way_ns: LatencySummary,
    p50_ratio_to_floor: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    cpus: [usize; 2],
    payload_bytes: usize,
    rows: Vec<Row>,
    /// etic's port layer (spin) p50 over bare iceoryx2 p50; target <= 1.2.
    etic_spin_over_bare: f64,
    /// Bare iceoryx2 p50 over the Unix socket p50; target <= 0.5.
    bare_over_socket: f64,
}

/// Runs `ping` on CPU `a` and `pong` on CPU `b`: `pong(total, barrier)` sets itself up, waits on
/// the barrier and echoes `total` messages; `ping` is timed here `total` times and must return
/// only once the echo is back.
fn ping_pong<P, Q>(cpus: [usize; 2], n: usize, mut ping: P, pong: Q) -> LatencyHistogram
where
    P: FnMut(),
    Q: FnOnce(usize, Arc<Barrier>) + Send + 'static,
{
    let barrier = Arc::new(Barrier::new(2));
    let b2 = barrier.clone();
    let total = n + WARM_UP;
    let ponger = std::thread::spawn(move || {
        etic_common::ipc::clock::pin_to_cpu(cpus[1]);
        pong(total, b2);
    });
    etic_common::ipc::clock::pin_to_cpu(cpus[0]);
    barrier.wait();
    let mut h = LatencyHistogram::new();
    for i in 0..total {
        let start = monotonic_ns();
        ping();
        let rtt = monotonic_ns() - start;
        if i >= WARM_UP {
            h.record((rtt / 2) as i64);
        }
    }
    let _ = ponger.join();
    h
}

fn floor(cpus: [usize; 2], n: usize) -> LatencyHistogram {
    let cell = Arc::new(AtomicU64::new(0));
    let c2 = cell.clone();
    let mut seq = 0u64;
    ping_pong(
        cpus,
        n,
        move || {
            seq += 2;
            cell.store(seq - 1, Ordering::Release);
            while cell.load(Ordering::Acquire) != seq {
                std::hint::spin_loop();
            }
        },
        move |total, barrier| {
            barrier.wait();
            for i in 1..=total as u64 {
                while c2.load(Ordering::Acquire) != 2 * i - 1 {
                    std::hint::spin_loop();
                }
                c2.store(2 * i, Ordering::Release);
            }
        },
    )
}

fn bench_context(wait: WaitStrategy) -> Result<RunContext> {
    #[derive(clap::Parser)]
    struct Flags {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        run: RunArgs,
    }
    let id = format!("bench{}{}", std::process::id(), wait.as_str());
    let flags = Flags::try_parse_from(["bench", "--run-id", &id, "--wait", wait.as_str()])?;
    let scenario = flags.scenario.validate()?;
    let settings = flags.run.validate(&scenario)?;
    Ok(RunContext::new(scenario, settings))
}

fn sample() -> StateSample {
    let seg = etic_common::DenseSegment::<3>::point(0.0, etic_common::State::<3>::zeros());
    StateSample::new(&seg, &etic_common::State::<3>::zeros())
}

fn bare_iceoryx2(cpus: [usize; 2], n: usize) -> Result<LatencyHistogram> {
    let ctx = bench_context(WaitStrategy::Spin)?;
    let open = |name: &str| -> Result<_> {
        let node = NodeBuilder::new()
            .config(&ctx.config)
            .create::<ipc::Service>()
            .context("node")?;
        let service = node
            .service_builder(&ServiceName::new(&ctx.service_name(name)).context("name")?)
            .publish_subscribe::<StateSample>()
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size(4)
            .open_or_create()
            .context("service")?;
        Ok((node, service))
    };
    let ctx2 = ctx.clone();
    let (node, ping_service) = open("ping")?;
    let (_node_b, pong_service) = open("pong")?;
    let publisher = ping_service.publisher_builder().create()?;
    let subscriber = pong_service.subscriber_builder().create()?;
    let payload = sample();
    let h = ping_pong(
        cpus,
        n,
        || {
            let _ = publisher.send_copy(payload);
            loop {
                if let Ok(Some(_)) = subscriber.receive() {
                    break;
                }
                std::hint::spin_loop();
            }
        },
        move |total, barrier| {
            let run = || -> Result<()> {
                let node = NodeBuilder::new()
                    .config(&ctx2.config)
                    .create::<ipc::Service>()?;
                let service = |name: &str| -> Result<_> {
                    Ok(node
                        .service_builder(&ServiceName::new(&ctx2.service_name(name))?)
                        .publish_subscribe::<StateSample>()
                        .enable_safe_overflow(false)
                        .subscriber_max_buffer_size(4)
                        .open_or_create()?)
                };
                let sub = service("ping")?.subscriber_builder().create()?;
                let publ = service("pong")?.publisher_builder().create()?;
                barrier.wait();
                for _ in 0..total {
                    let s = loop {
                        if let Ok(Some(s)) = sub.receive() {
                            break *s;
                        }
                        std::hint::spin_loop();
                    };
                    let _ = publ.send_copy(s);
                }
                Ok(())
            };
            if let Err(e) = run() {
                eprintln!("bare iceoryx2 pong failed: {e:#}");
            }
        },
    );
    drop(node);
    Ok(h)
}

fn etic_ports(cpus: [usize; 2], n: usize, wait: WaitStrategy) -> Result<LatencyHistogram> {
    let ctx = bench_context(wait)?;
    let qos = ChannelQos::queue(4);
    let node = create_node::<ipc::Service>(&ctx, "bench-ping")?;
    let ping_out = Outbox::<ipc::Service, StateSample>::open(&node, &ctx, "ping", qos)?;
    let pong_in = Inbox::<ipc::Service, StateSample>::open(&node, &ctx, "pong", qos)?;
    let ctx2 = ctx.clone();
    let payload = sample();
    let h = ping_pong(
        cpus,
        n,
        || {
            let _ = ping_out.send(payload);
            let _ = pong_in.receive_until(u64::MAX);
        },
        move |total, barrier| {
            let run = || -> Result<()> {
                let node = create_node::<ipc::Service>(&ctx2, "bench-pong")?;
                let ping_in = Inbox::<ipc::Service, StateSample>::open(&node, &ctx2, "ping", qos)?;
                let pong_out =
                    Outbox::<ipc::Service, StateSample>::open(&node, &ctx2, "pong", qos)?;
                barrier.wait();
                for _ in 0..total {
                    if let Some(s) = ping_in.receive_until(u64::MAX)? {
                        pong_out.send(s)?;
                    }
                }
                Ok(())
            };
            if let Err(e) = run() {
                eprintln!("etic pong failed: {e:#}");
            }
        },
    );
    drop((ping_out, pong_in, node));
    etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(&ctx);
    Ok(h)
}

fn unix_socket(cpus: [usize; 2], n: usize) -> Result<LatencyHistogram> {
    let (mut a, mut b) = std::os::unix::net::UnixStream::pair()?;
    let size = std::mem::size_of::<StateSample>();
    let mut out = vec![7u8; size];
    let mut back = vec![0u8; size];
    let h = ping_pong(
        cpus,
        n,
        move || {
            let _ = a.write_all(&out);
            let _ = a.read_exact(&mut back);
            out[0] = out[0].wrapping_add(1);
        },
        move |total, barrier| {
            barrier.wait();
            let mut buf = vec![0u8; size];
            for _ in 0..total {
                if b.read_exact(&mut buf).is_err() || b.write_all(&buf).is_err() {
                    break;
                }
            }
        },
    );
    Ok(h)
}

fn parse_cpus(text: &str) -> Result<[usize; 2]> {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let bad = || {
        crate::BadInput(format!(
            "--cpu must be two CPU numbers below {cpus}, A,B, got {text:?}"
        ))
    };
    let parts: Vec<usize> = text
        .split(',')
        .map(|p| p.trim().parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad())?;
    match parts[..] {
        [a, b] if a < cpus && b < cpus => Ok([a, b]),
        _ => Err(bad().into()),
    }
}

/// Runs the benchmark and prints its figures.
pub fn run(args: &Args) -> Result<()> {
    let cpus = parse_cpus(&args.cpu)?;
    if let Some(dir) = &args.plot_dir {
        crate::check_plot_dir(dir)?;
    }
    let n = args.round_trips.max(1);
    let slow = (n / 5).max(1);
    let mut measured: Vec<(String, usize, LatencyHistogram)> = Vec::new();
    let mut step = |name: &str, rounds: usize, f: &dyn Fn() -> Result<LatencyHistogram>| {
        if !args.json {
            eprintln!("measuring {name} ({rounds} round trips)...");
        }
        f().map(|h| measured.push((name.to_string(), rounds, h)))
    };
    step("floor: atomic ping-pong, 2 threads", n, &|| {
        Ok(floor(cpus, n))
    })?;
    step("iceoryx2 pub/sub, busy poll", n, &|| bare_iceoryx2(cpus, n))?;
    step("etic ports, spin", n, &|| {
        etic_ports(cpus, n, WaitStrategy::Spin)
    })?;
    step("etic ports, hybrid", slow, &|| {
        etic_ports(cpus, slow, WaitStrategy::Hybrid)
    })?;
    step("etic ports, block", slow, &|| {
        etic_ports(cpus, slow, WaitStrategy::Block)
    })?;
    step("unix socket pair, blocking", slow, &|| {
        unix_socket(cpus, slow)
    })?;
    let floor_p50 = measured[0].2.summary().p50.max(1) as f64;
    let rows: Vec<Row> = measured
        .iter()
        .map(|(name, rounds, h)| Row {
            transport: name.clone(),
            round_trips: *rounds,
            one_way_ns: h.summary(),
            p50_ratio_to_floor: h.summary().p50 as f64 / floor_p50,
        })
        .collect();
    let p50 = |i: usize| rows[i].one_way_ns.p50.max(1) as f64;
    let report = Report {
        cpus,
        payload_bytes: std::mem::size_of::<StateSample>(),
        etic_spin_over_bare: p50(2) / p50(1),
        bare_over_socket: p50(1) / p50(5),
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
            report.payload_bytes, cpus[0], cpus[1]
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
    println!(
        "one-way latency (half round trip), {} byte payload, threads on CPUs {} and {}:",
        report.payload_bytes, cpus[0], cpus[1]
    );
    println!(
        "  {:<38} {:>9} {:>9} {:>9} {:>10} {:>8}",
        "transport", "p50 ns", "p99 ns", "p99.9 ns", "max ns", "p50/floor"
    );
    for r in &report.rows {
        let s = &r.one_way_ns;
        println!(
            "  {:<38} {:>9} {:>9} {:>9} {:>10} {:>8.1}",
            r.transport, s.p50, s.p99, s.p999, s.max, r.p50_ratio_to_floor
        );
    }
    println!(
        "  etic ports (spin) / bare iceoryx2 at p50: {:.2} (target <= 1.2)",
        report.etic_spin_over_bare
    );
    println!(
        "  bare iceoryx2 / unix socket at p50: {:.2} (target <= 0.5)",
        report.bare_over_socket
    );
    Ok(())
}
