//! The certifier against adversarial systems: suprema attained at a kink's one side only, at a
//! box's edge, at the ball's radius, just outside the shell's inner sphere, with tiny and huge
//! radii and coefficients. Each certified upper bound is compared with the exact constant where
//! it is known in closed form, and with dense sampling plus local maximisation that hits the
//! kinks and the boundary exactly: a sampled value above a certified upper bound is a bug.
//!
//! The systems multiply each kink by a factor that changes with `x` (`(x1 + abs(x1))*(1 + x1)`),
//! so that the Jacobian holds both the kink's slope and the function's value: a slope taken
//! from the wrong side of the kink on a box that ends there is not made up for by the other
//! side of the ball (as it is for `abs(x1)` alone, whose two slopes only swap places).

use std::time::Duration;

use etic_formula::certify::{certify, ratio_at, Bound, Certificate, CertifyOptions, Quantity};
use etic_formula::{Interval, System};

/// xorshift64*, the tests' own randomness.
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

/// One adversarial system: its formulas, ball, the points where its suprema lie (kinks, the
/// boundary), and the exact `L1`, `mu`, `L2` where known.
struct Case {
    name: &'static str,
    f: Vec<String>,
    g: Vec<String>,
    radius: f64,
    horizon: f64,
    special: Vec<Vec<f64>>,
    exact: [Option<f64>; 3],
}

fn case(
    name: &'static str,
    f: &[&str],
    g: &[&str],
    radius: f64,
    special: &[&[f64]],
    exact: [Option<f64>; 3],
) -> Case {
    Case {
        name,
        f: f.iter().map(|s| s.to_string()).collect(),
        g: g.iter().map(|s| s.to_string()).collect(),
        radius,
        horizon: 0.0,
        special: special.iter().map(|p| p.to_vec()).collect(),
        exact,
    }
}

fn norm(x: &[f64]) -> f64 {
    x.iter().map(|a| a * a).sum::<f64>().sqrt()
}

fn bound_of(c: &Certificate, q: Quantity) -> &Bound {
    match q {
        Quantity::L1 => &c.l1,
        Quantity::Mu => &c.mu,
        Quantity::L2 => &c.l2,
    }
}

/// The exact ratio is at least the enclosure's lower end at the point.
fn sampled(system: &System, q: Quantity, t: f64, x: &[f64]) -> f64 {
    if x.iter().all(|&v| v == 0.0) {
        return f64::NEG_INFINITY;
    }
    ratio_at(system, q, t, x).map_or(f64::NEG_INFINITY, |e| e.lo)
}

/// Pulls `x` into the closed ball.
fn into_ball(mut x: Vec<f64>, radius: f64) -> Vec<f64> {
    let r = norm(&x);
    if r > radius {
        x.iter_mut().for_each(|a| *a *= radius / r);
        // Rounding may leave the norm an ulp above R: shrink until it is not.
        while norm(&x) > radius {
            x.iter_mut().for_each(|a| *a *= 1.0 - 1e-15);
        }
    }
    x
}

/// Dense sampling (the special points, their neighbours an ulp away, random points at every
/// scale and on the sphere of radius R), then hill climbing from the best points: every value
/// found must be at most the certified upper bound. Returns the best value found.
fn assert_no_sample_above(case: &Case, system: &System, c: &Certificate, q: Quantity) -> f64 {
    let b = bound_of(c, q);
    let n = system.dim();
    let mut rng = Rng(0xad5e ^ case.radius.to_bits() ^ q as u64);
    let times: Vec<f64> = if case.horizon > 0.0 {
        (0..=4).map(|k| case.horizon * k as f64 / 4.0).collect()
    } else {
        vec![0.0]
    };
    let mut points: Vec<Vec<f64>> = Vec::new();
    for p in &case.special {
        points.push(p.clone());
        for i in 0..n {
            for step in [f64::next_up, f64::next_down] {
                let mut y = p.clone();
                y[i] = step(y[i]);
                points.push(y);
            }
        }
    }
    for k in 0..3000 {
        let dir: Vec<f64> = (0..n).map(|_| rng.normal()).collect();
        let r = match k % 3 {
            0 => case.radius,
            1 => case.radius * rng.unit().powf(1.0 / n as f64),
            _ => case.radius * 10f64.powf(-8.0 * rng.unit()),
        };
        points.push(dir.iter().map(|d| d / norm(&dir) * r).collect());
    }
    let mut best: Vec<(f64, Vec<f64>, f64)> = Vec::new();
    for x in points {
        let x = into_ball(x, case.radius);
        for &t in &times {
            let v = sampled(system, q, t, &x);
            assert!(
                v <= b.upper,
                "{}: {q} = {v} at x = {x:?}, t = {t} above the certified {b:?}",
                case.name
            );
            best.push((v, x.clone(), t));
        }
    }
    best.sort_by(|a, b| b.0.total_cmp(&a.0));
    best.truncate(10);
    let mut top = best[0].0;
    for (mut value, mut x, t) in best {
        let mut step = 0.05 * norm(&x).max(1e-300);
        for _ in 0..600 {
            let y: Vec<f64> = x.iter().map(|a| a + step * rng.normal()).collect();
            let y = into_ball(y, case.radius);
            let v = sampled(system, q, t, &y);
            assert!(
                v <= b.upper,
                "{}: {q} = {v} at x = {y:?}, t = {t} above the certified {b:?}",
                case.name
            );
            if v > value {
                (value, x) = (v, y);
            } else {
                step *= 0.99;
            }
        }
        top = top.max(value);
    }
    top
}

fn check(case: &Case) {
    let system = System::parse(&case.f, &case.g).unwrap();
    let options = CertifyOptions {
        radius: case.radius,
        horizon: case.horizon,
        max_time: Duration::from_secs(4),
        ..CertifyOptions::default()
    };
    let c = certify(&system, &options).unwrap();
    for (k, q) in [Quantity::L1, Quantity::Mu, Quantity::L2]
        .into_iter()
        .enumerate()
    {
        let b = bound_of(&c, q);
        assert!(b.lower <= b.upper, "{}: {b:?}", case.name);
        if let Some(exact) = case.exact[k] {
            // The exact constant is what the bound bounds: never above it.
            assert!(
                exact <= b.upper,
                "{}: the exact {q} = {exact} is above the certified {b:?}",
                case.name
            );
        }
        let found = assert_no_sample_above(case, &system, &c, q);
        if let Some(exact) = case.exact[k] {
            // The sampling did reach the supremum (so the comparison above had teeth).
            assert!(
                found >= exact - 1e-6 * exact.abs().max(f64::MIN_POSITIVE),
                "{}: sampling found {q} only up to {found}, exact {exact}",
                case.name
            );
        }
    }
}

/// Each side of each kink (`abs` at 0, `max`/`min` at a tie with either argument first, `sat` at
/// -1 and at 1, from inside and from outside), the supremum on that side only, attained at the
/// boundary of the ball where a box of the branch and bound ends.
#[test]
fn one_sided_suprema_at_kinks_are_bounded() {
    let two_and_four = [Some(4.0), Some(4.0), Some(0.5)];
    let cases = [
        // x > 0: 2 x (1 + x), ratio 2 (1 + x) up to 4 at x = 1; 0 for x < 0.
        case(
            "abs, right",
            &["(x1 + abs(x1))*(1 + x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[1.0], &[0.0]],
            two_and_four,
        ),
        // x < 0: 2 x (1 - x), ratio 2 (1 - x) up to 4 at x = -1; 0 for x > 0.
        case(
            "abs, left",
            &["(x1 - abs(x1))*(1 - x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[-1.0]],
            two_and_four,
        ),
        case(
            "max(x, 0)",
            &["2*max(x1, 0)*(1 + x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[1.0]],
            two_and_four,
        ),
        case(
            "max(0, x)",
            &["2*max(0, x1)*(1 + x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[1.0]],
            two_and_four,
        ),
        case(
            "min(x, 0)",
            &["2*min(x1, 0)*(1 - x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[-1.0]],
            two_and_four,
        ),
        case(
            "min(0, x)",
            &["2*min(0, x1)*(1 - x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[-1.0]],
            two_and_four,
        ),
        // Outside sat's kinks: x > 1: x^2 - 1, ratio (x^2 - 1)/x up to 8/3 at x = 3.
        case(
            "sat, above 1",
            &["(x1 - sat(x1))*(1 + x1)"],
            &["-0.5*x1"],
            3.0,
            &[&[3.0], &[1.0], &[-1.0]],
            [Some(8.0 / 3.0), Some(8.0 / 3.0), Some(0.5)],
        ),
        // x < -1: (x + 1)(1 - x), ratio up to 8/3 at x = -3.
        case(
            "sat, below -1",
            &["(x1 - sat(x1))*(1 - x1)"],
            &["-0.5*x1"],
            3.0,
            &[&[-3.0], &[1.0], &[-1.0]],
            [Some(8.0 / 3.0), Some(8.0 / 3.0), Some(0.5)],
        ),
        // Inside: x (2 + x) on [-1, 1], ratio 2 + x up to 3 at x = 1, where the ball ends at
        // the kink: the box [.., 1] sees sat's inner slope only.
        case(
            "sat, inside up to 1",
            &["sat(x1)*(2 + x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[1.0], &[-1.0]],
            [Some(3.0), Some(3.0), Some(0.5)],
        ),
        case(
            "sat, inside down to -1",
            &["sat(x1)*(2 - x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[-1.0], &[1.0]],
            [Some(3.0), Some(3.0), Some(0.5)],
        ),
        // The impulse's kinks: x + g = (x + abs(x))(1 + x) - x... ratio of x + g is that of f.
        case(
            "abs in g",
            &["-x1"],
            &["(x1 + abs(x1))*(1 + x1) - x1"],
            1.0,
            &[&[1.0]],
            [Some(1.0), Some(-1.0), Some(4.0)],
        ),
        case(
            "sat in g",
            &["-x1"],
            &["(x1 - sat(x1))*(1 + x1) - x1"],
            3.0,
            &[&[3.0]],
            [Some(1.0), Some(-1.0), Some(8.0 / 3.0)],
        ),
    ];
    for c in &cases {
        check(c);
    }
}

/// Kinks at the ball's radius, `f` linear on the ball (so the Jacobian's supremum is the
/// ratio's, and a slope from the wrong side is not hidden by a looser bound): the boxes that end
/// at the radius end at the kink, and must take the inner side's slope. And `sat`'s two kinks
/// apart, one inside the ball and one at its radius, so that the first box lies across only one
/// of them.
#[test]
fn kinks_at_the_radius_take_the_inner_slope() {
    let two = [Some(2.0), Some(2.0), Some(1.5)];
    let seven_thirds = [Some(7.0 / 3.0), Some(7.0 / 3.0), Some(0.5)];
    let cases = [
        case(
            "sat at R",
            &["x1 + sat(x1)"],
            &["sat(x1) - 0.5*x1"],
            1.0,
            &[&[1.0], &[-1.0]],
            two,
        ),
        case(
            "abs(x1 - 1) at R",
            &["x1 + 1 - abs(x1 - 1)"],
            &["1 - abs(x1 - 1) - 0.5*x1"],
            1.0,
            &[&[1.0], &[-1.0]],
            two,
        ),
        case(
            "abs(x1 + 1) at -R",
            &["x1 + abs(x1 + 1) - 1"],
            &["abs(x1 + 1) - 1 - 0.5*x1"],
            1.0,
            &[&[1.0], &[-1.0]],
            two,
        ),
        case(
            "min(x1, 1) at R",
            &["x1 + min(x1, 1)"],
            &["min(x1, 1) - 0.5*x1"],
            1.0,
            &[&[1.0]],
            two,
        ),
        case(
            "min(1, x1) at R",
            &["x1 + min(1, x1)"],
            &["min(1, x1) - 0.5*x1"],
            1.0,
            &[&[1.0]],
            two,
        ),
        case(
            "max(x1, -1) at -R",
            &["x1 + max(x1, -1)"],
            &["max(x1, -1) - 0.5*x1"],
            1.0,
            &[&[-1.0]],
            two,
        ),
        case(
            "max(-1, x1) at -R",
            &["x1 + max(-1, x1)"],
            &["max(-1, x1) - 0.5*x1"],
            1.0,
            &[&[-1.0]],
            two,
        ),
        // Slope 6 below -R/2 only, 1 above: ratio (6|x| - 2.5)/|x| up to 3.5 at x = -R, which
        // a cover of the ball that missed its far side would not see.
        case(
            "slope 6 below -R/2",
            &["x1 + 5*min(x1 + 0.5, 0)"],
            &["-0.5*x1"],
            1.0,
            &[&[-1.0], &[-0.5]],
            [Some(3.5), Some(3.5), Some(0.5)],
        ),
        case(
            "slope 6 above R/2",
            &["x1 + 5*max(x1 - 0.5, 0)"],
            &["-0.5*x1"],
            1.0,
            &[&[1.0], &[0.5]],
            [Some(3.5), Some(3.5), Some(0.5)],
        ),
        // Slope 1 on (-0.5, 1.5), 3 below -0.5: ratio (3|x| - 1)/|x| up to 7/3 at x = -1.5.
        case(
            "sat's lower kink inside, upper at R",
            &["3*x1 - 2*(sat(x1 - 0.5) + 0.5)"],
            &["-0.5*x1"],
            1.5,
            &[&[-1.5], &[-0.5], &[1.5]],
            seven_thirds,
        ),
        case(
            "sat's upper kink inside, lower at -R",
            &["3*x1 - 2*(sat(x1 + 0.5) - 0.5)"],
            &["-0.5*x1"],
            1.5,
            &[&[1.5], &[0.5], &[-1.5]],
            seven_thirds,
        ),
    ];
    for c in &cases {
        check(c);
    }
}

/// Kinks off the axes (`sat(x1 + x2)`, a tie `min(x1, x2)` along the diagonal), kinks of kinks
/// (`abs(sat(x1) - x2)`), and a kink in `t`: no exact value, but sampling hits the kink sets.
#[test]
fn kinks_off_the_axes_and_nested_are_bounded() {
    let mut tie = case(
        "min/max tie on the diagonal",
        &["min(x1, x2)*(1 + x1)", "max(x1, x2)*(1 - x2) - x1"],
        &["-0.5*x1", "-0.5*x2 + 0.1*abs(x1 - x2)"],
        2.0,
        &[&[1.0, 1.0], &[-1.0, -1.0], &[std::f64::consts::SQRT_2, 0.0]],
        [None; 3],
    );
    for k in 0..=40 {
        let a = -1.4 + 0.07 * f64::from(k);
        tie.special.push(vec![a, a]);
    }
    let mut diagonal = case(
        "sat(x1 + x2)",
        &["(x1 + x2 - sat(x1 + x2))*(1 + x1)", "-x2 + sat(x1 + x2)*x1"],
        &["-0.5*x1", "-0.5*x2"],
        3.0,
        &[&[3.0, 0.0], &[0.0, 3.0]],
        [None; 3],
    );
    for k in 0..=40 {
        let a = -2.0 + 0.1 * f64::from(k);
        diagonal.special.push(vec![a, 1.0 - a]);
        diagonal.special.push(vec![a, -1.0 - a]);
    }
    let nested = case(
        "abs(sat(x1) - x2)",
        &["abs(sat(x1) - x2)*(1 + x1) - x2", "x1 - sat(x2)*abs(x1)"],
        &["-0.5*x1 + 0.2*sat(x2)", "-0.5*x2"],
        2.0,
        &[&[1.0, 1.0], &[-1.0, -1.0], &[1.0, 0.0], &[0.5, 0.5]],
        [None; 3],
    );
    let mut in_time = case(
        "sat in t",
        &["(1 + sat(2*t - 3))*x1*(1 + x1)"],
        &["-0.5*x1 + 0.4*sat(t - 1)*x1"],
        1.0,
        &[&[1.0], &[-1.0]],
        [Some(4.0), Some(4.0), Some(0.9)],
    );
    in_time.horizon = 4.0;
    for c in [tie, diagonal, nested, in_time] {
        check(&c);
    }
}

/// The ratio peaks just outside the shell's inner sphere (`r0 = R/4` and `R/16`): a tent of
/// height `k |x|` on `r0 <= |x| <= 1.1 r0`, where the Jacobian is steep (so the first search's
/// bound is far above and the shell's is used), nothing inside `B(r0)`.
#[test]
fn a_peak_just_outside_the_inner_sphere_is_bounded() {
    for (name, r0) in [("tent at R/4", 1.0), ("tent at R/16", 0.25)] {
        let tent = format!("max(0, min(abs(x1) - {r0}, {} - abs(x1)))", 1.1 * r0);
        let height = 100.0 / r0;
        let f = format!("x1*(1 + {height}*{tent})");
        let g = format!("x1*({height}*{tent} - 0.5)");
        let peak = 1.05 * r0;
        let exact = 1.0 + height * 0.05 * r0;
        let c = Case {
            name,
            f: vec![f],
            g: vec![g],
            radius: 4.0,
            horizon: 0.0,
            special: vec![vec![peak], vec![-peak], vec![r0], vec![1.1 * r0]],
            exact: [Some(exact), Some(exact), Some(exact - 0.5)],
        };
        check(&c);
        let system = System::parse(&c.f, &c.g).unwrap();
        let bound = certify(
            &system,
            &CertifyOptions {
                radius: 4.0,
                horizon: 0.0,
                max_time: Duration::from_secs(4),
                ..CertifyOptions::default()
            },
        )
        .unwrap();
        assert!(
            bound.l1.shell_radius.is_some() && bound.l1.upper < 2.0 * exact,
            "{name}: the shell's bound is what this case tests: {:?}",
            bound.l1
        );
    }
}

/// Tiny and huge radii and coefficients: the same one-sided kink at scales where the products
/// underflow below 1e-290 (where the interval operations widen unconditionally) or come near
/// overflow.
#[test]
fn tiny_and_huge_scales_are_bounded() {
    let cases = [
        case(
            "R = 1e-6",
            &["(x1 + abs(x1))*(1 + 1000000*x1)"],
            &["-0.5*x1"],
            1e-6,
            &[&[1e-6]],
            [Some(4.0), Some(4.0), Some(0.5)],
        ),
        case(
            "R = 1e6",
            &["(x1 + abs(x1))*(1 + 0.000001*x1)"],
            &["-0.5*x1"],
            1e6,
            &[&[1e6]],
            [Some(4.0), Some(4.0), Some(0.5)],
        ),
        case(
            "coefficient 1e-150",
            &["1e-150*(x1 + abs(x1))*(1 + x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[1.0]],
            [Some(4e-150), Some(4e-150), Some(0.5)],
        ),
        // ||f||^2 underflows to 0 here, so L1's sampled enclosure is 0: mu's is not.
        case(
            "coefficient 1e-300",
            &["1e-300*(x1 + abs(x1))*(1 + x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[1.0]],
            [None, Some(4e-300), Some(0.5)],
        ),
        case(
            "coefficient 1e150",
            &["1e150*(x1 + abs(x1))*(1 + x1)"],
            &["-0.5*x1"],
            1.0,
            &[&[1.0]],
            [Some(4e150), Some(4e150), Some(0.5)],
        ),
        case(
            "coefficient 1e300 in g",
            &["-x1"],
            &["1e300*(x1 - sat(x1))*(1 + x1)"],
            3.0,
            &[&[3.0]],
            [Some(1.0), Some(-1.0), None],
        ),
        case(
            "sat(1e6 x) on R = 1e-5",
            &["(x1 - sat(1000000*x1)/1000000)*(1 + x1)", "-x2"],
            &["-0.5*x1", "-0.5*x2"],
            1e-5,
            &[&[1e-5, 0.0], &[1e-6, 0.0], &[-1e-6, 0.0]],
            [None; 3],
        ),
    ];
    for c in &cases {
        check(c);
    }
}

/// A literal that no `f64` is (`0.1`, `3.2`, `8/3` written out, `pi`) is enclosed, not taken as its
/// nearest `f64`: the ratio `<x, c x> / |x|^2 = c` at `x = 1` is then an interval strictly
/// around the `f64`, on whichever side the real number lies. An exact one (`1.25`) stays thin,
/// which the kinks' one-sided slopes rely on (`sat(1.25*x1 - 1.25)` ends exactly at 0).
#[test]
fn inexact_literals_are_enclosed_exact_ones_stay_thin() {
    for literal in [
        "0.1",
        "0.3",
        "3.2",
        "2.6666666666666665",
        "1e-3",
        "0.7",
        "1e-300",
        "pi",
    ] {
        let system = System::parse(&[format!("{literal}*x1")], &["-x1".to_string()]).unwrap();
        let v: f64 = literal.parse().unwrap_or(std::f64::consts::PI);
        let r = ratio_at(&system, Quantity::Mu, 0.0, &[1.0]).unwrap();
        assert!(r.lo < v && v < r.hi, "{literal}: {r:?}");
    }
    for literal in ["1.25", "0.5", "3", "1e3", "2.5e-1"] {
        let system = System::parse(&[format!("{literal}*x1")], &["-x1".to_string()]).unwrap();
        let v: f64 = literal.parse().unwrap();
        let r = ratio_at(&system, Quantity::Mu, 0.0, &[1.0]).unwrap();
        assert!(r.lo == v && r.hi == v, "{literal}: {r:?}");
    }
}

/// `sin` and `cos` of intervals far from 0 that hold an extremum within an ulp or so of an
/// endpoint: `k 2 pi` computed in `f64` is off by about `k 2.4e-16` (plus its rounding), so an
/// extremum is found only with the margin `periodic` gives it. The intervals were found by a
/// search in 60-digit arithmetic; that each holds its extremum is checked here in double-double
/// arithmetic (`pi = PI + PI_LO`).
#[test]
fn extrema_of_sin_and_cos_far_from_zero_are_not_missed() {
    const PI_LO: f64 = 1.2246467991473532e-16;
    // (a, b, the extremum's multiple m of pi, sin or cos, max or min)
    let cases: [(f64, f64, f64, bool, bool); 4] = [
        (
            6283185402.998162,
            6283185402.999163,
            2.0 * 1000000015.0 + 0.5,
            true,
            true,
        ),
        (
            6283185421.847718,
            6283185421.848719,
            2.0 * 1000000018.0 + 0.5,
            true,
            true,
        ),
        (
            -6283183551.030293,
            -6283183551.029293,
            2.0 * -999999721.0 + 1.0,
            false,
            false,
        ),
        (
            -6283183431.649773,
            -6283183431.648772,
            2.0 * -999999702.0 + 1.0,
            false,
            false,
        ),
    ];
    for (a, b, m, is_sin, is_max) in cases {
        // m pi = p + e + m PI_LO exactly up to 1e-22: p - a and b - p are exact (Sterbenz).
        let p = m * std::f64::consts::PI;
        let e = m.mul_add(std::f64::consts::PI, -p);
        let tail = e + m * PI_LO;
        let (after_a, before_b) = ((p - a) + tail, (b - p) - tail);
        assert!(
            after_a > 1e-15 && before_b > 1e-15,
            "{a}..{b} does not hold {m} pi: {after_a}, {before_b}"
        );
        let x = Interval::new(a, b);
        let y = if is_sin { x.sin() } else { x.cos() };
        if is_max {
            assert_eq!(
                y.hi,
                1.0,
                "{} on {x:?}: {y:?}",
                if is_sin { "sin" } else { "cos" }
            );
        } else {
            assert_eq!(
                y.lo,
                -1.0,
                "{} on {x:?}: {y:?}",
                if is_sin { "sin" } else { "cos" }
            );
        }
    }
}
