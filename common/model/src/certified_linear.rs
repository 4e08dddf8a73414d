//! Certified constants of the built-in linear family `x' = A x + B h(x)`, `dx = C(t) x` (the
//! paper's Section V example is its member [`LinearSpec::paper`]): rigorous, outward-rounded upper
//! bounds of `L1`, `mu` and `L2`, and lower bounds with their witnesses, by the method of
//! `../shared/notes/certify.md` ("The paper's example as a check").
//!
//! **The hull argument.** Each component of `h` is the saturation `q(z) = clamp(z, -1, 1)` or the
//! identity, so `h(x) = D(x) x` with `D(x) = diag(q(x_i) / x_i)` (1 where `x_i = 0`), each entry
//! in `[0, 1]`. Hence `f(x) = (A + B D(x)) x` with `A + B D(x)` in the convex hull of the `2^n`
//! vertex matrices `A + B D`, `D` diagonal with entries in `{0, 1}`:
//!
//! - `||f(x)|| <= ||A + B D(x)||_2 ||x||`, and the spectral norm is convex, so its maximum over
//!   the hull is at a vertex: `L1 <= max over vertices of ||A + B D||_2`. This is never above the
//!   paper's `||A|| + ||B||` (triangle inequality, `||B D|| <= ||B||`) and for the paper's example
//!   it is `6.4549` against `8.0099`.
//! - `<x, f(x)> = x' (A + B D(x)) x <= lambda_max(sym(A + B D(x))) ||x||^2`, and `lambda_max` of
//!   the symmetric part is convex in `D` too (the symmetric part is affine in `D`): `mu <= max over
//!   vertices of lambda_max((M + M') / 2)`, taken as `min(mu, L1)` and kept at least
//!   [`MU_FLOOR`] as a formula plant's is.
//! - With `h` the identity, `D = I`: the one matrix `A + B`, and the bound is `||A + B||` itself.
//! - `L2 <= ||I + C0|| + || |amplitudes| ||` for every `t`, the closed form's argument (see
//!   [`crate::plants`]), with each norm bounded rigorously.
//!
//! This is an argument on `f` itself, not the mean-value form on its Jacobian, and it needs no
//! branch and bound: `2^n` point matrices (256 for `n = 8`). Each norm is bounded by
//! etic-formula's proven bounds (an estimate checked by an interval Cholesky of `c^2 I - M' M`,
//! [`etic_formula::matrix`]), on the matrix scaled by a power of two so that entries of any
//! magnitude keep their squares finite; the entries `a_ij + b_ij` are intervals with outward
//! rounding. The bounds are exact up to the proof's margin (1e-12 relative).
//!
//! The lower bounds are of the constants themselves (`sup ||f(x)|| / ||x||`, ...): the plant is
//! written as formulas ([`as_formulas`]) and etic-formula's certifier samples it and climbs, on a
//! budget of a few boxes only (its own upper bound, by the same supremum, cannot be below the
//! vertex bound); its lower ends are enclosures, so they are lower bounds of the `f64` plant too.
//! They are computed only when a report asks for them ([`certificate`]): the role processes need
//! the upper bounds only.

use crate::formula_plant::MU_FLOOR;
use crate::linear_spec::{LinearSpec, PlantConstantsError};
use crate::model::PlantConstants;
use crate::norms::NormError;
use etic_formula::certify::{certify_one, Bound, Certificate, CertifyOptions, Quantity};
use etic_formula::interval::{mul_up, Interval};
use etic_formula::matrix::{
    point_lambda_max_estimate, point_norm_estimate, spectral_norm_upper, sym_lambda_max_upper,
};
use etic_formula::System;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The certified upper bounds, with what the report says of how they were found.
#[derive(Debug, Clone, PartialEq)]
pub struct Uppers {
    /// The constants the theorems use (`mu` as `min(mu, L1)`, at least [`MU_FLOOR`]).
    pub constants: PlantConstants,
    /// `max over vertices of ||A + B D||_2`, rounded up.
    pub l1: f64,
    /// `max over vertices of lambda_max(sym(A + B D))`, rounded up (may be negative).
    pub mu: f64,
    /// `||I + C0|| + || |amplitudes| ||`, rounded up.
    pub l2: f64,
    /// The vertex where `||A + B D||` is largest: `D`'s diagonal.
    pub l1_vertex: Vec<bool>,
    /// Its `||A + B D||` by an SVD (the Jacobian's supremum the bound is within 1e-12 of).
    pub l1_vertex_value: f64,
    /// The vertex where `lambda_max` is largest.
    pub mu_vertex: Vec<bool>,
    /// Its `lambda_max` by an eigen-solver.
    pub mu_vertex_value: f64,
    /// Vertices enumerated (`2^n` with saturation, 1 without).
    pub vertices: usize,
    /// Time the enumeration took.
    pub elapsed: Duration,
}

/// The certified constants of `spec`: the upper bounds, computed once per process for each spec.
pub fn certified(spec: &LinearSpec) -> Result<Arc<Uppers>, PlantConstantsError> {
    static DONE: Mutex<Vec<(LinearSpec, Arc<Uppers>)>> = Mutex::new(Vec::new());
    if let Some(u) = lookup(&DONE, spec) {
        return Ok(u);
    }
    let uppers = Arc::new(uppers_of(spec)?);
    keep(&DONE, spec.clone(), &uppers);
    Ok(uppers)
}

/// The certificate of `spec` for `t` in `[0, horizon]`: the upper bounds of [`certified`] with
/// lower bounds and witnesses found by sampling and local search; once per process for each.
pub fn certificate(
    spec: &LinearSpec,
    horizon: f64,
) -> Result<Arc<Certificate>, PlantConstantsError> {
    type Done = Mutex<Vec<((LinearSpec, u64), Arc<Certificate>)>>;
    static DONE: Done = Mutex::new(Vec::new());
    let key = (spec.clone(), horizon.to_bits());
    if let Some(c) = lookup(&DONE, &key) {
        return Ok(c);
    }
    let uppers = certified(spec)?;
    let certificate = Arc::new(with_lower_bounds(spec, &uppers, horizon));
    keep(&DONE, key, &certificate);
    Ok(certificate)
}

/// How many specs a cache keeps (a sweep's points share one plant).
const KEPT: usize = 8;

fn lookup<K: PartialEq, V>(cache: &Mutex<Vec<(K, Arc<V>)>>, key: &K) -> Option<Arc<V>> {
    let done = cache.lock().unwrap_or_else(|e| e.into_inner());
    done.iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| Arc::clone(v))
}

fn keep<K, V>(cache: &Mutex<Vec<(K, Arc<V>)>>, key: K, value: &Arc<V>) {
    let mut done = cache.lock().unwrap_or_else(|e| e.into_inner());
    if done.len() == KEPT {
        done.remove(0);
    }
    done.push((key, Arc::clone(value)));
}

/// The vertex matrices' bounds and the gain's.
fn uppers_of(spec: &LinearSpec) -> Result<Uppers, PlantConstantsError> {
    let started = Instant::now();
    let n = spec.dim;
    let overflow = |matrix: &'static str, entries: &[f64]| PlantConstantsError {
        matrix,
        source: NormError::Overflow {
            largest: largest(entries),
        },
    };
    let family = if spec.saturation { "a and b" } else { "a + b" };
    let both: Vec<f64> = spec.a.iter().chain(&spec.b).copied().collect();
    let scale = scale_of(&both);
    let vertices = vertices_of(spec);
    let (l1, mu) = largest_over(spec, &vertices, scale);
    let l1_upper = unscaled(l1.0, scale);
    let mu_upper = unscaled(mu.0, scale);
    if !(l1_upper.is_finite() && mu_upper.is_finite()) {
        return Err(overflow(family, &both));
    }
    let l2 = l2_upper(spec).ok_or_else(|| {
        let entries: Vec<f64> = spec.c.iter().flat_map(|e| [e.value, e.amplitude]).collect();
        overflow("c", &entries)
    })?;
    let point = |d: &[bool]| -> Vec<f64> {
        let m = vertex_matrix(spec, d, 1.0);
        m.iter().map(|e| e.mid()).collect()
    };
    let (l1_point, mu_point) = (point(&vertices[l1.1]), point(&vertices[mu.1]));
    let sym: Vec<f64> = (0..n * n)
        .map(|k| 0.5 * (mu_point[k] + mu_point[(k % n) * n + k / n]))
        .collect();
    Ok(Uppers {
        constants: PlantConstants {
            l1: l1_upper,
            l2,
            mu: mu_upper.min(l1_upper).max(MU_FLOOR),
            radius: f64::INFINITY,
        },
        l1: l1_upper,
        mu: mu_upper,
        l2,
        l1_vertex: vertices[l1.1].clone(),
        l1_vertex_value: point_norm_estimate(n, &l1_point),
        mu_vertex: vertices[mu.1].clone(),
        mu_vertex_value: point_lambda_max_estimate(n, &sym),
        vertices: vertices.len(),
        elapsed: started.elapsed(),
    })
}

/// The diagonals of the vertices `D`: all `2^n` of 0s and 1s with the saturation, the identity
/// without.
fn vertices_of(spec: &LinearSpec) -> Vec<Vec<bool>> {
    let n = spec.dim;
    if spec.saturation {
        (0..1usize << n)
            .map(|bits| (0..n).map(|j| bits >> j & 1 == 1).collect())
            .collect()
    } else {
        vec![vec![true; n]]
    }
}

/// The largest upper bound of `||A + B D||` and of `lambda_max(sym(A + B D))` over the vertices
/// (of the matrices divided by `scale`), each with the index of its vertex. A bound that came out
/// NaN counts as infinite: a vertex is never skipped for want of a number.
fn largest_over(
    spec: &LinearSpec,
    vertices: &[Vec<bool>],
    scale: f64,
) -> ((f64, usize), (f64, usize)) {
    let n = spec.dim;
    let sound = |v: f64| if v.is_nan() { f64::INFINITY } else { v };
    let mut l1 = (f64::NEG_INFINITY, 0);
    let mut mu = (f64::NEG_INFINITY, 0);
    for (k, d) in vertices.iter().enumerate() {
        let m = vertex_matrix(spec, d, scale);
        let norm = sound(spectral_norm_upper(n, &m)).min(sound(remainder_norm(n, &m)));
        let lambda = sound(sym_lambda_max_upper(n, &m));
        if norm > l1.0 {
            l1 = (norm, k);
        }
        if lambda > mu.0 {
            mu = (lambda, k);
        }
    }
    (l1, mu)
}

/// `(A + B D) / scale` as an interval matrix, row-major: `a_ij + b_ij` where `d_j` holds.
fn vertex_matrix(spec: &LinearSpec, d: &[bool], scale: f64) -> Vec<Interval> {
    let n = spec.dim;
    let scaled = |v: f64| scaled(v, scale);
    (0..n * n)
        .map(|k| {
            let a = scaled(spec.a[k]);
            if d[k % n] {
                a.plus(scaled(spec.b[k])).unwrap_or(Interval::ENTIRE)
            } else {
                a
            }
        })
        .collect()
}

/// `v / scale` enclosed (exact unless it underflows; `scale` is a power of two).
fn scaled(v: f64, scale: f64) -> Interval {
    Interval::point(v)
        .times(Interval::point(1.0 / scale))
        .unwrap_or(Interval::ENTIRE)
}

/// `bound * scale`, rounded up.
fn unscaled(bound: f64, scale: f64) -> f64 {
    mul_up(bound, scale)
}

/// A power of two near the largest entry's magnitude, between `2^-1000` and `2^1000` (so that its
/// reciprocal is exact too): dividing by it brings the entries to about 1, where `M' M` is finite.
fn scale_of(entries: &[f64]) -> f64 {
    let top = largest(entries);
    if top == 0.0 {
        return 1.0;
    }
    2f64.powi((top.log2().floor() as i32).clamp(-1000, 1000))
}

fn largest(entries: &[f64]) -> f64 {
    entries.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// `sqrt(||M||_1 ||M||_inf)` of the magnitudes, rounded up: sound for every matrix of `m`, and
/// exact where the Cholesky's margin is not (a matrix with one entry per row and column, as the
/// paper's gain amplitudes).
fn remainder_norm(n: usize, m: &[Interval]) -> f64 {
    let sum = |k: &mut dyn Iterator<Item = usize>| {
        k.fold(0.0, |acc, k| {
            etic_formula::interval::add_up(acc, m[k].mag())
        })
    };
    let row = (0..n)
        .map(|i| sum(&mut (0..n).map(|j| i * n + j)))
        .fold(0.0, f64::max);
    let col = (0..n)
        .map(|j| sum(&mut (0..n).map(|i| i * n + j)))
        .fold(0.0, f64::max);
    Interval::point(mul_up(row, col))
        .sqrt()
        .map_or(f64::INFINITY, |s| s.hi)
}

/// `||I + C0|| + || |amplitudes| ||`, rounded up; `None` if it is not finite.
fn l2_upper(spec: &LinearSpec) -> Option<f64> {
    let n = spec.dim;
    let entries: Vec<f64> = spec.c.iter().flat_map(|e| [e.value, e.amplitude]).collect();
    let scale = scale_of(&entries);
    let constant: Vec<Interval> = (0..n * n)
        .map(|k| {
            let v = scaled(spec.c[k].value, scale);
            if k % (n + 1) == 0 {
                v.plus(scaled(1.0, scale)).unwrap_or(Interval::ENTIRE)
            } else {
                v
            }
        })
        .collect();
    let amplitudes: Vec<Interval> = spec
        .c
        .iter()
        .map(|e| scaled(e.amplitude.abs(), scale))
        .collect();
    let sound = |v: f64| if v.is_nan() { f64::INFINITY } else { v };
    let norm = |m: &[Interval]| sound(spectral_norm_upper(n, m)).min(sound(remainder_norm(n, m)));
    let sum = etic_formula::interval::add_up(norm(&constant), norm(&amplitudes));
    Some(unscaled(sum, scale)).filter(|v| v.is_finite())
}

/// `f` and `g` of `spec` as etic-formula's formulas: `f_i = sum_j a_ij x_j + b_ij h(x_j)`,
/// `g_i = sum_j (value + amplitude sin(omega t + phase)) x_j`, each number in its shortest form
/// that reads back to the same `f64`.
pub fn as_formulas(spec: &LinearSpec) -> (Vec<String>, Vec<String>) {
    let n = spec.dim;
    let h = |j: usize| {
        if spec.saturation {
            format!("sat(x{j})")
        } else {
            format!("x{j}")
        }
    };
    let sum = |terms: Vec<String>| {
        if terms.is_empty() {
            "0".to_string()
        } else {
            terms.join(" + ")
        }
    };
    let f = (0..n)
        .map(|i| {
            let mut terms = Vec::new();
            for j in 0..n {
                let (a, b) = (spec.a[i * n + j], spec.b[i * n + j]);
                if a != 0.0 {
                    terms.push(format!("({a:?})*x{}", j + 1));
                }
                if b != 0.0 {
                    terms.push(format!("({b:?})*{}", h(j + 1)));
                }
            }
            sum(terms)
        })
        .collect();
    let g = (0..n)
        .map(|i| {
            let terms = (0..n)
                .filter_map(|j| {
                    let e = spec.c[i * n + j];
                    let x = format!("x{}", j + 1);
                    match (e.value != 0.0, e.amplitude != 0.0) {
                        (_, true) => Some(format!(
                            "({:?} + ({:?})*sin(({:?})*t + ({:?})))*{x}",
                            e.value, e.amplitude, e.omega, e.phase
                        )),
                        (true, false) => Some(format!("({:?})*{x}", e.value)),
                        (false, false) => None,
                    }
                })
                .collect();
            sum(terms)
        })
        .collect();
    (f, g)
}

/// The lower-bound search's budget: samples and hill climbing, and a few boxes (the bound they
/// would give is the vertex bound's at best).
fn lower_options(horizon: f64) -> CertifyOptions {
    CertifyOptions {
        radius: f64::INFINITY,
        horizon,
        max_boxes: 16,
        max_time: Duration::from_secs(30),
        ..CertifyOptions::default()
    }
}

/// The certificate: [`Uppers`] as the upper bounds, the formula certifier's lower bounds.
fn with_lower_bounds(spec: &LinearSpec, uppers: &Uppers, horizon: f64) -> Certificate {
    let (f, g) = as_formulas(spec);
    let system = System::parse(&f, &g).ok();
    let options = lower_options(horizon);
    let bound = |quantity: Quantity, upper: f64, supremum: f64| {
        let started = Instant::now();
        let found = system
            .as_ref()
            .and_then(|s| certify_one(s, quantity, &options).ok());
        let (lower, witness_x, witness_t) = match found {
            Some(b) => (b.lower.min(upper), b.witness_x, b.witness_t),
            // Written as formulas, the plant always parses and is bounded on R^n; were it not,
            // the lower bound would say nothing rather than something false.
            None => (f64::NEG_INFINITY, vec![0.0; spec.dim], 0.0),
        };
        Bound {
            quantity,
            lower,
            upper,
            witness_x,
            witness_t,
            jacobian_lower: supremum,
            converged: true,
            boxes: if quantity == Quantity::L2 {
                1
            } else {
                uppers.vertices
            },
            // The search's time, and for L1 and mu the enumeration's, which bounded both at once.
            elapsed: started.elapsed()
                + if quantity == Quantity::L2 {
                    Duration::ZERO
                } else {
                    uppers.elapsed
                },
            shell_radius: None,
        }
    };
    Certificate {
        l1: bound(Quantity::L1, uppers.l1, uppers.l1_vertex_value),
        mu: bound(Quantity::Mu, uppers.mu, uppers.mu_vertex_value),
        l2: bound(Quantity::L2, uppers.l2, uppers.l2),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plants::{GainEntry, PlantSpec};

    /// A seeded generator (SplitMix64), so failures reproduce.
    struct Rng(u64);

    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }

        fn symmetric(&mut self, scale: f64) -> f64 {
            (2.0 * self.unit() - 1.0) * scale
        }
    }

    fn random_spec(rng: &mut Rng, dim: usize, saturation: bool) -> LinearSpec {
        let mut m = |s: f64| -> Vec<f64> { (0..dim * dim).map(|_| rng.symmetric(s)).collect() };
        let (a, b) = (m(2.0), m(4.0));
        let c = (0..dim * dim)
            .map(|k| GainEntry {
                value: if k % (dim + 1) == 0 { -0.9 } else { 0.0 },
                amplitude: if k % 3 == 0 { 0.1 } else { 0.0 },
                omega: 1.0 + k as f64,
                phase: 0.3 * k as f64,
            })
            .collect();
        LinearSpec {
            dim,
            a,
            b,
            saturation,
            c,
        }
    }

    fn flow(spec: &LinearSpec, x: &[f64]) -> Vec<f64> {
        let n = spec.dim;
        let h = |z: f64| {
            if spec.saturation {
                z.clamp(-1.0, 1.0)
            } else {
                z
            }
        };
        (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| spec.a[i * n + j] * x[j] + spec.b[i * n + j] * h(x[j]))
                    .sum()
            })
            .collect()
    }

    #[test]
    fn the_papers_example_certifies_the_hull_values() {
        let u = certified(&LinearSpec::paper()).unwrap();
        // certify.md: 6.4549 at D = diag(1, 1, 0), mu 4.677; the paper's ||A|| + ||B|| is 8.0099.
        assert!(u.l1 >= 6.4549036 && u.l1 <= 6.4549037, "{}", u.l1);
        assert_eq!(u.l1_vertex, [true, true, false]);
        assert!(u.l1 >= u.l1_vertex_value && u.l1 <= u.l1_vertex_value * (1.0 + 1e-11));
        assert!((u.mu - 4.6768523).abs() < 1e-6, "{}", u.mu);
        assert!(u.l2 >= 0.4 && u.l2 <= 0.4 * (1.0 + 1e-15), "{}", u.l2);
        assert_eq!(u.vertices, 8);
        let c = certificate(&LinearSpec::paper(), 10.0).unwrap();
        // Near the origin f = (A + B) x: the lower bound reaches ||A + B|| = 6.3985.
        assert!(c.l1.lower > 6.398 && c.l1.lower <= c.l1.upper, "{}", c.l1);
        assert!(c.mu.lower > 4.6 && c.mu.lower <= c.mu.upper, "{}", c.mu);
        assert!(c.l2.lower > 0.3999 && c.l2.lower <= c.l2.upper, "{}", c.l2);
    }

    #[test]
    fn random_linear_plants_never_exceed_their_certified_bounds() {
        let mut rng = Rng(0xce27_1f1e);
        for dim in 1..=8 {
            for saturation in [false, true] {
                let spec = random_spec(&mut rng, dim, saturation);
                let u = certified(&spec).unwrap();
                let paper = PlantSpec::Linear(spec.clone()).paper_constants().unwrap();
                // Never worse than the paper's closed form beyond the proof's margin.
                assert!(
                    u.l1 <= paper.l1 * (1.0 + 1e-11),
                    "dim {dim}: {} > {}",
                    u.l1,
                    paper.l1
                );
                for k in 0..1000 {
                    // Radii over decades: inside the linear zone, across the kinks, saturated.
                    let r = 10f64.powf(rng.symmetric(3.0));
                    let x: Vec<f64> = (0..dim).map(|_| rng.symmetric(r)).collect();
                    let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
                    let fx = flow(&spec, &x);
                    let ratio = fx.iter().map(|v| v * v).sum::<f64>().sqrt() / norm;
                    let inner = x.iter().zip(&fx).map(|(a, b)| a * b).sum::<f64>() / norm / norm;
                    let slack = 1.0 + 1e-12;
                    assert!(
                        ratio <= u.l1 * slack,
                        "dim {dim} point {k}: {ratio} > {}",
                        u.l1
                    );
                    assert!(
                        inner <= u.mu.abs() * 1e-12 + u.mu,
                        "dim {dim} point {k}: {inner}"
                    );
                }
                if !saturation {
                    let sum: Vec<f64> = spec.a.iter().zip(&spec.b).map(|(a, b)| a + b).collect();
                    let exact = point_norm_estimate(dim, &sum);
                    assert!(u.l1 >= exact && u.l1 <= exact * (1.0 + 1e-11), "dim {dim}");
                }
            }
        }
    }

    #[test]
    fn the_lower_bounds_are_below_the_upper_and_found_in_eight_dimensions() {
        let mut rng = Rng(7);
        let spec = random_spec(&mut rng, 8, true);
        let c = certificate(&spec, 5.0).unwrap();
        for b in [&c.l1, &c.mu, &c.l2] {
            assert!(b.lower.is_finite() && b.lower <= b.upper, "{b}");
            assert_eq!(b.witness_x.len(), 8);
        }
        assert_eq!(c.l1.boxes, 256);
    }

    #[test]
    fn huge_entries_are_scaled_not_overflowed() {
        let mut spec = LinearSpec::paper();
        spec.a[0] = 1e155;
        let u = certified(&spec).unwrap();
        assert!(u.l1 >= 1e155 && u.l1 <= 1e155 * (1.0 + 1e-9), "{}", u.l1);
        spec.a[0] = f64::MAX;
        spec.b[0] = f64::MAX;
        assert_eq!(certified(&spec).unwrap_err().matrix, "a and b");
    }
}
