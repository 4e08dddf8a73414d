//! The clock exchange between two hosts of a run over Zenoh, NTP's four timestamps: one side
//! answers probes ([`serve`]), the other times round trips and bounds the offset between the two
//! hosts' `CLOCK_MONOTONIC` from them ([`measure`]), with the one-way latency of each direction.

use crate::link::{publisher, subscriber, Subscriber};
use etic_common::ipc::bridge_report::ClockReport;
use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::clock_offset::{ClockOffset, ClockOffsetError, RoundTrip};
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::signals::stop_requested;
use std::time::Duration;
use zenoh::Wait;

/// How far apart two hosts' clocks may run: quartz oscillators stay within 100 ppm of each other.
pub const DRIFT_PPM: f64 = 100.0;

/// How long [`measure`] waits for the first answer: the other host's bridge may still be starting.
pub const FIRST_ANSWER_TIMEOUT: Duration = Duration::from_secs(10);

/// How long [`measure`] waits for each later answer.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);

fn probe_key(run_id: &str) -> String {
    format!("etic/{run_id}/clock/probe")
}

fn answer_key(run_id: &str) -> String {
    format!("etic/{run_id}/clock/answer")
}

/// What went wrong in the exchange.
#[derive(Debug, thiserror::Error)]
pub enum ClockSyncError {
    /// Zenoh failed to declare or move a message.
    #[error("Zenoh: {0}")]
    Zenoh(String),
    /// The other side never answered.
    #[error(
        "no answer to clock probes of run {run_id} within {waited_s} s: is `etic-bridge clock-serve` \
         running on the other host with this run id, and its endpoint the one connected to?"
    )]
    NoAnswer {
        /// The run id the probes carried.
        run_id: String,
        /// How long was waited [s].
        waited_s: f64,
    },
    /// The round trips bound no offset.
    #[error(transparent)]
    Offset(#[from] ClockOffsetError),
    /// A stop was requested before the exchange ended.
    #[error("stopped")]
    Stopped,
}

fn zenoh_error(e: impl std::fmt::Display) -> ClockSyncError {
    ClockSyncError::Zenoh(e.to_string())
}

/// Answers clock probes of run `run_id` on `session` until a stop is requested or `done` says
/// so: each answer carries the probe's number and send time, and this host's clock when the probe
/// came and when the answer left.
pub fn serve(
    session: &zenoh::Session,
    run_id: &str,
    done: &dyn Fn() -> bool,
) -> Result<(), ClockSyncError> {
    let answers = publisher(session, answer_key(run_id)).map_err(zenoh_error)?;
    let probes = subscriber(session, probe_key(run_id), 64).map_err(zenoh_error)?;
    while !stop_requested() && !done() {
        let Some(probe) = probes
            .recv_timeout(Duration::from_millis(50))
            .map_err(zenoh_error)?
        else {
            continue;
        };
        let arrived = monotonic_ns();
        let Some((number, sent)) = decode_probe(&probe.payload().to_bytes()) else {
            continue;
        };
        let answer = encode_answer(number, sent, arrived, monotonic_ns());
        answers.put(answer.to_vec()).wait().map_err(zenoh_error)?;
    }
    Ok(())
}

/// The offset [`measure`] found, to map instants with, and its figures.
#[derive(Debug, Clone)]
pub struct Measured {
    /// The other host's clock against this one's.
    pub offset: ClockOffset,
    /// The figures of the exchange.
    pub report: ClockReport,
    /// The round trips it was made from, in order.
    pub trips: Vec<RoundTrip>,
}

/// Times `rounds` round trips with the other host's [`serve`], `interval` apart, and bounds the
/// offset of its clock from them.
pub fn measure(
    session: &zenoh::Session,
    run_id: &str,
    rounds: usize,
    interval: Duration,
) -> Result<Measured, ClockSyncError> {
    let trips = Prober::new(session, run_id)?.exchange(rounds, interval, FIRST_ANSWER_TIMEOUT)?;
    measured(run_id, &trips)
}

/// Times round trips with the other host's [`serve`], exchange after exchange, numbering its
/// probes on from one to the next, so that a late answer to an earlier exchange is never taken
/// for a later one's.
pub struct Prober<'a> {
    probes: zenoh::pubsub::Publisher<'a>,
    answers: Subscriber,
    run_id: String,
    number: u64,
}

impl<'a> Prober<'a> {
    /// Declares the probes' publisher and the answers' subscriber of run `run_id`.
    pub fn new(session: &'a zenoh::Session, run_id: &str) -> Result<Self, ClockSyncError> {
        Ok(Self {
            probes: publisher(session, probe_key(run_id)).map_err(zenoh_error)?,
            answers: subscriber(session, answer_key(run_id), 64).map_err(zenoh_error)?,
            run_id: run_id.to_string(),
            number: 0,
        })
    }

    /// `rounds` round trips, `interval` apart. Until the other side has declared its
    /// subscriber, probes go nowhere: the first is repeated until answered, for at most
    /// `first_within`.
    pub fn exchange(
        &mut self,
        rounds: usize,
        interval: Duration,
        first_within: Duration,
    ) -> Result<Vec<RoundTrip>, ClockSyncError> {
        let started = monotonic_ns();
        let mut trips = Vec::with_capacity(rounds);
        while trips.len() < rounds {
            if stop_requested() {
                return Err(ClockSyncError::Stopped);
            }
            self.number += 1;
            let sent = monotonic_ns();
            self.probes
                .put(encode_probe(self.number, sent).to_vec())
                .wait()
                .map_err(zenoh_error)?;
            let patience = if trips.is_empty() {
                Duration::from_millis(100)
            } else {
                ANSWER_TIMEOUT
            };
            match receive_answer(&self.answers, self.number, patience)? {
                Some(trip) => trips.push(trip),
                None if trips.is_empty()
                    && monotonic_ns() - started < first_within.as_nanos() as u64 =>
                {
                    continue
                }
                None => {
                    return Err(ClockSyncError::NoAnswer {
                        run_id: self.run_id.clone(),
                        waited_s: if trips.is_empty() {
                            first_within.as_secs_f64()
                        } else {
                            ANSWER_TIMEOUT.as_secs_f64()
                        },
                    })
                }
            }
            std::thread::sleep(interval);
        }
        Ok(trips)
    }
}

/// The answer to probe `number`, stamped on arrival, or `None` after `patience`; answers to
/// earlier probes (one that timed out, answered late) are passed over.
fn receive_answer(
    answers: &Subscriber,
    number: u64,
    patience: Duration,
) -> Result<Option<RoundTrip>, ClockSyncError> {
    let deadline = std::time::Instant::now() + patience;
    loop {
        let Some(answer) = answers.recv_deadline(deadline).map_err(zenoh_error)? else {
            return Ok(None);
        };
        let back = monotonic_ns();
        match decode_answer(&answer.payload().to_bytes()) {
            Some((n, t0, t1, t2)) if n == number => {
                return Ok(Some(RoundTrip {
                    t0,
                    t1,
                    t2,
                    t3: back,
                }))
            }
            _ => continue,
        }
    }
}

/// The offset the round trips `trips` bound, the exchange's figures on it, and the trips.
pub fn measured(run_id: &str, trips: &[RoundTrip]) -> Result<Measured, ClockSyncError> {
    let offset = ClockOffset::estimate(trips, DRIFT_PPM)?;
    let (mut round_trip, mut there, mut back) = (
        LatencyHistogram::new(),
        LatencyHistogram::new(),
        LatencyHistogram::new(),
    );
    for trip in trips {
        round_trip.record(trip.delay_ns() as i64);
        // The remote stamps on this host's clock: the one-way times on the offset found.
        there.record(offset.to_local(trip.t1) as i64 - trip.t0 as i64);
        back.record(trip.t3 as i64 - offset.to_local(trip.t2) as i64);
    }
    let report = ClockReport {
        run_id: run_id.to_string(),
        round_trips: trips.len(),
        offset_ns: offset.offset_ns,
        uncertainty_ns: offset.uncertainty_ns,
        min_round_trip_ns: offset.min_delay_ns,
        round_trip_ns: round_trip.summary(),
        one_way_there_ns: there.summary(),
        one_way_back_ns: back.summary(),
        measured_at_ns: offset.at_local_ns,
        drift_ppm: DRIFT_PPM,
        refreshed: Vec::new(),
        inconsistent: 0,
    };
    Ok(Measured {
        offset,
        report,
        trips: trips.to_vec(),
    })
}

fn encode_probe(number: u64, sent: u64) -> [u8; 16] {
    let mut bytes = [0u8; 16];
    bytes[..8].copy_from_slice(&number.to_le_bytes());
    bytes[8..].copy_from_slice(&sent.to_le_bytes());
    bytes
}

fn decode_probe(bytes: &[u8]) -> Option<(u64, u64)> {
    let words = words::<2>(bytes)?;
    Some((words[0], words[1]))
}

fn encode_answer(number: u64, t0: u64, t1: u64, t2: u64) -> [u8; 32] {
    let mut bytes = [0u8; 32];
    for (i, word) in [number, t0, t1, t2].into_iter().enumerate() {
        bytes[i * 8..(i + 1) * 8].copy_from_slice(&word.to_le_bytes());
    }
    bytes
}

fn decode_answer(bytes: &[u8]) -> Option<(u64, u64, u64, u64)> {
    let w = words::<4>(bytes)?;
    Some((w[0], w[1], w[2], w[3]))
}

/// `N` little-endian u64 words, if `bytes` is exactly that long (a message of another version or
/// sender is ignored, not misread).
fn words<const N: usize>(bytes: &[u8]) -> Option<[u64; N]> {
    if bytes.len() != N * 8 {
        return None;
    }
    let mut words = [0u64; N];
    for (i, chunk) in bytes.chunks_exact(8).enumerate() {
        words[i] = u64::from_le_bytes(chunk.try_into().ok()?);
    }
    Some(words)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probes_and_answers_read_back_and_other_lengths_are_ignored() {
        assert_eq!(decode_probe(&encode_probe(3, 99)), Some((3, 99)));
        assert_eq!(
            decode_answer(&encode_answer(3, 99, 150, 160)),
            Some((3, 99, 150, 160))
        );
        assert_eq!(decode_probe(&[0; 15]), None);
        assert_eq!(decode_answer(&encode_probe(3, 99)), None);
    }

    #[test]
    fn the_report_splits_each_round_trip_by_the_offset_found() {
        // The remote clock 1 ms ahead; 30 us there, 50 us back, 5 us of turnaround.
        let trips: Vec<RoundTrip> = (0..10u64)
            .map(|i| {
                let t0 = 1_000_000_000 + i * 1_000_000;
                RoundTrip {
                    t0,
                    t1: t0 + 30_000 + 1_000_000,
                    t2: t0 + 35_000 + 1_000_000,
                    t3: t0 + 85_000,
                }
            })
            .collect();
        let r = measured("r1", &trips).unwrap().report;
        assert_eq!(r.round_trips, 10);
        // Bounds [t2 - t3, t1 - t0] = [950 us, 1030 us]: the middle, 990 us, +-40 us (and drift).
        assert!((r.offset_ns - 990_000.0).abs() < 1_000.0, "{r:?}");
        assert!((r.uncertainty_ns - 40_000.0).abs() < 1_000.0, "{r:?}");
        assert!(
            (r.offset_ns - 1_000_000.0).abs() <= r.uncertainty_ns,
            "the true offset is inside the bounds"
        );
        assert!(r.round_trip_ns.p50.abs_diff(80_000) < 200, "{r:?}");
        // The offset found puts 40 us each way (the truth, 30 and 50, is within the uncertainty).
        assert!(r.one_way_there_ns.p50.abs_diff(40_000) < 1_000, "{r:?}");
        assert!(r.one_way_back_ns.p50.abs_diff(40_000) < 1_000, "{r:?}");
    }
}
