//! What no process of the protocol may send, checked by each receiver as it takes a message: a
//! sample, snapshot or impulse whose numbers or times no run can reach (past the horizon, a NaN
//! speed, an epoch of another clock, a number near `u64::MAX`) is refused at once, naming the
//! field and what was expected, instead of steering the loop for as long as the run's deadline.
//!
//! Each check is a few comparisons against the run's own figures ([`RunLimits`]); the error is
//! only built when one fails. What the trigger checks of a sample's flow (finite states, time not
//! going back, dimension, interpolant) stays with the segments it builds (`etic_trigger`).

use super::clock::ModelClock;
use super::run::RunContext;
use super::wire::{
    ControllerSnapshot, Impulse, StateSample, IMPULSE_ANNOUNCE, IMPULSE_END, SNAPSHOT_END,
};

/// Sample and event numbers of every run stay below this: a sample every nanosecond for the
/// longest run allowed (`MAX_RUN_WALL_S`) numbers fewer, restarts' jumps included.
pub const NUMBER_LIMIT: u64 = 1 << 56;

/// A message no process of the protocol may send: which message, the field, its value, and
/// what a run's message holds there.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message} {number}: {field} = {value}, expected {expected}")]
pub struct WireViolation {
    /// `sample`, `snapshot` or `impulse`.
    pub message: &'static str,
    /// Its number (`seq`, or the event number `k`).
    pub number: u64,
    /// The field at fault, as docs/wire.md names it.
    pub field: &'static str,
    /// Its value.
    pub value: String,
    /// What it must be.
    pub expected: String,
}

/// The run's figures a message is checked against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunLimits {
    dim: u32,
    horizon: f64,
    speed: f64,
    tau: f64,
    /// How many plants and actuators the run has: a sample's and an impulse's `replica` is below.
    plant_replicas: u32,
    replicas: u32,
    /// How far a sample's time may lie ahead of its clock [model s]: one sample interval (a
    /// stopped plant's final sample is at the end of the step it computed ahead) and a stall
    /// timeout of the clocks of two hosts disagreeing.
    ahead: f64,
    longest_run_ns: u64,
}

/// Slack on the comparisons with the horizon and the run's speed: a plant of the user's own may
/// add up its steps and round.
const RELATIVE_SLACK: f64 = 1e-9;

/// Whether `value` is `expected` up to [`RELATIVE_SLACK`] (never for a NaN).
fn near(value: f64, expected: f64) -> bool {
    (value - expected).abs() <= RELATIVE_SLACK * expected.abs().max(1.0)
}

fn num(x: f64) -> String {
    format!("{x}")
}

impl RunLimits {
    /// The limits of run `ctx`, whose plant has dimension `dim`.
    pub fn of(ctx: &RunContext, dim: usize) -> Self {
        let speed = ctx.settings.speed;
        let stall_s = ctx.settings.stall_timeout_ns as f64 / 1e9;
        Self {
            dim: dim as u32,
            horizon: ctx.scenario.horizon,
            speed,
            tau: ctx.scenario.tau,
            plant_replicas: ctx.settings.plant_replicas,
            replicas: ctx.settings.replicas,
            ahead: ctx.settings.sample_interval + stall_s * speed,
            longest_run_ns: ctx.longest_run_ns(),
        }
    }

    fn within_horizon(&self, t: f64) -> bool {
        (0.0..=self.horizon + RELATIVE_SLACK * self.horizon.max(1.0)).contains(&t)
    }

    fn is_runs_speed(&self, speed: f64) -> bool {
        near(speed, self.speed)
    }

    fn horizon_range(&self) -> String {
        format!("a model time from 0 to the run's horizon {}", self.horizon)
    }

    /// Checks the clock a message carries (`epoch_ns`, `speed`), arrived at `received_ns`.
    fn check_clock(
        &self,
        (message, number): (&'static str, u64),
        epoch_ns: u64,
        speed: f64,
        received_ns: u64,
    ) -> Result<(), WireViolation> {
        if !self.is_runs_speed(speed) {
            return Err(violation(
                (message, number),
                "speed",
                num(speed),
                format!("the run's speed {}", self.speed),
            ));
        }
        if epoch_ns == 0 || received_ns.saturating_sub(epoch_ns) > self.longest_run_ns {
            return Err(violation(
                (message, number),
                "epoch_ns",
                epoch_ns.to_string(),
                format!(
                    "the run's epoch, CLOCK_MONOTONIC ns at model time 0: at most {:.0} s \
                     (the longest the run may last) before the message arrived at {received_ns}",
                    self.longest_run_ns as f64 / 1e9
                ),
            ));
        }
        Ok(())
    }

    /// Checks a state sample that arrived at `received_ns`.
    pub fn check_sample(&self, s: &StateSample, received_ns: u64) -> Result<(), WireViolation> {
        let at = ("sample", s.seq);
        if s.seq >= NUMBER_LIMIT {
            return Err(too_large(at, "seq", s.seq));
        }
        self.check_clock(at, s.epoch_ns, s.speed, received_ns)?;
        if !self.within_horizon(s.t1) {
            return Err(violation(at, "t1", num(s.t1), self.horizon_range()));
        }
        if !(0.0..=s.t1).contains(&s.t0) {
            return Err(violation(
                at,
                "t0",
                num(s.t0),
                format!("a model time from 0 to the sample's t1 = {}", s.t1),
            ));
        }
        let clock = ModelClock {
            epoch_ns: s.epoch_ns,
            speed: s.speed,
        };
        let now = clock.model_at(received_ns);
        if s.t1 > now + self.ahead {
            return Err(violation(
                at,
                "t1",
                num(s.t1),
                format!(
                    "a time its clock has reached: model time {now} when it arrived (a plant \
                     publishes a step once the clock reaches its end)"
                ),
            ));
        }
        if s.replica >= self.plant_replicas {
            return Err(not_a_replica(at, s.replica, self.plant_replicas, "plant"));
        }
        if s.last_impulse_k >= NUMBER_LIMIT {
            return Err(too_large(at, "last_impulse_k", s.last_impulse_k));
        }
        if !self.within_horizon(s.last_impulse_t) {
            return Err(violation(
                at,
                "last_impulse_t",
                num(s.last_impulse_t),
                self.horizon_range(),
            ));
        }
        Ok(())
    }

    /// Checks a snapshot that arrived at `received_ns` (the end marker carries nothing to check).
    pub fn check_snapshot(
        &self,
        s: &ControllerSnapshot,
        received_ns: u64,
    ) -> Result<(), WireViolation> {
        if s.flags & SNAPSHOT_END != 0 {
            return Ok(());
        }
        let at = ("snapshot", s.k);
        self.check_event(at, s.k, s.dim, s.t_event)?;
        let due = s.t_event + self.tau;
        if !near(s.fire_at, due) {
            return Err(violation(
                at,
                "fire_at",
                num(s.fire_at),
                format!("t_event + tau = {due}"),
            ));
        }
        self.check_vector(at, "x", &s.x)?;
        self.check_vector(at, "u", &s.u)?;
        self.check_clock(at, s.epoch_ns, s.speed, received_ns)
    }

    /// Checks an impulse, or an impulse's notice that arrived at `received_ns()` (read for a
    /// notice only: an impulse's path to the jump takes no clock reading more). The end marker
    /// carries nothing to check.
    pub fn check_impulse(
        &self,
        i: &Impulse,
        received_ns: impl FnOnce() -> u64,
    ) -> Result<(), WireViolation> {
        if i.flags & IMPULSE_END != 0 {
            return Ok(());
        }
        let at = ("impulse", i.k);
        self.check_event(at, i.k, i.dim, i.t_event)?;
        if i.replica >= self.replicas {
            return Err(not_a_replica(at, i.replica, self.replicas, "actuator"));
        }
        if i.flags & IMPULSE_ANNOUNCE != 0 {
            let received_ns = received_ns();
            if i.target_ns == 0 || i.target_ns > received_ns.saturating_add(self.longest_run_ns) {
                return Err(violation(
                    at,
                    "target_ns",
                    i.target_ns.to_string(),
                    format!(
                        "an instant within the run: at most {:.0} s after the notice arrived \
                         at {received_ns}",
                        self.longest_run_ns as f64 / 1e9
                    ),
                ));
            }
            return Ok(());
        }
        if i.send_ns == 0 {
            return Err(violation(
                at,
                "send_ns",
                "0".into(),
                "the instant the actuator fired it".into(),
            ));
        }
        self.check_vector(at, "u", &i.u)
    }

    /// Checks what a snapshot and an impulse both carry of their event.
    fn check_event(
        &self,
        at: (&'static str, u64),
        k: u64,
        dim: u32,
        t_event: f64,
    ) -> Result<(), WireViolation> {
        if k == 0 || k >= NUMBER_LIMIT {
            return Err(violation(
                at,
                "k",
                k.to_string(),
                format!("an event number from 1 to below {NUMBER_LIMIT}"),
            ));
        }
        if dim != self.dim {
            return Err(violation(
                at,
                "dim",
                dim.to_string(),
                format!("the run's plant's dimension {}", self.dim),
            ));
        }
        if !self.within_horizon(t_event) {
            return Err(violation(at, "t_event", num(t_event), self.horizon_range()));
        }
        Ok(())
    }

    /// Checks that the used components of `v` are finite.
    fn check_vector(
        &self,
        at: (&'static str, u64),
        field: &'static str,
        v: &[f64],
    ) -> Result<(), WireViolation> {
        let used = &v[..(self.dim as usize).min(v.len())];
        if used.iter().all(|x| x.is_finite()) {
            return Ok(());
        }
        Err(violation(
            at,
            field,
            format!("{used:?}"),
            "finite components".into(),
        ))
    }
}

#[cold]
fn violation(
    (message, number): (&'static str, u64),
    field: &'static str,
    value: String,
    expected: String,
) -> WireViolation {
    WireViolation {
        message,
        number,
        field,
        value,
        expected,
    }
}

#[cold]
fn not_a_replica(
    at: (&'static str, u64),
    replica: u32,
    replicas: u32,
    role: &str,
) -> WireViolation {
    violation(
        at,
        "replica",
        replica.to_string(),
        format!("below {replicas}, the run's {role} replicas"),
    )
}

#[cold]
fn too_large(at: (&'static str, u64), field: &'static str, value: u64) -> WireViolation {
    violation(
        at,
        field,
        value.to_string(),
        format!("below {NUMBER_LIMIT}, more than any run numbers"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::clock::monotonic_ns;
    use etic_model::integrator::DenseSegment;
    use etic_model::model::State;

    /// The limits of a run of horizon 15, tau 0.05, speed 1 and dimension 3.
    fn limits() -> RunLimits {
        let flags = ["--run-id", "wirecheck", "--horizon", "15", "--tau", "0.05"];
        RunLimits::of(&RunContext::from_flags(&flags).unwrap(), 3)
    }

    /// A good sample at `t`, arrived as the clock reached it, and when it arrived.
    fn sample(t: f64) -> (StateSample, u64) {
        let now = monotonic_ns();
        let x = State::<3>::new(1e-3, 0.0, 0.0);
        let mut s = StateSample::new(&DenseSegment::point(t, x), &x);
        s.seq = 7;
        s.speed = 1.0;
        s.epoch_ns = now - (t * 1e9) as u64;
        (s, now)
    }

    /// A field and how to spoil it in message `T`.
    type Spoil<T> = (&'static str, fn(&mut T));

    fn refused_field(result: Result<(), WireViolation>) -> &'static str {
        result.expect_err("refused").field
    }

    #[test]
    fn a_sample_of_the_run_passes() {
        let limits = limits();
        let (s, at) = sample(2.0);
        limits.check_sample(&s, at).unwrap();
        // The final sample, at the horizon, and one a stopped plant sent a step ahead.
        let (mut end, at) = sample(15.0);
        limits.check_sample(&end, at).unwrap();
        end.t1 = 15.0 + 1e-12;
        end.t0 = end.t1;
        limits.check_sample(&end, at).unwrap();
    }

    #[test]
    fn a_sample_no_run_sends_is_refused_naming_the_field() {
        let limits = limits();
        let cases: [Spoil<StateSample>; 10] = [
            ("replica", |s| s.replica = 4),
            ("t1", |s| {
                s.t1 = 1e6;
            }),
            ("t1", |s| s.t1 = f64::NAN),
            ("t0", |s| s.t0 = -5.0),
            ("speed", |s| s.speed = f64::NAN),
            ("speed", |s| s.speed = 2.0),
            ("epoch_ns", |s| s.epoch_ns = 0),
            ("seq", |s| s.seq = u64::MAX - 1),
            ("last_impulse_k", |s| s.last_impulse_k = u64::MAX),
            ("last_impulse_t", |s| s.last_impulse_t = f64::INFINITY),
        ];
        for (field, spoil) in cases {
            let (mut s, at) = sample(2.0);
            spoil(&mut s);
            if field == "t1" {
                s.t0 = 0.0;
            }
            assert_eq!(refused_field(limits.check_sample(&s, at)), field);
        }
        // A time ahead of the clock it carries: an epoch in the future.
        let (mut s, at) = sample(2.0);
        s.epoch_ns += 3_600_000_000_000;
        let e = limits.check_sample(&s, at).unwrap_err();
        assert_eq!(e.field, "t1");
        assert!(e
            .to_string()
            .starts_with("sample 7: t1 = 2, expected a time its clock"));
        // An epoch older than the run can be.
        let (mut s, at) = sample(2.0);
        s.epoch_ns = 1;
        assert_eq!(refused_field(limits.check_sample(&s, at)), "epoch_ns");
    }

    #[test]
    fn a_snapshot_or_impulse_no_run_sends_is_refused_naming_the_field() {
        let limits = limits();
        let x = State::<3>::new(1e-3, 0.0, 0.0);
        let now = monotonic_ns();
        let good = || {
            let mut s = ControllerSnapshot::new(3, 1.0, 1.05, &x, &x);
            s.epoch_ns = now - 1_000_000_000;
            s.speed = 1.0;
            s
        };
        limits.check_snapshot(&good(), now).unwrap();
        let mut end = ControllerSnapshot::new(0, 0.0, f64::INFINITY, &x, &x);
        end.flags = SNAPSHOT_END;
        limits.check_snapshot(&end, now).unwrap();
        let cases: [Spoil<ControllerSnapshot>; 7] = [
            ("k", |s| s.k = u64::MAX),
            ("k", |s| s.k = 0),
            ("dim", |s| s.dim = 9),
            ("t_event", |s| s.t_event = f64::NAN),
            ("fire_at", |s| s.fire_at = 1e300),
            ("u", |s| s.u[1] = f64::NAN),
            ("epoch_ns", |s| s.epoch_ns = 0),
        ];
        for (field, spoil) in cases {
            let mut s = good();
            spoil(&mut s);
            assert_eq!(refused_field(limits.check_snapshot(&s, now)), field);
        }

        let mut impulse = Impulse::of(&good());
        impulse.send_ns = now;
        limits.check_impulse(&impulse, || now).unwrap();
        let cases: [Spoil<Impulse>; 5] = [
            ("replica", |i| i.replica = u32::MAX),
            ("k", |i| i.k = u64::MAX - 1),
            ("t_event", |i| i.t_event = 1e6),
            ("u", |i| i.u[0] = f64::INFINITY),
            ("send_ns", |i| i.send_ns = 0),
        ];
        for (field, spoil) in cases {
            let mut i = impulse;
            spoil(&mut i);
            assert_eq!(refused_field(limits.check_impulse(&i, || now)), field);
        }
        let mut notice = impulse;
        notice.flags = IMPULSE_ANNOUNCE;
        notice.target_ns = now + 50_000_000;
        limits.check_impulse(&notice, || now).unwrap();
        notice.target_ns = u64::MAX - 10;
        assert_eq!(
            refused_field(limits.check_impulse(&notice, || now)),
            "target_ns"
        );
    }
}
