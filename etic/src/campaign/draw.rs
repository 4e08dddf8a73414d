//! Drawing system `i` of a campaign: its family, dimension and plant, from the stream of the seed
//! and `i` alone ([`super::rng`]). The linear family is scaled so that most draws have
//! `L2 < 1` (`C` near `-I`) and so a positive `tau_max`; formula plants are a linear part plus
//! small polynomial, saturated or sine terms with `f(0) = 0`, and an impulse `g = -k x` plus a
//! small nonlinear term, certified by etic's certifier like any user's formula plant.

use super::rng::{SplitMix64, Stream};
use etic_model::formula_plant::{CertifyBudget, FormulaOptions, Weight};
use etic_model::plants::{FormulaSpec, GainEntry, LinearSpec, PlantSpec, MAX_PLANT_DIM};
use serde::{Deserialize, Serialize};

/// Largest dimension of a drawn formula plant: certification grows with the dimension, the
/// linear family goes to [`MAX_PLANT_DIM`].
pub const MAX_FORMULA_DIM: usize = 4;

/// Boxes per constant the certifier of a drawn formula plant spends by default (`--certify-budget`):
/// a tenth of a user's default, enough for a bound within a few percent of the constant on most
/// 3-D plants (the default's last boxes mostly go to a shell bound that gains nothing on them),
/// in a tenth of the time. By boxes only, with no clock: every machine and shard, however loaded,
/// certifies a system to the same constants.
pub const DEFAULT_CERTIFY_BOXES: usize = 20_000;

/// The budget a formula plant of a campaign is certified within: `boxes` per constant, no clock.
pub fn certify_budget(boxes: usize) -> CertifyBudget {
    CertifyBudget { boxes, time: None }
}

/// A family of random systems.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// `x' = A x + B h(x)`, `dx = C(t) x`, `h` the saturation or the identity, dimensions 1 to 8.
    Linear,
    /// Formula plants: polynomial or saturated vector fields, dimensions 1 to 4.
    Formula,
}

impl Family {
    /// The family's name, as `--family` takes it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Linear => "linear",
            Self::Formula => "formula",
        }
    }

    /// The largest dimension the family draws.
    pub fn max_dim(self) -> usize {
        match self {
            Self::Linear => MAX_PLANT_DIM,
            Self::Formula => MAX_FORMULA_DIM,
        }
    }
}

/// The dimensions a campaign draws (`--dims LO-HI`): each family's own range, cut to these. The
/// dimension is drawn uniformly from what is left, from the same place in the system's stream, so
/// a campaign without the restriction draws exactly the systems it always drew.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dims {
    /// The smallest dimension drawn.
    pub min: usize,
    /// The largest.
    pub max: usize,
}

impl Dims {
    /// `family`'s dimensions within `dims` (all of the family's without a restriction), `None`
    /// when none is left.
    pub fn of(dims: Option<Dims>, family: Family) -> Option<Dims> {
        let top = family.max_dim();
        let Dims { min, max } = dims.unwrap_or(Dims { min: 1, max: top });
        let max = max.min(top);
        (min.max(1) <= max).then_some(Dims {
            min: min.max(1),
            max,
        })
    }

    /// `--dims D` or `--dims LO-HI` with `1 <= LO <= HI <= 8`, every family in `families` keeping
    /// a dimension in it; the one-line refusal otherwise.
    pub fn parse(text: &str, families: &[Family]) -> Result<Dims, String> {
        let top = MAX_PLANT_DIM;
        let cut: String = text.chars().take(40).collect();
        let bad = || {
            format!(
                "--dims {cut}: expected D or LO-HI, dimensions with 1 <= LO <= HI <= {top} (e.g. 3 or 1-3)"
            )
        };
        let (lo, hi) = text.split_once('-').unwrap_or((text, text));
        let (min, max): (usize, usize) = (
            lo.trim().parse().map_err(|_| bad())?,
            hi.trim().parse().map_err(|_| bad())?,
        );
        if min == 0 || min > max || max > top {
            return Err(bad());
        }
        let dims = Dims { min, max };
        match families.iter().find(|&&f| Dims::of(Some(dims), f).is_none()) {
            Some(family) => Err(format!(
                "--dims {cut}: the {} family has no plant of these dimensions (it draws 1 to {}); pick --family or --dims",
                family.as_str(),
                family.max_dim()
            )),
            None => Ok(dims),
        }
    }

    /// As `--dims` takes it: `3` or `1-3`.
    pub fn label(self) -> String {
        if self.min == self.max {
            self.min.to_string()
        } else {
            format!("{}-{}", self.min, self.max)
        }
    }

    fn draw(self, rng: &mut SplitMix64) -> usize {
        self.min + rng.below((self.max - self.min + 1) as u64) as usize
    }
}

/// A drawn system: what it is, and its plant with the constants certified, or why it has none.
#[derive(Debug, Clone)]
pub struct DrawnSystem {
    /// Its index in the campaign.
    pub index: u64,
    /// Its family.
    pub family: Family,
    /// Its dimension.
    pub dim: usize,
    /// The plant, or the certifier's refusal (a system without a guarantee, not a failure).
    pub plant: Result<PlantSpec, String>,
}

/// Draws system `index` of the campaign `seed` from `families` (in the order given), its
/// certificate covering `t` in `[0, horizon]` within [`DEFAULT_CERTIFY_BOXES`].
pub fn draw(seed: u64, index: u64, families: &[Family], horizon: f64) -> DrawnSystem {
    let certify = Certify {
        horizon,
        boxes: DEFAULT_CERTIFY_BOXES,
    };
    draw_within(seed, index, families, None, certify)
}

/// What a drawn formula plant's certificate covers, and its budget.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Certify {
    /// `t` in `[0, horizon]`.
    pub horizon: f64,
    /// Boxes per constant ([`certify_budget`]).
    pub boxes: usize,
}

/// [`draw`], the dimension drawn within `dims` (every family in `families` must have one there:
/// [`Dims::of`]) and a formula plant certified as `certify` says.
pub fn draw_within(
    seed: u64,
    index: u64,
    families: &[Family],
    dims: Option<Dims>,
    certify: Certify,
) -> DrawnSystem {
    let mut rng = SplitMix64::for_system(seed, index, Stream::Plant);
    let family = families[rng.below(families.len() as u64) as usize];
    let within = Dims::of(dims, family);
    debug_assert!(
        within.is_some(),
        "the campaign checks --dims against its families"
    );
    let n = within
        .unwrap_or(Dims {
            min: 1,
            max: family.max_dim(),
        })
        .draw(&mut rng);
    match family {
        Family::Linear => {
            let spec = linear(&mut rng, n);
            DrawnSystem {
                index,
                family,
                dim: spec.dim,
                plant: Ok(PlantSpec::Linear(spec)),
            }
        }
        Family::Formula => {
            let (dim, f, g, radius) = formula(&mut rng, n);
            let options = FormulaOptions {
                radius,
                horizon: certify.horizon,
                weight: Weight::Euclidean,
                budget: certify_budget(certify.boxes),
            };
            let plant = FormulaSpec::with_options(&f, &g, &options)
                .map(PlantSpec::Formula)
                .map_err(|e| e.to_string());
            DrawnSystem {
                index,
                family,
                dim,
                plant,
            }
        }
    }
}

/// `v` rounded to 5 significant digits: the drawn values print as a person would write them,
/// and the file written back holds exactly the system that ran.
fn tidy(v: f64) -> f64 {
    format!("{v:.4e}").parse().unwrap_or(v)
}

fn gaussian(rng: &mut SplitMix64, n: usize) -> Vec<f64> {
    (0..n * n).map(|_| rng.normal()).collect()
}

fn norm(n: usize, m: &[f64]) -> f64 {
    etic_model::norms::spectral_norm_of(n, m).unwrap_or(f64::NAN)
}

/// `m` scaled to spectral norm `target` (left as it is when it is 0).
fn scaled(n: usize, m: Vec<f64>, target: f64) -> Vec<f64> {
    let s = norm(n, &m);
    if s > 0.0 && s.is_finite() {
        m.into_iter().map(|v| tidy(v * target / s)).collect()
    } else {
        m
    }
}

/// A linear plant: `L1` log-uniform in [0.5, 8] (the paper's is 8), `L2` uniform in
/// [0.05, 0.9] with `C(t) = -I + E + S(t)`, the sinusoids `S` on half of the draws.
fn linear(rng: &mut SplitMix64, n: usize) -> LinearSpec {
    let saturation = rng.chance(0.5);
    let l1 = rng.log_uniform(0.5, 8.0);
    let (a, b) = if saturation {
        // L1 = ||A|| + ||B||.
        let share = rng.uniform(0.2, 0.8);
        let a = scaled(n, gaussian(rng, n), l1 * share);
        let b = scaled(n, gaussian(rng, n), l1 * (1.0 - share));
        (a, b)
    } else {
        // L1 = ||A + B||: both scaled by the norm of their sum.
        let (a, b) = (gaussian(rng, n), gaussian(rng, n));
        let sum: Vec<f64> = a.iter().zip(&b).map(|(x, y)| x + y).collect();
        let s = l1 / norm(n, &sum);
        let scale = |m: Vec<f64>| m.into_iter().map(|v| tidy(v * s)).collect::<Vec<_>>();
        (scale(a), scale(b))
    };
    let l2 = rng.uniform(0.05, 0.9);
    let varying = rng.chance(0.5);
    let amplitude_share = if varying { rng.uniform(0.1, 0.5) } else { 0.0 };
    let e = scaled(n, gaussian(rng, n), l2 * (1.0 - amplitude_share));
    let amplitudes = if varying {
        let sparse: Vec<f64> = (0..n * n)
            .map(|_| if rng.chance(0.5) { rng.unit() } else { 0.0 })
            .collect();
        scaled(n, sparse, l2 * amplitude_share)
    } else {
        vec![0.0; n * n]
    };
    let c = (0..n * n)
        .map(|k| {
            let diagonal = if k / n == k % n { -1.0 } else { 0.0 };
            let amplitude = amplitudes[k];
            let (omega, phase) = if amplitude == 0.0 {
                (0.0, 0.0)
            } else {
                (
                    tidy(rng.log_uniform(0.3, 5.0)),
                    tidy(rng.uniform(0.0, std::f64::consts::TAU)),
                )
            };
            GainEntry {
                value: tidy(diagonal + e[k]),
                amplitude,
                omega,
                phase,
            }
        })
        .collect();
    LinearSpec {
        dim: n,
        a,
        b,
        saturation,
        c,
    }
}

/// A sum of `coefficient*monomial` terms as a formula, zero coefficients left out.
pub(super) fn sum_of(terms: &[(f64, String)]) -> String {
    let mut out = String::new();
    for (c, m) in terms.iter().filter(|(c, _)| *c != 0.0) {
        if out.is_empty() {
            out = format!("{c}*{m}");
        } else if *c < 0.0 {
            out.push_str(&format!(" - {}*{m}", -c));
        } else {
            out.push_str(&format!(" + {c}*{m}"));
        }
    }
    if out.is_empty() {
        "0*x1".to_string()
    } else {
        out
    }
}

/// A formula plant: the linear part's norm log-uniform in [0.5, 5]; polynomial plants (three in
/// five) add quadratic or cubic terms of up to half its size on a finite ball `B(R)`, saturated
/// ones (`R = inf`) `sat` or `sin` terms. `g = -k x` with `|1 - k|` below a drawn `L2`, plus a
/// small square (polynomial) or `tanh` (saturated) term.
fn formula(rng: &mut SplitMix64, n: usize) -> (usize, Vec<String>, Vec<String>, f64) {
    let polynomial = rng.chance(0.6);
    let radius = if polynomial {
        tidy(rng.log_uniform(0.5, 3.0))
    } else {
        f64::INFINITY
    };
    let l1 = rng.log_uniform(0.5, 5.0);
    let linear = scaled(n, gaussian(rng, n), l1);
    let x = |j: usize| format!("x{}", j + 1);
    let f = (0..n)
        .map(|i| {
            let mut terms: Vec<(f64, String)> = (0..n).map(|j| (linear[i * n + j], x(j))).collect();
            let size = rng.uniform(0.05, 0.5) * l1;
            let (j, k) = (rng.below(n as u64) as usize, rng.below(n as u64) as usize);
            let sign = if rng.chance(0.5) { 1.0 } else { -1.0 };
            if polynomial {
                if rng.chance(0.5) {
                    terms.push((tidy(sign * size / radius), format!("{}*{}", x(j), x(k))));
                } else {
                    terms.push((tidy(sign * size / (radius * radius)), format!("{}^3", x(j))));
                }
            } else if rng.chance(0.5) {
                terms.push((tidy(sign * size), format!("sat({})", x(j))));
            } else {
                terms.push((tidy(sign * size), format!("sin({})", x(j))));
            }
            sum_of(&terms)
        })
        .collect();
    let l2 = rng.uniform(0.05, 0.8);
    let g = (0..n)
        .map(|i| {
            let k = tidy(1.0 - l2 * rng.uniform(-1.0, 1.0));
            let mut terms = vec![(-k, x(i))];
            if rng.chance(0.5) {
                let j = rng.below(n as u64) as usize;
                let size = rng.uniform(0.0, 0.1);
                if polynomial {
                    terms.push((tidy(size / radius), format!("{}^2", x(j))));
                } else {
                    terms.push((tidy(size), format!("tanh({})", x(j))));
                }
            }
            sum_of(&terms)
        })
        .collect();
    (n, f, g, radius)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_system_is_a_function_of_seed_and_index() {
        let both = [Family::Linear, Family::Formula];
        for index in 0..6 {
            let a = draw(4, index, &both, 10.0);
            let b = draw(4, index, &both, 10.0);
            assert_eq!((a.family, a.dim), (b.family, b.dim));
            assert_eq!(a.plant, b.plant);
        }
    }

    #[test]
    fn the_linear_family_has_l2_below_one_and_the_dimensions_drawn() {
        let mut dims = [0usize; MAX_PLANT_DIM + 1];
        for index in 0..200 {
            let s = draw(1, index, &[Family::Linear], 10.0);
            dims[s.dim] += 1;
            let c = s.plant.unwrap().constants();
            assert!(c.l2 < 1.0 && c.l1 > 0.0, "{index}: {c:?}");
        }
        assert!(dims[1..].iter().all(|&k| k > 0), "{dims:?}");
    }

    #[test]
    fn drawn_formulas_vanish_at_the_origin_and_are_certified() {
        // Seed 4's systems 2 to 4 are formula plants of dimensions 3, 2 and 1, cheap to certify
        // in a debug build (a 4-D polynomial plant takes seconds).
        let both = [Family::Linear, Family::Formula];
        let mut formulas = 0;
        for index in 0..6 {
            let s = draw(4, index, &both, 10.0);
            if s.family == Family::Formula {
                formulas += 1;
                assert!((1..=MAX_FORMULA_DIM).contains(&s.dim));
                let Ok(PlantSpec::Formula(spec)) = &s.plant else {
                    panic!("{index}: {:?}", s.plant.err());
                };
                assert!(spec.constants().l2 < 1.0, "{:?}", spec.g());
            }
        }
        assert_eq!(formulas, 3);
    }

    #[test]
    fn the_dimensions_drawn_are_cut_to_dims_and_the_full_range_draws_as_before() {
        let both = [Family::Linear, Family::Formula];
        let three = Some(Dims { min: 3, max: 3 });
        let everything = Some(Dims { min: 1, max: 8 });
        let certify = Certify {
            horizon: 10.0,
            boxes: DEFAULT_CERTIFY_BOXES,
        };
        for index in 0..40 {
            let s = draw_within(2, index, &[Family::Linear], three, certify);
            assert_eq!((s.dim, s.plant.unwrap().dim()), (3, 3));
            let (all, none) = (
                draw_within(2, index, &[Family::Linear], everything, certify),
                draw(2, index, &[Family::Linear], 10.0),
            );
            assert_eq!((all.dim, all.plant), (none.dim, none.plant));
        }
        let formula = draw_within(4, 2, &both, Some(Dims { min: 1, max: 2 }), certify);
        assert_eq!(formula.family, Family::Formula);
        assert!(formula.dim <= 2);
        assert_eq!(
            Dims::of(Some(Dims { min: 5, max: 8 }), Family::Formula),
            None
        );
        assert_eq!(Dims { min: 1, max: 3 }.label(), "1-3");
    }

    #[test]
    fn sums_are_written_with_their_signs() {
        let terms = [
            (0.5, "x1".to_string()),
            (-0.25, "x2".into()),
            (0.0, "x3".into()),
        ];
        assert_eq!(sum_of(&terms), "0.5*x1 - 0.25*x2");
        assert_eq!(sum_of(&[(-1.0, "x1".into())]), "-1*x1");
    }
}
