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
    for name in ["paper-formula", "lorenz", "chua", "pendulum"] {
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
            plant(r#"["x2", "-x1"]"#, ok_g, "p = [[1.0, 0.0], [0.0, 1.0]]\n"),
            ":5:5: p is not supported yet",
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
    assert!(matches!(out.status.code(), Some(0 | 1)), "inside: {stderr}");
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
    assert!(card(&[]).get("formulas").is_none());
}
