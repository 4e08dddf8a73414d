//! Stalls as intervals of one CPU's time, and what two CPUs' stalls have in common: pure functions
//! over stall lists (probed or hand-made), so that the figures of `etic-bench jitter` are tested
//! exactly. A list holds one CPU's stalls in the order they happened: sorted by start and
//! disjoint, as the consecutive clock reads of one spinning thread make them.

use serde::Serialize;

/// Time taken from a spinning thread, from the clock read before the gap to the one after it:
/// the half-open interval `[start_ns, end_ns)` of CLOCK_MONOTONIC.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Stall {
    pub start_ns: u64,
    pub end_ns: u64,
}

impl Stall {
    /// Its length [ns].
    pub fn len_ns(&self) -> u64 {
        self.end_ns.saturating_sub(self.start_ns)
    }
}

/// The stalls longer than `ns` (strictly, as "stalls longer than the slack" means it).
pub fn longer_than(stalls: &[Stall], ns: u64) -> Vec<Stall> {
    stalls.iter().copied().filter(|s| s.len_ns() > ns).collect()
}

/// Time spent inside `stalls` [ns].
pub fn time_inside_ns(stalls: &[Stall]) -> u64 {
    stalls.iter().map(Stall::len_ns).sum()
}

/// Time during which a stall of `a` and a stall of `b` are both under way [ns]: the length of
/// the intersection of the two unions of intervals.
pub fn intersection_ns(a: &[Stall], b: &[Stall]) -> u64 {
    let (mut i, mut j, mut total) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        let start = a[i].start_ns.max(b[j].start_ns);
        let end = a[i].end_ns.min(b[j].end_ns);
        total += end.saturating_sub(start);
        // The stall that ends first can meet nothing further on the other side.
        if a[i].end_ns <= b[j].end_ns {
            i += 1;
        } else {
            j += 1;
        }
    }
    total
}

/// How many stalls of `a` meet at least one stall of `b` (their intervals intersect).
pub fn meeting(a: &[Stall], b: &[Stall]) -> u64 {
    let mut j = 0;
    let mut count = 0;
    for s in a {
        // `b`'s stalls that end before `s` starts cannot meet `s` nor any later stall of `a`.
        while j < b.len() && b[j].end_ns <= s.start_ns {
            j += 1;
        }
        if j < b.len() && b[j].start_ns < s.end_ns {
            count += 1;
        }
    }
    count
}

/// Length of the time two probes both ran, from their first to their last clock read [ns].
pub fn common_window_ns(a: (u64, u64), b: (u64, u64)) -> u64 {
    a.1.min(b.1).saturating_sub(a.0.max(b.0))
}

/// One CPU's stalls longer than one threshold.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ThresholdStalls {
    pub threshold_ns: u64,
    /// How many.
    pub stalls: u64,
    pub per_second: f64,
    /// Share of the probed time spent inside them.
    pub share_of_time_inside: f64,
}

/// One CPU's stalls above each of `thresholds_ns`, over `seconds` of probing.
pub fn per_threshold(
    stalls: &[Stall],
    seconds: f64,
    thresholds_ns: &[u64],
) -> Vec<ThresholdStalls> {
    thresholds_ns
        .iter()
        .map(|&t| {
            let longer = longer_than(stalls, t);
            ThresholdStalls {
                threshold_ns: t,
                stalls: longer.len() as u64,
                per_second: share(longer.len() as f64, seconds),
                share_of_time_inside: share(time_inside_ns(&longer) as f64, seconds * 1e9),
            }
        })
        .collect()
}

/// What the stalls longer than one threshold of two CPUs, a and b, have in common.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OverlapAtThreshold {
    pub threshold_ns: u64,
    /// Share of the time both probed during which both CPUs were inside such a stall.
    pub share_of_time_both_inside: f64,
    /// CPU a's stalls longer than the threshold.
    pub a_stalls: u64,
    /// Of them, those that meet one of CPU b's stalls longer than the threshold.
    pub a_meeting_b: u64,
    /// CPU b's stalls longer than the threshold.
    pub b_stalls: u64,
    /// Of them, those that meet one of CPU a's stalls longer than the threshold.
    pub b_meeting_a: u64,
}

/// The overlap of `a`'s and `b`'s stalls above each of `thresholds_ns`, over a common probed
/// window of `window_ns`.
pub fn overlap(
    a: &[Stall],
    b: &[Stall],
    window_ns: u64,
    thresholds_ns: &[u64],
) -> Vec<OverlapAtThreshold> {
    thresholds_ns
        .iter()
        .map(|&t| {
            let (a, b) = (longer_than(a, t), longer_than(b, t));
            OverlapAtThreshold {
                threshold_ns: t,
                share_of_time_both_inside: share(intersection_ns(&a, &b) as f64, window_ns as f64),
                a_stalls: a.len() as u64,
                a_meeting_b: meeting(&a, &b),
                b_stalls: b.len() as u64,
                b_meeting_a: meeting(&b, &a),
            }
        })
        .collect()
}

/// `part / whole`, 0 over nothing.
fn share(part: f64, whole: f64) -> f64 {
    if whole > 0.0 {
        part / whole
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stalls(intervals: &[(u64, u64)]) -> Vec<Stall> {
        intervals
            .iter()
            .map(|&(start_ns, end_ns)| Stall { start_ns, end_ns })
            .collect()
    }

    #[test]
    fn two_half_overlapping_stalls_share_their_middle() {
        let a = stalls(&[(0, 100)]);
        let b = stalls(&[(50, 150)]);
        assert_eq!(intersection_ns(&a, &b), 50);
        assert_eq!(intersection_ns(&b, &a), 50);
        assert_eq!(meeting(&a, &b), 1);
        assert_eq!(meeting(&b, &a), 1);
    }

    #[test]
    fn touching_stalls_do_not_meet_and_share_nothing() {
        // Half open: [0, 100) and [100, 200) have no instant in common.
        let a = stalls(&[(0, 100)]);
        let b = stalls(&[(100, 200)]);
        assert_eq!(intersection_ns(&a, &b), 0);
        assert_eq!(meeting(&a, &b), 0);
        assert_eq!(meeting(&b, &a), 0);
    }

    #[test]
    fn one_long_stall_spanning_several_short_ones_meets_each_of_them() {
        let long = stalls(&[(1_000, 10_000)]);
        let short = stalls(&[
            (0, 1_500),
            (3_000, 3_100),
            (9_900, 12_000),
            (20_000, 21_000),
        ]);
        // 500 + 100 + 100 ns inside the long stall; the last short one is past it.
        assert_eq!(intersection_ns(&long, &short), 700);
        assert_eq!(intersection_ns(&short, &long), 700);
        assert_eq!(meeting(&long, &short), 1);
        assert_eq!(meeting(&short, &long), 3);
    }

    #[test]
    fn interleaved_lists_add_up_every_piece() {
        let a = stalls(&[(0, 10), (20, 30), (40, 50)]);
        let b = stalls(&[(5, 25), (45, 60)]);
        // [5,10) + [20,25) + [45,50).
        assert_eq!(intersection_ns(&a, &b), 15);
        assert_eq!(meeting(&a, &b), 3);
        assert_eq!(meeting(&b, &a), 2);
        assert_eq!(intersection_ns(&a, &[]), 0);
        assert_eq!(meeting(&[], &b), 0);
    }

    #[test]
    fn a_short_stall_meeting_a_long_one_counts_only_below_its_own_length() {
        // CPU a: 30 us at [1 ms, 1.03 ms); CPU b: 500 us at [0.8 ms, 1.3 ms). One second probed.
        let a = stalls(&[(1_000_000, 1_030_000)]);
        let b = stalls(&[(800_000, 1_300_000)]);
        let o = overlap(&a, &b, 1_000_000_000, &[20_000, 400_000]);
        assert_eq!(
            o[0],
            OverlapAtThreshold {
                threshold_ns: 20_000,
                share_of_time_both_inside: 30_000.0 / 1e9,
                a_stalls: 1,
                a_meeting_b: 1,
                b_stalls: 1,
                b_meeting_a: 1,
            }
        );
        // Above 400 us only b's stall is left, and nothing of a's meets it.
        assert_eq!(
            o[1],
            OverlapAtThreshold {
                threshold_ns: 400_000,
                share_of_time_both_inside: 0.0,
                a_stalls: 0,
                a_meeting_b: 0,
                b_stalls: 1,
                b_meeting_a: 0,
            }
        );
    }

    #[test]
    fn per_cpu_rates_and_shares_count_only_the_stalls_past_each_threshold() {
        let s = stalls(&[(0, 3_000), (10_000, 70_000), (100_000, 2_100_000)]);
        let t = per_threshold(&s, 2.0, &[2_000, 50_000, 60_000, 1_000_000, 2_000_000]);
        let counts: Vec<u64> = t.iter().map(|t| t.stalls).collect();
        // Strictly longer: the 2 ms stall is not longer than 2 ms.
        assert_eq!(counts, [3, 2, 1, 1, 0]);
        assert_eq!(t[1].per_second, 1.0);
        assert_eq!(t[1].share_of_time_inside, 2_060_000.0 / 2e9);
        assert_eq!(t[4].share_of_time_inside, 0.0);
        assert!(per_threshold(&s, 0.0, &[0])
            .iter()
            .all(|t| t.per_second == 0.0));
    }

    #[test]
    fn the_common_window_is_where_both_probes_ran() {
        assert_eq!(common_window_ns((0, 100), (30, 200)), 70);
        assert_eq!(common_window_ns((30, 200), (0, 100)), 70);
        assert_eq!(common_window_ns((0, 10), (20, 30)), 0);
    }
}
