//! The plants a scenario can name, chosen at run time: the paper's Section V example, the family
//! `x' = A x + B h(x)`, `dx = C(t) x` of any dimension up to [`MAX_PLANT_DIM`] with `L1`, `L2` and
//! `mu` computed from the matrices, the two scalar examples of the paper's remark on `R`, and
//! plants written as formulas with certified constants ([`FormulaSpec`]). Each built-in plant has
//! two sets of constants ([`ConstantSet`]): etic's certified ones ([`crate::certified_linear`]),
//! which the theorems use by default, and the paper's closed forms, kept to reproduce its numbers.
//! [`with_plant!`](crate::with_plant) turns a [`PlantSpec`] into a concrete [`Plant`] of its
//! dimension for code that is generic over both.

pub use crate::formula_plant::{FormulaPlant, FormulaPlantError, FormulaSpec};
use crate::model::{PaperExample, Plant, PlantConstants, State};
use crate::norms::{largest_entry, spectral_norm_of, sum_of_norms, NormError};
use nalgebra::SMatrix;

pub use crate::linear_spec::{GainEntry, LinearSpec, PlantConstantsError};

/// The largest state dimension etic runs; the wire format's fixed arrays are sized by it.
pub const MAX_PLANT_DIM: usize = 8;

/// Which constants the theorems are evaluated with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ConstantSet {
    /// etic's certified upper bounds: for the linear family and the paper's example the hull of
    /// the vertex matrices `A + B D` ([`crate::certified_linear`]); a formula plant's certificate.
    #[default]
    Certified,
    /// The paper's closed forms (`L1 = ||A|| + ||B||`, `mu = L1`, floating-point norms), kept for
    /// reproducing its numbers. A formula plant has none.
    Paper,
}

impl ConstantSet {
    /// The name in files, flags and reports: `certified` or `paper`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Certified => "certified",
            Self::Paper => "paper",
        }
    }

    /// The set named `name`, if it is one.
    pub fn named(name: &str) -> Option<Self> {
        match name {
            "certified" => Some(Self::Certified),
            "paper" => Some(Self::Paper),
            _ => None,
        }
    }
}

/// A plant a scenario names.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantSpec {
    /// The paper's Section V example.
    Paper,
    /// A user's plant of the linear-with-saturation family.
    Linear(LinearSpec),
    /// The remark's `f(x) = g(x) = x^3` on `B(R)`: `L1 = L2 = R^2` (only locally Lipschitz, finite
    /// escape time without impulses, so `R` and `eps1` bind).
    Cubic {
        /// Radius of the ball on which the assumptions are taken.
        radius: f64,
    },
    /// The remark's `f(x) = c x`, `g(x) = x^{3/2}` (odd extension) on `B(R)`: `L1 = c`,
    /// `L2 = sqrt(R)`.
    PowerImpulse {
        /// The growth rate `c > 0`.
        c: f64,
        /// Radius of the ball.
        radius: f64,
    },
    /// A plant written as formulas, its constants certified once when it was made.
    Formula(FormulaSpec),
}

impl PlantSpec {
    /// The state dimension.
    pub fn dim(&self) -> usize {
        match self {
            Self::Paper => 3,
            Self::Linear(l) => l.dim,
            Self::Cubic { .. } | Self::PowerImpulse { .. } => 1,
            Self::Formula(f) => f.dim(),
        }
    }

    /// The name in reports.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Paper => "paper-example",
            Self::Linear(_) => "linear",
            Self::Cubic { .. } => "cubic",
            Self::PowerImpulse { .. } => "power-impulse",
            Self::Formula(_) => "formula",
        }
    }

    /// The Lyapunov function `V(x)` of the plant: `||x||`, or a formula plant's `||S x||` with
    /// `P = S'S` (`V = sqrt(x' P x)`), as its [`Plant::lyapunov`] computes it.
    pub fn lyapunov(&self, x: &[f64]) -> f64 {
        match self {
            Self::Formula(f) => f.lyapunov(x),
            _ => x.iter().map(|v| v * v).sum::<f64>().sqrt(),
        }
    }

    /// The certified constants (the default set), computed from the plant's definition. A plant
    /// whose constants are not finite (see [`Self::try_constants`]) is refused by scenario
    /// validation; should an unchecked one get here, its constants are NaN, for which no condition
    /// of any theorem holds.
    pub fn constants(&self) -> PlantConstants {
        self.constants_for(ConstantSet::Certified)
    }

    /// The constants of `set`; for a formula plant, which has only certified ones, those.
    pub fn constants_for(&self, set: ConstantSet) -> PlantConstants {
        let nan = PlantConstants {
            l1: f64::NAN,
            l2: f64::NAN,
            mu: f64::NAN,
            radius: f64::NAN,
        };
        match set {
            ConstantSet::Certified => self.try_constants().unwrap_or(nan),
            ConstantSet::Paper => match self.try_paper_constants() {
                Ok(Some(c)) => c,
                Ok(None) => self.constants(),
                Err(_) => nan,
            },
        }
    }

    /// The paper's closed-form constants, or `None` for a formula plant (it has only certified
    /// ones). For the cubic and power-impulse examples they are the certified ones: their closed
    /// forms are the exact suprema.
    pub fn paper_constants(&self) -> Option<PlantConstants> {
        self.try_paper_constants().ok().flatten()
    }

    /// The certified constants, or which matrix makes them not finite. The paper's closed forms
    /// are checked too, so that a plant refused by neither set has both to show.
    pub fn try_constants(&self) -> Result<PlantConstants, PlantConstantsError> {
        self.try_paper_constants()?;
        match self {
            Self::Paper => Ok(crate::certified_linear::certified(&LinearSpec::paper())?.constants),
            Self::Linear(l) => Ok(crate::certified_linear::certified(l)?.constants),
            Self::Formula(f) => Ok(f.constants()),
            Self::Cubic { .. } | Self::PowerImpulse { .. } => {
                Ok(self.try_paper_constants()?.unwrap_or(PlantConstants {
                    l1: f64::NAN,
                    l2: f64::NAN,
                    mu: f64::NAN,
                    radius: f64::NAN,
                }))
            }
        }
    }

    /// The paper's closed-form constants (`None` for a formula plant), or which matrix makes
    /// them not finite.
    pub fn try_paper_constants(&self) -> Result<Option<PlantConstants>, PlantConstantsError> {
        let c = match self {
            Self::Paper => PaperExample::new().constants(),
            Self::Linear(l) => linear_constants(l)?,
            // Assumption II.1 bounds ||x + g(x)||: |x + x^3| <= (1 + R^2)|x| on B(R).
            Self::Cubic { radius } => PlantConstants {
                l1: radius * radius,
                l2: 1.0 + radius * radius,
                mu: radius * radius,
                radius: *radius,
            },
            // |x + x^{3/2}| <= (1 + sqrt(R))|x| on B(R).
            Self::PowerImpulse { c, radius } => PlantConstants {
                l1: *c,
                l2: 1.0 + radius.sqrt(),
                mu: *c,
                radius: *radius,
            },
            Self::Formula(_) => return Ok(None),
        };
        // The cubic example squares its radius: R^2 overflows for R above about 1.3e154.
        match self {
            Self::Cubic { radius } if !(c.l1.is_finite() && c.l2.is_finite()) => {
                Err(PlantConstantsError {
                    matrix: "radius",
                    source: NormError::RadiusTooLarge(*radius),
                })
            }
            _ => Ok(Some(c)),
        }
    }

    /// What the report should say about this plant's constants, if anything.
    pub fn note(&self) -> Option<String> {
        let (paper, ours, formula) = match self {
            Self::Cubic { radius } => (radius * radius, 1.0 + radius * radius, "R^2"),
            Self::PowerImpulse { radius, .. } => (radius.sqrt(), 1.0 + radius.sqrt(), "sqrt(R)"),
            _ => return None,
        };
        Some(format!(
            "the paper's remark on R takes L2 = {formula} = {paper:.6}, a bound on ||g(x)||; \
             Assumption II.1 bounds ||x + g(x)||, so etic uses L2 = 1 + {formula} = {ours:.6}. \
             With L2 > 1, rho > 1 and no delay is admissible for this impulse; what the remark is \
             about shows in eps1 = ln(R/a)/mu and inequality1, the two conditions that depend on R"
        ))
    }
}

fn linear_constants(l: &LinearSpec) -> Result<PlantConstants, PlantConstantsError> {
    let n = l.dim;
    let named = |matrix: &'static str| move |source| PlantConstantsError { matrix, source };
    // ||h(x)|| <= ||x|| for the saturation, so ||f(x)|| <= (||A|| + ||B||) ||x||; with h the
    // identity f is linear and ||A + B|| is the exact bound.
    let l1 = if l.saturation {
        let a = spectral_norm_of(n, &l.a).map_err(named("a"))?;
        let b = spectral_norm_of(n, &l.b).map_err(named("b"))?;
        let largest = largest_entry(&l.a).max(largest_entry(&l.b));
        sum_of_norms(a, b, largest).map_err(named("a and b"))?
    } else {
        let sum: Vec<f64> = l.a.iter().zip(&l.b).map(|(a, b)| a + b).collect();
        spectral_norm_of(n, &sum).map_err(named("a + b"))?
    };
    // L2 bounds sup_t ||I + C(t)||. With C(t) = C0 + S(t), |S(t)_ij| <= |amplitude_ij|, and the
    // spectral norm is monotone in the entries' magnitudes, so ||I + C0|| + || |amplitudes| || is
    // a bound that holds for every t and every mix of frequencies (a grid of times can miss the
    // peak when frequencies alias). It is exact when the sinusoids can all peak at once, as in
    // the paper's example (0.4).
    let mut constant: Vec<f64> = l.c.iter().map(|e| e.value).collect();
    for i in 0..n {
        constant[i * n + i] += 1.0;
    }
    let amplitudes: Vec<f64> = l.c.iter().map(|e| e.amplitude.abs()).collect();
    let l2 = sum_of_norms(
        spectral_norm_of(n, &constant).map_err(named("c"))?,
        spectral_norm_of(n, &amplitudes).map_err(named("c"))?,
        largest_entry(&constant).max(largest_entry(&amplitudes)),
    )
    .map_err(named("c"))?;
    Ok(PlantConstants {
        l1,
        l2,
        // D+V <= ||f(x)|| for V = ||x||, as the paper takes it.
        mu: l1,
        radius: f64::INFINITY,
    })
}

/// A [`LinearSpec`] as a plant of dimension `N`.
#[derive(Debug, Clone)]
pub struct LinearPlant<const N: usize> {
    a: SMatrix<f64, N, N>,
    b: SMatrix<f64, N, N>,
    saturation: bool,
    c: Vec<GainEntry>,
    constants: PlantConstants,
}

impl<const N: usize> LinearPlant<N> {
    /// The plant of `spec`, whose dimension must be `N`.
    pub fn new(spec: &LinearSpec) -> Self {
        debug_assert_eq!(spec.dim, N);
        Self {
            a: SMatrix::from_row_slice(&spec.a),
            b: SMatrix::from_row_slice(&spec.b),
            saturation: spec.saturation,
            c: spec.c.clone(),
            constants: PlantSpec::Linear(spec.clone()).constants(),
        }
    }
}

impl<const N: usize> Plant<N> for LinearPlant<N> {
    fn name(&self) -> &'static str {
        "linear"
    }

    fn flow(&self, x: &State<N>, dx: &mut State<N>) {
        if self.saturation {
            *dx = self.a * x + self.b * x.map(|z| z.clamp(-1.0, 1.0));
        } else {
            *dx = self.a * x + self.b * x;
        }
    }

    fn impulse(&self, t_event: f64, x: &State<N>) -> State<N> {
        let c = SMatrix::<f64, N, N>::from_fn(|i, j| self.c[i * N + j].at(t_event));
        c * x
    }

    fn constants(&self) -> PlantConstants {
        self.constants
    }
}

/// `f(x) = g(x) = x^3`.
#[derive(Debug, Clone)]
pub struct CubicPlant {
    constants: PlantConstants,
}

impl CubicPlant {
    /// The plant on `B(radius)`.
    pub fn new(radius: f64) -> Self {
        Self {
            constants: PlantSpec::Cubic { radius }.constants(),
        }
    }
}

impl Plant<1> for CubicPlant {
    fn name(&self) -> &'static str {
        "cubic"
    }

    fn flow(&self, x: &State<1>, dx: &mut State<1>) {
        dx[0] = x[0].powi(3);
    }

    fn impulse(&self, _t_event: f64, x: &State<1>) -> State<1> {
        State::<1>::new(x[0].powi(3))
    }

    fn constants(&self) -> PlantConstants {
        self.constants
    }
}

/// `f(x) = c x`, `g(x) = sign(x) |x|^{3/2}`.
#[derive(Debug, Clone)]
pub struct PowerImpulsePlant {
    c: f64,
    constants: PlantConstants,
}

impl PowerImpulsePlant {
    /// The plant with growth `c` on `B(radius)`.
    pub fn new(c: f64, radius: f64) -> Self {
        Self {
            c,
            constants: PlantSpec::PowerImpulse { c, radius }.constants(),
        }
    }
}

impl Plant<1> for PowerImpulsePlant {
    fn name(&self) -> &'static str {
        "power-impulse"
    }

    fn flow(&self, x: &State<1>, dx: &mut State<1>) {
        dx[0] = self.c * x[0];
    }

    fn impulse(&self, _t_event: f64, x: &State<1>) -> State<1> {
        State::<1>::new(x[0].signum() * x[0].abs().powf(1.5))
    }

    fn constants(&self) -> PlantConstants {
        self.constants
    }
}

/// Runs `$body` with `$plant` bound to the concrete plant of `$spec` and `$n` to its dimension
/// (a `const usize`), so code generic over `P: Plant<N>` and `const N` runs any scenario's plant.
#[macro_export]
macro_rules! with_plant {
    ($spec:expr, |$plant:ident, $n:ident| $body:expr) => {{
        use $crate::plants::{CubicPlant, FormulaPlant, LinearPlant, PlantSpec, PowerImpulsePlant};
        match $spec {
            PlantSpec::Paper => {
                const $n: usize = 3;
                let $plant = $crate::PaperExample::new();
                $body
            }
            PlantSpec::Cubic { radius } => {
                const $n: usize = 1;
                let $plant = CubicPlant::new(*radius);
                $body
            }
            PlantSpec::PowerImpulse { c, radius } => {
                const $n: usize = 1;
                let $plant = PowerImpulsePlant::new(*c, *radius);
                $body
            }
            PlantSpec::Linear(spec) => match spec.dim {
                1 => {
                    const $n: usize = 1;
                    let $plant = LinearPlant::<1>::new(spec);
                    $body
                }
                2 => {
                    const $n: usize = 2;
                    let $plant = LinearPlant::<2>::new(spec);
                    $body
                }
                3 => {
                    const $n: usize = 3;
                    let $plant = LinearPlant::<3>::new(spec);
                    $body
                }
                4 => {
                    const $n: usize = 4;
                    let $plant = LinearPlant::<4>::new(spec);
                    $body
                }
                5 => {
                    const $n: usize = 5;
                    let $plant = LinearPlant::<5>::new(spec);
                    $body
                }
                6 => {
                    const $n: usize = 6;
                    let $plant = LinearPlant::<6>::new(spec);
                    $body
                }
                7 => {
                    const $n: usize = 7;
                    let $plant = LinearPlant::<7>::new(spec);
                    $body
                }
                _ => {
                    // Scenario validation admits 1..=MAX_PLANT_DIM only.
                    const $n: usize = 8;
                    let $plant = LinearPlant::<8>::new(spec);
                    $body
                }
            },
            PlantSpec::Formula(spec) => match spec.dim() {
                1 => {
                    const $n: usize = 1;
                    let $plant = FormulaPlant::<1>::new(spec);
                    $body
                }
                2 => {
                    const $n: usize = 2;
                    let $plant = FormulaPlant::<2>::new(spec);
                    $body
                }
                3 => {
                    const $n: usize = 3;
                    let $plant = FormulaPlant::<3>::new(spec);
                    $body
                }
                4 => {
                    const $n: usize = 4;
                    let $plant = FormulaPlant::<4>::new(spec);
                    $body
                }
                5 => {
                    const $n: usize = 5;
                    let $plant = FormulaPlant::<5>::new(spec);
                    $body
                }
                6 => {
                    const $n: usize = 6;
                    let $plant = FormulaPlant::<6>::new(spec);
                    $body
                }
                7 => {
                    const $n: usize = 7;
                    let $plant = FormulaPlant::<7>::new(spec);
                    $body
                }
                _ => {
                    // etic_formula admits 1..=MAX_DIMENSION (= MAX_PLANT_DIM) only.
                    const $n: usize = 8;
                    let $plant = FormulaPlant::<8>::new(spec);
                    $body
                }
            },
        }
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The paper's example written as a user's linear plant.
    pub fn paper_as_linear() -> LinearSpec {
        LinearSpec::paper()
    }

    #[test]
    fn the_paper_as_a_linear_plant_has_the_papers_constants() {
        let spec = PlantSpec::Linear(paper_as_linear());
        let c = spec.paper_constants().unwrap();
        let paper = PaperExample::new().constants();
        assert!((c.l1 - paper.l1).abs() < 1e-12, "L1 {}", c.l1);
        assert!((c.l2 - 0.4).abs() < 1e-12, "L2 {}", c.l2);
        assert_eq!(c.mu, c.l1);
        assert!(c.radius.is_infinite());
        // The certified set is the paper's example's, built-in or written as a linear plant.
        assert_eq!(spec.constants(), PlantSpec::Paper.constants());
        assert_eq!(spec.constants_for(ConstantSet::Paper), c);
        assert!(spec.constants().l1 < 6.46 && spec.constants().mu < 4.68);
    }

    #[test]
    fn the_paper_as_a_linear_plant_flows_and_jumps_like_the_paper() {
        let linear = LinearPlant::<3>::new(&paper_as_linear());
        let paper = PaperExample::new();
        let x = State::<3>::new(0.7, -1.4, 2.1);
        let (mut a, mut b) = (State::<3>::zeros(), State::<3>::zeros());
        linear.flow(&x, &mut a);
        paper.flow(&x, &mut b);
        assert!((a - b).norm() < 1e-14);
        for t in [0.0, 0.3, 1.7, 5.5] {
            let d = linear.impulse(t, &x) - paper.impulse(t, &x);
            assert!(d.norm() < 1e-14, "t = {t}");
        }
    }

    #[test]
    fn l2_bounds_every_time_even_when_frequencies_alias() {
        let spec = LinearSpec {
            dim: 2,
            a: vec![0.0; 4],
            b: vec![0.0; 4],
            saturation: false,
            c: vec![
                GainEntry {
                    value: -1.0,
                    amplitude: 0.5,
                    omega: 1.0,
                    phase: 0.0,
                },
                GainEntry {
                    value: 0.0,
                    amplitude: 0.5,
                    omega: 2048.0,
                    phase: 0.0,
                },
                GainEntry::default(),
                GainEntry {
                    value: -1.0,
                    ..Default::default()
                },
            ],
        };
        let l2 = PlantSpec::Linear(spec.clone()).constants().l2;
        // Sample densely: no time exceeds the bound.
        for i in 0..200_000 {
            let t = i as f64 * 1e-4;
            let mut m: Vec<f64> = spec.c.iter().map(|e| e.at(t)).collect();
            m[0] += 1.0;
            m[3] += 1.0;
            assert!(spectral_norm_of(2, &m).unwrap() <= l2 + 1e-12, "t = {t}");
        }
        assert!(l2 >= 0.7, "{l2}");
    }

    #[test]
    fn a_plant_whose_constants_overflow_names_its_matrix() {
        let mut spec = paper_as_linear();
        spec.a[0] = 1e155;
        let c = PlantSpec::Linear(spec.clone()).try_constants().unwrap();
        assert!(c.l1 >= 1e155 && c.l1.is_finite(), "{c:?}");
        spec.a[0] = f64::MAX;
        spec.b[0] = f64::MAX;
        let e = PlantSpec::Linear(spec.clone()).try_constants().unwrap_err();
        assert_eq!(e.matrix, "a and b", "{e}");
        spec.saturation = false;
        let e = PlantSpec::Linear(spec).try_constants().unwrap_err();
        assert_eq!(e.matrix, "a + b", "{e}");
        assert!(e.to_string().contains("finite"), "{e}");
        let e = PlantSpec::Cubic { radius: 1e200 }
            .try_constants()
            .unwrap_err();
        assert_eq!(e.matrix, "radius");
        // Unchecked, such a plant's constants are NaN: no condition holds for them.
        assert!(PlantSpec::Cubic { radius: 1e200 }.constants().l1.is_nan());
    }

    #[test]
    fn the_scalar_examples_have_the_remarks_constants() {
        let c = PlantSpec::Cubic { radius: 0.5 }.constants();
        assert_eq!((c.l1, c.l2, c.mu, c.radius), (0.25, 1.25, 0.25, 0.5));
        let c = PlantSpec::PowerImpulse {
            c: 2.0,
            radius: 0.04,
        }
        .constants();
        assert_eq!((c.l1, c.l2, c.mu), (2.0, 1.2, 2.0));
        assert!(PlantSpec::Cubic { radius: 0.5 }
            .note()
            .unwrap()
            .contains("L2 = R^2 = 0.250000"));
        let p = PowerImpulsePlant::new(2.0, 0.04);
        assert_eq!(p.impulse(0.0, &State::<1>::new(-0.04))[0], -0.008);
    }

    #[test]
    fn with_plant_gives_each_spec_its_dimension() {
        fn dim_of<P: Plant<N>, const N: usize>(_: &P) -> usize {
            N
        }
        for (spec, dim) in [
            (PlantSpec::Paper, 3),
            (PlantSpec::Cubic { radius: 1.0 }, 1),
            (PlantSpec::Linear(paper_as_linear()), 3),
        ] {
            let got = crate::with_plant!(&spec, |plant, N| dim_of::<_, N>(&plant));
            assert_eq!(got, dim);
            assert_eq!(spec.dim(), dim);
        }
    }
}
