//! `etic-bench jitter`: the machine's own scheduling noise, the floor under every wait strategy.
//! One thread per CPU, side by side: a spinning thread records every gap between two consecutive
//! clock reads (time the CPU was taken from it: the hypervisor, interrupts, kernel threads), then a
//! sleeping thread records how late absolute `clock_nanosleep` wake-ups land. Per loop speed it
//! gives the share of time spent inside stalls longer than that speed's wall slack, which is what
//! no wait strategy can beat.

use anyhow::Result;
use etic_common::ipc::clock::{allowed_cpus, monotonic_ns, pin_to_cpu, sleep_until_ns, CpusSeen};
use etic_common::ipc::latency::{LatencyHistogram, LatencySummary};
use serde::Serialize;

/// Gaps shorter than this are the loop's own cost (a clock read and a compare), not a stall.
const GAP_FLOOR_NS: u64 = 2_000;
/// Thresholds the report counts stalls above [ns].
const THRESHOLDS_NS: [u64; 5] = [20_000, 50_000, 100_000, 500_000, 1_000_000];

/// Flags of `etic-bench jitter`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The scenario whose slack `tau_max - tau` the stalls are related to (default the paper's
    /// ETM1 example).
    #[command(flatten)]
    scenario: etic_spec::scenario::ScenarioArgs,
    /// Wall seconds of each probe (spinning, then sleeping) on every CPU at once.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// Loop speeds to relate the stalls to (the scenario's wall slack at each).
    #[arg(long, default_value = "1,10,100,1000")]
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
    /// Every gap of at least 2 us between two clock reads [ns].
    #[serde(skip)]
    pub gaps_ns: Vec<u64>,
    /// Stalls per second longer than 20 us, 50 us, 100 us, 500 us, 1 ms.
    pub stalls_per_second: [f64; 5],
    /// The longest stall [ns].
    pub max_ns: u64,
}

impl SpinProbe {
    /// Share of the probed time spent inside stalls longer than `ns`.
    pub fn share_inside_stalls_longer_than(&self, ns: u64) -> f64 {
        let inside: u64 = self.gaps_ns.iter().filter(|&&g| g > ns).sum();
        inside as f64 / (self.seconds * 1e9)
    }

    /// Stalls per second longer than `ns`.
    pub fn rate_longer_than(&self, ns: u64) -> f64 {
        self.gaps_ns.iter().filter(|&&g| g > ns).count() as f64 / self.seconds
    }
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

fn spin_on(index: usize, seconds: f64) -> Result<SpinProbe> {
    let (cpu, mut ran_on) = pinned(index)?;
    let end = monotonic_ns() + (seconds * 1e9) as u64;
    let mut gaps_ns = Vec::new();
    let mut last = monotonic_ns();
    let mut reads = 0u32;
    while last < end {
        reads = reads.wrapping_add(1);
        if reads.is_multiple_of(crate::stop::POLLS_PER_STOP_CHECK)
            && etic_common::ipc::signals::stop_requested()
        {
            return Err(crate::stop::Stopped.into());
        }
        let now = monotonic_ns();
        let gap = now - last;
        if gap >= GAP_FLOOR_NS {
            gaps_ns.push(gap);
        }
        last = now;
    }
    ran_on.sample();
    let mut probe = SpinProbe {
        cpu,
        ran_on,
        seconds,
        stalls_per_second: [0.0; 5],
        max_ns: gaps_ns.iter().copied().max().unwrap_or(0),
        gaps_ns,
    };
    probe.stalls_per_second = THRESHOLDS_NS.map(|t| probe.rate_longer_than(t));
    Ok(probe)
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

/// Spins on every CPU at once for `seconds`.
pub fn spin_probes(seconds: f64) -> Result<Vec<SpinProbe>> {
    on_every_cpu(|index| spin_on(index, seconds))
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
    sleeping: Vec<SleepProbe>,
    slack_model_s: f64,
    per_speed: Vec<SpeedFloor>,
}

/// Runs the probes and prints what they saw.
pub fn run(args: &Args) -> Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 600.0) {
        return Err(crate::BadInput(format!(
            "--seconds must be a number in (0, 600], got {}",
            args.seconds
        ))
        .into());
    }
    let speeds = crate::parse_speeds(&args.speeds)?;
    let scenario = args
        .scenario
        .validate()
        .map_err(|e| crate::BadInput(e.to_string()))?;
    if !args.json {
        eprintln!(
            "spinning on {} CPUs for {} s, then sleeping for {} s...",
            cpus(),
            args.seconds,
            args.seconds
        );
    }
    let spinning = spin_probes(args.seconds)?;
    let sleeping = sleep_probes(args.seconds)?;
    let slack = slack_of(&scenario);
    let report = Report {
        cpus: cpus(),
        allowed_cpus: allowed_cpus().to_vec(),
        per_speed: floors(&spinning, slack, &speeds),
        spinning,
        sleeping,
        slack_model_s: slack,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_text(&report, &scenario);
    Ok(())
}

/// The probes' figures as text: spinning, then sleeping, then against the slack per speed.
fn print_text(report: &Report, scenario: &etic_spec::scenario::Scenario) {
    println!("stalls of a spinning thread, per second (longer than 20 us / 50 us / 100 us / 500 us / 1 ms), and the longest:");
    for p in &report.spinning {
        let r = p.stalls_per_second;
        println!(
            "  cpu {} (ran on {}): {:.0} / {:.0} / {:.1} / {:.1} / {:.1}; max {:.0} us",
            p.cpu,
            p.ran_on,
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            p.max_ns as f64 / 1e3
        );
    }
    println!("lateness of absolute sleeps (clock_nanosleep, 1 us timer slack), wall us:");
    for p in &report.sleeping {
        let s = &p.late_ns;
        println!(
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
    println!(
        "against the slack tau_max - tau = {:.6} model s of {}:",
        report.slack_model_s,
        etic::report::Params::of(scenario).summary()
    );
    for f in &report.per_speed {
        println!(
            "  speed {:>6}: slack {:>9.1} us wall; stalls longer: {:>7.2}/s; share of time inside them {:.4}%",
            f.speed,
            f.slack_wall_ns / 1e3,
            f.stalls_longer_than_slack_per_second,
            f.share_of_time_inside * 100.0
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_and_rates_count_only_the_stalls_past_the_threshold() {
        let probe = SpinProbe {
            cpu: 0,
            ran_on: CpusSeen::default(),
            seconds: 1.0,
            gaps_ns: vec![3_000, 60_000, 2_000_000],
            stalls_per_second: [0.0; 5],
            max_ns: 2_000_000,
        };
        assert_eq!(probe.rate_longer_than(50_000), 2.0);
        assert!((probe.share_inside_stalls_longer_than(100_000) - 0.002).abs() < 1e-12);
        let f = floors(&[probe], 0.01, &[1.0, 100.0]);
        // 10 ms of slack at speed 1: no stall is longer; 100 us at speed 100: one is.
        assert_eq!(f[0].stalls_longer_than_slack_per_second, 0.0);
        assert_eq!(f[1].stalls_longer_than_slack_per_second, 1.0);
    }
}
