//! The one model clock of a run: model time = speed x (CLOCK_MONOTONIC - epoch), the same for the
//! three processes on one host, plus the precise waits built on it.

/// Nanoseconds on `CLOCK_MONOTONIC`, the clock every process on the host shares.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC is always available on Linux.
    unsafe {
        libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts);
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until `CLOCK_MONOTONIC` reaches `target_ns` (absolute, so no drift from late wake-ups).
pub fn sleep_until_ns(target_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (target_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (target_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: `ts` is a valid timespec; a signal ends the sleep early, which callers tolerate.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        );
    }
}

/// Spins until `CLOCK_MONOTONIC` reaches `target_ns`.
pub fn spin_until_ns(target_ns: u64) {
    while monotonic_ns() < target_ns {
        std::hint::spin_loop();
    }
}

/// Makes this process's timed sleeps precise: Linux lets a sleep end up to the "timer slack"
/// (50 us by default) late so it can batch wake-ups; 1 us costs no CPU worth counting
/// (`etic bench jitter` measures how late such sleeps still wake).
pub fn tighten_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes a plain integer and affects only this thread.
    unsafe {
        libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong, 0, 0, 0);
    }
}

/// Asks the scheduler to favour this process (nice -10) when it wakes: the actuator's timer and
/// the plant's impulse path are the latency-critical ones. Silently does nothing without the
/// privilege.
pub fn favour_this_process() {
    // SAFETY: setpriority on our own process.
    unsafe {
        libc::setpriority(libc::PRIO_PROCESS, 0, -10);
    }
}

/// The `SCHED_FIFO` priority of a `--realtime` run's roles: one for all three, so that none
/// preempts another (a role's spin before an impulse is bounded and ends in a block), and low
/// enough that the kernel's own real-time threads (priority 50 and up) still preempt them.
pub const REALTIME_PRIORITY: i32 = 10;

/// Puts the calling thread, and the threads it starts later, under `SCHED_FIFO` at
/// [`REALTIME_PRIORITY`]: a wake-up then preempts whatever normal thread holds the CPU at once,
/// where the fair scheduler lets the running thread finish its slice. Needs `CAP_SYS_NICE` or an
/// rtprio limit (`ulimit -r`) of at least the priority.
pub fn make_this_thread_realtime() -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: REALTIME_PRIORITY,
    };
    // SAFETY: sched_setscheduler on the calling thread with a valid parameter.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Why this process may not run threads under `SCHED_FIFO` at [`REALTIME_PRIORITY`], or `None`
/// when it may: tried on a thread of its own, which ends with the try, so the caller's own
/// scheduling is untouched.
pub fn realtime_refusal() -> Option<String> {
    let tried = std::thread::spawn(make_this_thread_realtime).join();
    match tried {
        Ok(Ok(())) => None,
        Ok(Err(e)) => {
            let mut limit = libc::rlimit {
                rlim_cur: 0,
                rlim_max: 0,
            };
            // SAFETY: getrlimit writes one rlimit.
            unsafe { libc::getrlimit(libc::RLIMIT_RTPRIO, &mut limit) };
            Some(format!(
                "SCHED_FIFO at priority {REALTIME_PRIORITY} refused ({e}): it needs CAP_SYS_NICE \
                 or an rtprio limit of at least {REALTIME_PRIORITY} (`ulimit -r`, here {})",
                limit.rlim_cur
            ))
        }
        Err(_) => Some("the thread that tried SCHED_FIFO panicked".to_string()),
    }
}

/// CPU seconds (user and system, every thread) this process has used so far.
pub fn process_cpu_seconds() -> f64 {
    cpu_seconds_of(libc::RUSAGE_SELF)
}

/// User and system CPU seconds of `who` (`RUSAGE_SELF`, or `RUSAGE_CHILDREN`: the children
/// reaped so far).
pub fn cpu_seconds_of(who: libc::c_int) -> f64 {
    // SAFETY: getrusage into a zeroed rusage we own.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        libc::getrusage(who, &mut usage);
        usage
    };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(usage.ru_utime) + seconds(usage.ru_stime)
}

/// The calling thread's scheduling as a report shows it: `fifo 10`, `normal nice -10`, `idle`.
pub fn scheduling_of_this_thread() -> String {
    // SAFETY: sched_getscheduler, sched_getparam and getpriority read the calling thread's own.
    unsafe {
        let policy = libc::sched_getscheduler(0);
        let mut param = libc::sched_param { sched_priority: 0 };
        libc::sched_getparam(0, &mut param);
        match policy {
            libc::SCHED_FIFO => format!("fifo {}", param.sched_priority),
            libc::SCHED_RR => format!("rr {}", param.sched_priority),
            libc::SCHED_IDLE => "idle".to_string(),
            libc::SCHED_BATCH => "batch".to_string(),
            _ => format!("normal nice {}", libc::getpriority(libc::PRIO_PROCESS, 0)),
        }
    }
}

/// Puts the calling thread in the idle scheduling class (`SCHED_IDLE`; on Linux a thread's policy
/// is its own): it runs on CPU time nothing else wants and never preempts a thread of the normal
/// class. For threads beside the loop, such as a recorder's, which must not take a CPU from a
/// role that wakes or spins; falls back to nice 19 where the class is refused.
pub fn defer_this_thread() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: sched_setscheduler and setpriority on the calling thread, with a valid parameter.
    unsafe {
        if libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) != 0 {
            libc::setpriority(libc::PRIO_PROCESS, 0, 19);
        }
    }
}

/// Why a thread could not be pinned to a CPU.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PinError {
    /// The index is not below the number of CPUs this process may run on.
    #[error("CPU index {index} is out of range: this process may run on {allowed} CPU(s) ({list}), so use an index below {allowed}")]
    OutOfRange {
        /// The index asked for.
        index: usize,
        /// How many CPUs the process may run on.
        allowed: usize,
        /// Those CPUs, as the kernel numbers them.
        list: String,
    },
    /// The kernel refused the affinity.
    #[error("cannot pin to CPU {cpu}: {reason}")]
    Affinity {
        /// The CPU (the kernel's number).
        cpu: usize,
        /// The kernel's reason.
        reason: String,
    },
}

static ALLOWED_CPUS: std::sync::OnceLock<Vec<usize>> = std::sync::OnceLock::new();

fn affinity_of_calling_thread() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t filled by the kernel for the calling thread (pid 0).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// The CPUs this process may run on, in the kernel's numbering, as they were before anything in
/// it pinned a thread.
///
/// Linux keeps an affinity mask per thread, and a thread inherits its creator's: once a thread
/// has pinned itself, the mask it (and every thread it spawns) sees is that one CPU. So the set
/// is read once, by the first call here or to [`pin_to_cpu`], which the binaries make first
/// thing in `main`. Never empty: if the kernel cannot say, the CPU this thread runs on.
pub fn allowed_cpus() -> &'static [usize] {
    ALLOWED_CPUS.get_or_init(|| {
        let cpus = affinity_of_calling_thread();
        if cpus.is_empty() {
            vec![current_cpu().unwrap_or(0)]
        } else {
            cpus
        }
    })
}

/// The CPUs of `cpus` as a short list, `0-3,6`.
pub fn cpu_list(cpus: &[usize]) -> String {
    let mut sorted = cpus.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let mut parts: Vec<String> = Vec::new();
    let mut i = 0;
    while i < sorted.len() {
        let mut j = i;
        while j + 1 < sorted.len() && sorted[j + 1] == sorted[j] + 1 {
            j += 1;
        }
        parts.push(if i == j {
            sorted[i].to_string()
        } else {
            format!("{}-{}", sorted[i], sorted[j])
        });
        i = j + 1;
    }
    parts.join(",")
}

/// Pins the calling thread (in a one-thread process: the process) to the `index`-th CPU of those
/// the process may run on ([`allowed_cpus`]), and returns that CPU's kernel number.
pub fn pin_to_cpu(index: usize) -> Result<usize, PinError> {
    let allowed = allowed_cpus();
    let &cpu = allowed.get(index).ok_or_else(|| PinError::OutOfRange {
        index,
        allowed: allowed.len(),
        list: cpu_list(allowed),
    })?;
    // SAFETY: a zeroed cpu_set_t with one bit set, for the calling thread (pid 0).
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc != 0 {
        return Err(PinError::Affinity {
            cpu,
            reason: std::io::Error::last_os_error().to_string(),
        });
    }
    Ok(cpu)
}

/// The CPU the calling thread runs on right now (`sched_getcpu`), `None` if the kernel cannot say.
pub fn current_cpu() -> Option<usize> {
    // SAFETY: sched_getcpu takes no arguments and only reads the calling thread's state.
    let cpu = unsafe { libc::sched_getcpu() };
    usize::try_from(cpu).ok()
}

/// The CPUs a set of threads was seen on, sampled with [`current_cpu`] at the start and the end of
/// each measurement (a thread that migrated shows two): what a benchmark reports beside its
/// figures, so a result measured on one shared CPU cannot pass for one measured on two.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CpusSeen(std::collections::BTreeSet<usize>);

impl CpusSeen {
    /// Records the CPU the calling thread runs on now.
    pub fn sample(&mut self) {
        if let Some(cpu) = current_cpu() {
            self.0.insert(cpu);
        }
    }

    /// Adds every CPU `other` saw.
    pub fn merge(&mut self, other: &CpusSeen) {
        self.0.extend(other.0.iter().copied());
    }

    /// The CPUs, ascending.
    pub fn cpus(&self) -> Vec<usize> {
        self.0.iter().copied().collect()
    }
}

impl serde::Serialize for CpusSeen {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.iter())
    }
}

impl std::fmt::Display for CpusSeen {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0.is_empty() {
            return f.write_str("?");
        }
        f.write_str(&cpu_list(&self.cpus()))
    }
}

/// Model time of a run: `speed * (monotonic - epoch)`, the one conversion between wall time
/// (`u64` nanoseconds on `CLOCK_MONOTONIC`, names ending in `_ns`) and model time (`f64` model
/// seconds).
///
/// ```
/// use etic_common::ipc::clock::ModelClock;
///
/// // At speed 10, one wall second is ten model seconds.
/// let clock = ModelClock { epoch_ns: 5_000_000_000, speed: 10.0 };
/// assert_eq!(clock.model_at(6_000_000_000), 10.0);
/// assert_eq!(clock.wall_ns_at(10.0), 6_000_000_000);
/// // Before the epoch, model time is negative.
/// assert_eq!(clock.model_at(4_900_000_000), -1.0);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelClock {
    /// Monotonic nanoseconds at model time 0.
    pub epoch_ns: u64,
    /// Model seconds per wall second.
    pub speed: f64,
}

impl ModelClock {
    /// Model time [model s] at monotonic instant `wall_ns` (negative before the epoch).
    pub fn model_at(&self, wall_ns: u64) -> f64 {
        (wall_ns as f64 - self.epoch_ns as f64) * 1e-9 * self.speed
    }

    /// Model time now [model s].
    pub fn now(&self) -> f64 {
        self.model_at(monotonic_ns())
    }

    /// The first monotonic instant [ns] at which [`Self::model_at`] reads at least `t`: what a
    /// waiter for `t` spins to. [`Self::wall_ns_at`] rounds to the nearest nanosecond, which half
    /// the time reads back a hair before `t`: a waiter woken there finds `t` not yet due and goes
    /// round its loop once more (that round was the actuator's median fire error, as `etic bench
    /// loop --speeds 1` measures it).
    pub fn wall_ns_reaching(&self, t: f64) -> u64 {
        let mut ns = self.wall_ns_at(t);
        // A few nanoseconds at most: one for the rounding, more only where f64 no longer tells
        // neighbouring nanoseconds apart (model times near 1e11 s at speed 1e4). Bounded anyway.
        for _ in 0..1024 {
            if self.model_at(ns) >= t {
                break;
            }
            ns += 1;
        }
        ns
    }

    /// The monotonic instant [ns] at which model time reaches `t` [model s].
    pub fn wall_ns_at(&self, t: f64) -> u64 {
        let offset = (t / self.speed * 1e9).round();
        if offset <= 0.0 {
            self.epoch_ns.saturating_sub((-offset) as u64)
        } else {
            self.epoch_ns.saturating_add(offset as u64)
        }
    }

    /// A span of model time [model s] in wall nanoseconds.
    pub fn wall_span_ns(&self, model_span: f64) -> f64 {
        model_span / self.speed * 1e9
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn model_and_wall_time_convert_both_ways() {
        let clock = ModelClock {
            epoch_ns: 5_000_000_000,
            speed: 100.0,
        };
        assert_eq!(clock.wall_ns_at(0.0), 5_000_000_000);
        assert_eq!(clock.wall_ns_at(1.0), 5_010_000_000);
        assert!((clock.model_at(5_010_000_000) - 1.0).abs() < 1e-12);
        assert!(clock.model_at(4_000_000_000) < 0.0);
    }

    #[test]
    fn a_waiter_woken_at_the_reaching_instant_finds_its_time_due() {
        // An epoch of days of uptime and fire times of a 750 s run, at the speeds runs use: the
        // rounded instant reads back before the time for about half of them.
        let mut rounded_short = 0;
        for speed in [1.0, 10.0, 100.0, 1e4] {
            let clock = ModelClock {
                epoch_ns: 345_678_901_234_567,
                speed,
            };
            for i in 0..2_000 {
                let t = 0.05 + i as f64 * 0.373_737_1;
                let reaching = clock.wall_ns_reaching(t);
                assert!(clock.model_at(reaching) >= t, "speed {speed}, t {t}");
                // The first such instant: a nanosecond earlier reads before t.
                assert!(clock.model_at(reaching - 1) < t, "speed {speed}, t {t}");
                assert!(reaching - clock.wall_ns_at(t) <= 1);
                rounded_short += usize::from(clock.model_at(clock.wall_ns_at(t)) < t);
            }
        }
        assert!(rounded_short > 100, "{rounded_short} of 8000");
    }

    #[test]
    fn cpu_lists_are_short_ranges() {
        assert_eq!(cpu_list(&[3, 0, 1, 2, 6, 8, 9]), "0-3,6,8-9");
        assert_eq!(cpu_list(&[5]), "5");
        assert_eq!(cpu_list(&[]), "");
    }

    #[test]
    fn an_index_past_the_allowed_cpus_is_refused() {
        let n = allowed_cpus().len();
        match pin_to_cpu(n) {
            Err(PinError::OutOfRange { index, allowed, .. }) => {
                assert_eq!((index, allowed), (n, n));
            }
            other => panic!("index {n} of {n} CPUs was not refused: {other:?}"),
        }
    }

    /// Where the probe says SCHED_FIFO is allowed, a thread that asks for it gets it, and says
    /// so; where it is not, the refusal names what would allow it. Either way the probing thread
    /// itself keeps its scheduling.
    #[test]
    fn realtime_is_granted_where_the_probe_says_so_and_the_refusal_says_what_is_missing() {
        let before = scheduling_of_this_thread();
        match realtime_refusal() {
            None => {
                let seen = std::thread::spawn(|| {
                    make_this_thread_realtime().map(|()| scheduling_of_this_thread())
                })
                .join()
                .unwrap();
                assert_eq!(seen.unwrap(), format!("fifo {REALTIME_PRIORITY}"));
            }
            Some(why) => {
                assert!(
                    why.contains("CAP_SYS_NICE") && why.contains("ulimit -r"),
                    "{why}"
                );
            }
        }
        assert_eq!(scheduling_of_this_thread(), before);
        assert!(before.starts_with("normal nice"), "{before}");
    }

    /// The regression of issue 9: threads spawned by an already pinned thread inherit its one-CPU
    /// mask; pinning them by index must still put them on distinct CPUs.
    #[test]
    fn threads_spawned_from_a_pinned_thread_pin_to_distinct_cpus() {
        if allowed_cpus().len() < 2 {
            println!(
                "skipped: this process may run on {} CPU only",
                allowed_cpus().len()
            );
            return;
        }
        let outer = std::thread::spawn(|| {
            let first = pin_to_cpu(0).unwrap();
            assert_eq!(current_cpu(), Some(first));
            let pinned = |index: usize| {
                std::thread::spawn(move || {
                    let cpu = pin_to_cpu(index).unwrap();
                    // The kernel moves a thread off a CPU it may no longer use before
                    // sched_setaffinity returns.
                    (cpu, current_cpu())
                })
            };
            let (a, b) = (pinned(0), pinned(1));
            (a.join().unwrap(), b.join().unwrap())
        });
        let ((cpu_a, ran_a), (cpu_b, ran_b)) = outer.join().unwrap();
        assert_eq!(ran_a, Some(cpu_a));
        assert_eq!(ran_b, Some(cpu_b));
        assert_ne!(ran_a, ran_b, "both threads ran on CPU {cpu_a}");
    }

    #[test]
    fn monotonic_clock_advances_and_sleeps_end_after_their_target() {
        let a = monotonic_ns();
        let target = a + 2_000_000;
        sleep_until_ns(target);
        assert!(monotonic_ns() >= target);
        spin_until_ns(target + 100_000);
        assert!(monotonic_ns() >= target + 100_000);
    }
}
