//! How a run goes, beside what it runs: the run flags (`--run-id`, `--speed`, `--wait`, ...) and
//! their validation against the scenario, the run id, the roles, and the limits a run must keep.

use crate::role::Role;
use crate::scenario::Scenario;
use clap::{Args, ValueEnum};
use etic_model::short_number::short;
use std::fmt;

/// Wall time the plant waits for the trigger and the actuator to join before giving up.
pub const JOIN_TIMEOUT_NS: u64 = 15_000_000_000;
/// Wall time between two checks for dead peers.
pub const PEER_CHECK_NS: u64 = 100_000_000;

/// How a process waits for its next message or deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WaitStrategy {
    /// Sleep in the kernel until notified or until the deadline (one syscall and a context switch
    /// per wake-up; least CPU).
    Block,
    /// Poll shared memory without sleeping (lowest latency; one core per process).
    Spin,
    /// Block until shortly before each deadline, then spin.
    Hybrid,
}

impl WaitStrategy {
    /// The default for every run: hybrid, so that the actuator fires on time to a few
    /// microseconds at every speed (a blocked wake-up is tens of microseconds late and now and
    /// then milliseconds, as `etic bench jitter`'s sleeps show; hybrid blocks until shortly
    /// before each deadline and spins the rest, at speed 1 for a little more CPU than block:
    /// `etic bench loop --speeds 1` with and without `--wait block`, docs/benchmarks.md).
    /// `block` stays for users who want the least CPU. Plain spinning is never the default:
    /// three spinners on two cores preempt each other for milliseconds.
    pub const DEFAULT: Self = Self::Hybrid;

    /// The name on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Block => "block",
            Self::Spin => "spin",
            Self::Hybrid => "hybrid",
        }
    }
}

/// Which roles share the plant's host in a run of two hosts (`--split`); the others stand on the
/// control host, and every channel between a role of one and a role of the other crosses the
/// network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ValueEnum)]
pub enum HostSplit {
    /// The plant alone; the trigger and the actuator on the control host (the state samples and
    /// the impulses cross). An impulse's network hop comes out of the slack `tau_max - tau`.
    #[default]
    Plant,
    /// The plant and the actuator; the trigger on the control host (the state samples and the
    /// snapshots cross). The actuator holds each snapshot to `t_k + tau` beside the plant, so
    /// the network's latency comes out of `tau` itself, not the slack: the networked-control
    /// layout the paper's delay is for.
    PlantActuator,
    /// The plant and the trigger; the actuator on the control host (the snapshots and the
    /// impulses cross).
    PlantTrigger,
}

impl HostSplit {
    /// The three splits.
    pub const ALL: [HostSplit; 3] = [Self::Plant, Self::PlantActuator, Self::PlantTrigger];

    /// The name on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::PlantActuator => "plant-actuator",
            Self::PlantTrigger => "plant-trigger",
        }
    }

    /// Whether `role` stands on the plant's host.
    pub fn beside_plant(self, role: Role) -> bool {
        match role {
            Role::Plant => true,
            Role::Trigger => self == Self::PlantTrigger,
            Role::Actuator => self == Self::PlantActuator,
        }
    }

    /// Whether the channel from `sender` to `receiver` crosses between the hosts.
    pub fn crosses(self, sender: Role, receiver: Role) -> bool {
        self.beside_plant(sender) != self.beside_plant(receiver)
    }
}

impl fmt::Display for HostSplit {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

pub use crate::role::HostSide;

/// Where a role stands in a split (the side itself is defined beside the roles).
impl HostSide {
    /// The host `role` stands on in `split`.
    pub fn of(role: Role, split: HostSplit) -> Self {
        if split.beside_plant(role) {
            Self::Plant
        } else {
            Self::Control
        }
    }
}

/// The flags that place a process in a run.
#[derive(Debug, Clone, Default, Args)]
pub struct RunArgs {
    /// Run identifier: every service name carries it, so runs with different ids never meet
    /// [required by the role binaries; default for `etic run`: a fresh random id].
    #[arg(long)]
    pub run_id: Option<String>,
    /// Model seconds per wall second, up to 1e4, with the run's wall time horizon/speed at most
    /// a year (accelerated time is the same code path) [default: 1].
    #[arg(long, allow_hyphen_values = true)]
    pub speed: Option<f64>,
    /// Wait strategy [default: hybrid, precise to microseconds at every speed; block uses the
    /// least CPU, but fires as late as its wake-ups come].
    #[arg(long, value_enum)]
    pub wait: Option<WaitStrategy>,
    /// Longest model time between two state samples [model s]; default tau/10 (delta/3 for etm2
    /// and etm3 if smaller), at most 0.005, but at least 200 us of wall time (capped at tau/4),
    /// and at most a quarter of the stall timeout in wall time. Accepted: from 1 us of wall time
    /// to a quarter of the stall timeout.
    #[arg(long, allow_hyphen_values = true)]
    pub sample_interval: Option<f64>,
    /// Wall seconds without a message from a peer after which a process gives up on it, 0.5 to
    /// 3600 [default: 3].
    #[arg(long, allow_hyphen_values = true)]
    pub stall_timeout: Option<f64>,
    /// Trigger and actuator replicas, 1 or 2: with 2, two triggers and two actuators (one of each
    /// per CPU) watch the same state samples and fire every snapshot; the first snapshot of an
    /// event an actuator holds, and the first impulse of an event the plant receives, win, so no
    /// single stalled CPU delays an impulse [default: 1].
    #[arg(long, allow_hyphen_values = true)]
    pub replicas: Option<u32>,
    /// Plant replicas, 1 or 2, at most --replicas: with 2, a second plant on the other CPU
    /// integrates the same flow (taking the first plant's state after each impulse) and publishes
    /// the same samples, the triggers taking the first copy of each, so a stalled plant CPU does
    /// not hold up the sample an event is found in. Impulses are applied by the first plant only
    /// [default: --replicas].
    #[arg(long, allow_hyphen_values = true)]
    pub plant_replicas: Option<u32>,
    /// Run the three roles under SCHED_FIFO (priority 10), so that a role's wake-up preempts
    /// whatever else holds its CPU at once; needs CAP_SYS_NICE or an rtprio limit of at least 10
    /// (`ulimit -r`), and a wait that blocks (hybrid or block) [default: false; `--realtime` alone
    /// means true].
    #[arg(long, num_args = 0..=1, require_equals = true, default_missing_value = "true")]
    pub realtime: Option<bool>,
    /// Play two hosts on this machine: the plant in one iceoryx2 domain, the trigger and the
    /// actuator in another that sees none of its shared memory, the channels carried between
    /// them by two `etic-bridge` processes over Zenoh (a Unix socket in the run's private
    /// directory, or TCP on 127.0.0.1 with `etic run --insecure-tcp`; no scouting). The
    /// report adds the clocks' offset, its uncertainty and each network hop, and an impulse is
    /// certified on time only by more than the clock uncertainty. Needs etic-bridge built (see
    /// the README) [default: false; `--hosts` alone means true].
    #[arg(long, num_args = 0..=1, require_equals = true, default_missing_value = "true")]
    pub hosts: Option<bool>,
    /// With `--hosts`, which roles share the plant's host: `plant` (the trigger and the actuator
    /// on the other), `plant-actuator` (the trigger alone on the other: the network's latency
    /// comes out of tau, not the slack) or `plant-trigger` (the actuator alone on the other)
    /// [default: plant].
    #[arg(long, value_enum)]
    pub split: Option<HostSplit>,
}

/// A run identifier that is safe in service and file names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunId(String);

impl RunId {
    /// A fresh id of 64 random bits (`r` and 16 hex digits). It must be one no other local user
    /// can guess: iceoryx2 names a run's shared memory after it and creates some of it readable
    /// and writable by everyone (its per-prefix `global_mgmt` segment, mode 0666), so whoever
    /// knows the id in advance can create those files first and block the run.
    pub fn fresh() -> Self {
        Self(format!("r{:016x}", random_u64()))
    }

    /// The id `text`, if it is 1 to 32 letters, digits, `-` and `_`.
    pub fn parse(text: &str) -> Result<Self, RunArgsError> {
        check_run_id(Some(text)).map(Self)
    }
}

/// 64 bits from the kernel's random source, for names no other local user can guess.
pub fn random_u64() -> u64 {
    let mut bytes = [0u8; 8];
    fill_random(&mut bytes);
    u64::from_ne_bytes(bytes)
}

/// Fills `buf` from `getrandom(2)`, or says why the kernel gave nothing: for what must be
/// secret, with no fallback (the bridges' link secret and nonces).
pub fn getrandom_exact(buf: &mut [u8]) -> std::io::Result<()> {
    let mut filled = 0;
    while filled < buf.len() {
        // SAFETY: the kernel writes at most `buf.len() - filled` bytes into the rest of `buf`.
        let n =
            unsafe { libc::getrandom(buf[filled..].as_mut_ptr().cast(), buf.len() - filled, 0) };
        if n > 0 {
            filled += n as usize;
            continue;
        }
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            return Err(e);
        }
    }
    Ok(())
}

/// Fills `buf` from the kernel's random source (`getrandom(2)`, else `/dev/urandom`). Both are
/// always there on Linux; should neither answer, the pid and the clock are the last resort, so an
/// id is still unique, though guessable.
fn fill_random(buf: &mut [u8]) {
    if getrandom_exact(buf).is_ok() {
        return;
    }
    use std::io::Read;
    if std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(buf))
        .is_ok()
    {
        return;
    }
    let fallback = (u64::from(std::process::id()) << 40)
        ^ std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
    for (b, f) in buf.iter_mut().zip(fallback.to_ne_bytes().iter().cycle()) {
        *b = *f;
    }
}

impl fmt::Display for RunId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Why run flags were refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunArgsError {
    /// The run id has characters that cannot go into names.
    #[error("--run-id must be 1 to 32 characters of letters, digits, '-' and '_', got {:?}", crate::quote::excerpt(.0))]
    BadRunId(String),
    /// A number that must be positive is not.
    #[error("--{flag} must be a positive finite number, got {}", short(*.value))]
    NotPositive {
        /// The flag.
        flag: &'static str,
        /// The value.
        value: f64,
    },
    /// A duration beyond what a run can use.
    #[error("--{flag} must be a positive number of seconds up to {}, got {}", short(*.max), short(*.value))]
    TooLong {
        /// The flag.
        flag: &'static str,
        /// The value.
        value: f64,
        /// The largest accepted.
        max: f64,
    },
    /// A value outside the range the run can serve, with the reason.
    #[error("--{flag} {}: {reason}", short(*.value))]
    OutOfRange {
        /// The flag.
        flag: &'static str,
        /// The value.
        value: f64,
        /// The accepted range and why.
        reason: String,
    },
    /// `--realtime` with a wait that never blocks.
    #[error(
        "--realtime with --wait spin: three spinning processes under SCHED_FIFO would hold both \
         CPUs from everything else; use --wait hybrid (precise to microseconds) or block"
    )]
    RealtimeSpin,
    /// The plant's shadow with the plant alone on its host.
    #[error(
        "--plant-replicas {0} with --hosts and the plant alone on its host: the shadow holds \
         from each event's snapshot, which would cross the network as the impulse does, only \
         tau before it, and at high speeds come after it; use --split plant-actuator (the \
         snapshots reach the shadow beside the actuators) or --plant-replicas 1"
    )]
    ShadowAcrossHosts(u32),
    /// `--split` without `--hosts`.
    #[error("--split {0} without --hosts: a split places roles on two hosts; add --hosts")]
    SplitWithoutHosts(HostSplit),
    /// A split that is not one etic knows.
    #[error("unknown split {:?}, expected plant, plant-actuator or plant-trigger", crate::quote::excerpt(.0))]
    UnknownSplit(String),
    /// The wait strategy is not one etic knows.
    #[error("unknown wait strategy {:?}, expected block, spin or hybrid", crate::quote::excerpt(.0))]
    UnknownWait(String),
    /// A value of the scenario file's `[run]` table is wrong where it stands.
    #[error(transparent)]
    File(#[from] crate::file_error::ScenarioFileError),
}

/// Validated run settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSettings {
    /// The run id.
    pub run_id: RunId,
    /// Model seconds per wall second.
    pub speed: f64,
    /// Wait strategy.
    pub wait: WaitStrategy,
    /// Longest model time between two samples.
    pub sample_interval: f64,
    /// Wall nanoseconds of silence before giving up on a peer.
    pub stall_timeout_ns: u64,
    /// Trigger and actuator replicas (1 or 2).
    pub replicas: u32,
    /// Plant replicas (1, or 2 with two trigger and actuator replicas).
    pub plant_replicas: u32,
    /// Whether the roles run under `SCHED_FIFO`.
    pub realtime: bool,
    /// Whether one machine plays two hosts bridged over Zenoh (`--hosts`).
    pub hosts: bool,
    /// Which roles share the plant's host when the run is across hosts.
    pub split: HostSplit,
}

impl RunSettings {
    /// How many processes of `role` the run has.
    pub fn replicas_of(&self, role: Role) -> u32 {
        match role {
            Role::Plant => self.plant_replicas,
            Role::Trigger | Role::Actuator => self.replicas,
        }
    }

    /// The name of replica `replica` of `role`: the role alone (`plant`, `trigger`) when the
    /// run has one of it, else `trigger.1`.
    pub fn process_name(&self, role: Role, replica: u32) -> String {
        if self.replicas_of(role) > 1 {
            format!("{}.{replica}", role.as_str())
        } else {
            role.as_str().to_string()
        }
    }
}

fn positive(flag: &'static str, value: f64) -> Result<f64, RunArgsError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(RunArgsError::NotPositive { flag, value })
    }
}

impl RunSettings {
    /// Checks that the real loop can serve these settings for `scenario`: a wall duration within
    /// [`MAX_RUN_WALL_S`], and state samples neither closer than one message hop nor so far apart
    /// that the trigger takes the plant for hung. `etic run` checks this before it starts any
    /// process; commands that do not run the loop in wall time need not. `explicit` says whether
    /// the sample interval was given (else it is the default, and the message says so).
    pub fn check_servable(&self, scenario: &Scenario, explicit: bool) -> Result<(), RunArgsError> {
        let speed = self.speed;
        let sample_interval = self.sample_interval;
        let stall = self.stall_timeout_ns as f64 / 1e9;
        let longest_interval = speed * stall / SAMPLES_PER_STALL;
        let wall_s = scenario.horizon / speed;
        if wall_s > MAX_RUN_WALL_S {
            return Err(RunArgsError::OutOfRange {
                flag: "speed",
                value: speed,
                reason: format!(
                    "the horizon {} at speed {} lasts {wall_s:.3e} s of wall time, more than \
                     the {MAX_RUN_WALL_S:e} s (a year) a run may last; raise --speed or shorten \
                     --horizon",
                    short(scenario.horizon),
                    short(speed)
                ),
            });
        }
        let shortest_interval = speed * MIN_SAMPLE_INTERVAL_WALL_S;
        if sample_interval < shortest_interval {
            return Err(RunArgsError::OutOfRange {
                flag: "sample-interval",
                value: sample_interval,
                reason: format!(
                    "expected at least {} model s at speed {}: a sample every {} s of wall \
                     time is more often than one message hop (about 1 us) can carry, so samples \
                     would queue up and the trigger fall behind{}",
                    short(shortest_interval),
                    short(speed),
                    short(sample_interval / speed),
                    if explicit {
                        ""
                    } else {
                        " (this is the default for this tau and speed: give --sample-interval)"
                    }
                ),
            });
        }
        if sample_interval > longest_interval {
            return Err(RunArgsError::OutOfRange {
                flag: "sample-interval",
                value: sample_interval,
                reason: format!(
                    "expected at most {} model s at speed {}: the trigger hears from the plant \
                     only through samples and gives up on it after --stall-timeout {} s of \
                     silence, and a sample every {} s of wall time would leave it silent longer \
                     than {} s",
                    short(longest_interval),
                    short(speed),
                    short(stall),
                    short(sample_interval / speed),
                    short(stall / SAMPLES_PER_STALL)
                ),
            });
        }
        Ok(())
    }
}

impl RunArgs {
    /// Checks the flags; the sample interval default depends on the scenario.
    pub fn validate(&self, scenario: &Scenario) -> Result<RunSettings, RunArgsError> {
        self.validate_in(scenario, None)
    }

    /// As [`Self::validate`], with the `[run]` table of a scenario file under the flags; a bad
    /// value from the file is reported at its line and column.
    pub fn validate_in(
        &self,
        scenario: &Scenario,
        file: Option<&crate::scenario_file::LoadedFile>,
    ) -> Result<RunSettings, RunArgsError> {
        let Some(loaded) = file else {
            return self.check(scenario);
        };
        let run = &loaded.spec.run;
        let mut merged = self.clone();
        let mut origins: Vec<(&'static str, usize)> = Vec::new();
        let mut fall_back =
            |flag: &'static str, key: &str, slot: &mut Option<f64>, v: Option<f64>| {
                if slot.is_none() && v.is_some() {
                    *slot = v;
                    origins.extend(loaded.offset(key).map(|o| (flag, o)));
                }
            };
        fall_back("speed", "run.speed", &mut merged.speed, run.speed);
        fall_back(
            "sample-interval",
            "run.sample_interval",
            &mut merged.sample_interval,
            run.sample_interval,
        );
        fall_back(
            "stall-timeout",
            "run.stall_timeout",
            &mut merged.stall_timeout,
            run.stall_timeout,
        );
        if merged.run_id.is_none() {
            merged.run_id.clone_from(&run.run_id);
        }
        if merged.replicas.is_none() {
            merged.replicas = run.replicas;
            origins.extend(loaded.offset("run.replicas").map(|o| ("replicas", o)));
        }
        if merged.plant_replicas.is_none() {
            merged.plant_replicas = run.plant_replicas;
            origins.extend(
                loaded
                    .offset("run.plant_replicas")
                    .map(|o| ("plant-replicas", o)),
            );
        }
        if merged.realtime.is_none() {
            merged.realtime = run.realtime;
        }
        if merged.hosts.is_none() {
            merged.hosts = run.hosts;
        }
        if merged.split.is_none() {
            if let Some(v) = &run.split {
                let split = HostSplit::from_str(v, false).map_err(|_| {
                    loaded.error_at_key(
                        "run.split",
                        RunArgsError::UnknownSplit(v.clone()).to_string(),
                    )
                })?;
                merged.split = Some(split);
            }
        }
        if merged.wait.is_none() {
            if let Some(v) = &run.wait {
                let wait = WaitStrategy::from_str(v, false).map_err(|_| {
                    loaded
                        .error_at_key("run.wait", RunArgsError::UnknownWait(v.clone()).to_string())
                })?;
                merged.wait = Some(wait);
            }
        }
        merged.check(scenario).map_err(|e| match &e {
            RunArgsError::NotPositive { flag, .. }
            | RunArgsError::TooLong { flag, .. }
            | RunArgsError::OutOfRange { flag, .. } => {
                match origins.iter().find(|(f, _)| f == flag) {
                    Some((_, offset)) => loaded
                        .error_at(*offset, e.to_string().replacen("--", "", 1))
                        .into(),
                    None => e,
                }
            }
            _ => e,
        })
    }

    fn check(&self, scenario: &Scenario) -> Result<RunSettings, RunArgsError> {
        let id = check_run_id(self.run_id.as_deref())?;
        let speed = check_speed(self.speed)?;
        let stall = check_stall_timeout(self.stall_timeout)?;
        let sample_interval = match self.sample_interval {
            Some(v) => positive("sample-interval", v)?,
            None => default_sample_interval(scenario, speed, stall),
        };
        let replicas = check_replicas(self.replicas)?;
        let wait = self.wait.unwrap_or(WaitStrategy::DEFAULT);
        let realtime = self.realtime.unwrap_or(false);
        if realtime && wait == WaitStrategy::Spin {
            return Err(RunArgsError::RealtimeSpin);
        }
        let hosts = self.hosts.unwrap_or(false);
        let split = self.split.unwrap_or_default();
        if !hosts && self.split.is_some_and(|s| s != HostSplit::Plant) {
            return Err(RunArgsError::SplitWithoutHosts(split));
        }
        Ok(RunSettings {
            run_id: RunId(id),
            speed,
            wait,
            sample_interval,
            // Rounded, so that seconds written back (`RunTable::of`) read back to the same nanoseconds.
            stall_timeout_ns: (stall * 1e9).round() as u64,
            replicas,
            plant_replicas: if hosts && split == HostSplit::Plant {
                match self.plant_replicas {
                    Some(p) if p > 1 => return Err(RunArgsError::ShadowAcrossHosts(p)),
                    given => check_plant_replicas(given.or(Some(1)), replicas)?,
                }
            } else {
                check_plant_replicas(self.plant_replicas, replicas)?
            },
            realtime,
            hosts,
            split,
        })
    }
}

/// The most trigger and actuator replicas a run may have: one of each per CPU of a 2-CPU machine.
pub const MAX_REPLICAS: u32 = 2;

/// `--replicas`, 1 to [`MAX_REPLICAS`].
fn check_replicas(given: Option<u32>) -> Result<u32, RunArgsError> {
    replica_count("replicas", given.unwrap_or(1), MAX_REPLICAS, || {
        format!(
            "expected 1 to {MAX_REPLICAS}: one trigger and one actuator per CPU, on a machine of \
             {MAX_REPLICAS} CPUs"
        )
    })
}

/// `count` if it is from 1 to `max`, else `--flag count` refused for `reason`.
fn replica_count(
    flag: &'static str,
    count: u32,
    max: u32,
    reason: impl FnOnce() -> String,
) -> Result<u32, RunArgsError> {
    if (1..=max).contains(&count) {
        Ok(count)
    } else {
        Err(RunArgsError::OutOfRange {
            flag,
            value: f64::from(count),
            reason: reason(),
        })
    }
}

/// `--run-id`, or a fresh one: letters, digits, - and _, at most 32.
fn check_run_id(given: Option<&str>) -> Result<String, RunArgsError> {
    // No fixed default: a run under a name known in advance can be blocked by another user.
    let id = match given {
        Some(id) => id.to_string(),
        None => RunId::fresh().0,
    };
    let id_ok = !id.is_empty()
        && id.len() <= 32
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if !id_ok {
        return Err(RunArgsError::BadRunId(id));
    }
    Ok(id)
}

/// `--speed`, 1 by default, at most [`MAX_SPEED`].
fn check_speed(given: Option<f64>) -> Result<f64, RunArgsError> {
    let speed = positive("speed", given.unwrap_or(1.0))?;
    if speed > MAX_SPEED {
        return Err(RunArgsError::OutOfRange {
            flag: "speed",
            value: speed,
            reason: format!(
                "expected a speed in (0, {MAX_SPEED:e}]: one message hop between the \
                 processes takes about 1 us of wall time at best, which at speed {MAX_SPEED:e} \
                 is already 0.01 model s; faster, the loop measures its transport, not the \
                 plant"
            ),
        });
    }
    Ok(speed)
}

/// `--stall-timeout` [s], 3 by default, between [`MIN_STALL_TIMEOUT_S`] and
/// [`MAX_STALL_TIMEOUT_S`].
fn check_stall_timeout(given: Option<f64>) -> Result<f64, RunArgsError> {
    let stall = positive("stall-timeout", given.unwrap_or(3.0))?;
    // An hour is longer than any peer is worth waiting for, and keeps every deadline that
    // adds it to a clock reading far from overflow.
    if stall > MAX_STALL_TIMEOUT_S {
        return Err(RunArgsError::TooLong {
            flag: "stall-timeout",
            value: stall,
            max: MAX_STALL_TIMEOUT_S,
        });
    }
    if stall < MIN_STALL_TIMEOUT_S {
        return Err(RunArgsError::OutOfRange {
            flag: "stall-timeout",
            value: stall,
            reason: format!(
                "expected at least {MIN_STALL_TIMEOUT_S} s: peers are looked for every {} s, \
                 and a process held up by the scheduler for a moment is not hung",
                PEER_CHECK_NS as f64 / 1e9
            ),
        });
    }
    Ok(stall)
}

/// The plant's sample interval [model s] when `--sample-interval` is not given: fine enough for
/// the delay and the sampling period, not so fine at high speed that samples crowd the wall
/// clock, and always well within the stall timeout.
fn default_sample_interval(scenario: &Scenario, speed: f64, stall: f64) -> f64 {
    DefaultInterval::of(scenario, speed, stall).0
}

/// Which term set the default sample interval, for the run report's `pacing`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum DefaultInterval {
    /// The finest default, [`FINEST_DEFAULT_INTERVAL`].
    Finest,
    /// A tenth of `tau`.
    TenthOfTau,
    /// A third of the sampling period `delta`.
    ThirdOfDelta,
    /// [`MIN_SAMPLE_WALL_NS`] of wall time at the run's speed.
    WallFloor,
    /// A quarter of `tau`, below the wall floor.
    QuarterOfTau,
    /// A quarter of the stall timeout's wall time at the run's speed.
    StallTimeout,
}

/// The default sample interval where neither `tau`, `delta`, the speed nor the stall timeout
/// asks for another [model s].
const FINEST_DEFAULT_INTERVAL: f64 = 0.005;

impl DefaultInterval {
    /// The default interval [model s] and the term that set it.
    fn of(scenario: &Scenario, speed: f64, stall: f64) -> (f64, Self) {
        let mut pick = (FINEST_DEFAULT_INTERVAL, Self::Finest);
        let mut lower = |value: f64, term: Self| {
            if value < pick.0 {
                pick = (value, term);
            }
        };
        if scenario.tau > 0.0 {
            lower(scenario.tau / 10.0, Self::TenthOfTau);
        }
        if let Some(d) = scenario.delta {
            lower(d / 3.0, Self::ThirdOfDelta);
        }
        // At high speed a sample every 0.005 model s is one every few microseconds of wall
        // time; keep samples at least MIN_SAMPLE_WALL_NS apart, but no more than a quarter of
        // the delay, so a snapshot still reaches the actuator well before its fire time. The
        // slack past `tau` is left to the machine's stalls.
        let wall_floor = speed * MIN_SAMPLE_WALL_NS as f64 * 1e-9;
        let floor = if scenario.tau > 0.0 && scenario.tau / 4.0 < wall_floor {
            (scenario.tau / 4.0, Self::QuarterOfTau)
        } else {
            (wall_floor, Self::WallFloor)
        };
        if floor.0 > pick.0 {
            pick = floor;
        }
        // The trigger hears from the plant only through samples and gives up on it after the
        // stall timeout of silence: samples must come well within it at any speed.
        let longest_interval = speed * stall / SAMPLES_PER_STALL;
        if longest_interval < pick.0 {
            pick = (longest_interval, Self::StallTimeout);
        }
        pick
    }

    /// The reason in words, for an interval of `value` at `speed`.
    fn says(self, value: f64, speed: f64) -> String {
        let wall = short(value / speed);
        match self {
            Self::Finest => format!("the finest default, {FINEST_DEFAULT_INTERVAL} model s"),
            Self::TenthOfTau => {
                "a tenth of tau: a detected event's snapshot reaches the actuator well inside \
                 the delay"
                    .to_string()
            }
            Self::ThirdOfDelta => "a third of the sampling period delta".to_string(),
            Self::WallFloor => format!(
                "the wall floor, {} us of wall time at speed {}: finer samples would crowd the \
                 wall clock",
                MIN_SAMPLE_WALL_NS / 1000,
                short(speed)
            ),
            Self::QuarterOfTau => format!(
                "a quarter of tau ({wall} s of wall time), below the wall floor of {} us at \
                 speed {}: a detected event's snapshot still reaches the actuator before its \
                 fire time",
                MIN_SAMPLE_WALL_NS / 1000,
                short(speed)
            ),
            Self::StallTimeout => format!(
                "a quarter of the stall timeout ({wall} s of wall time): the trigger takes a \
                 silent plant for hung"
            ),
        }
    }
}

/// Why the run samples every `settings.sample_interval` model s, for the run report's `pacing`:
/// the default's deciding term, or that it was given (a value other than the default's).
pub fn sample_interval_reason(scenario: &Scenario, settings: &RunSettings) -> String {
    let stall = settings.stall_timeout_ns as f64 / 1e9;
    let (value, term) = DefaultInterval::of(scenario, settings.speed, stall);
    if value.to_bits() == settings.sample_interval.to_bits() {
        format!("the default: {}", term.says(value, settings.speed))
    } else {
        "given (--sample-interval, or run.sample_interval in the scenario file)".to_string()
    }
}

/// The longest `--stall-timeout` accepted [s].
pub const MAX_STALL_TIMEOUT_S: f64 = 3600.0;

/// The shortest `--stall-timeout` accepted [s]: a few peer checks ([`PEER_CHECK_NS`]).
pub const MIN_STALL_TIMEOUT_S: f64 = 0.5;

/// The fastest `--speed` accepted.
pub const MAX_SPEED: f64 = 1e4;

/// The longest wall time a run may last [s]: a year. It keeps every wall deadline, in
/// nanoseconds from a clock reading, far from `u64` overflow (a year is 3.2e16 ns of 1.8e19).
pub const MAX_RUN_WALL_S: f64 = 365.0 * 86400.0;

/// Least wall time between two state samples a run accepts [s]: about one message hop.
pub const MIN_SAMPLE_INTERVAL_WALL_S: f64 = 1e-6;

/// Samples the trigger must receive within one stall timeout at least.
const SAMPLES_PER_STALL: f64 = 4.0;

/// `--plant-replicas`, 1 or 2 and at most `replicas`: a second plant is of use only beside a
/// second trigger on the other CPU. By default as many as `replicas`: measured at speed 10, two
/// triggers and actuators alone still lost events to a stall of the plant's CPU, and none with
/// the shadow (`etic bench loop --replicas 1,2/1,2`: docs/benchmarks.md, "Replicas").
fn check_plant_replicas(given: Option<u32>, replicas: u32) -> Result<u32, RunArgsError> {
    replica_count(
        "plant-replicas",
        given.unwrap_or(replicas),
        replicas,
        || {
            format!(
                "expected 1 to {replicas} (the run's --replicas): a second plant feeds a second \
             trigger on the other CPU"
            )
        },
    )
}

/// Least wall time between two state samples by default.
pub const MIN_SAMPLE_WALL_NS: u64 = 200_000;

impl crate::run_spec::RunTable {
    /// The table of `settings`.
    pub fn of(settings: &RunSettings) -> Self {
        Self {
            run_id: Some(settings.run_id.to_string()),
            speed: Some(settings.speed),
            wait: Some(settings.wait.as_str().to_string()),
            sample_interval: Some(settings.sample_interval),
            stall_timeout: Some(settings.stall_timeout_ns as f64 / 1e9),
            replicas: Some(settings.replicas),
            plant_replicas: Some(settings.plant_replicas),
            // Left out when off, so the specs of runs without it read as before.
            realtime: settings.realtime.then_some(true),
            hosts: settings.hosts.then_some(true),
            // Left out at its default, so the specs of runs without it read as before.
            split: (settings.split != HostSplit::Plant).then(|| settings.split.as_str().into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::ScenarioArgs;

    fn scenario(horizon: f64, b: f64) -> Scenario {
        ScenarioArgs {
            horizon: Some(horizon),
            b: Some(b),
            ..Default::default()
        }
        .validate()
        .unwrap()
    }

    fn settings(s: &Scenario, args: RunArgs) -> Result<RunSettings, RunArgsError> {
        let settings = args.validate(s)?;
        settings.check_servable(s, args.sample_interval.is_some())?;
        Ok(settings)
    }

    #[test]
    fn a_run_the_loop_cannot_serve_is_refused_naming_the_value_and_the_reason() {
        let s = scenario(10.0, 0.1);
        let with = |speed: Option<f64>, sample_interval: Option<f64>| RunArgs {
            speed,
            sample_interval,
            ..Default::default()
        };
        let cases: &[(RunArgs, &str)] = &[
            (
                with(Some(1e9), None),
                "--speed 1000000000: expected a speed in (0, 1e4]",
            ),
            (
                with(Some(1e-12), None),
                "lasts 1.000e13 s of wall time, more than",
            ),
            (
                with(None, Some(1e-12)),
                "expected at least 1e-6 model s at speed 1",
            ),
            (
                with(None, Some(10.0)),
                "expected at most 0.75 model s at speed 1",
            ),
            (
                RunArgs {
                    stall_timeout: Some(1e-9),
                    ..Default::default()
                },
                "--stall-timeout 1e-9: expected at least 0.5 s",
            ),
        ];
        for (args, expected) in cases {
            let e = settings(&s, args.clone()).unwrap_err().to_string();
            assert!(e.contains(expected), "{args:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        // The longest run accepted is a year of wall time.
        let long = scenario(3e7, 1e-6);
        assert!(settings(&long, with(Some(1.0), None)).is_ok());
        assert!(settings(&scenario(4e7, 1e-6), with(Some(1.0), None)).is_err());
    }

    #[test]
    fn the_default_sample_interval_keeps_the_trigger_hearing_from_the_plant_at_slow_speeds() {
        let s = scenario(10.0, 0.1);
        for speed in [1e-3, 0.1, 1.0, 100.0, 1e4] {
            let args = RunArgs {
                speed: Some(speed),
                ..Default::default()
            };
            let got = settings(&s, args).unwrap_or_else(|e| panic!("speed {speed}: {e}"));
            // A sample at least every quarter of the 3 s stall timeout, in wall time.
            assert!(
                got.sample_interval / speed <= 0.75,
                "speed {speed}: {got:?}"
            );
        }
    }

    #[test]
    fn the_reason_for_the_sample_interval_names_the_term_that_set_it() {
        let s = scenario(10.0, 0.1);
        assert_eq!(s.tau, 0.05);
        let reason_at = |speed: f64, sample_interval: Option<f64>| {
            let args = RunArgs {
                speed: Some(speed),
                sample_interval,
                ..Default::default()
            };
            sample_interval_reason(&s, &settings(&s, args).unwrap())
        };
        // 0.005 is a tenth of tau too: the finest default holds unless something asks for less.
        assert!(reason_at(1.0, None).contains("the finest default"));
        assert!(reason_at(50.0, None).contains("the wall floor, 200 us"));
        assert!(reason_at(300.0, None).contains("a quarter of tau"));
        assert!(reason_at(1e-3, None).contains("a quarter of the stall timeout"));
        assert!(reason_at(1.0, Some(0.003)).starts_with("given"));
        for speed in [1e-3, 1.0, 50.0, 300.0] {
            assert!(reason_at(speed, None).starts_with("the default: "));
        }
        let short_tau = Scenario {
            tau: 0.02,
            ..s.clone()
        };
        let at_one = settings(&short_tau, RunArgs::default()).unwrap();
        assert_eq!(at_one.sample_interval, 0.002);
        assert!(sample_interval_reason(&short_tau, &at_one).contains("a tenth of tau"));
        let gridded = Scenario {
            delta: Some(0.009),
            ..s.clone()
        };
        let at_one = settings(&gridded, RunArgs::default()).unwrap();
        assert!(sample_interval_reason(&gridded, &at_one).contains("a third of the sampling"));
    }

    use clap::Parser;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        run: RunArgs,
    }

    fn settings_of(args: &[&str]) -> Result<RunSettings, RunArgsError> {
        let flags = Flags::parse_from(std::iter::once("test").chain(args.iter().copied()));
        let scenario = flags.scenario.validate().unwrap();
        flags.run.validate(&scenario)
    }

    // Not derived from the pid as the old ids were (`r<pid>...`): 16 random hex digits hold a
    // pid's decimal digits somewhere often enough (2 % of 100 ids for a 5-digit pid) that a
    // check for the pid anywhere in them failed now and then; the old ids began with it.
    fn is_random_id(id: &str) -> bool {
        id.len() == 17
            && id.starts_with('r')
            && id[1..].chars().all(|c| c.is_ascii_hexdigit())
            && !id[1..].starts_with(&std::process::id().to_string())
    }

    #[test]
    fn fresh_ids_are_random_and_valid_names() {
        let ids: std::collections::HashSet<String> =
            (0..100).map(|_| RunId::fresh().to_string()).collect();
        assert_eq!(ids.len(), 100);
        for id in &ids {
            assert!(is_random_id(id), "{id}");
            assert_eq!(
                settings_of(&["--run-id", id]).unwrap().run_id.to_string(),
                *id
            );
        }
    }

    #[test]
    fn replicas_are_one_or_two() {
        assert_eq!(settings_of(&[]).unwrap().replicas, 1);
        assert_eq!(settings_of(&["--replicas", "2"]).unwrap().replicas, 2);
        for bad in ["0", "3"] {
            let e = settings_of(&["--replicas", bad]).unwrap_err().to_string();
            assert!(
                e.contains(&format!("--replicas {bad}: expected 1 to 2")),
                "{e}"
            );
        }
    }

    #[test]
    fn a_split_needs_two_hosts_and_defaults_to_the_plant_alone() {
        assert_eq!(settings_of(&["--hosts"]).unwrap().split, HostSplit::Plant);
        let s = settings_of(&["--hosts", "--split", "plant-actuator"]).unwrap();
        assert_eq!(s.split, HostSplit::PlantActuator);
        assert!(HostSplit::PlantActuator.beside_plant(Role::Actuator));
        assert!(HostSplit::PlantActuator.crosses(Role::Plant, Role::Trigger));
        assert!(!HostSplit::PlantActuator.crosses(Role::Actuator, Role::Plant));
        let e = settings_of(&["--split", "plant-trigger"])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("--split plant-trigger without --hosts") && e.contains("add --hosts"),
            "{e}"
        );
        assert!(settings_of(&["--split", "plant"]).is_ok());
    }

    #[test]
    fn two_hosts_are_off_unless_asked() {
        assert!(!settings_of(&[]).unwrap().hosts);
        assert!(settings_of(&["--hosts"]).unwrap().hosts);
        assert!(
            !settings_of(&["--hosts=false", "--replicas", "2"])
                .unwrap()
                .hosts
        );
        // The plant alone on its host runs without its shadow (whose snapshots would cross
        // the network as late as the impulses); beside the actuators it has it.
        let replicated = settings_of(&["--hosts", "--replicas", "2"]).unwrap();
        assert!(replicated.hosts && replicated.replicas == 2 && replicated.plant_replicas == 1);
        let beside =
            settings_of(&["--hosts", "--split", "plant-actuator", "--replicas", "2"]).unwrap();
        assert_eq!(beside.plant_replicas, 2);
        let e = settings_of(&["--hosts", "--replicas", "2", "--plant-replicas", "2"])
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("--plant-replicas 2 with --hosts")
                && e.contains("--split plant-actuator"),
            "{e}"
        );
    }

    #[test]
    fn realtime_is_off_unless_asked_and_never_with_a_spinning_wait() {
        assert!(!settings_of(&[]).unwrap().realtime);
        assert!(settings_of(&["--realtime"]).unwrap().realtime);
        assert!(
            settings_of(&["--realtime=true", "--wait", "block"])
                .unwrap()
                .realtime
        );
        assert!(
            !settings_of(&["--realtime=false", "--wait", "spin"])
                .unwrap()
                .realtime
        );
        let e = settings_of(&["--realtime", "--wait", "spin"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--realtime with --wait spin") && e.contains("hybrid"),
            "{e}"
        );
    }

    #[test]
    fn plant_replicas_are_at_most_the_replicas() {
        assert_eq!(settings_of(&[]).unwrap().plant_replicas, 1);
        let shadowed = settings_of(&["--replicas", "2"]).unwrap();
        assert_eq!(shadowed.replicas_of(Role::Plant), 2);
        let alone = settings_of(&["--replicas", "2", "--plant-replicas", "1"]).unwrap();
        assert_eq!(alone.process_name(Role::Plant, 0), "plant");
        assert_eq!(shadowed.process_name(Role::Plant, 1), "plant.1");
        let e = settings_of(&["--plant-replicas", "2"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--plant-replicas 2: expected 1 to 1 (the run's --replicas)"),
            "{e}"
        );
        let e = settings_of(&["--replicas", "2", "--plant-replicas", "0"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("--plant-replicas 0: expected 1 to 2"), "{e}");
    }

    #[test]
    fn without_an_id_a_run_gets_a_fresh_one_not_a_fixed_default() {
        let a = settings_of(&[]).unwrap().run_id.to_string();
        let b = settings_of(&[]).unwrap().run_id.to_string();
        assert!(is_random_id(&a), "{a}");
        assert_ne!(a, b);
        assert_eq!(
            settings_of(&["--run-id", "demo"])
                .unwrap()
                .run_id
                .to_string(),
            "demo"
        );
        assert!(settings_of(&["--run-id", "a/b"]).is_err());
    }
}
