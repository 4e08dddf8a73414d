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
/// (50 us by default) late so it can batch wake-ups; 1 us costs nothing here.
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

/// Pins the calling thread (in a one-thread process: the process) to CPU `index` (modulo the
/// CPUs available). Does nothing on a single-CPU machine.
pub fn pin_to_cpu(index: usize) {
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cpus < 2 {
        return;
    }
    // SAFETY: a zeroed cpu_set_t with one bit set, for the calling thread (pid 0).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(index % cpus, &mut set);
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// Model time of a run: `speed * (monotonic - epoch)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModelClock {
    /// Monotonic nanoseconds at model time 0.
    pub epoch_ns: u64,
    /// Model seconds per wall second.
    pub speed: f64,
}

impl ModelClock {
    /// Model time at monotonic instant `ns` (negative before the epoch).
    pub fn model_at(&self, ns: u64) -> f64 {
        (ns as f64 - self.epoch_ns as f64) * 1e-9 * self.speed
    }

    /// Model time now.
    pub fn now(&self) -> f64 {
        self.model_at(monotonic_ns())
    }

    /// The monotonic instant at which model time reaches `t`.
    pub fn wall_ns_at(&self, t: f64) -> u64 {
        let offset = (t / self.speed * 1e9).round();
        if offset <= 0.0 {
            self.epoch_ns.saturating_sub((-offset) as u64)
        } else {
            self.epoch_ns.saturating_add(offset as u64)
        }
    }

    /// A model-time span in wall nanoseconds.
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
    fn monotonic_clock_advances_and_sleeps_end_after_their_target() {
        let a = monotonic_ns();
        let target = a + 2_000_000;
        sleep_until_ns(target);
        assert!(monotonic_ns() >= target);
        spin_until_ns(target + 100_000);
        assert!(monotonic_ns() >= target + 100_000);
    }
}
