//! Plants written as formulas, from the command line: the paper's example as formulas certifies
//! tighter constants than the paper's and holds the guarantee at a delay the paper's refuse, runs
//! the same events as the built-in plant, round-trips through `etic scenario show`, every example
//! runs, and every bad formula is refused in one line at its file, line and column.

use super::{etic, example, json_of, scratch_dir};
use serde_json::Value;

fn event_times(report: &Value) -> Vec<f64> {
    report["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["t_event"].as_f64().unwrap())
        .collect()
}

#[test]
fn the_papers_example_as_formulas_certifies_l1_below_6_46_and_tau_max_above_0_0715() {
    let paper = example("paper-formula.toml");
    let out = etic(&["bounds", "--scenario", &paper, "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let r = json_of(&out);
    let c = &r["certificate"];
    let (lower, upper) = (
        c["L1"]["lower"].as_f64().unwrap(),
        c["L1"]["upper"].as_f64().unwrap(),
    );
    // The true L1 lies in [||A + B||, max over the vertices ||A + B D||] = [6.3985, 6.4549].
    assert!((6.4549..=6.46).contains(&upper), "{c}");
    assert!(lower <= upper && lower >= 6.39, "{c}");
    assert_eq!(r["bounds"]["L1"], c["L1"]["upper"]);
    assert!(c["mu"]["upper"].as_f64().unwrap() <= 4.68, "{c}");
    assert!(
        r["bounds"]["tau_max"].as_f64().unwrap() >= 0.0715,
        "{}",
        r["bounds"]
    );
    for key in [
        "witness_x",
        "witness_t",
        "boxes",
        "seconds",
        "gap",
        "converged",
    ] {
        assert!(c["L1"].get(key).is_some(), "certificate.L1.{key}");
    }
    let text = String::from_utf8(etic(&["bounds", "--scenario", &paper]).stdout).unwrap();
    assert!(
        text.contains("    L1 in [6.39") && text.contains("  tau_max = 0.0716"),
        "{text}"
    );
    // The built-in plant is certified by the hull of its vertex matrices, to the same L1.
    let built_in = json_of(&etic(&["bounds", "--json"]));
    assert_eq!(built_in["certificate"]["method"], "vertices");
    let (hull, formula) = (&built_in["bounds"]["L1"], &r["bounds"]["L1"]);
    assert!(
        (hull.as_f64().unwrap() - formula.as_f64().unwrap()).abs() < 1e-9,
        "{hull} vs {formula}"
    );
}

#[test]
fn at_tau_0_065_the_certified_constants_hold_the_guarantee_the_papers_refuse() {
    let out = etic(&[
        "simulate",
        "--scenario",
        &example("paper-formula.toml"),
        "--tau",
        "0.065",
        "--json",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let r = json_of(&out);
    for key in ["admissible", "zeno_free", "envelope_ok", "stable"] {
        assert_eq!(r["verdict"][key], Value::Bool(true), "verdict.{key}");
    }
    let paper = etic(&[
        "bounds",
        "--scenario",
        &example("etm1.toml"),
        "--tau",
        "0.065",
        "--constants",
        "paper",
    ]);
    assert_eq!(paper.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&paper.stdout).contains("verdict: NOT admissible"));
}

#[test]
fn the_papers_example_as_formulas_fires_the_built_in_plants_events() {
    for trigger in ["etm1", "etm2", "etm3"] {
        let run = |file: &str| {
            let out = etic(&[
                "simulate",
                "--scenario",
                &example(file),
                "--trigger",
                trigger,
                "--json",
            ]);
            event_times(&json_of(&out))
        };
        let (formula, built_in) = (run("paper-formula.toml"), run("etm1.toml"));
        assert!(built_in.len() >= 5, "{trigger}: {built_in:?}");
        assert_eq!(formula.len(), built_in.len(), "{trigger}");
        for (a, b) in formula.iter().zip(&built_in) {
            assert!(
                (a - b).abs() < 1e-6,
                "{trigger}: {formula:?} vs {built_in:?}"
            );
        }
    }
}

#[test]
fn scenario_show_writes_a_formula_plant_back_as_a_file_that_runs_the_same() {
    let dir = scratch_dir("formula-show");
    let shown = etic(&["scenario", "show", "--scenario", &example("lorenz.toml")]);
    assert_eq!(shown.status.code(), Some(0));
    let text = String::from_utf8(shown.stdout).unwrap();
    assert!(
        text.contains("model = \"formula\"") && text.contains("radius = 10"),
        "{text}"
    );
    let path = dir.join("shown.toml");
    std::fs::write(&path, &text).unwrap();
    let again = etic(&["scenario", "show", "--scenario", path.to_str().unwrap()]);
    assert_eq!(String::from_utf8(again.stdout).unwrap(), text);
    let simulate = |file: &str| {
        let mut r = json_of(&etic(&["simulate", "--scenario", file, "--json"]));
        r["stats"] = Value::Null;
        r
    };
    assert_eq!(
        simulate(path.to_str().unwrap()),
        simulate(&example("lorenz.toml"))
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn every_formula_example_certifies_and_holds_its_guarantee() {
    for name in ["paper-formula", "lorenz", "chua", "pendulum", "oscillator"] {
        let file = example(&format!("{name}.toml"));
        let bounds = json_of(&etic(&["bounds", "--scenario", &file, "--json"]));
        let tau_max = bounds["bounds"]["tau_max"].as_f64().unwrap();
        let tau = bounds["params"]["tau"].as_f64().unwrap();
        assert!(tau < tau_max, "{name}: tau {tau}, tau_max {tau_max}");
        for constant in ["L1", "mu", "L2"] {
            let c = &bounds["certificate"][constant];
            assert!(
                c["lower"].as_f64() <= c["upper"].as_f64(),
                "{name} {constant}: {c}"
            );
        }
        for trigger in ["etm1", "etm2", "etm3"] {
            let out = etic(&[
                "simulate",
                "--scenario",
                &file,
                "--trigger",
                trigger,
                "--json",
            ]);
            let r = json_of(&out);
            assert_eq!(
                out.status.code(),
                Some(0),
                "{name} {trigger}: {}",
                r["verdict"]
            );
        }
    }
}

#[test]
fn a_bad_formula_plant_is_refused_in_one_line_at_its_place() {
    let dir = scratch_dir("formula-bad");
    let plant = |f: &str, g: &str, extra: &str| {
        format!("[plant]\nmodel = \"formula\"\nf = {f}\ng = {g}\n{extra}[simulation]\nx0 = [0.1, 0.2]\n")
    };
    let ok_g = r#"["-x1", "-x2"]"#;
    let cases: Vec<(String, &str)> = vec![
        (
            plant(r#"["x2", "-x1*(1 + sin(t))"]"#, ok_g, ""),
            ":3:26: f[2]: `t` in f",
        ),
        (
            plant(r#"["x2", "-x1 * * x2"]"#, ok_g, ""),
            ":3:19: f[2]: unexpected `*`",
        ),
        (
            plant(r#"["x2", "-x1 + \u00e9"]"#, ok_g, ""),
            ":3:19: f[2]: unknown name `é`",
        ),
        (
            plant(r#"["x2", "cos(x1) - x2"]"#, ok_g, ""),
            ":3:13: f[2] = `cos(x1) - x2` is 1 at x = 0",
        ),
        (
            plant(r#"["x2", "-x1"]"#, r#"["-x1", "0.1 - x2"]"#, ""),
            ":4:14: g[2] = `0.1 - x2` is 0.1",
        ),
        (
            plant(r#"["x2", "-x1 - x1*x2"]"#, ok_g, ""),
            ":3:19: f[2]: `x1*x2` has a derivative",
        ),
        (
            plant(r#"["x2", "-x1/(1 - x2)"]"#, ok_g, "radius = 2\n"),
            ":3:13: f[2]: `-x1/(1 - x2)`: it divides by an interval that contains 0",
        ),
        (
            plant(r#"["x2", "-x1"]"#, r#"["-x1"]"#, ""),
            ":4:5: g must have 2 formulas like f",
        ),
        (
            plant(r#"["x2", "-x3"]"#, ok_g, ""),
            ":3:14: f[2]: `x3` is not a variable",
        ),
        (
            plant(r#"["x2", "-x1"]"#, ok_g, "p = [[1.0, 0.5], [0.0, 1.0]]\n"),
            ":5:19: p is not symmetric: p[1][2] = 0.5 but p[2][1] = 0",
        ),
        (
            plant(r#"["x2", "-x1"]"#, ok_g, "p = [[1.0, 2.0], [2.0, 1.0]]\n"),
            ":5:5: p is not positive definite",
        ),
        (
            plant(
                r#"["x2", "-x1"]"#,
                ok_g,
                "p = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]\n",
            ),
            ":5:5: p must be 2 rows of 2 numbers",
        ),
        (
            plant(
                r#"["x2", "-x1"]"#,
                ok_g,
                "p = [[1.0, 0.0], [0.0, \"one\"]]\n",
            ),
            ":5:24: p[2][2] must be a finite number, got \"one\"",
        ),
        (
            plant(r#"["x2", "-x1"]"#, ok_g, "p = \"lyapunov\"\n"),
            ":5:5: the linearisation J0 = J_f(0, 0) has an eigenvalue with real part 0 >= 0",
        ),
        (
            plant(r#"["x2", "-x1 - x2"]"#, ok_g, "p = \"cholesky\"\n"),
            ":5:5: p must be 2 rows of 2 numbers",
        ),
        (
            plant(r#"["x2", "-x1 - x2"]"#, ok_g, "certify_budget = 0\n"),
            ":5:18: certify_budget: 0 boxes: expected 1 to 10000000 boxes",
        ),
        (
            plant(
                r#"["x2", "-x1 - x2"]"#,
                ok_g,
                "certify_budget = \"30 minutes\"\n",
            ),
            ":5:18: certify_budget: \"30 minutes\": expected a number of boxes",
        ),
        (
            plant(r#"["x2", "-x1 - x2"]"#, ok_g, "certify_budget = 2.5\n"),
            ":5:18: certify_budget must be a number of boxes (500000) or a string",
        ),
        (
            plant(r#"["x2", "-x1"]"#, ok_g, "radius = 0\n"),
            ":5:10: radius must be a positive number",
        ),
        (
            plant(&format!("[{}]", ["\"-x1\""; 9].join(", ")), ok_g, ""),
            ":3:5: f must have 1 to 8 formulas",
        ),
        (
            plant(r#"["x2", "-x1", "-x3"]"#, r#"["-x1", "-x2", "-x3"]"#, ""),
            ":6:6: x0 must have 3 components for the formula plant, got 2",
        ),
    ];
    for (i, (text, expected)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{i}.toml"));
        std::fs::write(&path, text).unwrap();
        for command in ["bounds", "simulate"] {
            let out = etic(&[command, "--scenario", path.to_str().unwrap()]);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{text}: {stderr}");
            assert!(out.stdout.is_empty(), "{text}");
            assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
            let place = format!("etic: {}{expected}", path.display());
            assert!(
                stderr.starts_with(&place),
                "{text}\n{stderr}\nexpected {place}"
            );
        }
    }
    // Nothing left behind: only the files the test wrote.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), cases.len());
    std::fs::remove_dir_all(&dir).unwrap();
}

// Soundness: at 1000 random points of each example's ball (and times of its horizon) no ratio
// the constants bound exceeds the certified bound the theorem is evaluated with.
#[test]
fn no_sampled_point_of_an_example_exceeds_its_certified_constants() {
    use etic_model::plants::PlantSpec;
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut unit = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for name in ["paper-formula", "lorenz", "chua", "pendulum"] {
        let scenario = etic_spec::scenario::ScenarioArgs {
            scenario: Some(example(&format!("{name}.toml")).into()),
            ..Default::default()
        }
        .validate()
        .unwrap();
        let PlantSpec::Formula(spec) = &scenario.plant else {
            panic!("{name}: {:?}", scenario.plant)
        };
        let c = spec.constants();
        let n = spec.dim();
        let (mut f, mut g) = (spec.system().f_evaluator(), spec.system().g_evaluator());
        let (mut fx, mut gx) = (vec![0.0; n], vec![0.0; n]);
        for _ in 0..1000 {
            // A direction, and a norm spread over many scales inside the ball.
            let mut x: Vec<f64> = (0..n).map(|_| unit() * 2.0 - 1.0).collect();
            let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
            let r = c.radius.min(100.0) * 10f64.powf(-4.0 * unit());
            x.iter_mut().for_each(|v| *v *= r / norm);
            let t = unit() * scenario.horizon;
            f.eval(t, &x, &mut fx);
            g.eval(t, &x, &mut gx);
            let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
            let nx = norm(&x);
            let jump: Vec<f64> = x.iter().zip(&gx).map(|(a, b)| a + b).collect();
            let inner: f64 = x.iter().zip(&fx).map(|(a, b)| a * b).sum();
            let slack = 1.0 + 1e-12;
            assert!(norm(&fx) / nx <= c.l1 * slack, "{name} L1 at {x:?}");
            assert!(inner / (nx * nx) <= c.mu * slack, "{name} mu at {x:?}");
            assert!(
                norm(&jump) / nx <= c.l2 * slack,
                "{name} L2 at {x:?}, t = {t}"
            );
        }
    }
}

// A hostile file cannot overflow the stack: a formula nested deeper than etic-formula's limit
// (parentheses, a chain of terms, nested calls) or past the length limit is refused in one line,
// exit 2; one nested just inside the depth limit is parsed, differentiated and certified.
#[test]
fn a_formula_nested_as_deep_as_its_length_allows_is_certified_and_a_longer_one_refused() {
    let dir = scratch_dir("formula-deep");
    let file = |name: &str, f: &str| {
        let path = dir.join(name);
        let text = format!(
            "[plant]\nmodel = \"formula\"\nf = [\"{f}\"]\ng = [\"-x1\"]\nradius = 1\n[simulation]\nx0 = [0.1]\n"
        );
        std::fs::write(&path, text).unwrap();
        path.to_str().unwrap().to_string()
    };
    let depth = etic_formula::MAX_DEPTH;
    let inside = format!("-{}x1{}", "(".repeat(depth - 10), ")".repeat(depth - 10));
    let out = etic(&[
        "bounds",
        "--scenario",
        &file("inside.toml", &inside),
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // x1' = -x1 with g = -x1 meets every condition: bounds exits 0, whatever the nesting.
    assert_eq!(out.status.code(), Some(0), "inside: {stderr}");
    assert!(json_of(&out)["certificate"]["L1"]["upper"]
        .as_f64()
        .is_some());
    let deep = format!("{}x1{}", "(".repeat(9999), ")".repeat(9999));
    let sum = vec!["-x1"; 6666].join("");
    let nested_max = format!("{}0{}", "max(x1,".repeat(2499), ")".repeat(2499));
    for (name, f) in [
        ("deep.toml", deep),
        ("sum.toml", sum),
        ("max.toml", nested_max),
    ] {
        let out = etic(&["bounds", "--scenario", &file(name, &f)]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{name}: {stderr}");
        assert!(
            stderr.contains(&format!("nests deeper than {depth} levels")),
            "{name}: {stderr}"
        );
    }
    let long = format!("{}x1{}", "(".repeat(10_000), ")".repeat(10_000));
    let path = file("long.toml", &long);
    let out = etic(&["bounds", "--scenario", &path]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with(&format!(
            "etic: {path}:3:7: f[1]: the formula has 20002 characters"
        )),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// The wire card carries the formulas, so that a plant of the user's own can check it runs the
// system the run certifies; a built-in plant's card has none.
#[test]
fn the_wire_card_carries_a_formula_plants_system() {
    let card = |args: &[&str]| {
        let mut all = vec!["scenario", "wire", "--run-id", "tformulacard"];
        all.extend_from_slice(args);
        json_of(&etic(&all))["plant"].clone()
    };
    let plant = card(&["--scenario", &example("lorenz.toml")]);
    assert_eq!(plant["model"], "formula");
    assert_eq!(plant["formulas"]["f"][1], "x1*(28 - x3) - x2");
    assert_eq!(plant["formulas"]["g"][0], "-(0.9 + 0.05*sin(t))*x1");
    assert_eq!(plant["formulas"]["R"], 10.0);
    assert!(plant["formulas"].get("P").is_none(), "V = ||x|| has no P");
    assert!(card(&[]).get("formulas").is_none());
    // A weighted V: the card carries P, solved, so that a plant of one's own sees the same V.
    let weighted = card(&["--scenario", &example("oscillator.toml")]);
    let p = &weighted["formulas"]["P"];
    assert_eq!(p.as_array().map(Vec::len), Some(2), "{weighted}");
    assert_eq!(p[0][1], p[1][0]);
    assert!(p[0][0].as_f64().unwrap() > 8.0, "{p}");
}

/// A role binary (built beside `etic` by `cargo test --workspace`) run with `args`.
fn role(name: &str, args: &[&str]) -> std::process::Output {
    let path = std::path::Path::new(env!("CARGO_BIN_EXE_etic")).with_file_name(name);
    assert!(
        path.is_file(),
        "{} is missing: run the tests with `cargo test --workspace`",
        path.display()
    );
    std::process::Command::new(path)
        .args(args)
        .output()
        .expect("the role binary runs")
}

/// `V(x) = ||S x||` for `S` row-major.
fn weighted_norm(s: &[f64], x: &[f64]) -> f64 {
    let n = x.len();
    (0..n)
        .map(|i| (0..n).map(|j| s[i * n + j] * x[j]).sum::<f64>().powi(2))
        .sum::<f64>()
        .sqrt()
}

// The oscillator of examples/oscillator.toml: in V = ||x|| its skewed Jacobian gives L1 = 25.3
// and tau_max = 0.0241; in the Lyapunov equation's P norm L1 = 5.74 and tau_max = 0.0944, and a
// P given by hand (the solved one, rounded) certifies as much. The report says which V, with P
// and S.
#[test]
fn a_weight_solved_or_given_certifies_the_oscillator_a_larger_tau_max() {
    let dir = scratch_dir("formula-weight");
    let oscillator = example("oscillator.toml");
    let text = std::fs::read_to_string(&oscillator).unwrap();
    let bounds = |path: &std::path::Path| {
        json_of(&etic(&[
            "bounds",
            "--scenario",
            path.to_str().unwrap(),
            "--json",
        ]))
    };
    let solved = bounds(std::path::Path::new(&oscillator));
    let c = &solved["certificate"];
    assert_eq!(c["lyapunov"], "sqrt(x' P x)");
    assert_eq!(c["p_from"], "lyapunov");
    assert_eq!(c["P"].as_array().unwrap().len(), 2);
    assert!(
        c["S"][1][0].as_f64() == Some(0.0),
        "S is upper triangular: {c}"
    );
    let tau_max = |r: &Value| r["bounds"]["tau_max"].as_f64().unwrap();
    assert!(tau_max(&solved) > 0.09, "{}", solved["bounds"]);
    assert!(c["L1"]["upper"].as_f64().unwrap() < 6.0, "{c}");
    assert!(
        c["mu"]["upper"].as_f64().unwrap() < 0.0,
        "the P log norm is negative: {c}"
    );
    let euclidean_path = dir.join("euclid.toml");
    std::fs::write(&euclidean_path, text.replace("p = \"lyapunov\"\n", "")).unwrap();
    let euclidean = bounds(&euclidean_path);
    assert!(tau_max(&euclidean) < 0.025, "{}", euclidean["bounds"]);
    assert!(euclidean["certificate"]["mu"]["upper"].as_f64().unwrap() > 10.0);
    assert!(euclidean["certificate"]["P"].is_null());
    let given_path = dir.join("given.toml");
    std::fs::write(
        &given_path,
        text.replace("p = \"lyapunov\"", "p = [[8.7, 0.02], [0.02, 0.35]]"),
    )
    .unwrap();
    let given = bounds(&given_path);
    assert_eq!(given["certificate"]["p_from"], "given");
    assert_eq!(given["certificate"]["P"][1][1], 0.35);
    assert!(tau_max(&given) > 0.09, "{}", given["bounds"]);
    let human = String::from_utf8(etic(&["bounds", "--scenario", &oscillator]).stdout).unwrap();
    assert!(
        human.contains("certified for V = sqrt(x' P x) in the coordinates z = S x")
            && human.contains("(solved from J0' P + P J0 = -I)"),
        "{human}"
    );
    // Written back with the keyword, and the file that reads back runs the same.
    let shown =
        String::from_utf8(etic(&["scenario", "show", "--scenario", &oscillator]).stdout).unwrap();
    assert!(shown.contains("p = \"lyapunov\""), "{shown}");
    let shown_given = etic(&[
        "scenario",
        "show",
        "--scenario",
        given_path.to_str().unwrap(),
    ]);
    let shown_given = String::from_utf8(shown_given.stdout).unwrap();
    assert!(
        shown_given.contains("p = [[8.7, 0.02], [0.02, 0.35]]"),
        "{shown_given}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// Soundness in the P norm: at 1000 random points of the ball per system (and times of its
// horizon) the sampled ||S f(x)|| / ||S x||, <S x, S f(x)> / ||S x||^2 and ||S (x + g)|| / ||S x||
// never exceed the certified L1, mu (its upper bound, before the floor) and L2.
#[test]
fn no_sampled_point_exceeds_the_constants_certified_in_a_p_norm() {
    use etic_model::plants::PlantSpec;
    let dir = scratch_dir("formula-p-sound");
    let pendulum = std::fs::read_to_string(example("pendulum.toml")).unwrap();
    let weighted_pendulum = dir.join("pendulum-p.toml");
    std::fs::write(
        &weighted_pendulum,
        pendulum.replace("g = [", "p = \"lyapunov\"\ng = ["),
    )
    .unwrap();
    let lorenz = std::fs::read_to_string(example("lorenz.toml")).unwrap();
    let weighted_lorenz = dir.join("lorenz-p.toml");
    std::fs::write(
        &weighted_lorenz,
        lorenz.replace(
            "g = [",
            "p = [[2.0, 0.5, 0.0], [0.5, 1.0, 0.0], [0.0, 0.0, 1.5]]\ng = [",
        ),
    )
    .unwrap();
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut unit = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for file in [
        example("oscillator.toml"),
        weighted_pendulum.display().to_string(),
        weighted_lorenz.display().to_string(),
    ] {
        let scenario = etic_spec::scenario::ScenarioArgs {
            scenario: Some(file.clone().into()),
            ..Default::default()
        }
        .validate()
        .unwrap();
        let PlantSpec::Formula(spec) = &scenario.plant else {
            panic!("{file}: {:?}", scenario.plant)
        };
        let s = spec.factor().expect("a weighted V").to_vec();
        let c = spec.constants();
        let mu_upper = spec.certificate().mu.upper;
        let n = spec.dim();
        let (mut f, mut g) = (spec.system().f_evaluator(), spec.system().g_evaluator());
        let (mut fx, mut gx) = (vec![0.0; n], vec![0.0; n]);
        let sv = |v: &[f64]| -> Vec<f64> {
            (0..n)
                .map(|i| (0..n).map(|j| s[i * n + j] * v[j]).sum())
                .collect()
        };
        for _ in 0..1000 {
            // A direction, scaled to a V spread over many scales inside {x : V(x) <= R}.
            let mut x: Vec<f64> = (0..n).map(|_| unit() * 2.0 - 1.0).collect();
            let v = weighted_norm(&s, &x);
            let r = c.radius.min(100.0) * 10f64.powf(-4.0 * unit());
            x.iter_mut().for_each(|a| *a *= r / v);
            let t = unit() * scenario.horizon;
            f.eval(t, &x, &mut fx);
            g.eval(t, &x, &mut gx);
            let vx = weighted_norm(&s, &x);
            assert!(vx <= c.radius * (1.0 + 1e-12));
            let jump: Vec<f64> = x.iter().zip(&gx).map(|(a, b)| a + b).collect();
            let inner: f64 = sv(&x).iter().zip(sv(&fx)).map(|(a, b)| a * b).sum();
            let slack = 1.0 + 1e-12;
            assert!(
                weighted_norm(&s, &fx) / vx <= c.l1 * slack,
                "{file} L1 at {x:?}"
            );
            assert!(
                inner / (vx * vx) <= mu_upper + 1e-12 * mu_upper.abs().max(1.0),
                "{file} mu at {x:?}: {} > {mu_upper}",
                inner / (vx * vx)
            );
            assert!(
                weighted_norm(&s, &jump) / vx <= c.l2 * slack,
                "{file} L2 at {x:?}, t = {t}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

// The trigger's V is the plant's: in simulate's trajectory V at t = 0 is sqrt(x0' P x0), not
// ||x0||, every ETM1 event is where that V crosses the line, and the report names V with P.
#[test]
fn the_loops_v_is_sqrt_x_p_x() {
    let dir = scratch_dir("formula-v");
    let csv = dir.join("trajectory.csv");
    let out = etic(&[
        "simulate",
        "--scenario",
        &example("oscillator.toml"),
        "--csv",
        csv.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let r = json_of(&out);
    let w = &r["lyapunov"];
    assert_eq!(w["V"], "sqrt(x' P x)");
    let p: Vec<f64> = w["P"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|row| row.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
        .collect();
    let x0 = [0.2, 0.4];
    let quadratic = x0[0] * (p[0] * x0[0] + p[1] * x0[1]) + x0[1] * (p[2] * x0[0] + p[3] * x0[1]);
    let v0 = quadratic.sqrt();
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let first: Vec<f64> = text
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|c| c.parse().unwrap())
        .collect();
    let column = header.iter().position(|h| *h == "V").unwrap();
    assert_eq!(first[0], 0.0);
    assert!(
        (first[column] - v0).abs() <= 1e-12 * v0,
        "V(x0) = {} against {v0}",
        first[column]
    );
    assert!(
        (v0 - (0.2f64.hypot(0.4))).abs() > 0.1,
        "the weighted V differs from ||x0||"
    );
    let bounds_v0 = r["bounds"]["conditions"][0]["lhs"].as_f64().unwrap();
    assert!(
        (bounds_v0 - v0).abs() <= 1e-12 * v0,
        "x0_in_ball's V(x0) {bounds_v0}"
    );
    let (a, b) = (1.0, 2.0);
    let events = r["events"].as_array().unwrap();
    assert!(!events.is_empty());
    for e in events {
        let (t, v) = (
            e["t_event"].as_f64().unwrap(),
            e["norm_at_event"].as_f64().unwrap(),
        );
        let line = a * f64::exp(-b * t);
        assert!(
            (v / line - 1.0).abs() < 1e-6,
            "event at {t}: V {v}, line {line}"
        );
    }
    let human =
        String::from_utf8(etic(&["simulate", "--scenario", &example("oscillator.toml")]).stdout)
            .unwrap();
    assert!(
        human
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("  V = sqrt(x' P x), P = [["),
        "{human}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

// --certify-budget: a budget of boxes is spent and said so; its value is written back to the spec;
// a bad one, one for a plant it does not apply to, and a time budget for `etic run` are refused in
// one line, exit 2.
#[test]
fn the_certify_budget_is_spent_shown_and_refused_when_bad() {
    let lorenz = example("lorenz.toml");
    let small = json_of(&etic(&[
        "bounds",
        "--scenario",
        &lorenz,
        "--certify-budget",
        "300",
        "--json",
    ]));
    let budget = &small["certificate"]["budget"];
    assert_eq!(budget["boxes"], 300);
    assert_eq!(budget["seconds"], 20.0);
    assert_eq!(budget["spent"], true);
    let l1 = &small["certificate"]["L1"];
    assert!(l1["boxes"].as_u64().unwrap() <= 301, "{l1}");
    let default = json_of(&etic(&["bounds", "--scenario", &lorenz, "--json"]));
    assert!(
        small["bounds"]["L1"].as_f64() > default["bounds"]["L1"].as_f64(),
        "a smaller budget gives a looser bound"
    );
    let human = String::from_utf8(
        etic(&[
            "bounds",
            "--scenario",
            &lorenz,
            "--certify-budget",
            "300,5s",
        ])
        .stdout,
    )
    .unwrap();
    assert!(
        human.contains("    budget spent: 300 boxes and 5 s per constant (--certify-budget)"),
        "{human}"
    );
    let shown = String::from_utf8(
        etic(&[
            "scenario",
            "show",
            "--scenario",
            &lorenz,
            "--certify-budget",
            "300,5s",
        ])
        .stdout,
    )
    .unwrap();
    assert!(shown.contains("certify_budget = \"300,5s\""), "{shown}");
    // The spec written back reads back to itself, budget and weight included.
    let dir = scratch_dir("formula-budget");
    let written = dir.join("shown.toml");
    let oscillator = String::from_utf8(
        etic(&[
            "scenario",
            "show",
            "--scenario",
            &example("oscillator.toml"),
            "--certify-budget",
            "5000",
        ])
        .stdout,
    )
    .unwrap();
    std::fs::write(&written, &oscillator).unwrap();
    let again = etic(&["scenario", "show", "--scenario", written.to_str().unwrap()]);
    assert_eq!(String::from_utf8(again.stdout).unwrap(), oscillator);
    assert!(
        oscillator.contains("certify_budget = \"5000\"") && oscillator.contains("p = \"lyapunov\"")
    );
    // A time budget in the file is refused by `etic run` (and by every role) where it stands.
    let timed = dir.join("timed.toml");
    let lorenz_text = std::fs::read_to_string(&lorenz).unwrap();
    std::fs::write(
        &timed,
        lorenz_text.replace("g = [", "certify_budget = \"30s\"\ng = ["),
    )
    .unwrap();
    for program in ["run", "plant"] {
        let out = if program == "run" {
            etic(&["run", "--scenario", timed.to_str().unwrap()])
        } else {
            role(
                "plant",
                &["--scenario", timed.to_str().unwrap(), "--run-id", "tbudget"],
            )
        };
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{program}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(&format!("{}:", timed.display()))
                && stderr
                    .contains(": certify_budget: \"30s\": a time budget does not apply to a run"),
            "{program}: {stderr}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
    for (args, expected) in [
        (
            vec!["bounds", "--scenario", &lorenz, "--certify-budget", "0"],
            "etic: --certify-budget: 0 boxes: expected 1 to 10000000",
        ),
        (
            vec!["bounds", "--scenario", &lorenz, "--certify-budget", "5x"],
            "etic: --certify-budget: \"5x\": expected a number of boxes",
        ),
        (
            vec!["bounds", "--scenario", &lorenz, "--certify-budget", "0s"],
            "etic: --certify-budget: 0s: expected a time per constant",
        ),
        (
            vec!["bounds", "--certify-budget", "1000"],
            "etic: --certify-budget: it applies to a formula plant only",
        ),
        (
            vec!["run", "--scenario", &lorenz, "--certify-budget", "1000,30s"],
            "etic: --certify-budget: \"1000,30s\": a time budget does not apply to a run",
        ),
    ] {
        let out = etic(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.starts_with(expected), "{args:?}: {stderr}");
    }
}
