//! `etic-bench loop --speeds auto`: the search for the highest speed a kind of run holds the
//! guarantee at, as a pure state machine told each run's outcome (the bench runs the loop).

/// Where the search starts: the speed every layout has held at (bench/RESULTS.md).
pub const START_SPEED: f64 = 10.0;

/// The step between speeds before a failure has bounded the search: half a decade.
const WIDEN: f64 = 3.162_277_660_168_379_5;

/// The search ends once the highest speed held and the lowest failed are this close.
const RESOLUTION: f64 = 1.25;

/// The slowest speed tried: below it the loop is not what fails.
const SLOWEST: f64 = 0.1;

/// The search for one kind of run: widened by half decades from [`START_SPEED`] until a run
/// fails (or down until one holds), then bisected in the logarithm of the speed, each speed
/// rounded to two significant digits, until [`RESOLUTION`].
#[derive(Debug, Clone, PartialEq)]
pub struct FrontierSearch {
    /// The highest speed that held.
    held: Option<f64>,
    /// The lowest speed that failed.
    failed: Option<f64>,
    /// The fastest speed the loop accepts.
    fastest: f64,
}

impl FrontierSearch {
    /// A search up to `fastest` (`etic run`'s largest `--speed`).
    pub fn new(fastest: f64) -> Self {
        Self {
            held: None,
            failed: None,
            fastest,
        }
    }

    /// The next speed to run, or `None` once the search is over.
    pub fn next_speed(&self) -> Option<f64> {
        match (self.held, self.failed) {
            (None, None) => Some(START_SPEED.min(self.fastest)),
            (Some(held), None) => {
                (held < self.fastest).then(|| two_digits(held * WIDEN).min(self.fastest))
            }
            (None, Some(failed)) => {
                (failed > SLOWEST).then(|| two_digits(failed / WIDEN).max(SLOWEST))
            }
            (Some(held), Some(failed)) => {
                let middle = two_digits((held * failed).sqrt());
                (failed / held > RESOLUTION && middle > held && middle < failed).then_some(middle)
            }
        }
    }

    /// Takes the outcome of the run at `speed`: whether the guarantee held over every impulse.
    pub fn record(&mut self, speed: f64, held: bool) {
        if held {
            self.held = Some(self.held.map_or(speed, |h| h.max(speed)));
        } else {
            self.failed = Some(self.failed.map_or(speed, |f| f.min(speed)));
        }
    }
}

/// `x` rounded to two significant digits: speeds a reader can repeat.
fn two_digits(x: f64) -> f64 {
    let scale = 10f64.powf(x.log10().floor() - 1.0);
    (x / scale).round() * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs the search against a loop that holds up to `limit` and fails above.
    fn search(limit: f64) -> (Option<f64>, Vec<f64>) {
        let mut s = FrontierSearch::new(1e4);
        let mut tried = Vec::new();
        while let Some(speed) = s.next_speed() {
            assert!(!tried.contains(&speed), "{speed} twice in {tried:?}");
            tried.push(speed);
            s.record(speed, speed <= limit);
        }
        (s.held, tried)
    }

    #[test]
    fn the_search_ends_within_its_resolution_below_the_true_frontier() {
        for limit in [0.5, 3.0, 10.0, 47.0, 150.0, 300.0, 999.0, 5000.0] {
            let (frontier, tried) = search(limit);
            let frontier = frontier.unwrap_or_else(|| panic!("{limit}: none in {tried:?}"));
            assert!(frontier <= limit, "{limit}: {frontier} in {tried:?}");
            let failed_above = tried
                .iter()
                .filter(|&&s| s > limit)
                .fold(f64::MAX, |m, &s| m.min(s));
            assert!(
                failed_above / frontier <= RESOLUTION * 1.05,
                "{limit}: {tried:?}"
            );
            assert!(tried.len() <= 10, "{limit}: {tried:?}");
        }
    }

    #[test]
    fn a_loop_that_holds_everywhere_stops_at_the_fastest_speed() {
        let (frontier, tried) = search(f64::INFINITY);
        assert_eq!(frontier, Some(1e4), "{tried:?}");
    }

    #[test]
    fn a_loop_that_fails_everywhere_has_no_frontier() {
        let (frontier, tried) = search(0.0);
        assert_eq!(frontier, None);
        assert_eq!(tried.last(), Some(&SLOWEST), "{tried:?}");
    }

    #[test]
    fn speeds_are_rounded_to_two_digits() {
        assert_eq!(two_digits(31.622), 32.0);
        assert_eq!(two_digits(177.8), 180.0);
        assert!((two_digits(0.316) - 0.32).abs() < 1e-12);
    }
}
