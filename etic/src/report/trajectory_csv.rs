//! The recorded trajectory as CSV (`etic simulate --csv`): one row per recorded point with the
//! state, `V` and the threshold line, so the run can be redrawn or checked in any tool.

use crate::closed_loop::simulate::TrajectoryPoint;
use etic_model::theory::ThresholdLine;
use std::fmt::Write as _;

/// The CSV text: header `t,x1,..,xN,V,threshold`, then one row per point. Numbers print in
/// Rust's shortest round-trip form, so reading them back gives the same `f64`s.
pub fn trajectory_csv(trajectory: &[TrajectoryPoint], dim: usize, line: ThresholdLine) -> String {
    let mut out = String::from("t");
    for i in 1..=dim {
        let _ = write!(out, ",x{i}");
    }
    out.push_str(",V,threshold\n");
    for p in trajectory {
        let _ = write!(out, "{}", p.t);
        for x in &p.x {
            let _ = write!(out, ",{x}");
        }
        let _ = writeln!(out, ",{},{}", p.v, line.at(p.t));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_names_every_column_and_rows_round_trip() {
        let line = ThresholdLine { a: 0.294, b: 0.1 };
        let points = [
            TrajectoryPoint {
                t: 0.0,
                x: vec![0.1, 0.2, -0.1],
                v: 0.245,
            },
            TrajectoryPoint {
                t: 1.05,
                x: vec![1e-3, -2.5e-7, 3.0],
                v: 0.1,
            },
        ];
        let csv = trajectory_csv(&points, 3, line);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "t,x1,x2,x3,V,threshold");
        assert_eq!(lines.len(), 3);
        let row: Vec<f64> = lines[2].split(',').map(|f| f.parse().unwrap()).collect();
        assert_eq!(row, vec![1.05, 1e-3, -2.5e-7, 3.0, 0.1, line.at(1.05)]);
        assert!(lines[1].starts_with("0,0.1,0.2,-0.1,"), "{}", lines[1]);
    }

    #[test]
    fn an_empty_trajectory_still_has_its_header() {
        let csv = trajectory_csv(&[], 2, ThresholdLine { a: 1.0, b: 1.0 });
        assert_eq!(csv, "t,x1,x2,V,threshold\n");
    }
}
