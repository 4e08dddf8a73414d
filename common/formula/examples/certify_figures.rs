//! Prints the certified constants and the time they took for the examples the tests certify:
//! `cargo run --release -p etic-formula --example certify_figures` (one core, as measured).

use std::time::Duration;

use etic_formula::certify::{certify, CertifyOptions};
use etic_formula::System;

fn main() {
    for (name, system, radius, horizon) in examples() {
        let options = CertifyOptions {
            radius,
            horizon,
            max_time: Duration::from_secs(60),
            ..CertifyOptions::default()
        };
        match certify(&system, &options) {
            Ok(c) => {
                println!("{name} (R = {radius}, T = {horizon}):");
                for b in [&c.l1, &c.mu, &c.l2] {
                    println!(
                        "  {:>2} in [{:.6}, {:.6}]  gap {:.3} %  sup of the Jacobian's >= {:.6}  {} boxes  {:.3} s{}  x* = {:.4?} t* = {:.4}",
                        b.quantity.to_string(),
                        b.lower,
                        b.upper,
                        100.0 * b.gap(),
                        b.jacobian_lower,
                        b.boxes,
                        b.elapsed.as_secs_f64(),
                        if b.converged { "" } else { " (budget spent)" },
                        b.witness_x,
                        b.witness_t
                    );
                }
            }
            Err(e) => println!("{name}: {e}"),
        }
    }
}

/// The examples: the paper's, Lorenz, a damped pendulum and a 6-D network.
pub fn examples() -> Vec<(&'static str, System, f64, f64)> {
    vec![
        ("paper", paper(), f64::INFINITY, 10.0),
        ("lorenz", lorenz(), 50.0, 10.0),
        ("pendulum", pendulum(), f64::INFINITY, 10.0),
        ("six", six(), 5.0, 10.0),
    ]
}

fn paper() -> System {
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
    ];
    System::parse(&f, &g.map(String::from)).unwrap()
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
