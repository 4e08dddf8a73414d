//! `etic-bench jitter`: the machine's own scheduling noise, the floor under every wait strategy.
//! One thread per CPU, side by side: a spinning thread records every gap between two consecutive
//! clock reads (time the CPU was taken from it: the hypervisor, interrupts, kernel threads), then a
//! sleeping thread records how late absolute `clock_nanosleep` wake-ups land. Per loop speed it
//! gives the share of time spent inside stalls longer than that speed's wall slack, which is what
//! no wait strategy can beat.
//!
//! The spinning threads start on a barrier and keep each stall's start and end instants, so the
//! CPUs are also measured together: the share of time both are stalled at once and how many
//! stalls of one meet a stall of the other ([`crate::stalls`]). That is what replicas spread over
//! the CPUs cannot beat.

use crate::stalls::{OverlapAtThreshold, Stall, ThresholdStalls};
use anyhow::Result;
use etic_common::ipc::clock::{allowed_cpus, monotonic_ns, pin_to_cpu, sleep_until_ns, CpusSeen};
use etic_common::ipc::latency::{LatencyHistogram, LatencySummary};
use serde::Serialize;

/// Gaps shorter than this are the loop's own cost (a clock read and a compare), not a stall.
const GAP_FLOOR_NS: u64 = 2_000;
/// Thresholds the report counts stalls above [ns]: the paper example's wall slacks at speeds 100
/// (78 us) and 10 (782 us), and round numbers around them.
pub const THRESHOLDS_NS: [u64; 5] = [20_000, 78_000, 400_000, 782_000, 1_000_000];
/// Stalls kept per CPU at most: 16 MiB, tens of minutes at the rates this probe records
/// (`stalls_recorded` over `seconds` in its JSON). Past it the probe keeps spinning, records
/// nothing more and says so (`truncated`).
const MAX_STALLS_PER_CPU: usize = 1 << 20;
/// Room reserved up front per probed second, about ten times the rate this probe records, so
/// that the spinning loop seldom reallocates (a reallocation would itself show as a stall).
const STALLS_RESERVED_PER_SECOND: f64 = 4_000.0;

/// Flags of `etic-bench jitter`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scenario whose slack `tau_max - tau` the stalls are related to (default the paper's
    /// ETM1 example).
    #[command(flatten)]
    scenario: etic_spec::scenario::ScenarioArgs,
    /// Wall seconds of each probe (spinning, then sleeping) on every CPU at once.
    #[arg(long, allow_hyphen_values = true, default_value_t = 5.0)]
    seconds: f64,
    /// Loop speeds to relate the stalls to (the scenario's wall slack at each).
    #[arg(long, allow_hyphen_values = true, default_value = "1,10,100,1000")]
    speeds: String,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
}

/// What a spinning thread saw on one CPU.
#[derive(Debug, Clone, Serialize)]
pub struct SpinProbe {
    /// The CPU it was pinned to (the kernel's number).
    pub cpu: usize,
    /// The CPUs it was seen on, at the start and the end of the probe.
    pub ran_on: CpusSeen,
    /// Wall seconds probed.
    pub seconds: f64,
    /// Every gap of at least 2 us between two clock reads, in order.
    #[serde(skip)]
    pub stalls: Vec<Stall>,
    /// The first and the last clock read of the probe [CLOCK_MONOTONIC ns].
    #[serde(skip)]
    pub window_ns: (u64, u64),
    /// Stalls recorded (gaps of at least 2 us).
    pub stalls_recorded: u64,
    /// The record filled up before the probe ended: every figure counts only the stalls before.
    pub truncated: bool,
    /// Stalls per second longer than 20 us, 78 us, 400 us, 782 us, 1 ms (`THRESHOLDS_NS`).
    pub stalls_per_second: [f64; 5],
    /// Per threshold of `THRESHOLDS_NS`: how many stalls, per second, share of time inside.
    pub per_threshold: Vec<ThresholdStalls>,
    /// The longest stall [ns].
    pub max_ns: u64,
}

impl SpinProbe {
    /// Share of the probed time spent inside stalls longer than `ns`.
    pub fn share_inside_stalls_longer_than(&self, ns: u64) -> f64 {
        let inside = crate::stalls::time_inside_ns(&crate::stalls::longer_than(&self.stalls, ns));
        inside as f64 / (self.seconds * 1e9)
    }

    /// Stalls per second longer than `ns`.
    pub fn rate_longer_than(&self, ns: u64) -> f64 {
        self.stalls.iter().filter(|s| s.len_ns() > ns).count() as f64 / self.seconds
    }

    /// Its figures, from its stalls.
    fn summarised(mut self) -> Self {
        self.stalls_recorded = self.stalls.len() as u64;
        self.max_ns = self.stalls.iter().map(Stall::len_ns).max().unwrap_or(0);
        self.stalls_per_second = THRESHOLDS_NS.map(|t| self.rate_longer_than(t));
        self.per_threshold =
            crate::stalls::per_threshold(&self.stalls, self.seconds, &THRESHOLDS_NS);
        self
    }
}

/// What the stalls of two CPUs, spinning at once, have in common.
#[derive(Debug, Clone, Serialize)]
pub struct PairOverlap {
    /// CPUs a and b (the kernel's numbers).
    pub cpus: [usize; 2],
    /// Wall seconds both probed.
    pub seconds: f64,
    /// Per threshold of `THRESHOLDS_NS`.
    pub per_threshold: Vec<OverlapAtThreshold>,
}

/// The overlap of every pair of probes.
pub fn overlaps(probes: &[SpinProbe]) -> Vec<PairOverlap> {
    let mut pairs = Vec::new();
    for (i, a) in probes.iter().enumerate() {
        for b in &probes[i + 1..] {
            let window_ns = crate::stalls::common_window_ns(a.window_ns, b.window_ns);
            pairs.push(PairOverlap {
                cpus: [a.cpu, b.cpu],
                seconds: window_ns as f64 / 1e9,
                per_threshold: crate::stalls::overlap(
                    &a.stalls,
                    &b.stalls,
                    window_ns,
                    &THRESHOLDS_NS,
                ),
            });
        }
    }
    pairs
}

/// Fire-error targets of issue 11 at speed 1 [ns]: p99 at most 5 us, max at most 50 us.
pub const FIRE_P99_TARGET_NS: u64 = 5_000;
/// See [`FIRE_P99_TARGET_NS`].
pub const FIRE_MAX_TARGET_NS: u64 = 50_000;

/// How late a waiter spinning on the probed CPU(s) acts when it is due at an instant drawn at
/// random: held by the stall its instant falls into until the stall ends. No wait strategy beats
/// this, so it is the floor under the actuator's fire error; over a pair, two waiters due at the
/// same instant, one per CPU, the first to act winning (what replicas get).
#[derive(Debug, Clone, Serialize)]
pub struct LatenessFloor {
    /// The CPU, or the pair (the kernel's numbers).
    pub cpus: Vec<usize>,
    /// Quantiles of the lateness [ns] (0 below the probe's 2 us floor).
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub p9999_ns: u64,
    /// Chance of acting more than 5 us late.
    pub share_late_by_more_than_5_us: f64,
    /// Chance of acting more than 50 us late.
    pub share_late_by_more_than_50_us: f64,
}

impl LatenessFloor {
    fn of(cpus: Vec<usize>, longest_ns: u64, share_late: impl Fn(u64) -> f64) -> Self {
        let quantile = |q| crate::stalls::lateness_quantile(&share_late, longest_ns, q);
        LatenessFloor {
            cpus,
            p50_ns: quantile(0.5),
            p99_ns: quantile(0.99),
            p999_ns: quantile(0.999),
            p9999_ns: quantile(0.9999),
            share_late_by_more_than_5_us: share_late(FIRE_P99_TARGET_NS),
            share_late_by_more_than_50_us: share_late(FIRE_MAX_TARGET_NS),
        }
    }

    /// One CPU's floor.
    pub fn of_cpu(p: &SpinProbe) -> Self {
        let window_ns = p.window_ns.1.saturating_sub(p.window_ns.0);
        LatenessFloor::of(vec![p.cpu], p.max_ns, |late| {
            crate::stalls::share_late_by_more_than(&p.stalls, window_ns, late)
        })
    }

    /// A pair's floor, over the time both probed.
    pub fn of_pair(a: &SpinProbe, b: &SpinProbe) -> Self {
        let window_ns = crate::stalls::common_window_ns(a.window_ns, b.window_ns);
        LatenessFloor::of(vec![a.cpu, b.cpu], a.max_ns.min(b.max_ns), |late| {
            crate::stalls::share_both_late_by_more_than(&a.stalls, &b.stalls, window_ns, late)
        })
    }

    /// The chance that `impulses` fire times drawn at random show a p99 within 5 us (at most
    /// `impulses - ceil(0.99 impulses)` of them later, as a histogram's p99 counts) and the
    /// chance that they show a maximum within 50 us: the speed-1 targets, as this floor alone
    /// allows them.
    pub fn chance_of_fire_targets(&self, impulses: u64) -> (f64, f64) {
        let allowed = impulses - (99 * impulses).div_ceil(100);
        (
            crate::stalls::chance_at_most_late(
                impulses,
                allowed,
                self.share_late_by_more_than_5_us,
            ),
            crate::stalls::chance_at_most_late(impulses, 0, self.share_late_by_more_than_50_us),
        )
    }
}

/// The fire-error floor of a loop with `replicas` actuators: the CPU the one actuator is placed
/// on (the second allowed CPU, as `etic run` pins it), or the first two CPUs as a pair.
pub fn fire_floor(probes: &[SpinProbe], replicas: u32) -> Option<LatenessFloor> {
    match probes {
        [a, b, ..] if replicas >= 2 => Some(LatenessFloor::of_pair(a, b)),
        [_, b, ..] => Some(LatenessFloor::of_cpu(b)),
        [a] => Some(LatenessFloor::of_cpu(a)),
        [] => None,
    }
}

/// Share of the time the first two probes both ran during which both were inside a stall longer
/// than `ns`; none with a single CPU.
fn both_share_inside_stalls_longer_than(probes: &[SpinProbe], ns: u64) -> Option<f64> {
    let [a, b, ..] = probes else {
        return None;
    };
    let window_ns = crate::stalls::common_window_ns(a.window_ns, b.window_ns);
    let o = crate::stalls::overlap(&a.stalls, &b.stalls, window_ns, &[ns]);
    Some(o[0].share_of_time_both_inside)
}

/// How late absolute sleeps woke on one CPU.
#[derive(Debug, Clone, Serialize)]
pub struct SleepProbe {
    /// The CPU it was pinned to (the kernel's number).
    pub cpu: usize,
    /// The CPUs it was seen on, at the start and the end of the probe.
    pub ran_on: CpusSeen,
    /// Wake-ups measured.
    pub wakeups: u64,
    /// Lateness of each wake-up past its target [ns].
    pub late_ns: LatencySummary,
}

/// CPUs this process may run on: one probe each.
fn cpus() -> usize {
    allowed_cpus().len()
}

/// Pins the calling thread to the `index`-th allowed CPU: its kernel number and where it runs.
fn pinned(index: usize) -> Result<(usize, CpusSeen)> {
    let cpu = pin_to_cpu(index)?;
    let mut seen = CpusSeen::default();
    seen.sample();
    Ok((cpu, seen))
}

fn spin_on(index: usize, seconds: f64, start: &std::sync::Barrier) -> Result<SpinProbe> {
    let pinned = pinned(index);
    // Every thread reaches the barrier, pinned or not, so a failed pin cannot leave the others
    // waiting; the spinning starts together, so the windows the overlap compares coincide.
    start.wait();
    let (cpu, mut ran_on) = pinned?;
    let cap = ((seconds * STALLS_RESERVED_PER_SECOND) as usize + 4_096).min(MAX_STALLS_PER_CPU);
    let mut stalls = Vec::with_capacity(cap);
    let mut truncated = false;
    let first = monotonic_ns();
    let end = first + (seconds * 1e9) as u64;
    let mut last = first;
    let mut reads = 0u32;
    while last < end {
        reads = reads.wrapping_add(1);
        if reads.is_multiple_of(crate::stop::POLLS_PER_STOP_CHECK)
            && etic_common::ipc::signals::stop_requested()
        {
            return Err(crate::stop::Stopped.into());
        }
        let now = monotonic_ns();
        if now - last >= GAP_FLOOR_NS {
            if stalls.len() < MAX_STALLS_PER_CPU {
                stalls.push(Stall {
                    start_ns: last,
                    end_ns: now,
                });
            } else {
                truncated = true;
            }
        }
        last = now;
    }
    ran_on.sample();
    Ok(SpinProbe {
        cpu,
        ran_on,
        seconds,
        stalls,
        window_ns: (first, last),
        stalls_recorded: 0,
        truncated,
        stalls_per_second: [0.0; 5],
        per_threshold: Vec::new(),
        max_ns: 0,
    }
    .summarised())
}

fn sleep_on(index: usize, seconds: f64) -> Result<SleepProbe> {
    let (cpu, mut ran_on) = pinned(index)?;
    etic_common::ipc::clock::tighten_timer_slack();
    let mut late = LatencyHistogram::new();
    let end = monotonic_ns() + (seconds * 1e9) as u64;
    let mut target = monotonic_ns() + 1_000_000;
    let mut wakeups = 0;
    while target < end {
        if etic_common::ipc::signals::stop_requested() {
            return Err(crate::stop::Stopped.into());
        }
        sleep_until_ns(target);
        late.record(monotonic_ns() as i64 - target as i64);
        wakeups += 1;
        // Odd spacing, so the wake-ups do not lock onto the timer tick.
        target += 997_000;
    }
    ran_on.sample();
    Ok(SleepProbe {
        cpu,
        ran_on,
        wakeups,
        late_ns: late.summary(),
    })
}

/// Runs `probe(index)` on every allowed CPU at once, one thread each.
fn on_every_cpu<T: Send>(probe: impl Fn(usize) -> Result<T> + Sync) -> Result<Vec<T>> {
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..cpus())
            .map(|index| {
                let probe = &probe;
                scope.spawn(move || probe(index))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .map_err(|_| anyhow::anyhow!("a probe thread panicked"))?
            })
            .collect()
    })
}

/// Spins on every CPU at once for `seconds`, all starting together.
pub fn spin_probes(seconds: f64) -> Result<Vec<SpinProbe>> {
    let start = std::sync::Barrier::new(cpus());
    on_every_cpu(|index| spin_on(index, seconds, &start))
}

/// A probe across which the benchmark was stopped and continued: its longest gap is the stop.
#[derive(Debug, thiserror::Error)]
#[error(
    "the benchmark was stopped (SIGSTOP or Ctrl-Z) and continued while it probed the machine: \
     the probe's longest gap, {longest_s:.3} s, may be the stop rather than the machine's noise, \
     so the probe gives no figure"
)]
pub struct ProbeStopped {
    /// The longest gap any probe recorded [s].
    pub longest_s: f64,
}

/// Refuses `probes` if the process was continued after a stop since [`crate::stop::continued`]
/// read `continued_before` (taken before the probes began).
pub fn check_not_stopped(probes: &[SpinProbe], continued_before: u64) -> Result<(), ProbeStopped> {
    if crate::stop::continued() == continued_before {
        return Ok(());
    }
    let longest_ns = probes.iter().map(|p| p.max_ns).max().unwrap_or(0);
    Err(ProbeStopped {
        longest_s: longest_ns as f64 * 1e-9,
    })
}

fn sleep_probes(seconds: f64) -> Result<Vec<SleepProbe>> {
    on_every_cpu(|index| sleep_on(index, seconds))
}

/// The stalls that matter at one loop speed.
#[derive(Debug, Clone, Serialize)]
pub struct SpeedFloor {
    /// Model seconds per wall second.
    pub speed: f64,
    /// `(tau_max - tau) / speed` [wall ns].
    pub slack_wall_ns: f64,
    /// Stalls longer than the slack, per second, on the worst CPU.
    pub stalls_longer_than_slack_per_second: f64,
    /// Share of time inside such stalls, mean over the CPUs: roughly the chance that one given
    /// moment of the loop (a publish, a fire, an apply) is held past the slack.
    pub share_of_time_inside: f64,
    /// Share of time the first two CPUs were both inside such a stall at once: roughly the chance
    /// that a moment is held past the slack on both, the floor under replicas spread over them
    /// (none with a single CPU).
    pub both_share_of_time_inside: Option<f64>,
}

/// Relates the probes to the slack of the paper's ETM1 at each speed.
pub fn floors(probes: &[SpinProbe], slack_model: f64, speeds: &[f64]) -> Vec<SpeedFloor> {
    speeds
        .iter()
        .map(|&speed| {
            let slack_wall_ns = slack_model / speed * 1e9;
            let ns = slack_wall_ns as u64;
            let n = probes.len().max(1) as f64;
            SpeedFloor {
                speed,
                slack_wall_ns,
                stalls_longer_than_slack_per_second: probes
                    .iter()
                    .map(|p| p.rate_longer_than(ns))
                    .fold(0.0, f64::max),
                share_of_time_inside: probes
                    .iter()
                    .map(|p| p.share_inside_stalls_longer_than(ns))
                    .sum::<f64>()
                    / n,
                both_share_of_time_inside: both_share_inside_stalls_longer_than(probes, ns),
            }
        })
        .collect()
}

/// The slack `tau_max - tau` of `scenario` [model s] (0 when no delay is admissible).
pub fn slack_of(scenario: &etic_spec::scenario::Scenario) -> f64 {
    scenario
        .analysis()
        .tau_max
        .map_or(0.0, |m| (m - scenario.tau).max(0.0))
}

#[derive(Debug, Serialize)]
struct Report {
    /// CPUs probed: every CPU this process may run on.
    cpus: usize,
    /// Their kernel numbers.
    allowed_cpus: Vec<usize>,
    spinning: Vec<SpinProbe>,
    /// Thresholds of every `per_threshold` list and of `stalls_per_second` [ns].
    thresholds_ns: [u64; 5],
    /// What the stalls of every pair of CPUs have in common.
    overlap: Vec<PairOverlap>,
    /// A spinning waiter's lateness at a random instant, per CPU, then for the first two CPUs as
    /// a pair (the first to act winning): the floor under the actuator's fire error.
    lateness: Vec<LatenessFloor>,
    sleeping: Vec<SleepProbe>,
    slack_model_s: f64,
    per_speed: Vec<SpeedFloor>,
}

/// Every CPU's lateness floor, then the first pair's.
fn lateness_floors(probes: &[SpinProbe]) -> Vec<LatenessFloor> {
    let mut floors: Vec<_> = probes.iter().map(LatenessFloor::of_cpu).collect();
    if let [a, b, ..] = probes {
        floors.push(LatenessFloor::of_pair(a, b));
    }
    floors
}

/// Runs the probes and prints what they saw.
pub fn run(args: &Args) -> Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 600.0) {
        return Err(crate::BadInput(format!(
            "--seconds must be a number in (0, 600], got {}",
            etic_model::short_number::short(args.seconds)
        ))
        .into());
    }
    let speeds = crate::parse_speeds(&args.speeds)?;
    let scenario = args
        .scenario
        .validate()
        .map_err(|e| crate::BadInput(e.to_string()))?;
    let continued_before = crate::stop::continued();
    if !args.json {
        etic_common::eprintln_whole!(
            "spinning on {} CPUs for {} s, then sleeping for {} s...",
            cpus(),
            args.seconds,
            args.seconds
        );
    }
    let spinning = spin_probes(args.seconds)?;
    let sleeping = sleep_probes(args.seconds)?;
    // The sleeps' lateness would hold the stop too.
    check_not_stopped(&spinning, continued_before)?;
    let slack = slack_of(&scenario);
    let report = Report {
        cpus: cpus(),
        allowed_cpus: allowed_cpus().to_vec(),
        per_speed: floors(&spinning, slack, &speeds),
        thresholds_ns: THRESHOLDS_NS,
        overlap: overlaps(&spinning),
        lateness: lateness_floors(&spinning),
        spinning,
        sleeping,
        slack_model_s: slack,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_text(&report, &scenario);
    Ok(())
}

/// A threshold as the tables head it: "20 us", "1 ms".
fn threshold_label(ns: u64) -> String {
    if ns >= 1_000_000 && ns.is_multiple_of(1_000_000) {
        format!("{} ms", ns / 1_000_000)
    } else {
        format!("{} us", ns / 1_000)
    }
}

/// Per CPU and threshold: stalls per second and the share of time inside them; the longest.
fn print_per_cpu(report: &Report) {
    outln!(
        "stalls of a spinning thread, every CPU spinning at once: per second / share of time \
         inside them, longer than each threshold; and the longest:"
    );
    let mut head = format!("  {:<14}", "cpu (ran on)");
    for &t in &report.thresholds_ns {
        head += &format!(" {:>17}", format!("> {}", threshold_label(t)));
    }
    outln!("{head} {:>9}", "longest");
    for p in &report.spinning {
        let mut line = format!("  {:<14}", format!("{} ({})", p.cpu, p.ran_on));
        for t in &p.per_threshold {
            let cell = format!(
                "{:.1}/s {:.3}%",
                t.per_second,
                t.share_of_time_inside * 100.0
            );
            line += &format!(" {cell:>17}");
        }
        let truncated = if p.truncated {
            "  (record full: later stalls not counted)"
        } else {
            ""
        };
        outln!("{line} {:>6.0} us{truncated}", p.max_ns as f64 / 1e3);
    }
}

/// Per pair and threshold: the share of time both CPUs were stalled, and the stalls that met.
fn print_overlap(report: &Report) {
    for o in &report.overlap {
        let [a, b] = o.cpus;
        outln!(
            "overlap of cpus {a} and {b} over {:.1} s (two stalls meet when their intervals \
             intersect; both above the same threshold):",
            o.seconds
        );
        outln!(
            "  {:>9} {:>12} {:>9} {:>22} {:>9} {:>22}",
            "threshold",
            "both time%",
            format!("cpu {a}"),
            format!("of them meeting cpu {b}"),
            format!("cpu {b}"),
            format!("of them meeting cpu {a}")
        );
        let of = |met: u64, all: u64| {
            let pct = if all == 0 {
                0.0
            } else {
                met as f64 / all as f64 * 100.0
            };
            format!("{met} ({pct:.1}%)")
        };
        for t in &o.per_threshold {
            outln!(
                "  {:>9} {:>12.4} {:>9} {:>22} {:>9} {:>22}",
                format!("> {}", threshold_label(t.threshold_ns)),
                t.share_of_time_both_inside * 100.0,
                t.a_stalls,
                of(t.a_meeting_b, t.a_stalls),
                t.b_stalls,
                of(t.b_meeting_a, t.b_stalls)
            );
        }
    }
}

/// The lateness floors as text, one line each.
fn print_lateness(floors: &[LatenessFloor]) {
    outln!(
        "lateness of a thread spinning for an instant drawn at random (held to the end of the \
         stall it falls into; a pair: the first of two, one per CPU), wall us:"
    );
    for f in floors {
        let cpus: Vec<String> = f.cpus.iter().map(usize::to_string).collect();
        let (p99, max) = f.chance_of_fire_targets(100);
        outln!(
            "  cpu {:<5} p50 {:.1}  p99 {:.1}  p99.9 {:.1}  p99.99 {:.1}; late > 5 us {:.3}%, \
             > 50 us {:.4}%; chance over 100 instants of p99 <= 5 us {:.0}%, of max <= 50 us \
             {:.0}%",
            cpus.join("+"),
            f.p50_ns as f64 / 1e3,
            f.p99_ns as f64 / 1e3,
            f.p999_ns as f64 / 1e3,
            f.p9999_ns as f64 / 1e3,
            f.share_late_by_more_than_5_us * 100.0,
            f.share_late_by_more_than_50_us * 100.0,
            p99 * 100.0,
            max * 100.0
        );
    }
}

/// The probes' figures as text: spinning per CPU and together, then sleeping, then against the
/// slack per speed.
fn print_text(report: &Report, scenario: &etic_spec::scenario::Scenario) {
    print_per_cpu(report);
    print_overlap(report);
    print_lateness(&report.lateness);
    outln!("lateness of absolute sleeps (clock_nanosleep, 1 us timer slack), wall us:");
    for p in &report.sleeping {
        let s = &p.late_ns;
        outln!(
            "  cpu {} (ran on {}): p50 {:.1}  p99 {:.1}  p99.9 {:.1}  max {:.0}  ({} wake-ups)",
            p.cpu,
            p.ran_on,
            s.p50 as f64 / 1e3,
            s.p99 as f64 / 1e3,
            s.p999 as f64 / 1e3,
            s.max as f64 / 1e3,
            p.wakeups
        );
    }
    outln!(
        "against the slack tau_max - tau = {:.6} model s of {}:",
        report.slack_model_s,
        etic::report::Params::of(scenario).summary()
    );
    for f in &report.per_speed {
        outln!(
            "  speed {:>6}: slack {:>9.1} us wall; stalls longer: {:>7.2}/s; share of time inside them {:.4}%; both CPUs at once {}",
            f.speed,
            f.slack_wall_ns / 1e3,
            f.stalls_longer_than_slack_per_second,
            f.share_of_time_inside * 100.0,
            f.both_share_of_time_inside
                .map_or("-".into(), |s| format!("{:.4}%", s * 100.0))
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn probe(cpu: usize, intervals: &[(u64, u64)]) -> SpinProbe {
        SpinProbe {
            cpu,
            ran_on: CpusSeen::default(),
            seconds: 1.0,
            stalls: intervals
                .iter()
                .map(|&(start_ns, end_ns)| Stall { start_ns, end_ns })
                .collect(),
            window_ns: (0, 1_000_000_000),
            stalls_recorded: 0,
            truncated: false,
            stalls_per_second: [0.0; 5],
            per_threshold: Vec::new(),
            max_ns: 0,
        }
        .summarised()
    }

    #[test]
    fn shares_and_rates_count_only_the_stalls_past_the_threshold() {
        let probe = probe(0, &[(0, 3_000), (10_000, 70_000), (100_000, 2_100_000)]);
        assert_eq!(probe.max_ns, 2_000_000);
        assert_eq!(probe.stalls_recorded, 3);
        assert_eq!(probe.rate_longer_than(50_000), 2.0);
        assert_eq!(probe.stalls_per_second, [2.0, 1.0, 1.0, 1.0, 1.0]);
        assert!((probe.share_inside_stalls_longer_than(100_000) - 0.002).abs() < 1e-12);
        let f = floors(&[probe], 0.01, &[1.0, 100.0]);
        // 10 ms of slack at speed 1: no stall is longer; 100 us at speed 100: one is.
        assert_eq!(f[0].stalls_longer_than_slack_per_second, 0.0);
        assert_eq!(f[1].stalls_longer_than_slack_per_second, 1.0);
        // One CPU: nothing to overlap.
        assert_eq!(f[1].both_share_of_time_inside, None);
    }

    #[test]
    fn the_fire_floor_is_the_actuators_cpu_or_the_pair() {
        // cpu 0 stalled 200 us from 0.1 ms, cpu 1 100 us from 0.15 ms, in one probed second:
        // alone, cpu 1 holds a waiter more than 50 us late for 50 us of the second; with cpu 0
        // beside it, for those same 50 us too ([0.15, 0.2) ms, where cpu 0 is held past 50 us
        // until 0.25 ms).
        let a = probe(0, &[(100_000, 300_000)]);
        let b = probe(1, &[(150_000, 250_000)]);
        let one = fire_floor(&[a.clone(), b.clone()], 1).unwrap();
        assert_eq!(one.cpus, [1]);
        assert_eq!(one.share_late_by_more_than_50_us, 50_000.0 / 1e9);
        assert_eq!(one.share_late_by_more_than_5_us, 95_000.0 / 1e9);
        let pair = fire_floor(&[a, b], 2).unwrap();
        assert_eq!(pair.cpus, [0, 1]);
        assert_eq!(pair.share_late_by_more_than_50_us, 50_000.0 / 1e9);
        // A 1e-4 chance at most in all: p99 and p99.9 are 0, and over 100 instants the targets
        // hold with a chance of at least 99%.
        assert_eq!((pair.p99_ns, pair.p999_ns), (0, 0));
        let (p99, max) = pair.chance_of_fire_targets(100);
        assert!(p99 > 0.9999 && max > 0.99, "{p99} {max}");
        assert!(fire_floor(&[], 1).is_none());
    }

    #[test]
    fn two_cpus_are_set_side_by_side_per_speed_and_per_pair() {
        // A 500 us stall on cpu 0 over a 30 us and a 200 us stall on cpu 1.
        let a = probe(0, &[(1_000_000, 1_500_000)]);
        let b = probe(1, &[(1_100_000, 1_130_000), (1_400_000, 1_600_000)]);
        // Slack 100 us at speed 100: both inside stalls longer than it for [1.4 ms, 1.5 ms).
        let f = floors(&[a.clone(), b.clone()], 0.01, &[100.0]);
        assert_eq!(f[0].both_share_of_time_inside, Some(100_000.0 / 1e9));
        let o = overlaps(&[a, b]);
        assert_eq!(o.len(), 1);
        assert_eq!(o[0].cpus, [0, 1]);
        let (above_20, above_78) = (&o[0].per_threshold[0], &o[0].per_threshold[1]);
        assert_eq!(above_20.share_of_time_both_inside, 130_000.0 / 1e9);
        assert_eq!((above_20.a_meeting_b, above_20.b_meeting_a), (1, 2));
        // Above 78 us the 30 us stall is gone: one of cpu 1's two meets cpu 0's.
        assert_eq!((above_78.b_stalls, above_78.b_meeting_a), (1, 1));
        assert_eq!(above_78.share_of_time_both_inside, 100_000.0 / 1e9);
    }
}
