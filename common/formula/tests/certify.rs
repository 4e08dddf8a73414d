//! The certifier from outside: the paper's example reaches its vertex values, no sampled point
//! exceeds a certified bound, linear systems' exact constants lie in their intervals, and every
//! refusal names what it refuses.

use std::time::Duration;

use etic_formula::certify::{
    certify, certify_one, certify_one_with_progress, ratio_at, Bound, Certificate, CertifyError,
    CertifyOptions, Quantity,
};
use etic_formula::{Component, DomainError, System};
use nalgebra::DMatrix;

/// xorshift64*, the tests' own randomness (not the certifier's).
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.unit().max(1e-300), self.unit());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

const B: [[f64; 3]; 3] = [[1.25, -3.2, -3.2], [-3.2, 1.1, -4.4], [-3.2, 4.4, 1.0]];

/// The paper's example, `x' = -x + B sat(x)`, impulse `C(t) x`, as formulas.
fn paper() -> System {
    let f: Vec<String> = (0..3)
        .map(|i| {
            format!(
                "-x{} + {}*sat(x1) + {}*sat(x2) + {}*sat(x3)",
                i + 1,
                B[i][0],
                B[i][1],
                B[i][2]
            )
        })
        .collect();
    let g = [
        "-x1 - 0.4*cos(pi*t)*x3",
        "-(1 + 0.4*sin(pi*t))*x2",
        "-0.4*sin(2*t)*x1 - x3",
    ]
    .map(String::from);
    System::parse(&f, &g).unwrap()
}

/// The largest `||A + B D||_2` and `lambda_max` of its symmetric part over the 8 vertices
/// `D = diag(0 or 1)`: the sup of the Jacobian's norm (convex, so at a vertex), computed apart.
fn paper_vertex_values() -> (f64, f64) {
    let mut worst = (0.0f64, f64::NEG_INFINITY);
    for mask in 0..8 {
        let m = DMatrix::from_fn(3, 3, |i, j| {
            let d = f64::from(u8::from(mask >> j & 1 == 1));
            B[i][j] * d - f64::from(u8::from(i == j))
        });
        let s = (&m + m.transpose()) * 0.5;
        worst.0 = worst.0.max(m.singular_values().max());
        worst.1 = worst.1.max(s.symmetric_eigenvalues().max());
    }
    worst
}

fn lorenz() -> System {
    System::parse(
        &["10*(x2 - x1)", "x1*(28 - x3) - x2", "x1*x2 - 8/3*x3"],
        &["-(0.9 + 0.05*sin(t))*x1", "-0.9*x2", "-0.9*x3"],
    )
    .unwrap()
}

fn pendulum() -> System {
    System::parse(&["x2", "-9.81*sin(x1) - 0.5*x2"], &["-0.8*x1", "-0.8*x2"]).unwrap()
}

fn six() -> System {
    System::parse(
        &[
            "-x1 + 2*tanh(x2) - 0.5*tanh(x6)",
            "-x2 + 1.5*tanh(x3) - tanh(x1)",
            "-2*x3 + tanh(x4) + 0.3*x1*x2",
            "-x4 + sin(x5) - 0.2*abs(x1)",
            "-x5 + max(x6, 0) - 0.5*x4",
            "-0.5*x6 + sat(x1 + x2) - 0.1*x3*x5",
        ],
        &[
            "-0.9*x1",
            "-0.9*x2",
            "-0.9*x3 + 0.05*sin(t)*x4",
            "-0.9*x4",
            "-0.9*x5",
            "-0.9*x6",
        ],
    )
    .unwrap()
}

fn options(radius: f64) -> CertifyOptions {
    CertifyOptions {
        radius,
        horizon: 10.0,
        ..CertifyOptions::default()
    }
}

#[test]
fn papers_example_is_certified_at_its_vertex_values() {
    let (l1_vertex, mu_vertex) = paper_vertex_values();
    assert!((l1_vertex - 6.4549).abs() < 1e-4 && (mu_vertex - 4.677).abs() < 1e-3);
    let c = certify(&paper(), &options(f64::INFINITY)).unwrap();
    // The true L1 lies in [6.3985, 6.4549]: the upper bound may not be below the sup of the
    // Jacobian's norm (it bounds it), and must be within the 6.46.
    assert!(c.l1.upper >= l1_vertex && c.l1.upper <= 6.46, "{:?}", c.l1);
    assert!(
        c.l1.lower >= 6.398 && c.l1.gap() <= 0.01 && c.l1.converged,
        "{:?}",
        c.l1
    );
    assert!(
        c.mu.upper >= mu_vertex && c.mu.upper <= mu_vertex * (1.0 + 1e-9),
        "{:?}",
        c.mu
    );
    assert!(c.mu.gap() <= 0.01, "{:?}", c.mu);
    assert!(
        c.l2.upper >= 0.4 && c.l2.upper <= 0.4 * (1.0 + 1e-9) && c.l2.lower >= 0.4 * (1.0 - 1e-9),
        "{:?}",
        c.l2
    );
    let line = c.l1.to_string();
    assert!(
        line.starts_with("L1 in [6.398") && line.contains("boxes") && line.contains("x* = ["),
        "{line}"
    );
    assert!(
        !line.contains('\n') && !line.contains("not reached"),
        "{line}"
    );
    // The witness reproduces the lower bound.
    let mut f = paper().f_evaluator();
    let mut v = [0.0; 3];
    f.eval(c.l1.witness_t, &c.l1.witness_x, &mut v);
    let ratio = norm(&v) / norm(&c.l1.witness_x);
    assert!(
        (ratio - c.l1.lower).abs() <= 1e-12 * ratio,
        "{ratio} vs {}",
        c.l1.lower
    );
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// The three ratios at `(t, x)`.
fn ratios(system: &System, t: f64, x: &[f64]) -> [f64; 3] {
    let n = x.len();
    let (mut fv, mut gv) = (vec![0.0; n], vec![0.0; n]);
    system.f_evaluator().eval(t, x, &mut fv);
    system.g_evaluator().eval(t, x, &mut gv);
    let nx = norm(x);
    let jump: Vec<f64> = x.iter().zip(&gv).map(|(a, b)| a + b).collect();
    let inner: f64 = x.iter().zip(&fv).map(|(a, b)| a * b).sum();
    [norm(&fv) / nx, inner / (nx * nx), norm(&jump) / nx]
}

/// 1000 random points of the ball (radii over decades for R = inf) never exceed the bounds.
fn check_samples(name: &str, system: &System, c: &Certificate, radius: f64, seed: u64) {
    let mut rng = Rng(seed);
    let n = system.dim();
    for _ in 0..1000 {
        let dir: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let r = if radius.is_finite() {
            radius * rng.unit().powf(1.0 / n as f64)
        } else {
            10f64.powf(6.0 * rng.unit() - 3.0)
        };
        let x: Vec<f64> = dir.iter().map(|d| d / norm(&dir) * r).collect();
        let t = 10.0 * rng.unit();
        let [l1, mu, l2] = ratios(system, t, &x);
        for (value, bound) in [(l1, &c.l1), (mu, &c.mu), (l2, &c.l2)] {
            // The exact ratio is at least the enclosure's lower end: that may never exceed the
            // bound. The plain f64 ratio may, by its own rounding (near the origin terms such as
            // abs(x1 + 1) - 1 cancel), but only by that: a relative 1e-9.
            let exact_at_least = ratio_at(system, bound.quantity, t, &x).unwrap().lo;
            let slack = 1e-9 * bound.upper.abs().max(1e-300);
            assert!(
                exact_at_least <= bound.upper && value <= bound.upper + slack,
                "{name}: {} = {value} (>= {exact_at_least}) at x = {x:?}, t = {t} exceeds {bound:?}",
                bound.quantity
            );
        }
    }
    for b in [&c.l1, &c.mu, &c.l2] {
        // The Jacobian's sup bounds the constant from above too, so the shell's bound may be below
        // it; the Jacobian's bound may not.
        let jacobian_ok = b.shell_radius.is_some() || b.jacobian_lower <= b.upper;
        assert!(b.lower <= b.upper && jacobian_ok, "{name}: {b:?}");
    }
}

#[test]
fn sampled_ratios_never_exceed_the_certified_bounds() {
    // A small budget: the bounds are sound whether or not they converged.
    let small = |radius| CertifyOptions {
        max_boxes: 3000,
        target_gap: 0.02,
        ..options(radius)
    };
    for (name, system, radius) in [
        ("paper", paper(), f64::INFINITY),
        ("lorenz", lorenz(), 50.0),
        ("pendulum", pendulum(), f64::INFINITY),
        ("six", six(), 5.0),
    ] {
        let c = certify(&system, &small(radius)).unwrap();
        check_samples(name, &system, &c, radius, 0x5eed ^ radius.to_bits());
    }
}

#[test]
fn the_shell_bound_is_tighter_on_a_finite_ball_and_still_above_every_sample() {
    // Lorenz on B(50): the Jacobian's sup is about 78.7 but the ratio's about 47.2; the inner
    // ball and shell get within a few per cent of the latter.
    let c = certify(&lorenz(), &options(50.0)).unwrap();
    assert!(
        c.l1.shell_radius.is_some() && c.l1.upper < 0.7 * c.l1.jacobian_lower,
        "{:?}",
        c.l1
    );
    assert!(c.l1.upper <= c.l1.lower * 1.05, "{:?}", c.l1);
    assert!(c.mu.upper < 0.7 * c.mu.jacobian_lower, "{:?}", c.mu);
    check_samples("lorenz (shell)", &lorenz(), &c, 50.0, 77);
    // Samples concentrated on the shell's inner spheres, where its bound is the loosest.
    let mut rng = Rng(5);
    for _ in 0..1000 {
        let dir: Vec<f64> = (0..3).map(|_| rng.normal()).collect();
        let r =
            [50.0 / 4.0, 50.0 / 16.0][usize::from(rng.unit() < 0.5)] * (0.95 + 0.1 * rng.unit());
        let x: Vec<f64> = dir.iter().map(|d| d / norm(&dir) * r).collect();
        let [l1, mu, _] = ratios(&lorenz(), 0.0, &x);
        assert!(l1 <= c.l1.upper && mu <= c.mu.upper, "{l1} / {mu} at {x:?}");
    }
    // The six-D system with a looser target, so that the first search leaves budget to the shell
    // (whose bound is kept where it is the smaller).
    let c6 = certify(
        &six(),
        &CertifyOptions {
            max_boxes: 20_000,
            target_gap: 0.2,
            ..options(5.0)
        },
    )
    .unwrap();
    check_samples("six (shell)", &six(), &c6, 5.0, 78);
}

/// Chua's circuit, piecewise linear: its Jacobian is one of two matrices (the diode's inner and
/// outer slopes), so on R^n the certified bounds must be the larger of their values, exactly.
#[test]
fn chuas_circuit_is_certified_at_its_two_slopes() {
    let (alpha, beta, m0, m1) = (15.6, 28.0, -8.0 / 7.0, -5.0 / 7.0);
    let chua = System::parse(
        &[
            "15.6*(x2 - x1 - (-5/7*x1 + 0.5*(-8/7 + 5/7)*(abs(x1 + 1) - abs(x1 - 1))))",
            "x1 - x2 + x3",
            "-28*x2",
        ],
        &["-0.9*x1", "-0.9*x2", "-0.9*x3"],
    )
    .unwrap();
    let c = certify(&chua, &options(f64::INFINITY)).unwrap();
    let (mut l1, mut mu) = (0.0f64, f64::NEG_INFINITY);
    for slope in [m0, m1] {
        let j = DMatrix::from_row_slice(
            3,
            3,
            &[
                alpha * (-1.0 - slope),
                alpha,
                0.0,
                1.0,
                -1.0,
                1.0,
                0.0,
                -beta,
                0.0,
            ],
        );
        l1 = l1.max(j.singular_values().max());
        mu = mu.max(((&j + j.transpose()) * 0.5).symmetric_eigenvalues().max());
    }
    assert!(
        c.l1.upper >= l1 && c.l1.upper <= l1 * (1.0 + 1e-9),
        "{l1} vs {:?}",
        c.l1
    );
    assert!(
        c.mu.upper >= mu && c.mu.upper <= mu + 1e-9 * l1,
        "{mu} vs {:?}",
        c.mu
    );
    assert!((c.l2.upper - 0.1).abs() < 1e-12, "{:?}", c.l2);
    check_samples("chua", &chua, &c, f64::INFINITY, 99);
}

fn linear_formulas(m: &DMatrix<f64>) -> Vec<String> {
    let n = m.nrows();
    (0..n)
        .map(|i| {
            (0..n)
                .map(|j| format!("{}*x{}", m[(i, j)], j + 1))
                .collect::<Vec<_>>()
                .join(" + ")
        })
        .collect()
}

#[test]
fn linear_systems_bounds_contain_the_exact_constants() {
    let mut rng = Rng(42);
    for case in 0..40 {
        let n = 1 + case % 8;
        let a = DMatrix::from_fn(n, n, |_, _| 4.0 * rng.normal());
        let b = DMatrix::from_fn(n, n, |_, _| 0.5 * rng.normal());
        let system = System::parse(&linear_formulas(&a), &linear_formulas(&b)).unwrap();
        let radius = if case % 2 == 0 {
            f64::INFINITY
        } else {
            1.0 + 10.0 * rng.unit()
        };
        let c = certify(
            &system,
            &CertifyOptions {
                samples: 200,
                ..options(radius)
            },
        )
        .unwrap();
        let sym = (&a + a.transpose()) * 0.5;
        let jump = DMatrix::identity(n, n) + &b;
        for (bound, exact) in [
            (&c.l1, a.singular_values().max()),
            (&c.mu, sym.symmetric_eigenvalues().max()),
            (&c.l2, jump.singular_values().max()),
        ] {
            assert_contains(bound, exact, n);
        }
    }
}

/// The bound holds the exact value, tightly (a linear system's Jacobian is one matrix), and its
/// lower end is the exact value up to the sampling's reach.
fn assert_contains(bound: &Bound, exact: f64, n: usize) {
    let scale = exact.abs().max(1e-9);
    assert!(
        bound.upper >= exact && bound.upper <= exact + 1e-9 * scale.max(1.0),
        "n {n}: {exact} vs {bound:?}"
    );
    assert!(
        bound.lower <= exact + 1e-12 * scale && bound.lower >= exact - 1e-6 * scale.max(1.0),
        "n {n}: {exact} vs {bound:?}"
    );
}

#[test]
fn refuses_an_origin_that_is_not_an_equilibrium() {
    let s = System::parse(&["-x1 + 1"], &["-x1"]).unwrap();
    let e = certify(&s, &options(1.0)).unwrap_err();
    assert!(
        matches!(e, CertifyError::NotEquilibrium { component: Component::F(1), value, .. } if value == 1.0),
        "{e:?}"
    );
    assert_eq!(
        e.to_string(),
        "f[1] = `-x1 + 1` is 1 at x = 0, t = 0: the origin must be an equilibrium (f(t, 0) = 0) for the constants to exist"
    );
    let s = System::parse(&["-x1", "-x2"], &["-x1", "-x2 + 0.01*sin(t)"]).unwrap();
    let e = certify(&s, &options(1.0)).unwrap_err();
    assert!(
        matches!(e, CertifyError::NotEquilibrium { component: Component::G(2), t, .. } if t > 0.0),
        "{e:?}"
    );
}

#[test]
fn refuses_an_origin_it_cannot_prove_an_equilibrium() {
    // sin(t)*sin(t) - sin(t)^2 is 0 at every point evaluated, but interval arithmetic cannot show
    // it is 0 for every t: refused rather than trusted.
    let s = System::parse(&["-x1 + sin(t)*sin(t) - sin(t)^2"], &["-x1"]).unwrap();
    let e = certify(&s, &options(1.0)).unwrap_err();
    assert!(
        matches!(
            e,
            CertifyError::EquilibriumUnproven {
                component: Component::F(1),
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .starts_with("f[1] = `-x1 + sin(t)*sin(t) - sin(t)^2` could not be proven"),
        "{e}"
    );
    // Terms that vanish at the origin through exact values are proven: sin(0), exp(0) - 1,
    // log(1), cos(0) - 1, sqrt(1) - 1, and a product with x.
    let s = System::parse(
        &["sin(x1) + exp(x2) - 1 + log(1 + x1^2) + cos(x2) - 1 + sqrt(1 + x1^2) - 1 + 0.3*cos(pi*t)*x2", "tanh(x1) - x2"],
        &["-x1", "-x2"],
    )
    .unwrap();
    assert!(certify_one(&s, Quantity::L1, &options(1.0)).is_ok());
}

#[test]
fn refuses_an_unbounded_term_on_all_of_rn() {
    let e = certify(&lorenz(), &options(f64::INFINITY)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "f[2], column 1: `x1*(28 - x3)` has a derivative in x1 that is unbounded on all of R^n: give a finite radius"
    );
    let s = System::parse(&["-x1 + 0.1*x1^3"], &["-x1"]).unwrap();
    let e = certify_one(&s, Quantity::L1, &options(f64::INFINITY)).unwrap_err();
    assert!(
        matches!(&e, CertifyError::Unbounded { expression, variable: 1, .. } if expression == "x1^3"),
        "{e:?}"
    );
    let s = System::parse(&["-x1", "x2 - exp(x1) + 1"], &["-x1", "-x2"]).unwrap();
    let e = certify_one(&s, Quantity::L1, &options(f64::INFINITY)).unwrap_err();
    assert!(
        matches!(&e, CertifyError::Unbounded { expression, .. } if expression == "exp(x1)"),
        "{e:?}"
    );
    // Bounded derivatives are fine on all of R^n, and a finite radius makes Lorenz certifiable.
    assert!(certify(&pendulum(), &options(f64::INFINITY)).is_ok());
    assert!(certify_one(
        &lorenz(),
        Quantity::L1,
        &CertifyOptions {
            max_boxes: 200,
            ..options(50.0)
        }
    )
    .is_ok());
}

#[test]
fn refuses_an_expression_without_a_bounded_value_on_the_ball() {
    let s = System::parse(&["log(1 + x1)"], &["-x1"]).unwrap();
    let e = certify_one(&s, Quantity::L1, &options(2.0)).unwrap_err();
    match &e {
        CertifyError::Domain(err, r, _) => {
            assert_eq!(
                (err.component, err.column, err.expression.as_str(), *r),
                (Component::F(1), 1, "log(1 + x1)", 2.0)
            );
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(
        e.to_string(),
        "f[1], column 1: `log(1 + x1)`: it takes log of an interval reaching 0 or below \
         (on the ball of radius 2, t in [0, 10])"
    );
    // Defined everywhere, but not differentiable at 0: the message says it is the derivative.
    let s = System::parse(&["-x1 + sqrt(x1^2)"], &["-x1"]).unwrap();
    let e = certify_one(&s, Quantity::L1, &options(1.0)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "f[1], column 7: `sqrt(x1^2)` (in its derivative): it divides by an interval that \
         contains 0 (on the ball of radius 1, t in [0, 10])"
    );
    let s = System::parse(&["-x1", "x1/(1 - x2) - x2"], &["-x1", "-x2"]).unwrap();
    let e = certify_one(&s, Quantity::L1, &options(3.0)).unwrap_err();
    assert!(
        matches!(&e, CertifyError::Domain(err, ..) if err.expression == "x1/(1 - x2)" && err.reason == DomainError::DivisionByZero),
        "{e:?}"
    );
    // The same on a ball that stays clear of the singularity is certified.
    assert!(certify_one(&s, Quantity::L1, &options(0.5)).is_ok());
    // A denominator that interval arithmetic on a large box cannot tell from 0 (2 + x^2 - x >=
    // 1.75) is split until it can: no refusal.
    let s = System::parse(&["x1/(2 + x1^2 - x1) - x1"], &["-x1"]).unwrap();
    let b = certify_one(&s, Quantity::L1, &options(3.0)).unwrap();
    assert!(b.upper >= b.lower && b.upper.is_finite(), "{b:?}");
}

#[test]
fn a_time_budget_ends_the_search_with_a_sound_bound() {
    // No box budget and a gap no search reaches: only the clock can end the Jacobian's search,
    // which gets half of it on a finite ball (before the budget was read on every split, this
    // ran on for minutes); the shell's may end sooner, when it cannot beat that bound.
    let budget = Duration::from_millis(200);
    let options = CertifyOptions {
        max_time: budget,
        max_boxes: usize::MAX,
        target_gap: 1e-9,
        ..options(5.0)
    };
    let b = certify_one(&six(), Quantity::Mu, &options).unwrap();
    assert!(!b.converged && b.elapsed >= budget / 2, "{b:?}");
    assert!(
        b.upper >= b.lower && b.upper >= b.jacobian_lower && b.upper.is_finite(),
        "{b:?}"
    );
}

#[test]
fn a_long_search_reports_its_progress() {
    let options = CertifyOptions {
        max_time: Duration::from_millis(800),
        max_boxes: usize::MAX,
        target_gap: 1e-9,
        ..options(5.0)
    };
    let mut reports = Vec::new();
    let b = certify_one_with_progress(&six(), Quantity::Mu, &options, &mut |p| {
        reports.push(p.clone())
    })
    .unwrap();
    assert!(!reports.is_empty(), "no progress in {:?}", b.elapsed);
    for pair in reports.windows(2) {
        assert!(
            pair[1].boxes > pair[0].boxes
                && pair[1].elapsed > pair[0].elapsed
                && pair[1].upper <= pair[0].upper,
            "{pair:?}"
        );
    }
    let last = reports.last().unwrap();
    assert!(
        last.quantity == Quantity::Mu && last.upper >= b.upper && last.jacobian_lower <= b.upper,
        "{last:?} {b:?}"
    );
}

#[test]
fn refuses_bad_options() {
    let s = pendulum();
    for radius in [0.0, -1.0, f64::NAN] {
        let e = certify(&s, &options(radius)).unwrap_err();
        assert!(
            matches!(e, CertifyError::BadRadius(r) if r.to_bits() == radius.to_bits()),
            "{e:?}"
        );
    }
    let e = certify(
        &s,
        &CertifyOptions {
            horizon: -1.0,
            ..options(1.0)
        },
    )
    .unwrap_err();
    assert_eq!(e, CertifyError::BadHorizon(-1.0));
    let e = certify(
        &s,
        &CertifyOptions {
            target_gap: 0.0,
            ..options(1.0)
        },
    )
    .unwrap_err();
    assert_eq!(e, CertifyError::BadGap(0.0));
}

#[test]
#[ignore = "a measurement, not a test: run with --release -- --ignored --nocapture"]
fn measure_certification_times() {
    for (name, system, radius) in [
        ("paper", paper(), f64::INFINITY),
        ("lorenz", lorenz(), 50.0),
        ("six", six(), 5.0),
    ] {
        let c = certify(
            &system,
            &CertifyOptions {
                max_time: Duration::from_secs(120),
                ..options(radius)
            },
        )
        .unwrap();
        for b in [&c.l1, &c.mu, &c.l2] {
            println!(
                "{name}: {} in [{:.6}, {:.6}], gap {:.2} %, Jacobian's sup >= {:.6}, {} boxes, {:.3} s{}",
                b.quantity,
                b.lower,
                b.upper,
                100.0 * b.gap(),
                b.jacobian_lower,
                b.boxes,
                b.elapsed.as_secs_f64(),
                if b.converged { "" } else { " (target gap not reached)" }
            );
        }
    }
}
