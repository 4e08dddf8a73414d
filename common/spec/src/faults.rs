//! Seeded, reproducible message faults: `--fault CHANNEL:SPEC` parsed into a plan, and the
//! injector that decides, message by message, what happens to each (extra delay, drop, duplicate,
//! reorder). The same plan gives the same decisions in virtual time and in the real loop.

use crate::quote::excerpt;
use etic_model::short_number::short;
use serde::{Deserialize, Serialize};

/// A channel of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Channel {
    /// Plant to trigger.
    State,
    /// Trigger to actuator.
    Snapshot,
    /// Actuator to plant.
    Impulse,
}

impl Channel {
    /// The three channels, in the loop's order.
    pub const ALL: [Channel; 3] = [Channel::State, Channel::Snapshot, Channel::Impulse];

    /// The name on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::State => "state",
            Self::Snapshot => "snapshot",
            Self::Impulse => "impulse",
        }
    }

    /// The role that sends on it.
    pub fn sender(self) -> crate::role::Role {
        use crate::role::Role;
        match self {
            Self::State => Role::Plant,
            Self::Snapshot => Role::Trigger,
            Self::Impulse => Role::Actuator,
        }
    }

    /// The role that reads it.
    pub fn receiver(self) -> crate::role::Role {
        use crate::role::Role;
        match self {
            Self::State => Role::Trigger,
            Self::Snapshot => Role::Actuator,
            Self::Impulse => Role::Plant,
        }
    }
}

/// What may happen to each message of one channel: a `--fault CHANNEL:SPEC`, or a
/// `[faults.CHANNEL]` table of a scenario file (every key optional).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultSpec {
    /// Constant extra delay [model s].
    pub delay: f64,
    /// Extra delay drawn uniformly from `[0, jitter)` [model s].
    pub jitter: f64,
    /// Probability that a message is lost.
    pub drop: f64,
    /// Probability that a message is delivered twice.
    pub dup: f64,
    /// Probability that a message is held back and delivered after the next one.
    pub reorder: f64,
    /// Seed of the channel's random stream.
    pub seed: u64,
}

impl Default for FaultSpec {
    fn default() -> Self {
        Self {
            delay: 0.0,
            jitter: 0.0,
            drop: 0.0,
            dup: 0.0,
            reorder: 0.0,
            seed: 1,
        }
    }
}

impl FaultSpec {
    /// The keys of a spec, in the order they are written.
    pub const KEYS: [&'static str; 6] = ["delay", "jitter", "drop", "dup", "reorder", "seed"];

    /// What is wrong with the value of `key` on `channel`, if anything: the one check of a value,
    /// whether it came from a flag or from a file.
    pub fn check_key(&self, channel: Channel, key: &str) -> Option<String> {
        let duration = |v: f64| {
            (!(v.is_finite() && v >= 0.0)).then(|| {
                format!(
                    "{key}={}: expected a non-negative number of model seconds",
                    short(v)
                )
            })
        };
        let probability = |v: f64| {
            (!(0.0..=1.0).contains(&v))
                .then(|| format!("{key}={}: expected a probability in [0, 1]", short(v)))
        };
        match key {
            "delay" => duration(self.delay),
            "jitter" => duration(self.jitter),
            "drop" => probability(self.drop),
            "dup" => probability(self.dup),
            "reorder" if channel == Channel::State && self.reorder > 0.0 => Some(
                "reorder applies to the snapshot and impulse channels; state samples are \
                 segments of one trajectory"
                    .into(),
            ),
            "reorder" => probability(self.reorder),
            // At most i64::MAX, so every seed also fits a scenario file's TOML integer.
            "seed" => (self.seed > i64::MAX as u64).then(|| {
                format!(
                    "seed={}: expected a non-negative integer up to {}",
                    self.seed,
                    i64::MAX
                )
            }),
            _ => None,
        }
    }
}

/// Why a `--fault` value was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FaultParseError {
    /// The value is not `CHANNEL:SPEC`.
    #[error("--fault {:?}: expected CHANNEL:SPEC, e.g. impulse:delay=0.01,seed=7", crate::quote::excerpt(.0))]
    Shape(String),
    /// Unknown channel.
    #[error("--fault {:?}: unknown channel {:?}, expected state, snapshot or impulse", crate::quote::excerpt(.text), crate::quote::excerpt(.channel))]
    Channel {
        /// The whole value.
        text: String,
        /// The channel given.
        channel: String,
    },
    /// Unknown key or bad number.
    #[error("--fault {:?}: {detail}", crate::quote::excerpt(.text))]
    Item {
        /// The whole value.
        text: String,
        /// What is wrong.
        detail: String,
    },
    /// A constant delay that no message of the run could outlast.
    #[error(
        "--fault {channel}:delay={}: the extra delay is not shorter than the horizon {}, so no \
         message on the {channel} channel could arrive within the run",
        short(*.delay),
        short(*.horizon)
    )]
    BeyondHorizon {
        /// The channel.
        channel: &'static str,
        /// Its constant extra delay.
        delay: f64,
        /// The run's horizon.
        horizon: f64,
    },
    /// The same channel twice.
    #[error("--fault: channel {0} is given twice; put all its faults in one SPEC")]
    Repeated(&'static str),
    /// A `[faults.CHANNEL]` table of the scenario file is wrong where it stands.
    #[error(transparent)]
    File(#[from] crate::file_error::ScenarioFileError),
}

/// Faults per channel: the `[faults]` tables of a run spec.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultPlan {
    /// Plant to trigger.
    pub state: Option<FaultSpec>,
    /// Trigger to actuator.
    pub snapshot: Option<FaultSpec>,
    /// Actuator to plant.
    pub impulse: Option<FaultSpec>,
}

fn parse_one(text: &str) -> Result<(Channel, FaultSpec), FaultParseError> {
    let (channel, spec) = text
        .split_once(':')
        .ok_or_else(|| FaultParseError::Shape(text.to_string()))?;
    let channel = match channel.trim() {
        "state" => Channel::State,
        "snapshot" => Channel::Snapshot,
        "impulse" => Channel::Impulse,
        other => {
            return Err(FaultParseError::Channel {
                text: text.to_string(),
                channel: other.to_string(),
            })
        }
    };
    let spec = parse_items(channel, spec).map_err(|detail| FaultParseError::Item {
        text: text.to_string(),
        detail,
    })?;
    Ok((channel, spec))
}

/// The SPEC after the channel: comma-separated KEY=VALUE items, each key once, each checked
/// for `channel`. The error is what is wrong, for [`FaultParseError::Item`].
fn parse_items(channel: Channel, spec: &str) -> Result<FaultSpec, String> {
    let mut f = FaultSpec::default();
    let items: Vec<&str> = spec.split(',').map(str::trim).collect();
    // An empty SPEC (`impulse:`) or an empty item (`delay=0.1,,seed=2`) is a typo, not "no
    // faults": a run that silently injects nothing would pass for a tested fault.
    if items.iter().all(|i| i.is_empty()) {
        return Err(
            "the SPEC after the channel is empty, expected KEY=VALUE items, e.g. delay=0.01".into(),
        );
    }
    if items.iter().any(|i| i.is_empty()) {
        return Err("an item of the SPEC is empty (two commas?)".into());
    }
    let mut seen: Vec<&str> = Vec::new();
    for item in items {
        let (key, full_value) = item
            .split_once('=')
            .ok_or_else(|| format!("{:?} is not KEY=VALUE", excerpt(item)))?;
        let key = key.trim();
        // Which of two values would win is a guess the user should not have to make.
        if seen.contains(&key) {
            return Err(format!(
                "{} is given twice; give each key once",
                excerpt(key)
            ));
        }
        seen.push(key);
        set_item(&mut f, key, full_value.trim())?;
        if let Some(detail) = f.check_key(channel, key) {
            return Err(detail);
        }
    }
    Ok(f)
}

/// Sets `key` of `f` to `value` as written (its range is checked by [`FaultSpec::check_key`]).
fn set_item(f: &mut FaultSpec, key: &str, value: &str) -> Result<(), String> {
    let shown = excerpt(value);
    let number = || {
        value
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{}={shown} is not a finite number", excerpt(key)))
    };
    match key {
        "delay" => f.delay = number()?,
        "jitter" => f.jitter = number()?,
        "drop" => f.drop = number()?,
        "dup" => f.dup = number()?,
        "reorder" => f.reorder = number()?,
        "seed" => {
            f.seed = value.parse::<u64>().map_err(|_| {
                format!(
                    "seed={shown}: expected a non-negative integer up to {}",
                    i64::MAX
                )
            })?
        }
        other => {
            return Err(format!(
                "unknown key {:?}, expected delay, jitter, drop, dup, reorder or seed",
                excerpt(other)
            ))
        }
    }
    Ok(())
}

impl FaultPlan {
    /// Parses the values of every `--fault` flag.
    ///
    /// ```
    /// use etic_spec::faults::FaultPlan;
    ///
    /// let plan = FaultPlan::parse(&["impulse:delay=0.01,drop=0.1,seed=7".to_string()]).unwrap();
    /// let impulse = plan.impulse.unwrap();
    /// assert_eq!((impulse.delay, impulse.drop, impulse.seed), (0.01, 0.1, 7));
    /// assert!(plan.state.is_none() && plan.snapshot.is_none());
    /// // A channel given twice is refused, naming it.
    /// let twice = ["snapshot:delay=0.1".to_string(), "snapshot:drop=0.5".to_string()];
    /// assert!(FaultPlan::parse(&twice).unwrap_err().to_string().contains("snapshot"));
    /// ```
    pub fn parse(values: &[String]) -> Result<Self, FaultParseError> {
        let mut plan = Self::default();
        for text in values {
            let (channel, spec) = parse_one(text)?;
            let slot = plan.channel_mut(channel);
            if slot.is_some() {
                return Err(FaultParseError::Repeated(channel.as_str()));
            }
            *slot = Some(spec);
        }
        Ok(plan)
    }

    /// The faults of `channel`.
    pub fn channel(&self, channel: Channel) -> Option<FaultSpec> {
        match channel {
            Channel::State => self.state,
            Channel::Snapshot => self.snapshot,
            Channel::Impulse => self.impulse,
        }
    }

    /// The faults of `channel`, to set them.
    pub fn channel_mut(&mut self, channel: Channel) -> &mut Option<FaultSpec> {
        match channel {
            Channel::State => &mut self.state,
            Channel::Snapshot => &mut self.snapshot,
            Channel::Impulse => &mut self.impulse,
        }
    }

    /// Refuses a plan that no run of `horizon` could carry out: a constant delay at least the
    /// horizon delivers nothing on its channel, which the one-process loop reports as lost
    /// impulses and the real loop as a hang; either way it is known before the run.
    pub fn check_horizon(&self, horizon: f64) -> Result<(), FaultParseError> {
        for (channel, spec) in [
            (Channel::State, self.state),
            (Channel::Snapshot, self.snapshot),
            (Channel::Impulse, self.impulse),
        ] {
            if let Some(f) = spec.filter(|f| f.delay >= horizon) {
                return Err(FaultParseError::BeyondHorizon {
                    channel: channel.as_str(),
                    delay: f.delay,
                    horizon,
                });
            }
        }
        Ok(())
    }

    /// Whether no fault is planned.
    pub fn is_empty(&self) -> bool {
        self.state.is_none() && self.snapshot.is_none() && self.impulse.is_none()
    }
}

/// SplitMix64: a small, fast, well-mixed generator; enough for fault decisions and reproducible
/// across builds and platforms.
#[derive(Debug, Clone)]
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// One injected fault, as the report logs it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    /// The channel.
    pub channel: Channel,
    /// The message: the sample number on the state channel, the event number `k` otherwise.
    pub message: u64,
    /// Model time of the message (the sample's end, or the event time).
    pub t: f64,
    /// What was done.
    pub decision: Decision,
}

/// What happens to one message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Extra delay [model s].
    pub extra_delay: f64,
    /// Lost.
    pub dropped: bool,
    /// Delivered twice.
    pub duplicated: bool,
    /// Held back behind the next message.
    pub reordered: bool,
}

impl Decision {
    /// Whether anything was done to the message.
    pub fn is_fault(&self) -> bool {
        self.extra_delay > 0.0 || self.dropped || self.duplicated || self.reordered
    }
}

/// The decisions for one channel, in message order.
#[derive(Debug, Clone)]
pub struct FaultInjector {
    spec: FaultSpec,
    rng: SplitMix64,
}

impl FaultInjector {
    /// The injector of `spec`.
    pub fn new(spec: FaultSpec) -> Self {
        Self {
            spec,
            rng: SplitMix64(spec.seed),
        }
    }

    /// Decides for the next message. Every message draws the same number of random numbers, so
    /// the decision for message n does not depend on what happened to the ones before.
    pub fn decide(&mut self) -> Decision {
        let (u_jitter, u_drop, u_dup, u_reorder) = (
            self.rng.next_f64(),
            self.rng.next_f64(),
            self.rng.next_f64(),
            self.rng.next_f64(),
        );
        let s = &self.spec;
        let dropped = u_drop < s.drop;
        Decision {
            extra_delay: s.delay + s.jitter * u_jitter,
            dropped,
            duplicated: !dropped && u_dup < s.dup,
            reordered: !dropped && u_reorder < s.reorder,
        }
    }
}

/// One channel's faults as a pure function of what is sent: every message offered is dropped,
/// delayed (constant plus jitter), duplicated or held back behind the next one, as the channel's
/// [`FaultSpec`] draws, and [`ReleaseQueue::offer`] says what leaves the channel and at what model
/// time. The virtual-time loop and the real loop's sending ends both push their messages through
/// one, so a fault means the same thing in both; only when a released message really goes is
/// theirs (the loop's event order, or the wall clock).
#[derive(Debug, Clone)]
pub struct ReleaseQueue<T> {
    channel: Channel,
    injector: Option<FaultInjector>,
    held: Vec<T>,
    log: Vec<FaultRecord>,
}

/// A message leaving a channel: `value` is delivered at model time `at`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Release<T> {
    /// When it is delivered [model s].
    pub at: f64,
    /// The message.
    pub value: T,
}

impl<T: Clone> ReleaseQueue<T> {
    /// The queue of `channel` under `spec` (no spec: every message leaves at once, untouched).
    pub fn new(channel: Channel, spec: Option<FaultSpec>) -> Self {
        Self {
            channel,
            injector: spec.map(FaultInjector::new),
            held: Vec::new(),
            log: Vec::new(),
        }
    }

    /// Offers message number `message` of model time `t` (the sample's end, or the event time:
    /// what the fault log records), sent at model time `sent_at`, and returns what leaves the
    /// channel because of it, in delivery order: nothing (dropped, or held back), the message
    /// (twice if duplicated) at `sent_at` plus its delay, then every message held back before
    /// it, at the same time (so they arrive right behind it, out of order).
    ///
    /// ```
    /// use etic_spec::faults::{Channel, FaultSpec, ReleaseQueue};
    ///
    /// let spec = FaultSpec { delay: 0.01, ..FaultSpec::default() };
    /// let mut queue = ReleaseQueue::new(Channel::Impulse, Some(spec));
    /// let out = queue.offer("u1", 1, 0.5, 0.5);
    /// assert_eq!((out.len(), out[0].at, out[0].value), (1, 0.51, "u1"));
    /// assert_eq!(queue.log().len(), 1); // the delay is a fault, logged with the message number
    /// ```
    pub fn offer(&mut self, value: T, message: u64, t: f64, sent_at: f64) -> Vec<Release<T>> {
        let mut out = Vec::new();
        self.offer_into(value, message, t, sent_at, &mut out);
        out
    }

    /// As [`Self::offer`], appending what leaves to `out`: a caller that offers a message per
    /// integrator step reuses one buffer instead of allocating one per step.
    pub fn offer_into(
        &mut self,
        value: T,
        message: u64,
        t: f64,
        sent_at: f64,
        out: &mut Vec<Release<T>>,
    ) {
        let Some(injector) = self.injector.as_mut() else {
            out.push(Release { at: sent_at, value });
            return;
        };
        let decision = injector.decide();
        if decision.is_fault() {
            self.log.push(FaultRecord {
                channel: self.channel,
                message,
                t,
                decision,
            });
        }
        if decision.dropped {
            return;
        }
        let copies = if decision.duplicated { 2 } else { 1 };
        if decision.reordered {
            self.held.extend(std::iter::repeat_n(value, copies));
            return;
        }
        let at = sent_at + decision.extra_delay;
        out.extend(std::iter::repeat_n(value, copies).map(|value| Release { at, value }));
        out.extend(self.held.drain(..).map(|value| Release { at, value }));
    }

    /// Whether the channel has faults at all (without, every message leaves as sent).
    pub fn has_faults(&self) -> bool {
        self.injector.is_some()
    }

    /// Messages held back and not yet released (they go behind the next message offered).
    pub fn held(&self) -> usize {
        self.held.len()
    }

    /// Every fault injected so far (and not taken), in message order.
    pub fn log(&self) -> &[FaultRecord] {
        &self.log
    }

    /// The faults injected since the last take, moved out: for a caller that keeps one log of
    /// several channels in the order things happened.
    pub fn take_log(&mut self) -> Vec<FaultRecord> {
        std::mem::take(&mut self.log)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(values: &[&str]) -> Result<FaultPlan, FaultParseError> {
        FaultPlan::parse(&values.iter().map(|s| s.to_string()).collect::<Vec<_>>())
    }

    fn queue(spec: &str) -> ReleaseQueue<u64> {
        let plan = plan(&[&format!("impulse:{spec}")]).unwrap();
        ReleaseQueue::new(Channel::Impulse, plan.impulse)
    }

    #[test]
    fn a_queue_without_faults_releases_each_message_at_once() {
        let mut q = ReleaseQueue::<u64>::new(Channel::Snapshot, None);
        for k in 1..=5 {
            assert_eq!(
                q.offer(k, k, k as f64, k as f64),
                vec![Release {
                    at: k as f64,
                    value: k
                }]
            );
        }
        assert!(q.log().is_empty());
    }

    #[test]
    fn delay_and_jitter_shift_the_release_within_their_bounds() {
        let mut q = queue("delay=0.01,jitter=0.004,seed=3");
        for k in 1..=200u64 {
            let out = q.offer(k, k, 1.0, 1.0);
            assert_eq!(out.len(), 1);
            assert!((1.01..1.014).contains(&out[0].at), "{}", out[0].at);
        }
        assert_eq!(q.log().len(), 200);
    }

    #[test]
    fn drops_duplicates_and_reorders_keep_every_message_accounted_for() {
        let mut q = queue("drop=0.2,dup=0.2,reorder=0.2,seed=11");
        let (mut released, mut order) = (0usize, Vec::new());
        for k in 1..=2000u64 {
            for r in q.offer(k, k, k as f64, k as f64) {
                // A held message leaves with a later one, at that one's time: never before it
                // was sent.
                assert!(r.at >= r.value as f64);
                order.push(r.value);
                released += 1;
            }
        }
        let logged = |f: fn(&Decision) -> bool| q.log().iter().filter(|r| f(&r.decision)).count();
        let (dropped, duplicated) = (logged(|d| d.dropped), logged(|d| d.duplicated));
        assert_eq!(released + q.held(), 2000 - dropped + duplicated);
        assert!(dropped > 300 && duplicated > 250, "{dropped} {duplicated}");
        // Reordering shows: some message leaves after one sent later.
        assert!(order.windows(2).any(|w| w[0] > w[1]));
    }

    #[test]
    fn a_held_message_leaves_right_behind_the_next_one() {
        // Find a seed whose first decision reorders and second does not: the first message must
        // come out after the second, at the second's release time.
        let seed = (1..10_000u64)
            .find(|seed| {
                let mut i = FaultInjector::new(FaultSpec {
                    reorder: 0.5,
                    seed: *seed,
                    ..FaultSpec::default()
                });
                i.decide().reordered && !i.decide().reordered
            })
            .unwrap();
        let mut q = queue(&format!("reorder=0.5,seed={seed}"));
        assert!(q.offer(1, 1, 0.1, 0.1).is_empty());
        let out = q.offer(2, 2, 0.2, 0.2);
        assert_eq!(
            out,
            vec![Release { at: 0.2, value: 2 }, Release { at: 0.2, value: 1 }]
        );
    }

    #[test]
    fn parses_every_key() {
        let p = plan(&["impulse:delay=0.01,jitter=0.002,drop=0.1,dup=0.05,reorder=0.2,seed=9"])
            .unwrap();
        let f = p.impulse.unwrap();
        assert_eq!(
            (f.delay, f.jitter, f.drop, f.dup, f.reorder, f.seed),
            (0.01, 0.002, 0.1, 0.05, 0.2, 9)
        );
        assert!(p.state.is_none() && p.snapshot.is_none());
        let text = toml::to_string(&p).unwrap();
        assert_eq!(toml::from_str::<FaultPlan>(&text).unwrap(), p);
    }

    #[test]
    fn refuses_bad_values_with_one_line_naming_them() {
        for (value, expected) in [
            ("impulse", "expected CHANNEL:SPEC"),
            ("radio:delay=1", "unknown channel \"radio\""),
            ("state:delay=-1", "non-negative number of model seconds"),
            ("state:drop=1.5", "probability in [0, 1]"),
            ("state:drop=nan", "not a finite number"),
            ("state:speed=2", "unknown key \"speed\""),
            ("state:seed=-3", "non-negative integer"),
            (
                "state:seed=9223372036854775808",
                "up to 9223372036854775807",
            ),
            ("state:delay", "is not KEY=VALUE"),
            ("impulse:delay=0.1,delay=0.2", "delay is given twice"),
            ("impulse:", "the SPEC after the channel is empty"),
            ("impulse: , ", "the SPEC after the channel is empty"),
            ("impulse:delay=0.1,,seed=2", "an item of the SPEC is empty"),
        ] {
            let e = plan(&[value]).unwrap_err().to_string();
            assert!(e.contains(expected), "{value}: {e}");
            assert!(!e.contains('\n'));
        }
        let e = plan(&["state:delay=1", "state:drop=0.1"]).unwrap_err();
        assert_eq!(e, FaultParseError::Repeated("state"));
        let long = plan(&["impulse:delay=10"]).unwrap();
        assert!(long.check_horizon(10.5).is_ok());
        let e = long.check_horizon(10.0).unwrap_err().to_string();
        assert!(e.contains("no message on the impulse channel"), "{e}");
    }

    #[test]
    fn decisions_are_reproducible_and_follow_the_probabilities() {
        let spec = FaultSpec {
            drop: 0.2,
            dup: 0.1,
            jitter: 0.01,
            delay: 0.005,
            seed: 42,
            ..FaultSpec::default()
        };
        let a: Vec<Decision> = {
            let mut i = FaultInjector::new(spec);
            (0..10_000).map(|_| i.decide()).collect()
        };
        let b: Vec<Decision> = {
            let mut i = FaultInjector::new(spec);
            (0..10_000).map(|_| i.decide()).collect()
        };
        assert_eq!(a, b);
        let dropped = a.iter().filter(|d| d.dropped).count() as f64 / 1e4;
        let duplicated = a.iter().filter(|d| d.duplicated).count() as f64 / 1e4;
        assert!((dropped - 0.2).abs() < 0.02, "{dropped}");
        assert!((duplicated - 0.08).abs() < 0.02, "{duplicated}");
        assert!(a
            .iter()
            .all(|d| d.extra_delay >= 0.005 && d.extra_delay < 0.015));
        let other: Vec<Decision> = {
            let mut i = FaultInjector::new(FaultSpec { seed: 43, ..spec });
            (0..100).map(|_| i.decide()).collect()
        };
        assert_ne!(other[..], a[..100]);
    }
}
