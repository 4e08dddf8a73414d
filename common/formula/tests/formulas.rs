//! The formula language from outside: what parses, what each error names, evaluation.

use etic_formula::{Component, FormulaErrorKind, System, SystemError, MAX_DIMENSION};

fn value(f: &str, t: f64, x: &[f64]) -> f64 {
    let n = x.len();
    let mut fs = vec!["0".to_string(); n];
    fs[0] = f.to_string();
    let s = System::parse(&fs, &fs).unwrap_or_else(|e| panic!("{f}: {e}"));
    let mut out = vec![0.0; n];
    s.f_evaluator().eval(t, x, &mut out);
    out[0]
}

fn error(f: &str, n: usize) -> (usize, FormulaErrorKind) {
    let mut fs = vec!["0".to_string(); n];
    fs[0] = f.to_string();
    match System::parse(&fs, &fs) {
        Err(SystemError::Formula(e)) => {
            assert_eq!(e.component, Component::F(1));
            (e.column, e.kind)
        }
        other => panic!("{f}: expected a formula error, got {other:?}"),
    }
}

#[test]
fn operators_precedence_and_numbers() {
    let x = [2.0, 3.0, -1.0];
    assert_eq!(value("1 + 2*3 - 4/2", 0.0, &x), 5.0);
    assert_eq!(value("-x1^2", 0.0, &x), -4.0);
    assert_eq!(value("x1**2 * x2", 0.0, &x), 12.0);
    assert_eq!(value("2^3^2", 0.0, &x), 512.0);
    assert_eq!(value("x1^-1 + x1^(-2)", 0.0, &x), 0.75);
    assert_eq!(value("8/3*x3", 0.0, &x), -8.0 / 3.0);
    assert_eq!(value("1e-3 + .5 + 2.5E1", 0.0, &x), 0.001 + 0.5 + 25.0);
    assert_eq!(value("- -x2", 0.0, &x), 3.0);
    assert_eq!(value("(x1 + x2) * t", 2.0, &x), 10.0);
    assert_eq!(value("cos(pi*t)", 1.0, &x), -1.0);
}

#[test]
fn functions() {
    let x = [0.5, -2.0, 3.0];
    assert_eq!(
        value("sin(x1) + cos(x1) + tan(x1)", 0.0, &x),
        0.5f64.sin() + 0.5f64.cos() + 0.5f64.tan()
    );
    assert_eq!(
        value("tanh(x2) + exp(x1) + log(x3) + sqrt(x3)", 0.0, &x),
        (-2f64).tanh() + 0.5f64.exp() + 3f64.ln() + 3f64.sqrt()
    );
    assert_eq!(
        value("abs(x2) + sat(x2) + sat(x1) + sat(x3)", 0.0, &x),
        2.0 - 1.0 + 0.5 + 1.0
    );
    assert_eq!(value("min(x1, x2, x3) + max(x1, x2, x3)", 0.0, &x), 1.0);
}

#[test]
fn every_dimension_up_to_the_wire() {
    for n in 1..=MAX_DIMENSION {
        let f: Vec<String> = (1..=n).map(|i| format!("-x{i}")).collect();
        let s = System::parse(&f, &f).unwrap();
        assert_eq!(s.dim(), n);
    }
    let f: Vec<String> = (1..=MAX_DIMENSION + 1).map(|i| format!("-x{i}")).collect();
    assert_eq!(
        System::parse(&f, &f).unwrap_err(),
        SystemError::Dimension(MAX_DIMENSION + 1)
    );
    let none: [&str; 0] = [];
    assert_eq!(
        System::parse(&none, &none).unwrap_err(),
        SystemError::Dimension(0)
    );
    assert_eq!(
        System::parse(&["-x1", "-x2"], &["-x1"]).unwrap_err(),
        SystemError::Mismatch { f: 2, g: 1 }
    );
}

#[test]
fn errors_name_the_column_and_reason() {
    assert_eq!(error("", 1), (1, FormulaErrorKind::Empty));
    assert_eq!(
        error("x1 + $", 1),
        (6, FormulaErrorKind::UnexpectedChar('$'))
    );
    assert_eq!(
        error("x1 +", 1),
        (
            5,
            FormulaErrorKind::UnexpectedEnd("a number, a variable, a function or `(`")
        )
    );
    assert!(matches!(
        error("x1 x2", 2),
        (4, FormulaErrorKind::Unexpected { .. })
    ));
    assert!(matches!(
        error("2x1", 1),
        (2, FormulaErrorKind::Unexpected { .. })
    ));
    assert!(matches!(
        error("(x1 + 1", 1),
        (8, FormulaErrorKind::UnexpectedEnd("`)`"))
    ));
    assert_eq!(
        error("x1 + y", 1),
        (
            6,
            FormulaErrorKind::UnknownName {
                name: "y".into(),
                n: 1
            }
        )
    );
    assert_eq!(
        error("x1 + x3", 2),
        (
            6,
            FormulaErrorKind::VariableOutOfRange {
                name: "x3".into(),
                n: 2
            }
        )
    );
    assert_eq!(
        error("x0", 2),
        (
            1,
            FormulaErrorKind::VariableOutOfRange {
                name: "x0".into(),
                n: 2
            }
        )
    );
    assert!(matches!(
        error("3*sin(x1, x2)", 2),
        (3, FormulaErrorKind::WrongArity { .. })
    ));
    assert!(matches!(
        error("min(x1)", 2),
        (1, FormulaErrorKind::WrongArity { .. })
    ));
    assert_eq!(error("x1^x2", 2), (4, FormulaErrorKind::BadExponent));
    assert_eq!(error("x1^0.5", 2), (4, FormulaErrorKind::BadExponent));
    assert_eq!(
        error("1e999*x1", 1),
        (1, FormulaErrorKind::BadNumber("1e999".into()))
    );
    assert!(matches!(
        error("foo(x1)", 1),
        (1, FormulaErrorKind::UnknownName { .. })
    ));
    // The message is one line naming the formula, the column and what was expected.
    let e = System::parse(&["-x1", "x1 + y"], &["0", "0"])
        .unwrap_err()
        .to_string();
    assert_eq!(e, "f[2], column 6: unknown name `y`: expected x1..x2, t, pi or one of sin cos tan tanh exp log sqrt abs min max sat");
    let e = System::parse(&["-x1"], &["x1 ) "]).unwrap_err().to_string();
    assert!(e.starts_with("g[1], column 4: unexpected `)`"), "{e}");
}

#[test]
fn hostile_formulas_are_refused_not_crashed_on() {
    // Nesting that would exhaust the stack of a recursive parser or of the differentiation.
    let parens = format!("{}x1{}", "(".repeat(100_000), ")".repeat(100_000));
    assert_eq!(error(&parens, 1).1, FormulaErrorKind::TooDeep);
    let signs = format!("{}x1", "-".repeat(100_000));
    assert_eq!(error(&signs, 1).1, FormulaErrorKind::TooDeep);
    let chain = vec!["x1"; 100_000].join(" * ");
    assert_eq!(error(&chain, 1), (1, FormulaErrorKind::TooDeep));
    let terms: Vec<String> = (0..100_000).map(|i| format!("x1 + {i}")).collect();
    let args = format!("min({})", terms.join(", "));
    assert_eq!(error(&args, 1).1, FormulaErrorKind::TooDeep);
    // Just under the limit parses, and differentiates.
    let ok = vec!["x1"; 400].join(" * ");
    assert_eq!(value(&ok, 0.0, &[1.0]), 1.0);
    // Odd characters, numbers and names are errors with a column.
    assert!(matches!(
        error("x1 + é", 1),
        (6, FormulaErrorKind::UnknownName { .. })
    ));
    assert!(matches!(
        error("1.2.3*x1", 1),
        (1, FormulaErrorKind::BadNumber(_))
    ));
    assert!(matches!(
        error(". + x1", 1),
        (1, FormulaErrorKind::BadNumber(_))
    ));
    assert_eq!(error("x1^99999999999", 1).1, FormulaErrorKind::BadExponent);
    assert!(matches!(
        error("x1 + \u{0}", 1),
        (6, FormulaErrorKind::UnexpectedChar('\u{0}'))
    ));
}

#[test]
fn jacobians_in_points() {
    let s = System::parse(
        &["10*(x2 - x1)", "x1*(28 - x3) - x2", "x1*x2 - 8/3*x3"],
        &["-(0.9 + 0.05*sin(t))*x1", "-0.9*x2", "-0.9*x3"],
    )
    .unwrap();
    let x = [1.0, 2.0, 3.0];
    let mut j = [0.0; 9];
    s.jf_evaluator().eval(0.0, &x, &mut j);
    assert_eq!(
        j,
        [-10.0, 10.0, 0.0, 25.0, -1.0, -1.0, 2.0, 1.0, -8.0 / 3.0]
    );
    s.jg_evaluator().eval(1.0, &x, &mut j);
    assert_eq!(
        j,
        [
            -(0.9 + 0.05 * 1f64.sin()),
            0.0,
            0.0,
            0.0,
            -0.9,
            0.0,
            0.0,
            0.0,
            -0.9
        ]
    );
    assert!(s.reads_time(true) && !s.reads_time(false));
}

#[test]
fn an_eight_dimensional_network_parses_and_evaluates() {
    // The wire's largest dimension, every term coupled: the parse derives 64 Jacobian entries and
    // their 576 derivatives, once.
    let f: Vec<String> = (1..=8)
        .map(|i| {
            let terms: Vec<String> = (1..=8)
                .map(|j| format!("{}*tanh(x{j})", 0.1 * (i + j) as f64))
                .collect();
            format!(
                "-x{i} + {} + 0.01*sin(t)*x{i}*x{}",
                terms.join(" + "),
                i % 8 + 1
            )
        })
        .collect();
    let g: Vec<String> = (1..=8).map(|i| format!("-0.9*x{i}")).collect();
    let s = System::parse(&f, &g).unwrap();
    let (mut e, mut j) = (s.f_evaluator(), s.jf_evaluator());
    let (mut out, mut jac) = ([0.0; 8], [0.0; 64]);
    e.eval(0.0, &[0.0; 8], &mut out);
    assert_eq!(out, [0.0; 8]);
    j.eval(0.0, &[0.0; 8], &mut jac);
    // tanh'(0) = 1: the entries are the weights.
    assert!(
        (jac[0] - (-1.0 + 0.2)).abs() < 1e-15 && (jac[1] - 0.3).abs() < 1e-15,
        "{jac:?}"
    );
}
