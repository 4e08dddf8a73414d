//! `etic watch`'s view of a running loop: what an observer's taps see, summed up over the last
//! seconds (per-channel rates, per-hop latencies from the messages' own stamps, events, impulses,
//! the largest real delay against `tau_max`), and the view drawn of it. [`WatchStats`] is pure:
//! it is fed messages and the clock; [`Watcher`] owns the taps; [`render`] draws a line to fit a
//! terminal's width.
//!
//! A watcher attached late has missed the messages before it (the snapshot and impulse channels
//! keep no history): the run's totals from its start come from the roles' journals, as the run's
//! report counts them, and [`WatchLine::count_from_run_start`] puts them in. A run without
//! journals (started by hand, or with a plant of the user's own) is counted from the messages
//! alone, and the line says from when ([`CountedFrom`]).

use etic_common::ipc::ports::{create_node, ConnectError, LoopService, TransferError};
use etic_common::ipc::run::{RunContext, IMPULSE_CHANNEL, SNAPSHOT_CHANNEL, STATE_CHANNEL};
use etic_common::ipc::tap::Tap;
use etic_common::ipc::wire::{
    ControllerSnapshot, Impulse, StateSample, IMPULSE_ANNOUNCE, IMPULSE_END, SAMPLE_FINAL,
    SAMPLE_IMPULSE, SNAPSHOT_END,
};
use hdrhistogram::Histogram;
use serde::Serialize;
use std::collections::{HashMap, VecDeque};

/// A hop's latency over the window [us].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct HopLatency {
    /// Messages measured.
    pub count: u64,
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
}

/// The hops an observer can time from the messages' stamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
enum Hop {
    /// The plant's lateness in publishing a sample: its send time against the wall time of the
    /// sample's model time.
    PublishLag,
    /// From the sample that revealed an event to its snapshot's send (the state hop and the
    /// trigger's work).
    Detection,
    /// The actuator's fire error: its send against the time it aimed at.
    FireError,
    /// From the impulse's send to the plant's jump sample (the impulse hop and the plant's work).
    ImpulseToJump,
}

const HOPS: [Hop; 4] = [
    Hop::PublishLag,
    Hop::Detection,
    Hop::FireError,
    Hop::ImpulseToJump,
];

/// What one interval saw.
struct Bucket {
    /// When the interval began (CLOCK_MONOTONIC ns).
    start_ns: u64,
    messages: [u64; 3],
    hops: HashMap<Hop, Histogram<u64>>,
}

impl Bucket {
    fn new(start_ns: u64) -> Self {
        Self {
            start_ns,
            messages: [0; 3],
            hops: HashMap::new(),
        }
    }

    fn record(&mut self, hop: Hop, ns: i128) {
        let h = self
            .hops
            .entry(hop)
            .or_insert_with(|| Histogram::new_with_bounds(1, 60_000_000_000, 3).unwrap());
        let _ = h.record(ns.clamp(1, 60_000_000_000) as u64);
    }
}

/// One line of `etic watch`: the run so far and the last seconds of it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WatchLine {
    /// The run id.
    pub run_id: String,
    /// Model time reached (the last sample's).
    pub model_time: f64,
    /// Messages per wall second over the window: state, snapshot, impulse (announcements of
    /// impulses and end markers included).
    pub rates: [f64; 3],
    /// The plant's publish lag over the window.
    pub publish_lag_us: HopLatency,
    /// Sample to snapshot over the window.
    pub detection_us: HopLatency,
    /// The actuator's fire error over the window.
    pub fire_error_us: HopLatency,
    /// Impulse to jump sample over the window.
    pub impulse_to_jump_us: HopLatency,
    /// Events so far: from the run's start, or those seen (see `counted_from`).
    pub events: u64,
    /// Impulses the plant applied: from the run's start, or those seen (see `counted_from`).
    pub impulses: u64,
    /// The largest real delay so far [model s] (see `counted_from`).
    pub max_real_delay: Option<f64>,
    /// Where `events`, `impulses` and `max_real_delay` count from.
    pub counted_from: CountedFrom,
    /// The theorem's bound, when the run's spec was found.
    pub tau_max: Option<f64>,
    /// `tau_max - max_real_delay`: what is left before a violation.
    pub slack: Option<f64>,
    /// Samples this watcher missed (its queue full): gaps in the plant's sequence numbers.
    pub missed_samples: u64,
    /// The run's recorder, when it has one (`etic run --record`): what it has written and lost.
    pub recorder: Option<etic_record::recording::RecorderStatus>,
    /// The run has ended (the plant's final sample seen, or no process of the run left).
    pub ended: bool,
}

/// Where a line's totals count from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CountedFrom {
    /// The run's start: the roles' journals, as the run's report counts.
    RunStart,
    /// The messages this watcher received, from the first sample it got (its model time): a
    /// watcher attached late has missed the events before it.
    FirstSample(f64),
}

impl WatchLine {
    /// Takes the totals from the run's start, as its journals hold them.
    pub fn count_from_run_start(&mut self, journals: &crate::launch::LiveStatus) {
        self.events = journals.events;
        self.impulses = journals.impulses;
        self.max_real_delay = journals.max_delay;
        self.slack = self.tau_max.zip(self.max_real_delay).map(|(m, d)| m - d);
        self.counted_from = CountedFrom::RunStart;
    }
}

/// The figures of a watched run, fed message by message.
pub struct WatchStats {
    run_id: String,
    tau_max: Option<f64>,
    window_ns: u64,
    buckets: VecDeque<Bucket>,
    model_time: f64,
    events: HashMap<u64, f64>,
    impulse_sent: HashMap<u64, u64>,
    /// Each jump the plant published: its sample's send time and the jump's model time. The
    /// three channels are drained one after the other, so a jump may be seen before the impulse
    /// or the snapshot it belongs to: whichever comes second completes the pair.
    jumps: HashMap<u64, (u64, f64)>,
    impulses: u64,
    max_real_delay: Option<f64>,
    next_seq: Option<u64>,
    missed_samples: u64,
    /// The model time of the first sample received.
    first_sample_t: Option<f64>,
    /// The plant's final sample was seen.
    plant_ended: bool,
    /// A trigger's end marker was seen: it sends it after its last event.
    trigger_ended: bool,
    /// No process of the run is left.
    run_gone: bool,
}

impl WatchStats {
    /// Figures of run `run_id` over windows of `window_ns`, starting at CLOCK_MONOTONIC `now_ns`.
    pub fn new(run_id: &str, tau_max: Option<f64>, window_ns: u64, now_ns: u64) -> Self {
        Self {
            run_id: run_id.to_string(),
            tau_max,
            window_ns,
            buckets: VecDeque::from([Bucket::new(now_ns)]),
            model_time: 0.0,
            events: HashMap::new(),
            impulse_sent: HashMap::new(),
            jumps: HashMap::new(),
            impulses: 0,
            max_real_delay: None,
            next_seq: None,
            missed_samples: 0,
            first_sample_t: None,
            plant_ended: false,
            trigger_ended: false,
            run_gone: false,
        }
    }

    fn bucket(&mut self) -> &mut Bucket {
        self.buckets.back_mut().expect("one bucket at least")
    }

    /// A state sample (the plant's; the shadow's copies are left out).
    pub fn on_state(&mut self, s: &StateSample) {
        if s.replica != 0 {
            return;
        }
        self.bucket().messages[0] += 1;
        if let Some(expected) = self.next_seq {
            self.missed_samples += s.seq.saturating_sub(expected);
        }
        self.next_seq = Some(s.seq + 1);
        self.first_sample_t.get_or_insert(s.t0);
        self.model_time = self.model_time.max(s.t1);
        if s.speed > 0.0 && s.epoch_ns > 0 {
            let due = s.epoch_ns as f64 + s.t1 / s.speed * 1e9;
            self.bucket()
                .record(Hop::PublishLag, s.send_ns as i128 - due as i128);
        }
        if s.flags & SAMPLE_IMPULSE != 0 && !self.jumps.contains_key(&s.last_impulse_k) {
            self.impulses += 1;
            let k = s.last_impulse_k;
            self.jumps.insert(k, (s.send_ns, s.last_impulse_t));
            if let Some(&t_event) = self.events.get(&k) {
                self.real_delay(s.last_impulse_t - t_event);
            }
            if let Some(&sent) = self.impulse_sent.get(&k) {
                self.bucket()
                    .record(Hop::ImpulseToJump, s.send_ns as i128 - sent as i128);
            }
        }
        if s.flags & SAMPLE_FINAL != 0 {
            self.plant_ended = true;
        }
    }

    /// A sample of the run's plant was received: a process of the run was alive to send it.
    pub fn heard_from_the_run(&self) -> bool {
        self.first_sample_t.is_some()
    }

    /// A snapshot (the first copy of each event counts).
    pub fn on_snapshot(&mut self, s: &ControllerSnapshot) {
        self.bucket().messages[1] += 1;
        if s.flags & SNAPSHOT_END != 0 {
            self.trigger_ended = true;
            return;
        }
        if self.events.contains_key(&s.k) {
            return;
        }
        self.events.insert(s.k, s.t_event);
        self.bucket()
            .record(Hop::Detection, s.send_ns as i128 - s.sample_send_ns as i128);
        if let Some(&(_, t_jump)) = self.jumps.get(&s.k) {
            self.real_delay(t_jump - s.t_event);
        }
    }

    fn real_delay(&mut self, delay: f64) {
        self.max_real_delay = Some(self.max_real_delay.map_or(delay, |m| m.max(delay)));
    }

    /// An impulse (announcements and end markers count as messages only).
    pub fn on_impulse(&mut self, i: &Impulse) {
        self.bucket().messages[2] += 1;
        if i.flags & (IMPULSE_ANNOUNCE | IMPULSE_END) != 0 || self.impulse_sent.contains_key(&i.k) {
            return;
        }
        self.impulse_sent.insert(i.k, i.send_ns);
        self.bucket()
            .record(Hop::FireError, i.send_ns as i128 - i.target_ns as i128);
        if let Some(&(jump_sent, _)) = self.jumps.get(&i.k) {
            self.bucket()
                .record(Hop::ImpulseToJump, jump_sent as i128 - i.send_ns as i128);
        }
    }

    /// The run has no process left.
    pub fn run_gone(&mut self) {
        self.run_gone = true;
    }

    /// Whether the run has ended: the plant's final sample and the trigger's end marker seen
    /// (the trigger may still find an event in the plant's last samples), or no process left.
    pub fn ended(&self) -> bool {
        self.run_gone || (self.plant_ended && self.trigger_ended)
    }

    /// Events seen: snapshots, and jumps whose snapshot went before this watcher came (a jump
    /// of impulse `k` is event `k`'s).
    fn events_seen(&self) -> u64 {
        let jumps_only = self.jumps.keys().filter(|k| !self.events.contains_key(k));
        (self.events.len() + jumps_only.count()) as u64
    }

    /// The line for now (CLOCK_MONOTONIC `now_ns`); starts the next interval.
    pub fn line(&mut self, now_ns: u64) -> WatchLine {
        let start = self.buckets.front().map_or(now_ns, |b| b.start_ns);
        let span_s = (now_ns.saturating_sub(start) as f64 * 1e-9).max(1e-3);
        let mut messages = [0u64; 3];
        let mut hops: HashMap<Hop, Histogram<u64>> = HashMap::new();
        for b in &self.buckets {
            for (m, n) in messages.iter_mut().zip(b.messages) {
                *m += n;
            }
            for (hop, h) in &b.hops {
                let merged = hops.entry(*hop).or_insert_with(|| Histogram::new_from(h));
                let _ = merged.add(h);
            }
        }
        let latency = |hop: Hop| {
            hops.get(&hop)
                .map_or(HopLatency::default(), |h| HopLatency {
                    count: h.len(),
                    p50: h.value_at_quantile(0.5) as f64 / 1e3,
                    p99: h.value_at_quantile(0.99) as f64 / 1e3,
                    max: h.max() as f64 / 1e3,
                })
        };
        let line = WatchLine {
            run_id: self.run_id.clone(),
            model_time: self.model_time,
            rates: messages.map(|m| m as f64 / span_s),
            publish_lag_us: latency(HOPS[0]),
            detection_us: latency(HOPS[1]),
            fire_error_us: latency(HOPS[2]),
            impulse_to_jump_us: latency(HOPS[3]),
            events: self.events_seen(),
            impulses: self.impulses,
            max_real_delay: self.max_real_delay,
            counted_from: CountedFrom::FirstSample(self.first_sample_t.unwrap_or(0.0)),
            tau_max: self.tau_max,
            slack: self.tau_max.zip(self.max_real_delay).map(|(m, d)| m - d),
            missed_samples: self.missed_samples,
            recorder: None,
            ended: self.ended(),
        };
        // The window slides: intervals older than it go; the next interval starts now.
        self.buckets.push_back(Bucket::new(now_ns));
        while self
            .buckets
            .front()
            .is_some_and(|b| now_ns.saturating_sub(b.start_ns) > self.window_ns)
        {
            self.buckets.pop_front();
        }
        line
    }
}

/// The view of `line` for a reader: the run's `summary` under its first line, then the figures;
/// with a `width`, every row fits in that many columns (the summary wrapped, other lines cut
/// short with `~`), so that a terminal shows each line on one row and a redraw that moves back
/// over the lines it drew lands on the first.
pub fn render(line: &WatchLine, summary: &str, width: Option<usize>) -> String {
    let mut rows = vec![format!(
        "{} at t = {:.3}{}",
        line.run_id,
        line.model_time,
        if line.ended { " (ended)" } else { "" }
    )];
    let wrap_at = width.map_or(usize::MAX, |w| w.saturating_sub(2).max(1));
    rows.extend(wrap(summary, wrap_at).into_iter().map(|r| format!("  {r}")));
    rows.push(format!(
        "  per second: {:.0} samples, {:.1} snapshots, {:.1} impulse messages",
        line.rates[0], line.rates[1], line.rates[2]
    ));
    rows.push(format!(
        "  {:<22} {:>10} {:>10} {:>10} {:>10}",
        "over the window [us]", "p50", "p99", "max", "count"
    ));
    for (name, hop) in [
        ("plant publish lag", &line.publish_lag_us),
        ("sample->snapshot", &line.detection_us),
        ("fire error", &line.fire_error_us),
        ("impulse->jump", &line.impulse_to_jump_us),
    ] {
        rows.push(format!(
            "    {name:<20} {:>10.1} {:>10.1} {:>10.1} {:>10}",
            hop.p50, hop.p99, hop.max, hop.count
        ));
    }
    rows.extend(totals_rows(line));
    if let Some(r) = &line.recorder {
        rows.push(format!(
            "  recorder: {} messages written, {} dropped by its queue, {} samples missing",
            r.messages, r.queue_drops, r.samples_missing
        ));
    }
    let mut text = String::new();
    for row in rows {
        text.push_str(&width.map_or(row.clone(), |w| cut(&row, w)));
        text.push('\n');
    }
    text
}

/// The totals' rows: events, impulses, where they count from, the largest delay.
fn totals_rows(line: &WatchLine) -> Vec<String> {
    let counted = match line.counted_from {
        CountedFrom::RunStart => "from the run's start".to_string(),
        CountedFrom::FirstSample(t) => format!("seen since t = {t:.3}"),
    };
    let mut rows = vec![format!(
        "  {} events, {} impulses {counted}",
        line.events, line.impulses
    )];
    if matches!(line.counted_from, CountedFrom::FirstSample(_)) {
        rows.push("  (no journals of this run: earlier ones not counted)".to_string());
    }
    rows.push(match (line.max_real_delay, line.tau_max, line.slack) {
        (Some(d), Some(m), Some(s)) => {
            format!("  max real delay {d:.6}, tau_max {m:.6}: slack {s:.6}")
        }
        (Some(d), _, _) => format!("  max real delay {d:.6} (tau_max unknown: no run spec)"),
        _ => "  max real delay: none measured yet".to_string(),
    });
    rows.push(format!(
        "  {} samples this watcher missed",
        line.missed_samples
    ));
    rows
}

/// `text` in rows of at most `width` characters, broken at spaces where it can be.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut rows = Vec::new();
    let mut row = String::new();
    for word in text.split(' ') {
        let fits = row.chars().count() + 1 + word.chars().count() <= width;
        if !row.is_empty() && !fits {
            rows.push(std::mem::take(&mut row));
        }
        if !row.is_empty() {
            row.push(' ');
        }
        row.push_str(word);
    }
    rows.push(row);
    rows.into_iter().map(|r| cut(&r, width)).collect()
}

/// `row` cut to `width` characters, its last one `~` when something was cut.
fn cut(row: &str, width: usize) -> String {
    if row.chars().count() <= width {
        return row.to_string();
    }
    let mut kept: String = row.chars().take(width.saturating_sub(1)).collect();
    if width > 0 {
        kept.push('~');
    }
    kept
}

/// An observer attached to a running loop's three channels.
pub struct Watcher<S: LoopService> {
    _node: iceoryx2::node::Node<S>,
    states: Tap<S, StateSample>,
    snapshots: Tap<S, ControllerSnapshot>,
    impulses: Tap<S, Impulse>,
}

impl<S: LoopService> Watcher<S> {
    /// Attaches to the channels of run `ctx` as they are (a run started by hand attaches as well
    /// as one of `etic run`); fails if the run has no state channel.
    pub fn attach(ctx: &RunContext) -> Result<Self, ConnectError> {
        let node = create_node::<S>(ctx, "watcher")?;
        let states = Tap::attach(&node, &ctx.service_name(STATE_CHANNEL))?;
        let snapshots = Tap::attach(&node, &ctx.service_name(SNAPSHOT_CHANNEL))?;
        let impulses = Tap::attach(&node, &ctx.service_name(IMPULSE_CHANNEL))?;
        Ok(Self {
            _node: node,
            states,
            snapshots,
            impulses,
        })
    }

    /// The run's summary line, from its channel.
    pub fn summary(&self) -> Option<&str> {
        self.states.summary()
    }

    /// Feeds every message waiting to `stats`.
    pub fn drain(&self, stats: &mut WatchStats) -> Result<(), TransferError> {
        self.states.drain(|s| stats.on_state(s))?;
        self.snapshots.drain(|s| stats.on_snapshot(s))?;
        self.impulses.drain(|i| stats.on_impulse(i))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etic_model::integrator::DenseSegment;
    use etic_model::model::State;

    fn sample(seq: u64, t: f64, flags: u32, k: u64) -> StateSample {
        let x = State::<2>::new(0.1, 0.0);
        let mut s = StateSample::new(&DenseSegment::point(t, x), &x);
        s.seq = seq;
        s.flags = flags;
        s.last_impulse_k = k;
        s.last_impulse_t = t;
        s.epoch_ns = 1_000_000_000;
        s.speed = 1.0;
        s.send_ns = 1_000_000_000 + (t * 1e9) as u64 + 20_000;
        s
    }

    #[test]
    fn the_line_says_what_the_messages_did_and_the_window_forgets() {
        let second = 1_000_000_000;
        let mut stats = WatchStats::new("r1", Some(0.0578), 5 * second, 0);
        stats.on_state(&sample(0, 0.0, 0, 0));
        stats.on_state(&sample(1, 0.3, 0, 0));
        let x = State::<2>::new(0.1, 0.0);
        let mut snap = ControllerSnapshot::new(1, 0.3, 0.35, &x, &x);
        snap.sample_send_ns = 1_300_020_000;
        snap.send_ns = 1_300_050_000;
        stats.on_snapshot(&snap);
        stats.on_snapshot(&snap);
        let mut impulse = Impulse::of(&snap);
        impulse.target_ns = 1_350_000_000;
        impulse.send_ns = 1_350_002_000;
        stats.on_impulse(&impulse);
        // Sample 2 is missed; the jump sample comes as sample 3 (and is seen again: counted once).
        stats.on_state(&sample(3, 0.35, SAMPLE_IMPULSE, 1));
        let line = stats.line(second);
        assert_eq!(line.impulse_to_jump_us.count, 1);
        assert_eq!(line.events, 1);
        assert_eq!(line.impulses, 1);
        assert_eq!(line.missed_samples, 1);
        assert!((line.max_real_delay.unwrap() - 0.05).abs() < 1e-12);
        assert!((line.slack.unwrap() - 0.0078).abs() < 1e-12);
        assert_eq!(line.rates, [3.0, 2.0, 1.0]);
        assert_eq!(line.detection_us.count, 1);
        assert!(
            (line.detection_us.p50 - 30.0).abs() < 0.1,
            "{:?}",
            line.detection_us
        );
        assert!((line.fire_error_us.max - 2.0).abs() < 0.01);
        assert!((line.publish_lag_us.p50 - 20.0).abs() < 0.1);
        assert!(!line.ended);
        // A jump seen before its snapshot and impulse (the channels are drained in turn).
        let mut snap2 = ControllerSnapshot::new(2, 0.5, 0.55, &x, &x);
        snap2.sample_send_ns = 1_500_000_000;
        snap2.send_ns = 1_500_010_000;
        let mut impulse2 = Impulse::of(&snap2);
        impulse2.target_ns = 1_550_000_000;
        impulse2.send_ns = 1_550_001_000;
        stats.on_state(&sample(4, 0.57, SAMPLE_IMPULSE, 2));
        stats.on_snapshot(&snap2);
        stats.on_impulse(&impulse2);
        let line = stats.line(2 * second);
        assert!((line.max_real_delay.unwrap() - 0.07).abs() < 1e-12);
        assert_eq!(line.impulse_to_jump_us.count, 2);
        // Ten seconds on, nothing new: the window holds none of it, the totals stay.
        stats.line(11 * second);
        let later = stats.line(12 * second);
        assert_eq!(later.rates, [0.0; 3]);
        assert_eq!(later.detection_us.count, 0);
        assert_eq!(later.events, 2);
        stats.on_state(&sample(5, 0.6, SAMPLE_FINAL, 2));
        assert!(
            !stats.line(13 * second).ended,
            "the trigger may still find an event in the last samples"
        );
        let mut end = ControllerSnapshot::new(0, 0.0, f64::INFINITY, &x, &x);
        end.flags = SNAPSHOT_END;
        stats.on_snapshot(&end);
        assert!(stats.line(14 * second).ended);
    }

    /// A line of a run watched from t = 2.49 on, with figures as wide as they come.
    fn late_line() -> WatchLine {
        let x = State::<2>::new(0.1, 0.0);
        let mut stats = WatchStats::new("watchlate-123456", Some(0.0578), 5_000_000_000, 0);
        stats.on_state(&sample(300, 2.49, 0, 0));
        // A jump whose event came before the watcher: counted as an event too.
        stats.on_state(&sample(301, 2.5, SAMPLE_IMPULSE, 4));
        let snap = ControllerSnapshot::new(5, 2.6, 2.65, &x, &x);
        stats.on_snapshot(&snap);
        let mut line = stats.line(1_000_000_000);
        line.publish_lag_us.max = 123_456_789.5;
        line.recorder = Some(etic_record::recording::RecorderStatus::default());
        line
    }

    const SUMMARY: &str = "etm1: a = 0.294, b = 0.1, tau = 0.05, horizon = 10, \
        x0 = (0.1, 0.2, -0.1) at speed 1 (hybrid wait)";

    // Each row fits the terminal: a row wider than it wraps on the terminal and takes two rows,
    // and the redraw, which moves back over the rows it drew, then piles a header above a stale
    // body. The summary wraps rather than losing its end.
    #[test]
    fn the_view_fits_the_terminals_width() {
        let line = late_line();
        for width in [80, 40] {
            let text = render(&line, SUMMARY, Some(width));
            for row in text.lines() {
                assert!(row.chars().count() <= width, "{width}: {row:?}\n{text}");
            }
            let words: Vec<&str> = text.split_whitespace().collect();
            for word in SUMMARY.split(' ') {
                assert!(words.contains(&word), "{width}: {word:?} lost\n{text}");
            }
        }
        // A log (no terminal) keeps every line whole.
        let whole = render(&line, SUMMARY, None);
        assert!(whole.contains(SUMMARY), "{whole}");
        assert!(!whole.contains('~'), "{whole}");
    }

    // A watcher attached late says what its totals count: what it saw since its first sample,
    // or, from the run's journals, the run's totals from its start.
    #[test]
    fn the_totals_say_where_they_count_from() {
        let mut line = late_line();
        assert_eq!(line.counted_from, CountedFrom::FirstSample(2.49));
        assert_eq!((line.events, line.impulses), (2, 1));
        let text = render(&line, SUMMARY, Some(80));
        assert!(
            text.contains("2 events, 1 impulses seen since t = 2.490"),
            "{text}"
        );
        assert!(text.contains("earlier ones not counted"), "{text}");
        line.count_from_run_start(&crate::launch::LiveStatus {
            model_time: 2.6,
            events: 5,
            impulses: 4,
            max_delay: Some(0.0512),
        });
        assert!((line.slack.unwrap() - 0.0066).abs() < 1e-12);
        let text = render(&line, SUMMARY, Some(80));
        assert!(
            text.contains("5 events, 4 impulses from the run's start"),
            "{text}"
        );
        let json = serde_json::to_value(&line).unwrap();
        assert_eq!(json["counted_from"], "run_start");
    }
}
