//! `etic-bench loop`: the real three-process loop at a list of speeds and replica counts, each
//! until at least N impulses, reporting violations, the largest real delay against `tau_max`,
//! the share of the slack used, the tails of every hop, CPU, the violation rate against the
//! machine's own stalls probed beside each run, and the highest speed with zero violations; over
//! shared memory, or across two host domains bridged over Zenoh (`--transport`).

use crate::compare;
use anyhow::{Context, Result};
use etic::launch::launch;
use etic::report::run::{merge, RunReport};
use etic::report::simulate_scenario;
use etic_common::ipc::latency::LatencySummary;
use etic_common::ipc::run::{RunArgs, RunContext};
use etic_common::ipc::signals::stop_requested;
use etic_spec::scenario::ScenarioArgs;
use etic_spec::settings::HostSplit;
use serde::Serialize;

/// Flags of `etic-bench loop`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Speeds to run at, comma separated, or `auto`: for each kind of run, the highest speed
    /// with zero violations over the impulses, searched from 10 by half decades up to the first
    /// failure, then bisected to within 25 % (every speed tried is a row).
    #[arg(long, allow_hyphen_values = true, default_value = "1,10,100,300,1000")]
    speeds: String,
    /// Trigger and actuator replicas to run each speed with, comma separated (1, 2 or both: one
    /// run per speed and count, alternated, so that the counts meet the same machine); R/P for
    /// P plant replicas beside R (R alone: as many as R, as `etic run --replicas R`; 2/1: the
    /// trigger and actuator replicas without the plant's shadow; over zenoh with the plant alone
    /// on its host always R/1).
    #[arg(long, allow_hyphen_values = true, default_value = "1")]
    replicas: String,
    /// Impulses to reach at each speed (the horizon is chosen from a simulation's impulse rate).
    #[arg(long, allow_hyphen_values = true, default_value_t = 1000)]
    impulses: u64,
    /// Wait strategy for every speed (default: each speed's own default).
    #[arg(long, value_enum)]
    wait: Option<etic_common::ipc::run::WaitStrategy>,
    /// Scheduling of the roles, comma separated: off (the fair scheduler), on (`--realtime`:
    /// SCHED_FIFO, which needs CAP_SYS_NICE or an rtprio limit), or off,on (one run of each per
    /// speed and replica count, alternated).
    #[arg(long, default_value = "off", value_name = "off,on")]
    realtime: String,
    /// How the plant's host and the control host meet, comma separated: shm (one iceoryx2
    /// domain, the plain loop), zenoh (`etic run --hosts`: two domains bridged over Zenoh on a
    /// Unix socket, the plant alone on its host; needs etic-bridge built beside etic-bench),
    /// zenoh:plant-actuator or zenoh:plant-trigger (`--split`: that role beside the plant); one
    /// run of each per speed, replica count and scheduling, alternated.
    #[arg(long, default_value = "shm", value_name = "shm,zenoh")]
    transport: String,
    /// Wall seconds of the machine probe beside each run (both CPUs spinning at once). Stalls
    /// of both CPUs together come a few times a minute: a short probe often sees none.
    #[arg(long, allow_hyphen_values = true, default_value_t = MACHINE_PROBE_SECONDS, value_name = "SECONDS")]
    probe_seconds: f64,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
    /// Write each speed's real-delay histogram and per-hop latency curves into DIR
    /// (real-delay-speed-S.svg/.png, latency-speed-S.svg/.png).
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<std::path::PathBuf>,
    /// Prefix of the run ids (one run per speed), so of every shared-memory and iceoryx2 file of
    /// the runs (letters, digits, - and _; at most 24) [default: a random one].
    #[arg(long, value_name = "PREFIX")]
    run_id_prefix: Option<String>,
    /// Another build to compare with: DIR holds its etic-bench and roles (a target/release
    /// directory). Each run of this build is followed by that build's run of the same speed and
    /// kind, its own `etic-bench loop` for one speed; with `--speeds auto` each build searches its
    /// own frontier, the two taking turns.
    #[arg(long, value_name = "DIR")]
    compare: Option<std::path::PathBuf>,
}

/// A network hop's median and tail.
#[derive(Debug, Serialize)]
struct NetHop {
    p50: u64,
    p99: u64,
    max: u64,
}

impl NetHop {
    fn of(s: &Option<LatencySummary>) -> Option<Self> {
        s.map(|s| Self {
            p50: s.p50,
            p99: s.p99,
            max: s.max,
        })
    }
}

#[derive(Debug, Serialize)]
struct Tail {
    p9999: u64,
    max: u64,
}

impl From<&Option<LatencySummary>> for Tail {
    fn from(s: &Option<LatencySummary>) -> Self {
        s.map_or(Tail { p9999: 0, max: 0 }, |s| Tail {
            p9999: s.p9999,
            max: s.max,
        })
    }
}

#[derive(Debug, Serialize)]
struct Row {
    speed: f64,
    /// Trigger and actuator replicas.
    replicas: u32,
    /// Plant replicas.
    plant_replicas: u32,
    wait: String,
    /// Whether the roles ran under SCHED_FIFO (`--realtime`).
    realtime: bool,
    /// `shm`, or `zenoh` across two host domains (`zenoh:SPLIT` with a role beside the plant).
    transport: &'static str,
    horizon: f64,
    /// Events the trigger published (each is applied on time, late, lost or still pending).
    events: u64,
    /// Impulses applied.
    impulses: u64,
    /// Events whose impulse came at or past `tau_max`, or never came (late + lost).
    violations: u64,
    /// Violations whose snapshot was published after `t_k + tau` (the state path was late).
    late_snapshot: u64,
    /// Across hosts: impulses on time by no more than the clock uncertainty, so not certified.
    uncertain: u64,
    /// Across hosts: the clock uncertainty at the end of the run [wall us].
    clock_uncertainty_us: Option<f64>,
    /// Across hosts: the network hop of the samples, of the snapshots (when the trigger and
    /// the actuator stand apart) and of the impulses, one way [wall ns].
    net_state_ns: Option<NetHop>,
    #[serde(skip_serializing_if = "Option::is_none")]
    net_snapshot_ns: Option<NetHop>,
    net_impulse_ns: Option<NetHop>,
    tau: f64,
    tau_max: Option<f64>,
    max_delay: Option<f64>,
    /// `(max_delay - tau) / (tau_max - tau)`: how much of the slack the run used.
    slack_used: Option<f64>,
    fire_error_ns: Tail,
    /// Its p99 [ns].
    fire_p99_ns: Option<u64>,
    /// The fire error of the impulses the plant applied: with replicas, of the first copy.
    applied_fire_error_ns: Tail,
    /// Its p99 [ns].
    applied_fire_p99_ns: Option<u64>,
    state_ns: Tail,
    snapshot_ns: Tail,
    impulse_ns: Tail,
    /// The state and impulse hops' median and p99 [wall ns]: over the network across hosts.
    state_p50_ns: Option<u64>,
    state_p99_ns: Option<u64>,
    impulse_p50_ns: Option<u64>,
    impulse_p99_ns: Option<u64>,
    cores_used: f64,
    /// Cores each process used over the run (its lives together), as it reported its CPU
    /// seconds: `plant`, `plant.1`, `trigger.0`, ... (a process killed before it reported counts
    /// only in `cores_used`).
    cores_by_process: Vec<ProcessCores>,
    wall_seconds: f64,
    stop: String,
    /// Violations per event (at most 1: a lost event is a violation without an impulse, so a
    /// share of impulses could pass 100%).
    violation_rate: f64,
    /// The machine's floor at this speed, probed just after the run (see `etic bench jitter`):
    /// share of time a spinning thread spent inside stalls longer than the wall slack (`null`
    /// when the probe was invalid: see `machine_probe_invalid`).
    machine_share_inside_stalls_longer_than_slack: Option<f64>,
    /// Such stalls per second on the worst CPU.
    machine_stalls_longer_than_slack_per_second: Option<f64>,
    /// Why the machine probe gave no figure (the benchmark was stopped while it ran), if it did
    /// not.
    machine_probe_invalid: Option<String>,
    /// Share of time the first two CPUs, spinning at once, were both inside such a stall: the
    /// floor under replicas spread over them (none with a single CPU).
    machine_both_share_inside_stalls_longer_than_slack: Option<f64>,
    /// `violation_rate / machine_share_inside_stalls_longer_than_slack`: how many times the
    /// loop's violation rate is the share of time one CPU is stalled past the slack (above 1: the
    /// loop amplifies the machine's stalls; `null` when the probe saw none).
    amplification_vs_single_cpu: Option<f64>,
    /// `violation_rate / machine_both_share_inside_stalls_longer_than_slack`: the same against
    /// both CPUs stalled at once, the floor under replicas.
    amplification_vs_both_cpus: Option<f64>,
    /// The fire error no wait strategy beats here, from the same probe: a thread spinning on the
    /// actuator's CPU (one replica) or on either of two (replicas, the first copy winning) for an
    /// instant drawn at random (see `etic bench jitter`).
    machine_fire_floor: Option<crate::jitter::LatenessFloor>,
    /// From that floor: the chance that this run's impulses show a fire error p99 within 5 us,
    /// and a maximum within 50 us (the speed-1 targets of issue 11).
    machine_chance_fire_p99_within_5_us: Option<f64>,
    machine_chance_fire_max_within_50_us: Option<f64>,
}

#[derive(Debug, Serialize)]
struct Report {
    impulses_per_speed: u64,
    rows: Vec<Row>,
    /// Over every replica count.
    highest_speed_without_violations: Option<f64>,
    /// Per replica count (`"1"`, `"2"`).
    highest_speed_without_violations_by_replicas: std::collections::BTreeMap<String, Option<f64>>,
    /// With `--compare`: the other build's runs, alternated with these.
    #[serde(skip_serializing_if = "Option::is_none")]
    compared: Option<ComparedReport>,
}

/// The other build's runs of `--compare`.
#[derive(Debug, Serialize)]
struct ComparedReport {
    dir: std::path::PathBuf,
    rows: Vec<crate::compare::ComparedRow>,
    /// Per kind of run, as `highest_speed_without_violations_by_replicas`.
    highest_speed_without_violations_by_replicas: std::collections::BTreeMap<String, Option<f64>>,
}

/// `rate / share`, where the share is above zero.
fn ratio(rate: f64, share: Option<f64>) -> Option<f64> {
    share.filter(|&s| s > 0.0).map(|s| rate / s)
}

/// `violations` as a share of `events`; no event, no violation.
fn violation_share(violations: u64, events: u64) -> f64 {
    if events == 0 {
        0.0
    } else {
        violations.min(events) as f64 / events as f64
    }
}

fn row(
    speed: f64,
    r: &RunReport,
    tau: f64,
    machine: Result<
        (
            crate::jitter::SpeedFloor,
            Option<crate::jitter::LatenessFloor>,
        ),
        String,
    >,
) -> Row {
    let v = &r.verdict;
    let violation_rate = violation_share(v.violations, r.accounting.events);
    let (floor, fire_floor, machine_probe_invalid) = match machine {
        Ok((floor, fire_floor)) => (Some(floor), fire_floor, None),
        Err(why) => (None, None, Some(why)),
    };
    let chances = fire_floor
        .as_ref()
        .map(|f| f.chance_of_fire_targets(r.impulses));
    let share = floor.as_ref().map(|f| f.share_of_time_inside);
    let both_share = floor.as_ref().and_then(|f| f.both_share_of_time_inside);
    Row {
        machine_fire_floor: fire_floor,
        machine_chance_fire_p99_within_5_us: chances.map(|c| c.0),
        machine_chance_fire_max_within_50_us: chances.map(|c| c.1),
        violation_rate,
        amplification_vs_single_cpu: ratio(violation_rate, share),
        amplification_vs_both_cpus: ratio(violation_rate, both_share),
        replicas: r.params.run.replicas.unwrap_or(1),
        plant_replicas: r.params.run.plant_replicas.unwrap_or(1),
        realtime: r.params.run.realtime.unwrap_or(false),
        transport: Transport::of_run(&r.params.run).name(),
        uncertain: v.uncertain,
        clock_uncertainty_us: v.clock_uncertainty.map(|u| u / speed * 1e6),
        net_state_ns: r.network.as_ref().and_then(|n| NetHop::of(&n.state_hop_ns)),
        net_snapshot_ns: r
            .network
            .as_ref()
            .and_then(|n| NetHop::of(&n.snapshot_hop_ns)),
        net_impulse_ns: r
            .network
            .as_ref()
            .and_then(|n| NetHop::of(&n.impulse_hop_ns)),
        events: r.accounting.events,
        machine_share_inside_stalls_longer_than_slack: share,
        machine_stalls_longer_than_slack_per_second: floor
            .as_ref()
            .map(|f| f.stalls_longer_than_slack_per_second),
        machine_both_share_inside_stalls_longer_than_slack: both_share,
        machine_probe_invalid,
        speed,
        wait: r.params.run.wait.clone().unwrap_or_default(),
        horizon: r.params.scenario.simulation.horizon.unwrap_or(0.0),
        impulses: r.impulses,
        violations: v.violations,
        late_snapshot: v.violations_with_late_snapshot,
        tau,
        tau_max: v.tau_max,
        max_delay: v.max_delay,
        slack_used: v
            .tau_max
            .zip(v.max_delay)
            .map(|(m, d)| (d - tau) / (m - tau)),
        fire_error_ns: (&r.latency.fire_error).into(),
        fire_p99_ns: r.latency.fire_error.map(|s| s.p99),
        applied_fire_error_ns: (&r.latency.applied_fire_error).into(),
        applied_fire_p99_ns: r.latency.applied_fire_error.map(|s| s.p99),
        state_ns: (&r.latency.state).into(),
        snapshot_ns: (&r.latency.snapshot).into(),
        impulse_ns: (&r.latency.impulse).into(),
        state_p50_ns: r.latency.state.map(|s| s.p50),
        state_p99_ns: r.latency.state.map(|s| s.p99),
        impulse_p50_ns: r.latency.impulse.map(|s| s.p50),
        impulse_p99_ns: r.latency.impulse.map(|s| s.p99),
        cores_used: r.resources.cores_used,
        cores_by_process: cores_by_process(r),
        wall_seconds: r.resources.wall_seconds,
        stop: serde_json::to_value(&r.stop)
            .ok()
            .and_then(|v| v["kind"].as_str().map(str::to_string))
            .unwrap_or_default(),
    }
}

/// The cores one process of a run used.
#[derive(Debug, Serialize)]
struct ProcessCores {
    /// `plant`, `plant.1`, `trigger.0`, ...
    process: String,
    cores: f64,
}

/// Each process's cores over the run, in launch order, its lives summed.
fn cores_by_process(r: &RunReport) -> Vec<ProcessCores> {
    let wall = r.resources.wall_seconds.max(1e-9);
    let mut cores: Vec<ProcessCores> = Vec::new();
    for p in &r.processes {
        let Some(cpu) = p.cpu_seconds else { continue };
        match cores.iter_mut().find(|c| c.process == p.name) {
            Some(c) => c.cores += cpu / wall,
            None => cores.push(ProcessCores {
                process: p.name.clone(),
                cores: cpu / wall,
            }),
        }
    }
    cores
}

/// `plant 0.310, trigger 0.120, ...`.
fn cores_in_words(cores: &[ProcessCores]) -> String {
    let each: Vec<String> = cores
        .iter()
        .map(|c| format!("{} {:.3}", c.process, c.cores))
        .collect();
    each.join(", ")
}

/// Wall seconds of the machine-noise probe beside each speed's run.
const MACHINE_PROBE_SECONDS: f64 = 2.0;

/// Runs the benchmark and prints its figures.
pub fn run(args: &Args) -> Result<()> {
    let plan = Plan::of(args)?;
    let mut figures = etic::figures::FigureWriter::new();
    let (rows, compared_rows) = run_plan(args, &plan, &mut figures)?;
    let report = report_of(args, &plan.kinds, rows, compared_rows);
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_table(&report);
    Ok(())
}

/// What one `bench loop` runs, from its flags, every one checked before the first run.
struct Plan {
    /// The speeds listed, or `None` for `--speeds auto`.
    speeds: Option<Vec<f64>>,
    /// Each kind of run once, in the order the flags give them.
    kinds: Vec<RunKind>,
    /// The scenario, its horizon set for the impulses asked for.
    scenario: etic_spec::scenario::Scenario,
    /// The run ids' prefix.
    prefix: String,
    /// `--compare`'s `etic-bench`.
    compared_bench: Option<std::path::PathBuf>,
}

impl Plan {
    fn of(args: &Args) -> Result<Self> {
        let speeds = match args.speeds.trim() {
            "auto" => None,
            listed => Some(crate::parse_speeds(listed)?),
        };
        let kinds = kinds_of(args)?;
        // The launched roles certify a formula plant by boxes only: so does this launcher.
        etic_model::formula_plant::certify_by_boxes_only();
        let mut scenario = args
            .scenario
            .validate()
            .map_err(|e| crate::BadInput(e.to_string()))?;
        check_sizes(args)?;
        let prefix = crate::stop::run_id_prefix(args.run_id_prefix.as_deref())?;
        let compared_bench = args
            .compare
            .as_deref()
            .map(compare::compared_bench)
            .transpose()?;
        if let Some(dir) = &args.plot_dir {
            crate::check_plot_dir(dir)?;
        }
        scenario.horizon = horizon_for(&scenario, args.impulses)?;
        etic_common::ipc::run::quiet_transport_logs();
        Ok(Self {
            speeds,
            kinds,
            scenario,
            prefix,
            compared_bench,
        })
    }
}

/// `--impulses` and `--probe-seconds` within what a run can use.
fn check_sizes(args: &Args) -> Result<()> {
    if args.impulses == 0 {
        return Err(crate::BadInput("--impulses must be at least 1".into()).into());
    }
    if !(args.probe_seconds.is_finite() && (0.1..=600.0).contains(&args.probe_seconds)) {
        return Err(crate::BadInput(format!(
            "--probe-seconds must be from 0.1 to 600, got {}",
            etic_model::short_number::short(args.probe_seconds)
        ))
        .into());
    }
    Ok(())
}

/// Every kind of run the flags ask for (replicas x scheduling x transport), each once; real-time
/// ones refused up front where this process may not have them.
fn kinds_of(args: &Args) -> Result<Vec<RunKind>> {
    let replica_counts = parse_replicas(&args.replicas)?;
    let realtimes = parse_realtime(&args.realtime)?;
    let transports = parse_transports(&args.transport)?;
    if realtimes.contains(&true) {
        if let Some(why) = etic_common::ipc::clock::realtime_refusal() {
            return Err(crate::BadInput(format!("--realtime on: {why}")).into());
        }
    }
    let kinds = replica_counts
        .iter()
        .flat_map(|&layout| realtimes.iter().map(move |&realtime| (layout, realtime)))
        .flat_map(|(layout, realtime)| {
            transports.iter().map(move |&transport| RunKind {
                // With the plant alone on its host the run has no shadow (`etic run --hosts`
                // refuses it there): R replicas are R/1.
                layout: match transport {
                    Transport::Zenoh(HostSplit::Plant) => (layout.0, 1),
                    _ => layout,
                },
                realtime,
                transport,
            })
        })
        .fold(Vec::new(), |mut unique, kind| {
            if !unique.contains(&kind) {
                unique.push(kind);
            }
            unique
        });
    Ok(kinds)
}

/// Runs the plan: each listed speed with each kind in turn, or each kind's frontier search;
/// with `--compare`, the other build's run of the same speed and kind after each.
fn run_plan(
    args: &Args,
    plan: &Plan,
    figures: &mut etic::figures::FigureWriter,
) -> Result<(Vec<Row>, Vec<compare::ComparedRow>)> {
    let mut run_one = |i: usize, kind: RunKind, speed: f64| {
        let run_id = format!(
            "{}s{i}r{}{}{}",
            plan.prefix,
            layout_name(kind.layout).replace('/', "p"),
            if kind.realtime { "t" } else { "" },
            kind.transport.run_id_mark()
        );
        run_speed(args, &plan.scenario, (run_id, kind), speed, figures)
    };
    let argv: Vec<String> = std::env::args().collect();
    let mut run_other = plan.compared_bench.as_ref().map(|bench| {
        let argv = &argv;
        move |kind: RunKind, speed: f64| {
            let realtime = if kind.realtime { "on" } else { "off" };
            let layout = layout_name(kind.layout);
            let kind_of = (layout.as_str(), realtime, kind.transport.name());
            let prefix = crate::stop::unique_run_id("c");
            let other = compare::compared_args(argv, speed, kind_of, (args.impulses, &prefix));
            compare::run_compared(bench, &other, kind.name())
        }
    });
    let Some(speeds) = &plan.speeds else {
        let other = run_other
            .as_mut()
            .map(|r| r as &mut dyn FnMut(RunKind, f64) -> Result<compare::ComparedRow>);
        return search_frontiers(&plan.kinds, args.impulses, &mut run_one, other);
    };
    let (mut rows, mut compared_rows) = (Vec::new(), Vec::new());
    for (i, &speed) in speeds.iter().enumerate() {
        for &kind in &plan.kinds {
            rows.push(run_one(i, kind, speed)?);
            if let Some(run_other) = run_other.as_mut() {
                compared_rows.push(run_other(kind, speed)?);
            }
        }
    }
    Ok((rows, compared_rows))
}

/// The highest speed of `speeds` (`None` if there is none).
fn highest(speeds: impl Iterator<Item = f64>) -> Option<f64> {
    speeds.fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.max(s))))
}

/// The report of the runs: every row, and each kind's highest speed that held, this build's
/// and the compared one's.
fn report_of(
    args: &Args,
    kinds: &[RunKind],
    rows: Vec<Row>,
    compared_rows: Vec<compare::ComparedRow>,
) -> Report {
    // An impulse on time by less than the clock uncertainty is not certified: no zero.
    let held_speeds = |of_kind: &dyn Fn(&Row) -> bool| {
        highest(
            rows.iter()
                .filter(|r| of_kind(r) && held(r, args.impulses))
                .map(|r| r.speed),
        )
    };
    let by_kind = kinds
        .iter()
        .map(|kind| {
            let of_kind = |r: &Row| {
                (r.replicas, r.plant_replicas) == kind.layout
                    && r.realtime == kind.realtime
                    && r.transport == kind.transport.name()
            };
            (kind.name(), held_speeds(&of_kind))
        })
        .collect();
    let compared = args.compare.clone().map(|dir| ComparedReport {
        dir,
        highest_speed_without_violations_by_replicas: kinds
            .iter()
            .map(|kind| {
                let of_kind = compared_rows
                    .iter()
                    .filter(|r| r.kind == kind.name() && r.held(args.impulses));
                (kind.name(), highest(of_kind.map(|r| r.speed)))
            })
            .collect(),
        rows: compared_rows,
    });
    Report {
        impulses_per_speed: args.impulses,
        highest_speed_without_violations: held_speeds(&|_| true),
        highest_speed_without_violations_by_replicas: by_kind,
        rows,
        compared,
    }
}

/// Whether a run held the guarantee over the impulses asked for: no violation, none uncertain
/// (an impulse on time by less than the clock uncertainty is not certified), to the horizon.
fn held(r: &Row, impulses: u64) -> bool {
    r.violations == 0 && r.uncertain == 0 && r.stop == "horizon" && r.impulses >= impulses
}

/// The other build's runner of `--compare`: one run of a kind at a speed.
type CompareRunner<'a> = &'a mut dyn FnMut(RunKind, f64) -> Result<compare::ComparedRow>;

/// `--speeds auto`: a frontier search per kind of run (and per build, with `--compare`), the
/// kinds and builds taking turns so that each round of runs meets the same machine; every run
/// is a row.
fn search_frontiers(
    kinds: &[RunKind],
    impulses: u64,
    run_one: &mut dyn FnMut(usize, RunKind, f64) -> Result<Row>,
    mut run_other: Option<CompareRunner<'_>>,
) -> Result<(Vec<Row>, Vec<compare::ComparedRow>)> {
    let fastest = etic_spec::settings::MAX_SPEED;
    let mut searches = vec![crate::frontier::FrontierSearch::new(fastest); kinds.len()];
    let mut others = searches.clone();
    let (mut rows, mut compared) = (Vec::new(), Vec::new());
    for round in 0.. {
        let mut ran = false;
        for (i, &kind) in kinds.iter().enumerate() {
            let mine = |speed| run_one(round, kind, speed);
            ran |= search_step(&mut searches[i], mine, |r| held(r, impulses), &mut rows)?;
            if let Some(run_other) = run_other.as_mut() {
                let theirs = |speed| run_other(kind, speed);
                ran |= search_step(&mut others[i], theirs, |r| r.held(impulses), &mut compared)?;
            }
        }
        if !ran {
            break;
        }
    }
    Ok((rows, compared))
}

/// One run of `search` at its next speed, if it has one, recorded in it and pushed onto `rows`;
/// whether it ran.
fn search_step<R>(
    search: &mut crate::frontier::FrontierSearch,
    run: impl FnOnce(f64) -> Result<R>,
    held: impl Fn(&R) -> bool,
    rows: &mut Vec<R>,
) -> Result<bool> {
    let Some(speed) = search.next_speed() else {
        return Ok(false);
    };
    let row = run(speed)?;
    search.record(speed, held(&row));
    rows.push(row);
    Ok(true)
}

/// Trigger and actuator replicas, and plant replicas, of one run: `R`, or `R/P` with plant
/// replicas.
fn layout_name((replicas, plant_replicas): (u32, u32)) -> String {
    if plant_replicas == replicas {
        replicas.to_string()
    } else {
        format!("{replicas}/{plant_replicas}")
    }
}

/// As [`layout_name`], with ` realtime` for a run under SCHED_FIFO.
/// A kind of run as its key names it (`2`, `1 realtime`, `2 zenoh:plant-actuator`), in words:
/// `2 replica(s)`, `1 replica(s), realtime`, `2 replica(s) over zenoh:plant-actuator`.
pub(crate) fn kind_in_words(key: &str) -> String {
    let mut words = key.split_whitespace();
    let mut out = format!("{} replica(s)", words.next().unwrap_or(key));
    for word in words {
        if word == "realtime" {
            out.push_str(", realtime");
        } else {
            out.push_str(&format!(" over {word}"));
        }
    }
    out
}

fn run_layout_name(layout: (u32, u32), realtime: bool) -> String {
    let name = layout_name(layout);
    if realtime {
        format!("{name} realtime")
    } else {
        name
    }
}

/// What one run of a speed is: its replicas, its scheduling and its transport.
#[derive(Debug, Clone, Copy, PartialEq)]
struct RunKind {
    /// Trigger and actuator replicas, and plant replicas.
    layout: (u32, u32),
    /// Under SCHED_FIFO.
    realtime: bool,
    /// Shared memory, or across two host domains over Zenoh.
    transport: Transport,
}

impl RunKind {
    /// As [`run_layout_name`], with the transport for a run across hosts (` zenoh`).
    fn name(self) -> String {
        let name = run_layout_name(self.layout, self.realtime);
        match self.transport {
            Transport::Shm => name,
            across => format!("{name} {}", across.name()),
        }
    }
}

/// How the hosts of a run meet: one iceoryx2 domain, or two bridged over Zenoh with a split.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transport {
    Shm,
    Zenoh(HostSplit),
}

impl Transport {
    /// Every transport, as `--transport` names them.
    const ALL: [Transport; 4] = [
        Self::Shm,
        Self::Zenoh(HostSplit::Plant),
        Self::Zenoh(HostSplit::PlantActuator),
        Self::Zenoh(HostSplit::PlantTrigger),
    ];

    /// Its name in `--transport` and in the rows.
    fn name(self) -> &'static str {
        match self {
            Self::Shm => "shm",
            Self::Zenoh(HostSplit::Plant) => "zenoh",
            Self::Zenoh(HostSplit::PlantActuator) => "zenoh:plant-actuator",
            Self::Zenoh(HostSplit::PlantTrigger) => "zenoh:plant-trigger",
        }
    }

    /// The transport of a run, from its report's run table.
    fn of_run(run: &etic_spec::run_spec::RunTable) -> Self {
        if !run.hosts.unwrap_or(false) {
            return Self::Shm;
        }
        let split = run.split.as_deref().unwrap_or("plant");
        Self::ALL
            .into_iter()
            .find(|t| matches!(t, Self::Zenoh(s) if s.as_str() == split))
            .unwrap_or(Self::Zenoh(HostSplit::Plant))
    }

    /// What the run ids of its runs carry.
    fn run_id_mark(self) -> &'static str {
        match self {
            Self::Shm => "",
            Self::Zenoh(HostSplit::Plant) => "z",
            Self::Zenoh(HostSplit::PlantActuator) => "za",
            Self::Zenoh(HostSplit::PlantTrigger) => "zt",
        }
    }

    /// The split across hosts, `None` on shared memory.
    fn split(self) -> Option<HostSplit> {
        match self {
            Self::Shm => None,
            Self::Zenoh(split) => Some(split),
        }
    }
}

/// `--transport`: transports of [`Transport::ALL`], comma separated, each once.
fn parse_transports(text: &str) -> Result<Vec<Transport>> {
    let choices: Vec<(&str, Transport)> = Transport::ALL.iter().map(|&t| (t.name(), t)).collect();
    let names: Vec<&str> = choices.iter().map(|(name, _)| *name).collect();
    let expected = format!("one or more of {}, comma separated", names.join(", "));
    parse_list("transport", text, &choices, &expected)
}

/// `--realtime`: off, on, or both, comma separated, each once.
fn parse_realtime(text: &str) -> Result<Vec<bool>> {
    parse_list(
        "realtime",
        text,
        &[("off", false), ("on", true)],
        "off, on or off,on",
    )
}

/// A flag that names some of `choices`, comma separated, each once, in the order given;
/// `expected` says what it takes.
fn parse_list<T: Copy + PartialEq>(
    flag: &str,
    text: &str,
    choices: &[(&str, T)],
    expected: &str,
) -> Result<Vec<T>> {
    let mut chosen = Vec::new();
    for part in text.split(',') {
        let Some(&(_, choice)) = choices.iter().find(|(name, _)| *name == part.trim()) else {
            return Err(
                crate::BadInput(format!("--{flag} must be {expected}, got {text:?}")).into(),
            );
        };
        if chosen.contains(&choice) {
            return Err(crate::BadInput(format!(
                "--{flag} names {} twice in {text:?}; expected {expected}",
                part.trim()
            ))
            .into());
        }
        chosen.push(choice);
    }
    Ok(chosen)
}

/// `--replicas`: replica counts from 1 to [`etic_spec::settings::MAX_REPLICAS`], each `R` (as
/// many plant replicas) or `R/P` with `P` plant replicas from 1 to `R`, comma separated.
fn parse_replicas(text: &str) -> Result<Vec<(u32, u32)>> {
    let max = etic_spec::settings::MAX_REPLICAS;
    let bad = || {
        crate::BadInput(format!(
            "--replicas must be counts from 1 to {max}, each R or R/P with P plant replicas from \
             1 to R, comma separated, got {text:?}"
        ))
    };
    let layout = |part: &str| -> Option<(u32, u32)> {
        let (r, p) = match part.trim().split_once('/') {
            Some((r, p)) => (r.parse::<u32>().ok()?, p.parse::<u32>().ok()?),
            None => {
                let r = part.trim().parse::<u32>().ok()?;
                (r, r)
            }
        };
        ((1..=max).contains(&r) && (1..=r).contains(&p)).then_some((r, p))
    };
    let counts: Vec<(u32, u32)> = text
        .split(',')
        .map(layout)
        .collect::<Option<_>>()
        .ok_or_else(bad)?;
    if counts.is_empty() {
        return Err(bad().into());
    }
    Ok(counts)
}

/// The horizon that gives `impulses`, from the one-process loop's impulse rate.
fn horizon_for(scenario: &etic_spec::scenario::Scenario, impulses: u64) -> Result<f64> {
    let probe_horizon = 100.0;
    let mut probe_scenario = scenario.clone();
    probe_scenario.horizon = probe_horizon;
    let (probe, _) = simulate_scenario(&probe_scenario, false);
    let rate = probe.impulses as f64 / probe_horizon;
    if rate <= 0.0 {
        return Err(crate::BadInput("this scenario fires no impulse in 100 model s".into()).into());
    }
    Ok((impulses as f64 / rate * 1.15).ceil())
}

/// One speed: the loop launched as run `run_id`, merged, set beside the machine's noise, its
/// figures written and its line printed.
fn run_speed(
    args: &Args,
    scenario: &etic_spec::scenario::Scenario,
    (run_id, kind): (String, RunKind),
    speed: f64,
    figures: &mut etic::figures::FigureWriter,
) -> Result<Row> {
    if stop_requested() {
        return Err(crate::stop::Stopped.into());
    }
    // From here: a stop of the benchmark during the run or the probe voids the probe.
    let continued_before = crate::stop::continued();
    let ((replicas, plant_replicas), realtime) = (kind.layout, kind.realtime);
    let run_args = RunArgs {
        run_id: Some(run_id),
        speed: Some(speed),
        wait: args.wait,
        sample_interval: None,
        stall_timeout: Some(3.0),
        replicas: Some(replicas),
        plant_replicas: Some(plant_replicas),
        realtime: realtime.then_some(true),
        hosts: kind.transport.split().map(|_| true),
        split: kind.transport.split(),
    };
    let settings = run_args
        .validate(scenario)
        .map_err(|e| crate::BadInput(e.to_string()))?;
    if !args.json {
        etic_common::eprintln_whole!(
            "speed {speed}, {} replica(s) ({}{}{}): {} model s, about {:.0} s of wall time...",
            layout_name((replicas, plant_replicas)),
            settings.wait.as_str(),
            if realtime { ", realtime" } else { "" },
            match kind.transport {
                Transport::Shm => String::new(),
                across => format!(", across hosts over {}", across.name()),
            },
            scenario.horizon,
            scenario.horizon / speed
        );
    }
    let ctx = RunContext::new(scenario.clone(), settings)?;
    let mut status = etic::progress::StatusLine::new(false);
    let (horizon, tau) = (scenario.horizon, scenario.tau);
    let tau_max = scenario.analysis().tau_max;
    let launched = launch(&ctx, None, &mut |s| {
        status.update(|| {
            format!(
                "speed {speed}: {}",
                etic::progress::run_status(s, horizon, tau, tau_max)
            )
        })
    })
    .context("launching the loop")?;
    status.finish();
    // Stopped: the launcher has stopped and reaped the roles; a run cut short is no figure.
    if stop_requested() {
        return Err(crate::stop::Stopped.into());
    }
    let report = merge(&ctx, &launched);
    // The machine's noise right after this speed's run, side by side with it.
    let probe = crate::jitter::spin_probes(args.probe_seconds)?;
    if stop_requested() {
        return Err(crate::stop::Stopped.into());
    }
    // Every CPU spun at once, so the probe also gives the share of time both were stalled.
    let machine = crate::jitter::check_not_stopped(&probe, continued_before)
        .map(|()| {
            let mut floor =
                crate::jitter::floors(&probe, crate::jitter::slack_of(scenario), &[speed]);
            (floor.remove(0), crate::jitter::fire_floor(&probe, replicas))
        })
        .map_err(|e| e.to_string());
    let r = row(speed, &report, scenario.tau, machine);
    if let Some(dir) = &args.plot_dir {
        write_speed_figures(figures, dir, &report, (speed, kind))?;
    }
    if !args.json {
        print_speed_line(&r);
    }
    Ok(r)
}

/// The real-delay histogram and the per-hop latency curves of one speed's run.
fn write_speed_figures(
    figures: &mut etic::figures::FigureWriter,
    dir: &std::path::Path,
    report: &RunReport,
    (speed, kind): (f64, RunKind),
) -> Result<()> {
    // One replica keeps the names figures had before replicas.
    let mut suffix = match kind.layout {
        (1, _) => format!("{speed}"),
        (replicas, 1) => format!("{speed}-replicas-{replicas}"),
        (replicas, plants) => format!("{speed}-replicas-{replicas}-plants-{plants}"),
    };
    if kind.realtime {
        suffix.push_str("-realtime");
    }
    if let Some(split) = kind.transport.split() {
        suffix.push_str("-zenoh");
        if split != HostSplit::Plant {
            suffix.push('-');
            suffix.push_str(split.as_str());
        }
    }
    let delays = etic::figures::run_plot::real_delays(report);
    let title = format!(
        "real delay of each impulse: {} at speed {speed}",
        report.trigger
    );
    let svg = etic::figures::run_plot::RealDelayFigure::of(&title, report, &delays).to_svg();
    crate::write_figure(figures, dir, &format!("real-delay-speed-{suffix}"), &svg)?;
    let hops = etic::figures::run_plot::LatencyFigure::hops_of(report);
    let title = format!("one-way latency per hop at speed {speed}");
    let svg = etic::figures::run_plot::LatencyFigure {
        title: &title,
        hops: &hops,
    }
    .to_svg();
    crate::write_figure(figures, dir, &format!("latency-speed-{suffix}"), &svg)
}

/// The line printed on stderr once a speed's run is done.
fn print_speed_line(r: &Row) {
    if r.transport.starts_with("zenoh") {
        let p50 = |h: &Option<NetHop>| {
            h.as_ref()
                .map_or("-".into(), |h| format!("{:.0}", h.p50 as f64 / 1e3))
        };
        etic_common::eprintln_whole!(
            "  across hosts: network hop p50 state {} us, snapshot {} us, impulse {} us; clock \
             uncertainty {} us; {} on time by less than it",
            p50(&r.net_state_ns),
            p50(&r.net_snapshot_ns),
            p50(&r.net_impulse_ns),
            r.clock_uncertainty_us
                .map_or("-".into(), |u| format!("{u:.0}")),
            r.uncertain
        );
    }
    let machine = match (
        &r.machine_probe_invalid,
        r.machine_stalls_longer_than_slack_per_second,
        r.machine_share_inside_stalls_longer_than_slack,
    ) {
        (None, Some(rate), Some(share)) => format!(
            "{rate:.1} stalls/s longer than the slack, {:.3}% of the time inside them, {} on \
             both CPUs at once; violation rate {} x the one-CPU share, {} x the both-CPUs share",
            share * 100.0,
            both_percent(r),
            times(r.amplification_vs_single_cpu),
            times(r.amplification_vs_both_cpus)
        ),
        (why, _, _) => format!("no figure: {}", why.as_deref().unwrap_or("no probe")),
    };
    etic_common::eprintln_whole!(
        "  {} events, {} impulses, {} violations ({:.2}% of events), max delay {}, cores \
         {:.2} ({}); machine: {machine}",
        r.events,
        r.impulses,
        r.violations,
        r.violation_rate * 100.0,
        r.max_delay.map_or("-".into(), |d| format!("{d:.5}")),
        r.cores_used,
        cores_in_words(&r.cores_by_process),
    );
    if let Some(f) = &r.machine_fire_floor {
        let us = |ns: u64| format!("{:.1}", ns as f64 / 1e3);
        let pct = |c: Option<f64>| c.map_or("-".into(), |c| format!("{:.0}%", c * 100.0));
        etic_common::eprintln_whole!(
            "  fire error p99 {} / max {} us (the plant's copies: p99 {} / max {}); a thread \
             spinning here: p99 {} / p99.9 {} us, chance over {} impulses of p99 <= 5 us {}, of \
             max <= 50 us {}",
            r.fire_p99_ns.map_or("-".into(), us),
            us(r.fire_error_ns.max),
            r.applied_fire_p99_ns.map_or("-".into(), us),
            us(r.applied_fire_error_ns.max),
            us(f.p99_ns),
            us(f.p999_ns),
            r.impulses,
            pct(r.machine_chance_fire_p99_within_5_us),
            pct(r.machine_chance_fire_max_within_50_us)
        );
    }
}

/// A ratio as printed ("-" where there is none).
fn times(ratio: Option<f64>) -> String {
    ratio.map_or("-".into(), |x| format!("{x:.2}"))
}

/// The both-CPUs share of time inside stalls longer than the slack, in percent ("-" with one CPU).
fn both_percent(r: &Row) -> String {
    r.machine_both_share_inside_stalls_longer_than_slack
        .map_or("-".into(), |s| format!("{:.3}", s * 100.0))
}

/// The text table of every speed and the highest speed without a violation.
/// The other build's runs of `--compare`, a line each, and its frontier per kind of run.
fn print_compared(compared: &ComparedReport, impulses: u64) {
    let dir = compared.dir.display();
    for r in &compared.rows {
        outln!(
            "compared {dir}: speed {} {}: {} violations ({} late) of {} events, {} impulses, \
             cores {:.2}, stop {}",
            r.speed,
            r.kind,
            r.violations,
            r.late_snapshot,
            r.events,
            r.impulses,
            r.cores_used,
            r.stop
        );
    }
    for (kind, highest) in &compared.highest_speed_without_violations_by_replicas {
        match highest {
            Some(s) => outln!(
                "compared {dir}: highest speed with zero violations over {impulses} impulses, \
                 {}: {s}",
                kind_in_words(kind)
            ),
            None => outln!(
                "compared {dir}: no speed ran {impulses} impulses without a violation with {}",
                kind_in_words(kind)
            ),
        }
    }
}

fn print_table(report: &Report) {
    outln!(
        "{:>7} {:>4} {:>5} {:>9} {:>7} {:>8} {:>13} {:>5} {:>9} {:>9} {:>6} {:>14} {:>14} {:>14} {:>14} {:>6} {:>8} {:>6} {:>6} {:>6}",
        "speed",
        "repl",
        "via",
        "wait",
        "events",
        "impulses",
        "viol (%ev)",
        "late",
        "max delay",
        "tau_max",
        "slack%",
        "fire p9999/max",
        "state p9999/max",
        "snap p9999/max",
        "imp p9999/max",
        "cores",
        "machine%",
        "both%",
        "amp1",
        "amp2"
    );
    let us = |t: &Tail| format!("{:.0}/{:.0}", t.p9999 as f64 / 1e3, t.max as f64 / 1e3);
    for r in &report.rows {
        outln!(
            "{:>7} {:>4} {:>5} {:>9} {:>7} {:>8} {:>13} {:>5} {:>9} {:>9} {:>6} {:>14} {:>14} {:>14} {:>14} {:>6.2} {:>8} {:>6} {:>6} {:>6}",
            r.speed,
            layout_name((r.replicas, r.plant_replicas)),
            r.transport,
            if r.realtime {
                format!("{}+rt", r.wait)
            } else {
                r.wait.clone()
            },
            r.events,
            r.impulses,
            if r.uncertain > 0 {
                format!(
                    "{}+{}u ({:.1}%)",
                    r.violations,
                    r.uncertain,
                    r.violation_rate * 100.0
                )
            } else {
                format!("{} ({:.1}%)", r.violations, r.violation_rate * 100.0)
            },
            r.late_snapshot,
            r.max_delay.map_or("-".into(), |d| format!("{d:.5}")),
            r.tau_max.map_or("-".into(), |d| format!("{d:.5}")),
            r.slack_used
                .map_or("-".into(), |s| format!("{:.0}", s * 100.0)),
            us(&r.applied_fire_error_ns),
            us(&r.state_ns),
            us(&r.snapshot_ns),
            us(&r.impulse_ns),
            r.cores_used,
            r.machine_share_inside_stalls_longer_than_slack
                .map_or("-".into(), |s| format!("{:.3}", s * 100.0)),
            both_percent(r),
            times(r.amplification_vs_single_cpu),
            times(r.amplification_vs_both_cpus)
        );
    }
    outln!(
        "(via: shm, one iceoryx2 domain, or zenoh, two host domains over the bridge; viol: events \
         whose impulse came at or past tau_max or never came, and their share of events, +Nu: \
         across hosts, N more on time by less than the clock uncertainty; late: violations whose snapshot was published after t_k + tau; latency tails in wall \
         microseconds, fire: of the impulses the plant applied (with replicas, the first copy); slack% = (max delay - tau) / (tau_max - tau); machine% = share of time a \
         spinning thread spent inside stalls longer than the wall slack, probed beside the run; \
         both% = share of time both CPUs, spinning at once, were inside such stalls together; \
         amp1, amp2 = the violation share of events over machine% and over both%)"
    );
    for r in report
        .rows
        .iter()
        .filter(|r| r.transport.starts_with("zenoh"))
    {
        let hop = |h: &Option<NetHop>| {
            h.as_ref().map_or("-".into(), |h| {
                format!(
                    "{:.0}/{:.0}/{:.0}",
                    h.p50 as f64 / 1e3,
                    h.p99 as f64 / 1e3,
                    h.max as f64 / 1e3
                )
            })
        };
        outln!(
            "speed {} over {}: network hop p50/p99/max state {} us, snapshot {} us, impulse {} \
             us; clock uncertainty at the end {} us",
            r.speed,
            r.transport,
            hop(&r.net_state_ns),
            hop(&r.net_snapshot_ns),
            hop(&r.net_impulse_ns),
            r.clock_uncertainty_us
                .map_or("-".into(), |u| format!("{u:.0}"))
        );
    }
    for r in &report.rows {
        outln!(
            "speed {} {}: cores by process {}",
            r.speed,
            layout_name((r.replicas, r.plant_replicas)),
            cores_in_words(&r.cores_by_process)
        );
    }
    if let Some(compared) = &report.compared {
        print_compared(compared, report.impulses_per_speed);
    }
    for (replicas, highest) in &report.highest_speed_without_violations_by_replicas {
        match highest {
            Some(s) => outln!(
                "highest speed with zero violations over {} impulses, {}: {s}",
                report.impulses_per_speed,
                kind_in_words(replicas)
            ),
            None => outln!(
                "no speed ran {} impulses without a violation with {}",
                report.impulses_per_speed,
                kind_in_words(replicas)
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each step runs the search's next speed once and records its outcome, until the search
    /// is over; a run that fails ends the search with its error.
    #[test]
    fn a_search_step_runs_the_next_speed_and_records_it() {
        let mut search = crate::frontier::FrontierSearch::new(1e4);
        let mut rows = Vec::new();
        let run = |speed: f64| Ok((speed, speed < 50.0));
        while search_step(&mut search, run, |r| r.1, &mut rows).unwrap() {}
        assert_eq!(rows[..2], [(10.0, true), (32.0, true)]);
        let held = rows.iter().filter(|r| r.1).map(|r| r.0).fold(0.0, f64::max);
        let failed = rows
            .iter()
            .filter(|r| !r.1)
            .map(|r| r.0)
            .fold(1e9, f64::min);
        assert!(
            held < 50.0 && failed >= 50.0 && failed / held <= 1.25,
            "{rows:?}"
        );
        assert!(!search_step(&mut search, run, |r| r.1, &mut rows).unwrap());
        let mut fresh = crate::frontier::FrontierSearch::new(1e4);
        let broken = |_: f64| -> Result<(f64, bool)> { anyhow::bail!("the run failed") };
        let e = search_step(&mut fresh, broken, |r| r.1, &mut rows).unwrap_err();
        assert_eq!(e.to_string(), "the run failed");
    }

    #[test]
    fn a_kind_of_run_reads_as_words() {
        assert_eq!(kind_in_words("2"), "2 replica(s)");
        assert_eq!(kind_in_words("2/1 realtime"), "2/1 replica(s), realtime");
        assert_eq!(
            kind_in_words("2 zenoh:plant-actuator"),
            "2 replica(s) over zenoh:plant-actuator"
        );
    }

    /// RESULTS.md once showed "1409 (100.07%)": 1409 violations over 1408 impulses applied, the
    /// lost events counted against impulses. Against events the share stays within 100%.
    #[test]
    fn violations_are_a_share_of_events_never_above_one() {
        assert_eq!(violation_share(0, 0), 0.0);
        assert_eq!(violation_share(30, 1146), 30.0 / 1146.0);
        // Every event violated: 100%, however few impulses were applied.
        assert_eq!(violation_share(1409, 1409), 1.0);
        assert!(violation_share(1409, 1408) <= 1.0);
    }

    #[test]
    fn replica_counts_are_one_or_two() {
        assert_eq!(parse_replicas("1,2").unwrap(), [(1, 1), (2, 2)]);
        assert_eq!(parse_replicas(" 2/1 ,2/2").unwrap(), [(2, 1), (2, 2)]);
        for bad in ["0", "3", "1,x", "", "1/2", "2/0", "2/"] {
            let e = parse_replicas(bad).unwrap_err().to_string();
            assert!(e.contains("--replicas must be counts from 1 to 2"), "{e}");
        }
    }

    #[test]
    fn realtime_is_off_on_or_both_each_once() {
        assert_eq!(parse_realtime("off").unwrap(), [false]);
        assert_eq!(parse_realtime(" off, on").unwrap(), [false, true]);
        assert_eq!(parse_realtime("on,off").unwrap(), [true, false]);
        for (bad, expected) in [
            ("yes", "--realtime must be off, on or off,on, got \"yes\""),
            ("", "--realtime must be off, on"),
            ("on,on", "--realtime names on twice"),
        ] {
            let e = parse_realtime(bad).unwrap_err().to_string();
            assert!(e.contains(expected), "{e}");
        }
        assert_eq!(
            parse_transports("shm,zenoh:plant-actuator").unwrap(),
            [Transport::Shm, Transport::Zenoh(HostSplit::PlantActuator)]
        );
        let e = parse_transports("tcp").unwrap_err().to_string();
        assert!(
            e.contains(
                "--transport must be one or more of shm, zenoh, zenoh:plant-actuator, \
                 zenoh:plant-trigger, comma separated, got \"tcp\""
            ),
            "{e}"
        );
        let e = parse_transports("zenoh,zenoh").unwrap_err().to_string();
        assert!(e.contains("--transport names zenoh twice"), "{e}");
        assert_eq!(run_layout_name((2, 1), true), "2/1 realtime");
        assert_eq!(run_layout_name((2, 2), false), "2");
    }

    #[test]
    fn amplification_is_the_violation_rate_over_the_stalled_share() {
        assert_eq!(ratio(0.0069, Some(0.004)), Some(0.0069 / 0.004));
        // No stall seen: no ratio, rather than an infinite one.
        assert_eq!(ratio(0.01, Some(0.0)), None);
        assert_eq!(ratio(0.01, None), None);
    }
}
