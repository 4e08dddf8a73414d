//! `etic-bench loop --compare DIR`: each run of this build alternated with another build's run of
//! the same speed and kind, that build's own `etic-bench loop` (in DIR, its roles beside it) run
//! for one speed and read back from its JSON, so that two builds meet the same machine.

use anyhow::{Context, Result};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Flags of this invocation that the compared run gets from this build, with a value each.
const REPLACED_WITH_VALUE: [&str; 8] = [
    "--speeds",
    "--replicas",
    "--realtime",
    "--transport",
    "--plot-dir",
    "--run-id-prefix",
    "--compare",
    "--impulses",
];

/// One run of the compared build, as its report gave it.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct ComparedRow {
    pub speed: f64,
    /// The kind of run, as this build names it (`2`, `2/1 realtime`, ...).
    pub kind: String,
    pub events: u64,
    pub impulses: u64,
    pub violations: u64,
    pub late_snapshot: u64,
    pub uncertain: u64,
    pub stop: String,
    pub cores_used: f64,
    /// The compared build's whole row, whatever fields that build reports.
    pub row: serde_json::Value,
}

impl ComparedRow {
    /// Whether the run held the guarantee over `impulses` (as `loop_bench::held`).
    pub fn held(&self, impulses: u64) -> bool {
        self.violations == 0
            && self.uncertain == 0
            && self.stop == "horizon"
            && self.impulses >= impulses
    }
}

/// The compared build's `etic-bench`, refused (exit 2) when DIR holds none.
pub(crate) fn compared_bench(dir: &Path) -> Result<PathBuf> {
    let bench = dir.join("etic-bench");
    let runnable = std::fs::metadata(&bench).is_ok_and(|m| {
        use std::os::unix::fs::PermissionsExt;
        m.is_file() && m.permissions().mode() & 0o111 != 0
    });
    if !runnable {
        return Err(crate::BadInput(format!(
            "--compare {}: no etic-bench there to run (expected a build's target/release \
             directory, with its plant, trigger and actuator)",
            dir.display()
        ))
        .into());
    }
    Ok(bench)
}

/// The arguments of the compared run: this invocation's after the subcommand `loop`, less the
/// flags that pick runs and outputs ([`REPLACED_WITH_VALUE`], `--json`), plus one speed and kind.
pub(crate) fn compared_args(
    argv: &[String],
    speed: f64,
    kind: (&str, &str, &str),
    (impulses, run_id_prefix): (u64, &str),
) -> Vec<String> {
    let after_loop = argv
        .iter()
        .skip(1)
        .position(|a| a == "loop")
        .map_or(argv.len(), |i| i + 2);
    let mut kept = Vec::new();
    let mut rest = argv[after_loop.min(argv.len())..].iter();
    while let Some(arg) = rest.next() {
        let name = arg.split('=').next().unwrap_or(arg);
        if arg == "--json" {
            continue;
        }
        if REPLACED_WITH_VALUE.contains(&name) {
            if !arg.contains('=') {
                rest.next();
            }
            continue;
        }
        kept.push(arg.clone());
    }
    let (replicas, realtime, transport) = kind;
    let mut args = vec!["loop".to_string()];
    args.extend(kept);
    for (flag, value) in [
        ("--speeds", speed.to_string()),
        ("--replicas", replicas.to_string()),
        ("--impulses", impulses.to_string()),
        ("--run-id-prefix", run_id_prefix.to_string()),
    ] {
        args.extend([flag.to_string(), value]);
    }
    // Named only when not the default, so a build from before these flags can still be run.
    if realtime != "off" {
        args.extend(["--realtime".into(), realtime.into()]);
    }
    if transport != "shm" {
        args.extend(["--transport".into(), transport.into()]);
    }
    args.push("--json".into());
    args
}

/// Runs the compared build once and reads its one row.
pub(crate) fn run_compared(bench: &Path, args: &[String], kind: String) -> Result<ComparedRow> {
    let mut command = std::process::Command::new(bench);
    command
        .args(args)
        .stdin(std::process::Stdio::null())
        .stderr(std::process::Stdio::inherit());
    etic::launch::die_with_parent(&mut command);
    let out = command
        .output()
        .with_context(|| format!("running {}", bench.display()))?;
    if !out.status.success() {
        anyhow::bail!(
            "{} {} failed ({})",
            bench.display(),
            args.join(" "),
            out.status
        );
    }
    let report: serde_json::Value = serde_json::from_slice(&out.stdout)
        .with_context(|| format!("{} printed no JSON report", bench.display()))?;
    let row = report["rows"]
        .as_array()
        .and_then(|rows| rows.first())
        .cloned()
        .with_context(|| format!("{} reported no run", bench.display()))?;
    let count = |field: &str| row[field].as_u64().unwrap_or(0);
    Ok(ComparedRow {
        speed: row["speed"].as_f64().unwrap_or(f64::NAN),
        kind,
        events: count("events"),
        impulses: count("impulses"),
        violations: count("violations"),
        late_snapshot: count("late_snapshot"),
        uncertain: count("uncertain"),
        stop: row["stop"].as_str().unwrap_or("unknown").to_string(),
        cores_used: row["cores_used"].as_f64().unwrap_or(f64::NAN),
        row,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(text: &str) -> Vec<String> {
        text.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn the_compared_run_keeps_the_scenario_and_takes_one_speed_and_kind() {
        let args = compared_args(
            &argv(
                "etic-bench loop --tau 0.04 --speeds auto --replicas=1,2 --compare old \
                 --json --rtol 1e-9 --impulses 500 --plot-dir figs",
            ),
            150.0,
            ("2/1", "off", "shm"),
            (500, "abc"),
        );
        assert_eq!(
            args,
            argv(
                "loop --tau 0.04 --rtol 1e-9 --speeds 150 --replicas 2/1 --impulses 500 \
                 --run-id-prefix abc --json"
            )
        );
        // Through `etic bench loop`, and with a kind off the defaults.
        let args = compared_args(
            &argv("etic bench loop --speeds 10"),
            10.0,
            ("1", "on", "zenoh"),
            (1000, "p"),
        );
        assert_eq!(
            args,
            argv(
                "loop --speeds 10 --replicas 1 --impulses 1000 --run-id-prefix p \
                 --realtime on --transport zenoh --json"
            )
        );
    }

    #[test]
    fn a_compared_run_holds_only_without_violations_to_the_horizon() {
        let row = |violations, stop: &str, impulses| ComparedRow {
            speed: 10.0,
            kind: "1".into(),
            events: impulses,
            impulses,
            violations,
            late_snapshot: 0,
            uncertain: 0,
            stop: stop.into(),
            cores_used: 0.1,
            row: serde_json::Value::Null,
        };
        assert!(row(0, "horizon", 1000).held(1000));
        assert!(!row(1, "horizon", 1000).held(1000));
        assert!(!row(0, "failed", 1000).held(1000));
        assert!(!row(0, "horizon", 999).held(1000));
    }
}
