//! The messages of the loop, as they lie in shared memory: `#[repr(C)]`, plain numbers and fixed
//! arrays, one definition for all three processes (two copies would not match by type name).
//!
//! States are stored in arrays of [`MAX_DIM`] entries of which the first `dim` are used: etic
//! supports plants of dimension up to 8.
//!
//! Units, by name: a field ending in `_ns` is nanoseconds on `CLOCK_MONOTONIC`, the wall clock
//! every process of the host shares (`u64`); every other time (`t0`, `t1`, `h`, `t_event`,
//! `fire_at`, `last_impulse_t`) is model seconds (`f64`). The one place that converts between
//! them is [`crate::ipc::clock::ModelClock`].

use etic_model::integrator::DenseSegment;
use etic_model::model::State;
use iceoryx2::prelude::ZeroCopySend;

/// The version of the wire protocol (docs/wire.md): the channels, their payload layouts and the
/// rules of start-up and end. Every publish/subscribe service carries it as its `etic.protocol`
/// attribute, and a process of another version is refused with both versions named. Version 2
/// added the samples without dense output (`StateSample::interpolant`, `dx_end`); version 1 was
/// every etic before, whose services carry no such attribute.
pub const PROTOCOL_VERSION: u32 = 3;

/// Largest plant dimension a message can carry.
pub const MAX_DIM: usize = etic_model::plants::MAX_PLANT_DIM;

/// `StateSample::flags`: the plant reached the horizon; no further sample follows.
pub const SAMPLE_FINAL: u32 = 1;
/// `StateSample::flags`: an impulse was applied at `t1`; `x_end` is the post-impulse state.
pub const SAMPLE_IMPULSE: u32 = 2;
/// `StateSample::interpolant`: `coefficients` hold the step's dense output (Hairer's form, as
/// etic's Dormand-Prince plant sends it); the trigger locates crossings on it exactly.
pub const INTERPOLANT_DENSE: u32 = 0;
/// `StateSample::interpolant`: no dense output; `x_end` and `dx_end = f(x_end)`, from which the
/// trigger builds the cubic Hermite interpolant between consecutive samples.
pub const INTERPOLANT_HERMITE: u32 = 1;
/// `StateSample::interpolant`: no dense output and no derivative; straight lines between samples.
pub const INTERPOLANT_LINEAR: u32 = 2;
/// `ControllerSnapshot::flags`: the run is over; no further snapshot follows.
pub const SNAPSHOT_END: u32 = 1;
/// `Impulse::flags`: the run is over; no further impulse follows.
pub const IMPULSE_END: u32 = 1;
/// `Impulse::flags`: not an impulse but notice that impulse `k` is due at `target_ns`, so the
/// plant can be awake for it (hybrid waits spin only around announced impulses). It carries no
/// control and changes nothing in the plant: the jump still happens when the impulse arrives.
pub const IMPULSE_ANNOUNCE: u32 = 2;

/// The iceoryx2 type name of payload `T`: what a process of another language must give its type
/// (docs/wire.md), and what a refused process is told.
pub fn type_name_of<T: ZeroCopySend>() -> &'static str {
    // SAFETY: type_name only returns the name the type's type_name attribute (or its Rust path)
    // gives; it has no precondition of its own.
    unsafe { <T as ZeroCopySend>::type_name() }
}

fn pack<const N: usize>(x: &State<N>) -> [f64; MAX_DIM] {
    let mut out = [0.0; MAX_DIM];
    out[..N].copy_from_slice(x.as_slice());
    out
}

fn unpack<const N: usize>(x: &[f64; MAX_DIM]) -> State<N> {
    State::<N>::from_column_slice(&x[..N])
}

/// One plant step: the interpolant of the flow on `[t0, t1]` (so the trigger can locate crossings
/// between samples exactly as in-process) and the state at `t1`.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("etic::StateSample")]
#[repr(C)]
pub struct StateSample {
    /// Sequence number, from 0.
    pub seq: u64,
    /// CLOCK_MONOTONIC nanoseconds when the plant sent it.
    pub send_ns: u64,
    /// The run's epoch (CLOCK_MONOTONIC ns at model time 0), chosen by the plant.
    pub epoch_ns: u64,
    /// The run's speed [model s per wall s].
    pub speed: f64,
    /// Plant dimension.
    pub dim: u32,
    /// `SAMPLE_*` bits.
    pub flags: u32,
    /// Start of the step [model s].
    pub t0: f64,
    /// End of the step, the sample's time [model s].
    pub t1: f64,
    /// Length of the step the coefficients belong to [model s].
    pub h: f64,
    /// Hairer's dense-output coefficients.
    pub coefficients: [[f64; MAX_DIM]; 5],
    /// State at `t1` (after the impulse when `SAMPLE_IMPULSE` is set).
    pub x_end: [f64; MAX_DIM],
    /// Number of the last impulse applied (0 before the first).
    pub last_impulse_k: u64,
    /// Time of the last impulse applied [model s].
    pub last_impulse_t: f64,
    /// The integrator's step controller after the step: the next step's size [model s] and the
    /// last error norm. A second plant that takes `x_end` at `t1` with these goes on with the
    /// same steps, bit for bit, so both publish the same samples.
    pub next_step: f64,
    /// See `next_step`.
    pub err_old: f64,
    /// Which plant replica published it (0 without plant replicas).
    pub replica: u32,
    /// How the flow between samples is known (`INTERPOLANT_*`): the dense output in
    /// `coefficients`, or only `x_end` (and `dx_end`) of each sample, from which the trigger
    /// builds the interpolant itself.
    pub interpolant: u32,
    /// `f(x_end)`, the plant's derivative at the sample (with `INTERPOLANT_HERMITE`).
    pub dx_end: [f64; MAX_DIM],
}

impl StateSample {
    /// A sample of `segment` ending in state `x_end`.
    pub fn new<const N: usize>(segment: &DenseSegment<N>, x_end: &State<N>) -> Self {
        let mut coefficients = [[0.0; MAX_DIM]; 5];
        for (slot, c) in coefficients.iter_mut().zip(&segment.coefficients) {
            *slot = pack(c);
        }
        Self {
            seq: 0,
            send_ns: 0,
            epoch_ns: 0,
            speed: 0.0,
            dim: N as u32,
            flags: 0,
            t0: segment.t0,
            t1: segment.t1,
            h: segment.h,
            coefficients,
            x_end: pack(x_end),
            last_impulse_k: 0,
            last_impulse_t: 0.0,
            next_step: 0.0,
            err_old: 0.0,
            replica: 0,
            interpolant: INTERPOLANT_DENSE,
            dx_end: [0.0; MAX_DIM],
        }
    }

    /// The interpolant carried.
    pub fn segment<const N: usize>(&self) -> DenseSegment<N> {
        DenseSegment {
            t0: self.t0,
            t1: self.t1,
            h: self.h,
            coefficients: self.coefficients.map(|c| unpack(&c)),
        }
    }

    /// The state at `t1`.
    pub fn state<const N: usize>(&self) -> State<N> {
        unpack(&self.x_end)
    }
}

/// The controller's snapshot at an event: `u_k = g(t_k, x(t_k))` and when it is due.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("etic::ControllerSnapshot")]
#[repr(C)]
pub struct ControllerSnapshot {
    /// Event number, from 1 (0 for the end marker).
    pub k: u64,
    /// `SNAPSHOT_*` bits.
    pub flags: u32,
    /// Plant dimension.
    pub dim: u32,
    /// The event time `t_k` [model s].
    pub t_event: f64,
    /// When the impulse is due: `t_k + tau` [model s].
    pub fire_at: f64,
    /// `x(t_k)`.
    pub x: [f64; MAX_DIM],
    /// `u_k`.
    pub u: [f64; MAX_DIM],
    /// The run's epoch, relayed from the plant.
    pub epoch_ns: u64,
    /// The run's speed [model s per wall s].
    pub speed: f64,
    /// When the sample that revealed the event was sent.
    pub sample_send_ns: u64,
    /// When the trigger sent this snapshot.
    pub send_ns: u64,
}

impl ControllerSnapshot {
    /// The snapshot of event `k`.
    pub fn new<const N: usize>(
        k: u64,
        t_event: f64,
        fire_at: f64,
        x: &State<N>,
        u: &State<N>,
    ) -> Self {
        Self {
            k,
            flags: 0,
            dim: N as u32,
            t_event,
            fire_at,
            x: pack(x),
            u: pack(u),
            epoch_ns: 0,
            speed: 0.0,
            sample_send_ns: 0,
            send_ns: 0,
        }
    }

    /// The control.
    pub fn control<const N: usize>(&self) -> State<N> {
        unpack(&self.u)
    }
}

/// The actuator's command to jump: apply `u` now.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("etic::Impulse")]
#[repr(C)]
pub struct Impulse {
    /// Event number.
    pub k: u64,
    /// `IMPULSE_*` bits.
    pub flags: u32,
    /// Plant dimension.
    pub dim: u32,
    /// The event time `t_k` [model s].
    pub t_event: f64,
    /// The fire time it was meant for, `t_k + tau` [model s]; the plant does not use it to apply
    /// the jump.
    pub fire_at: f64,
    /// The control.
    pub u: [f64; MAX_DIM],
    /// CLOCK_MONOTONIC ns the actuator aimed at.
    pub target_ns: u64,
    /// When the actuator sent it.
    pub send_ns: u64,
    /// Which actuator replica fired it (0 without replicas).
    pub replica: u32,
    /// Unused; keeps the layout free of implicit padding.
    pub reserved: u32,
}

impl Impulse {
    /// Impulse `k` of event `t_event`, due at `fire_at`, with control `u`.
    pub fn new<const N: usize>(k: u64, t_event: f64, fire_at: f64, u: &State<N>) -> Self {
        Self {
            k,
            flags: 0,
            dim: N as u32,
            t_event,
            fire_at,
            u: pack(u),
            target_ns: 0,
            send_ns: 0,
            replica: 0,
            reserved: 0,
        }
    }

    /// The impulse of a snapshot.
    pub fn of(snapshot: &ControllerSnapshot) -> Self {
        Self {
            k: snapshot.k,
            flags: 0,
            dim: snapshot.dim,
            t_event: snapshot.t_event,
            fire_at: snapshot.fire_at,
            u: snapshot.u,
            target_ns: 0,
            send_ns: 0,
            replica: 0,
            reserved: 0,
        }
    }

    /// The control.
    pub fn control<const N: usize>(&self) -> State<N> {
        unpack(&self.u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sample_carries_the_interpolant_exactly() {
        let seg = DenseSegment::<3> {
            t0: 1.0,
            t1: 1.5,
            h: 0.5,
            coefficients: [
                State::<3>::new(1.0, 2.0, 3.0),
                State::<3>::new(0.1, 0.2, 0.3),
                State::<3>::new(-0.01, 0.0, 0.02),
                State::<3>::new(0.001, 0.002, 0.003),
                State::<3>::new(1e-4, -1e-4, 0.0),
            ],
        };
        let sample = StateSample::new(&seg, &seg.end());
        let back: DenseSegment<3> = sample.segment();
        assert_eq!(back, seg);
        assert_eq!(sample.state::<3>(), seg.end());
        assert_eq!(sample.dim, 3);
    }

    #[test]
    fn messages_have_a_fixed_size() {
        // What lies in shared memory must not change silently between builds.
        assert_eq!(std::mem::size_of::<StateSample>(), 552);
        assert_eq!(std::mem::size_of::<ControllerSnapshot>(), 192);
        assert_eq!(std::mem::size_of::<Impulse>(), 120);
    }

    /// The rows (field, offset, type) of the table under `### {heading}` in
    /// docs/wire.md, and the heading line itself.
    fn documented(heading: &str) -> (String, Vec<(String, usize, String)>) {
        let doc = include_str!("../../../docs/wire.md");
        let start = doc
            .find(&format!("### {heading} "))
            .unwrap_or_else(|| panic!("docs/wire.md has no section {heading}"));
        let section = &doc[start..];
        let title = section.lines().next().unwrap_or_default().to_string();
        let rows = section
            .lines()
            .skip_while(|l| !l.starts_with("| `"))
            .take_while(|l| l.starts_with("| `"))
            .map(|l| {
                let cells: Vec<&str> = l.split('|').map(str::trim).collect();
                let offset = cells[2]
                    .parse()
                    .unwrap_or_else(|_| panic!("offset {:?} in {l}", cells[2]));
                (
                    cells[1].trim_matches('`').to_string(),
                    offset,
                    cells[3].to_string(),
                )
            })
            .collect();
        (title, rows)
    }

    /// Checks a struct's documented rows against `(field, offset, type)`, its size and its
    /// iceoryx2 type name against the section's heading.
    fn check(heading: &str, type_name: &str, size: usize, fields: &[(&str, usize, &str)]) {
        let (title, rows) = documented(heading);
        assert!(
            title.contains(&format!("`{type_name}`, {size} bytes")),
            "docs/wire.md heading {title:?}: expected `{type_name}`, {size} bytes"
        );
        let expected: Vec<(String, usize, String)> = fields
            .iter()
            .map(|&(f, o, t)| (f.to_string(), o, t.to_string()))
            .collect();
        assert_eq!(rows, expected, "docs/wire.md's table of {heading}");
    }

    #[test]
    fn the_documented_layout_is_the_layout() {
        use std::mem::{offset_of, size_of};
        const STATE: &str = "[f64; 8]";
        assert_eq!(MAX_DIM, 8, "docs/wire.md documents 8-entry states");
        let names = [
            type_name_of::<StateSample>(),
            type_name_of::<ControllerSnapshot>(),
            type_name_of::<Impulse>(),
        ];
        macro_rules! at {
            ($t:ty, $f:ident, $ty:expr) => {
                (stringify!($f), offset_of!($t, $f), $ty)
            };
        }
        check(
            "StateSample",
            names[0],
            size_of::<StateSample>(),
            &[
                at!(StateSample, seq, "u64"),
                at!(StateSample, send_ns, "u64"),
                at!(StateSample, epoch_ns, "u64"),
                at!(StateSample, speed, "f64"),
                at!(StateSample, dim, "u32"),
                at!(StateSample, flags, "u32"),
                at!(StateSample, t0, "f64"),
                at!(StateSample, t1, "f64"),
                at!(StateSample, h, "f64"),
                at!(StateSample, coefficients, "[[f64; 8]; 5]"),
                at!(StateSample, x_end, STATE),
                at!(StateSample, last_impulse_k, "u64"),
                at!(StateSample, last_impulse_t, "f64"),
                at!(StateSample, next_step, "f64"),
                at!(StateSample, err_old, "f64"),
                at!(StateSample, replica, "u32"),
                at!(StateSample, interpolant, "u32"),
                at!(StateSample, dx_end, STATE),
            ],
        );
        check(
            "ControllerSnapshot",
            names[1],
            size_of::<ControllerSnapshot>(),
            &[
                at!(ControllerSnapshot, k, "u64"),
                at!(ControllerSnapshot, flags, "u32"),
                at!(ControllerSnapshot, dim, "u32"),
                at!(ControllerSnapshot, t_event, "f64"),
                at!(ControllerSnapshot, fire_at, "f64"),
                at!(ControllerSnapshot, x, STATE),
                at!(ControllerSnapshot, u, STATE),
                at!(ControllerSnapshot, epoch_ns, "u64"),
                at!(ControllerSnapshot, speed, "f64"),
                at!(ControllerSnapshot, sample_send_ns, "u64"),
                at!(ControllerSnapshot, send_ns, "u64"),
            ],
        );
        check(
            "Impulse",
            names[2],
            size_of::<Impulse>(),
            &[
                at!(Impulse, k, "u64"),
                at!(Impulse, flags, "u32"),
                at!(Impulse, dim, "u32"),
                at!(Impulse, t_event, "f64"),
                at!(Impulse, fire_at, "f64"),
                at!(Impulse, u, STATE),
                at!(Impulse, target_ns, "u64"),
                at!(Impulse, send_ns, "u64"),
                at!(Impulse, replica, "u32"),
                at!(Impulse, reserved, "u32"),
            ],
        );
        // The protocol version the page documents is the one processes present.
        let doc = include_str!("../../../docs/wire.md");
        assert!(
            doc.starts_with(&format!(
                "# etic's wire protocol, version {PROTOCOL_VERSION}\n"
            )),
            "docs/wire.md's title names another version than PROTOCOL_VERSION {PROTOCOL_VERSION}"
        );
    }
}
