//! Constants in a weighted norm V(x) = ||S x||, P = S^T S: linear systems' exact values lie in the
//! certified intervals, samples of the V-ratios never exceed them, and bad weights are refused.

use etic_formula::certify::CertifyOptions;
use etic_formula::weighted::{certify_weighted, WeightError, WeightedNorm};
use etic_formula::System;
use nalgebra::DMatrix;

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
fn lyapunov_weighted_constants_of_linear_systems_contain_the_exact_ones() {
    let mut seed = 11u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for n in 1..=6 {
        // Hurwitz: a random matrix shifted left of its spectral radius.
        let raw = DMatrix::from_fn(n, n, |_, _| 2.0 * next());
        let shift = raw
            .complex_eigenvalues()
            .iter()
            .map(|e| e.re)
            .fold(f64::NEG_INFINITY, f64::max)
            + 0.5;
        let a = raw - DMatrix::identity(n, n) * shift;
        let b = DMatrix::from_fn(n, n, |_, _| 0.3 * next()) - DMatrix::identity(n, n) * 0.9;
        let system = System::parse(&linear_formulas(&a), &linear_formulas(&b)).unwrap();
        let norm = WeightedNorm::lyapunov(&system).unwrap();
        assert!(norm.delta() < 1e-12, "{}", norm.delta());
        let s = DMatrix::from_row_slice(n, n, norm.factor());
        let t = s.clone().try_inverse().unwrap();
        let c = certify_weighted(
            &system,
            &norm,
            &CertifyOptions {
                samples: 200,
                ..CertifyOptions::default()
            },
        )
        .unwrap();
        let in_v = |m: &DMatrix<f64>| &s * m * &t;
        let l1 = in_v(&a).singular_values().max();
        let sym = (in_v(&a) + in_v(&a).transpose()) * 0.5;
        let mu = sym.symmetric_eigenvalues().max();
        let l2 = in_v(&(DMatrix::identity(n, n) + &b))
            .singular_values()
            .max();
        for (name, bound, exact) in [("L1", &c.l1, l1), ("mu", &c.mu, mu), ("L2", &c.l2, l2)] {
            let tol = 1e-9 * exact.abs().max(1.0);
            assert!(
                bound.lower <= exact + tol && exact <= bound.upper && bound.upper <= exact + tol,
                "n {n} {name}: {exact} vs {bound:?}"
            );
        }
        // With P from the Lyapunov equation, V decreases along the flow: mu < 0.
        assert!(c.mu.upper < 0.0, "n {n}: {:?}", c.mu);
        // The witness is in x: its V-ratio reproduces the lower bound.
        let x = nalgebra::DVector::from_column_slice(&c.l1.witness_x);
        let ratio = (&s * &a * &x).norm() / (&s * &x).norm();
        assert!(
            (ratio - c.l1.lower).abs() <= 1e-9 * ratio,
            "n {n}: {ratio} vs {:?}",
            c.l1
        );
    }
}

#[test]
fn nonlinear_weighted_bounds_hold_at_sampled_points() {
    // The paper's example with a weight: every sampled V-ratio stays below the bound.
    let b = [[1.25, -3.2, -3.2], [-3.2, 1.1, -4.4], [-3.2, 4.4, 1.0]];
    let f: Vec<String> = (0..3)
        .map(|i| {
            format!(
                "-x{} + {}*sat(x1) + {}*sat(x2) + {}*sat(x3)",
                i + 1,
                b[i][0],
                b[i][1],
                b[i][2]
            )
        })
        .collect();
    let g = [
        "-x1 - 0.4*cos(pi*t)*x3",
        "-(1 + 0.4*sin(pi*t))*x2",
        "-0.4*sin(2*t)*x1 - x3",
    ]
    .map(String::from);
    let system = System::parse(&f, &g).unwrap();
    let p = [2.0, 0.3, 0.0, 0.3, 1.0, -0.2, 0.0, -0.2, 1.5];
    let norm = WeightedNorm::from_p(3, &p).unwrap();
    let c = certify_weighted(
        &system,
        &norm,
        &CertifyOptions {
            radius: 4.0,
            max_boxes: 20_000,
            ..CertifyOptions::default()
        },
    )
    .unwrap();
    let s = DMatrix::from_row_slice(3, 3, norm.factor());
    let (mut fe, mut ge) = (system.f_evaluator(), system.g_evaluator());
    let mut seed = 3u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for _ in 0..1000 {
        let x = nalgebra::DVector::from_fn(3, |_, _| 3.0 * next());
        let sx = &s * &x;
        if sx.norm() > 4.0 || sx.norm() == 0.0 {
            continue;
        }
        let t = 5.0 + 5.0 * next();
        let (mut fv, mut gv) = ([0.0; 3], [0.0; 3]);
        fe.eval(t, x.as_slice(), &mut fv);
        ge.eval(t, x.as_slice(), &mut gv);
        let sf = &s * nalgebra::DVector::from_column_slice(&fv);
        let jump = &s * (&x + nalgebra::DVector::from_column_slice(&gv));
        let v2 = sx.norm_squared();
        let slack = 1.0 + 1e-9;
        assert!(sf.norm() / sx.norm() <= c.l1.upper * slack, "L1 at {x}");
        assert!(
            sx.dot(&sf) / v2 <= c.mu.upper + 1e-9 * c.l1.upper,
            "mu at {x}"
        );
        assert!(jump.norm() / sx.norm() <= c.l2.upper * slack, "L2 at {x}");
    }
    for bound in [&c.l1, &c.mu, &c.l2] {
        assert!(bound.lower <= bound.upper, "{bound:?}");
    }
}

#[test]
fn a_weighted_refusal_names_the_formula_as_written() {
    let system = System::parse(&["-x1", "-x2 + 1"], &["-x1", "-x2"]).unwrap();
    let norm = WeightedNorm::from_p(2, &[2.0, 0.5, 0.5, 1.0]).unwrap();
    let e = certify_weighted(&system, &norm, &CertifyOptions::default()).unwrap_err();
    assert!(
        e.to_string().starts_with("f[2] = `-x2 + 1` is 1 at x = 0"),
        "{e}"
    );
}

#[test]
fn bad_weights_are_refused() {
    assert_eq!(
        WeightedNorm::from_p(2, &[1.0, 0.0, 0.0]),
        Err(WeightError::Size { n: 2, found: 3 })
    );
    assert!(matches!(
        WeightedNorm::from_p(2, &[1.0, 0.5, 0.4, 1.0]),
        Err(WeightError::NotSymmetric { i: 1, j: 2, .. })
    ));
    assert_eq!(
        WeightedNorm::from_p(2, &[1.0, 2.0, 2.0, 1.0]),
        Err(WeightError::NotPositiveDefinite)
    );
    // Lorenz's linearisation at the origin is unstable: no Lyapunov weight.
    let lorenz = System::parse(
        &["10*(x2 - x1)", "x1*(28 - x3) - x2", "x1*x2 - 8/3*x3"],
        &["-x1", "-x2", "-x3"],
    )
    .unwrap();
    let e = WeightedNorm::lyapunov(&lorenz).unwrap_err();
    assert!(
        matches!(e, WeightError::NotHurwitz(re) if re > 0.0),
        "{e:?}"
    );
    assert!(e.to_string().contains("is not Hurwitz"), "{e}");
}
