//! The decay rate of `log V` over the second half of a run, and whether it establishes
//! convergence: a line fitted to the upper envelope of `log V`, with the rate's uncertainty, so
//! that a verdict of stability names a rate and how sure it is.
//!
//! One end value of `V`, or its peaks in the two halves, calls a slow drift "stable" when the
//! horizon happens to end on a low point. The fit uses the whole second half instead. `V` of an
//! impulsive trajectory is a sawtooth, so the fit is of its upper envelope: the window is cut into
//! [`BLOCKS`] equal blocks, and a least-squares line is fitted to the logarithm of each block's
//! largest `V` against the block's middle. Its slope is the decay rate; its standard error, from
//! the residuals with `BLOCKS - 2` degrees of freedom, is the rate's uncertainty, and the verdict
//! asks the rate to be Student's t quantile times that away from 0 (a two-sided 95 % interval).
//! A sawtooth slower than a block scatters the maxima and widens the interval: the verdict is
//! then "undecided", and a longer horizon decides it. So is a window with impulses but fewer than
//! [`CONCLUSIVE_CYCLES`] of them: over a few cycles a transient (an overshoot that the loop
//! corrects later, a dip before a slow escape) looks like a trend, both ways.

use serde::Serialize;

/// Blocks the window is cut into.
pub const BLOCKS: usize = 8;

/// The fewest impulses in the window for a verdict other than "undecided" (two per block); a
/// window with none is a smooth flow, whose fit is conclusive.
pub const CONCLUSIVE_CYCLES: u64 = 2 * BLOCKS as u64;

/// Student's t quantiles for a two-sided 95 % interval, by degrees of freedom (1 to 6).
const T_QUANTILE_95: [f64; BLOCKS - 2] = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447];

/// The smallest `V` the fit takes the logarithm of: a state at exactly 0 (an impulse `g = -x`)
/// has converged, and its `log V` is held at this floor's rather than at minus infinity.
const V_FLOOR: f64 = f64::MIN_POSITIVE;

/// What the fit says about convergence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DecayVerdict {
    /// The rate's 95 % interval lies below 0.
    Decays,
    /// The rate's 95 % interval lies above 0.
    Grows,
    /// The interval holds 0: the window cannot separate decay from drift; a longer horizon can.
    Undecided,
}

impl DecayVerdict {
    /// The verdict in a report's words.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Decays => "decays",
            Self::Grows => "grows",
            Self::Undecided => "undecided",
        }
    }
}

/// The fitted rate of `log V` over a window of the run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DecayRate {
    /// `d log V / dt` of the envelope's fitted line [1/model s]; negative when `V` decays.
    pub rate: f64,
    /// The rate's standard error [1/model s].
    pub uncertainty: f64,
    /// Half the width of the rate's 95 % interval [1/model s]: `t quantile * uncertainty`.
    pub margin: f64,
    /// The window's start [model s].
    pub from: f64,
    /// The window's end [model s].
    pub to: f64,
    /// Impulses applied in the window.
    pub cycles: u64,
    /// What the rate and its uncertainty say.
    pub verdict: DecayVerdict,
}

/// Fits the decay rate of `log V` over `[from, to]` from a run's points.
#[derive(Debug, Clone, PartialEq)]
pub struct DecayFit {
    from: f64,
    to: f64,
    block_peaks: [Option<f64>; BLOCKS],
    cycles: u64,
}

impl DecayFit {
    /// A fit over the window `[from, to]` [model s] (the second half of the horizon).
    pub fn new(from: f64, to: f64) -> Self {
        Self {
            from,
            to,
            block_peaks: [None; BLOCKS],
            cycles: 0,
        }
    }

    fn block_of(&self, t: f64) -> Option<usize> {
        let width = self.to - self.from;
        if !(width > 0.0 && t >= self.from && t <= self.to) {
            return None;
        }
        Some((((t - self.from) / width * BLOCKS as f64) as usize).min(BLOCKS - 1))
    }

    /// Takes `V = v` at model time `t`.
    pub fn observe(&mut self, t: f64, v: f64) {
        if let (Some(i), true) = (self.block_of(t), v >= 0.0) {
            let peak = self.block_peaks[i].get_or_insert(v);
            *peak = peak.max(v);
        }
    }

    /// Counts an impulse applied at `t`.
    pub fn impulse_at(&mut self, t: f64) {
        if self.block_of(t).is_some() {
            self.cycles += 1;
        }
    }

    /// The fitted rate, or `None` while fewer than three blocks have a point.
    pub fn rate(&self) -> Option<DecayRate> {
        let width = (self.to - self.from) / BLOCKS as f64;
        let points: Vec<(f64, f64)> = (self.block_peaks.iter().enumerate())
            .filter_map(|(i, p)| p.map(|v| ((i as f64 + 0.5) * width, v.max(V_FLOOR).ln())))
            .collect();
        if points.len() < 3 {
            return None;
        }
        let n = points.len() as f64;
        let t_mean = points.iter().map(|p| p.0).sum::<f64>() / n;
        let y_mean = points.iter().map(|p| p.1).sum::<f64>() / n;
        let spread: f64 = points.iter().map(|p| (p.0 - t_mean).powi(2)).sum();
        let rate = points
            .iter()
            .map(|p| (p.0 - t_mean) * (p.1 - y_mean))
            .sum::<f64>()
            / spread;
        let residuals: f64 = (points.iter())
            .map(|p| (p.1 - y_mean - rate * (p.0 - t_mean)).powi(2))
            .sum();
        let uncertainty = (residuals / (n - 2.0) / spread).sqrt();
        let margin = T_QUANTILE_95[points.len() - 3] * uncertainty;
        // A window spent at the origin has converged, whatever a line through the floor says.
        let at_origin = self.block_peaks.iter().flatten().all(|&v| v == 0.0);
        let conclusive = self.cycles == 0 || self.cycles >= CONCLUSIVE_CYCLES;
        let verdict = if at_origin {
            DecayVerdict::Decays
        } else if !conclusive {
            DecayVerdict::Undecided
        } else if rate + margin < 0.0 {
            DecayVerdict::Decays
        } else if rate - margin > 0.0 {
            DecayVerdict::Grows
        } else {
            DecayVerdict::Undecided
        };
        Some(DecayRate {
            rate,
            uncertainty,
            margin,
            from: self.from,
            to: self.to,
            cycles: self.cycles,
            verdict,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `V = e^{rate t} (1 + ripple sawtooth)` over `[0, horizon]`, sampled unevenly, with
    /// `period`-spaced jumps.
    fn fit_of(rate: f64, ripple: f64, period: f64, horizon: f64) -> DecayRate {
        let mut fit = DecayFit::new(horizon / 2.0, horizon);
        let mut t = 0.0;
        let mut step = 0.003;
        let mut next_jump = period;
        while t < horizon {
            let phase = (t % period) / period;
            fit.observe(t, (rate * t).exp() * (1.0 + ripple * phase));
            t += step;
            step = if step > 0.01 { 0.003 } else { step * 1.7 };
            if t >= next_jump {
                fit.observe(next_jump, (rate * next_jump).exp() * (1.0 + ripple));
                fit.observe(next_jump, (rate * next_jump).exp());
                fit.impulse_at(next_jump);
                next_jump += period;
            }
        }
        fit.rate().unwrap()
    }

    #[test]
    fn a_pure_exponential_gives_its_rate_with_no_doubt() {
        let r = fit_of(-0.3, 0.0, 100.0, 10.0);
        assert!((r.rate + 0.3).abs() < 0.01, "{r:?}");
        assert!(r.margin < 0.01, "{r:?}");
        assert_eq!(r.verdict, DecayVerdict::Decays);
        assert_eq!((r.from, r.to, r.cycles), (5.0, 10.0, 0));
    }

    #[test]
    fn a_sawtooth_around_a_decaying_line_decays_and_one_around_a_flat_line_is_undecided() {
        let decaying = fit_of(-0.1, 0.3, 0.5, 20.0);
        assert_eq!(decaying.cycles, 21);
        assert!((decaying.rate + 0.1).abs() < 0.02, "{decaying:?}");
        assert_eq!(decaying.verdict, DecayVerdict::Decays);
        let flat = fit_of(0.0, 0.3, 0.5, 20.0);
        assert!(flat.rate.abs() < 0.02, "{flat:?}");
        assert_eq!(flat.verdict, DecayVerdict::Undecided);
        let growing = fit_of(0.2, 0.3, 0.5, 20.0);
        assert_eq!(growing.verdict, DecayVerdict::Grows);
    }

    #[test]
    fn a_sawtooth_slower_than_a_block_is_undecided_until_the_window_holds_many() {
        let short = fit_of(-0.05, 2.0, 1.0, 4.0);
        assert_eq!(short.verdict, DecayVerdict::Undecided, "{short:?}");
        let long = fit_of(-0.05, 2.0, 1.0, 400.0);
        assert_eq!(long.verdict, DecayVerdict::Decays, "{long:?}");
    }

    #[test]
    fn too_few_cycles_decide_nothing() {
        let few = fit_of(-1.0, 0.3, 1.0, 20.0);
        assert_eq!(few.cycles, 11);
        assert!(few.rate + few.margin < 0.0, "{few:?}");
        assert_eq!(few.verdict, DecayVerdict::Undecided);
    }

    #[test]
    fn points_outside_the_window_do_not_enter() {
        let mut fit = DecayFit::new(1.0, 2.0);
        fit.observe(0.5, 1e9);
        fit.observe(2.5, 1e9);
        for i in 0..=80 {
            let t = 1.0 + f64::from(i) / 80.0;
            fit.observe(t, (-t).exp());
        }
        let r = fit.rate().unwrap();
        assert!((r.rate + 1.0).abs() < 0.02, "{r:?}");
        assert!(DecayFit::new(1.0, 2.0).rate().is_none());
    }

    #[test]
    fn a_state_at_exactly_zero_has_decayed() {
        let mut at_origin = DecayFit::new(0.0, 1.0);
        for i in 0..=10 {
            at_origin.observe(f64::from(i) / 10.0, 0.0);
        }
        assert_eq!(at_origin.rate().unwrap().verdict, DecayVerdict::Decays);
    }
}
