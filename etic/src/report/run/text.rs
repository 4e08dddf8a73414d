//! The human text of `etic run`'s report.

use super::network::NetworkReport;
use super::sections::{RunStop, RunVerdict};
use super::RunReport;
use crate::report::{fmt_opt, theorem_name, yes_no, Params};
use etic_common::ipc::latency::LatencySummary;
use etic_common::ipc::run::RunContext;
use std::fmt::Write as _;

fn hop(name: &str, s: &Option<LatencySummary>) -> String {
    match s {
        Some(s) => format!(
            "  {name:<11} p50 {:>9.1} us  p99 {:>9.1} us  max {:>9.1} us  ({} messages)",
            s.p50 as f64 / 1e3,
            s.p99 as f64 / 1e3,
            s.max as f64 / 1e3,
            s.count
        ),
        None => format!("  {name:<11} (not measured)"),
    }
}

/// The human text of `etic run`.
pub fn run_text(ctx: &RunContext, r: &RunReport) -> String {
    let mut out = String::new();
    let v = &r.verdict;
    let _ = writeln!(
        out,
        "etic run {}: {} at speed {} ({} wait)",
        ctx.settings.run_id,
        Params::of(&ctx.scenario).summary(),
        ctx.settings.speed,
        ctx.settings.wait.as_str()
    );
    if let Some(w) = &r.lyapunov {
        let _ = writeln!(out, "{}", w.line());
    }
    write_processes(&mut out, r);
    if let Some(command) = &r.plant_command {
        let _ = writeln!(
            out,
            "  plant: `{command}` (yours; its impulses and V as the trigger read them in its \
             samples, by {} detection; {})",
            r.detection.map_or("no", |d| d.as_str()),
            if r.latency.impulse.is_some() {
                "the impulse hop from the report it printed"
            } else {
                "it printed no report, so the impulse hop is not measured"
            }
        );
    }
    write_drift(&mut out, r);
    let a = &r.accounting;
    let _ = writeln!(
        out,
        "  events {}: {} on time, {}{} late{}, {} lost, {} pending at the end; impulses {}",
        a.events,
        a.on_time,
        if a.uncertain > 0 {
            format!("{} uncertain, ", a.uncertain)
        } else {
            String::new()
        },
        a.late,
        a.max_late_delay
            .map_or(String::new(), |d| format!(" (max delay {d:.6})")),
        a.lost,
        a.pending,
        r.impulses
    );
    let _ = writeln!(out, "{}", hop("state", &r.latency.state));
    let _ = writeln!(out, "{}", hop("snapshot", &r.latency.snapshot));
    let _ = writeln!(out, "{}", hop("impulse", &r.latency.impulse));
    let _ = writeln!(out, "{}", hop("fire error", &r.latency.fire_error));
    if ctx.settings.replicas > 1 {
        // Both actuators' every firing above; the copy the plant applied here.
        let _ = writeln!(out, "{}", hop("applied", &r.latency.applied_fire_error));
    }
    if let Some(d) = &r.real_delay {
        let _ = writeln!(
            out,
            "  real delay  min {:.6}  p50 {:.6}  p99 {:.6}  max {:.6} (model s; tau = {})",
            d.min, d.p50, d.p99, d.max, ctx.scenario.tau
        );
    }
    if let Some(n) = &r.network {
        write_network(&mut out, n, v);
    }
    let _ = writeln!(
        out,
        "  {}: tau_max = {}, slack = {}, violations = {} ({} with the snapshot published after t_k + tau)",
        theorem_name(ctx.scenario.trigger),
        fmt_opt(v.tau_max),
        fmt_opt(v.slack),
        v.violations,
        v.violations_with_late_snapshot
    );
    let _ = writeln!(
        out,
        "  final V = {} at t = {}; {}; {}; {}",
        r.final_norm.map_or("-".into(), |v| format!("{v:.4e}")),
        r.final_time.map_or("-".into(), |v| format!("{v:.4}")),
        yes_no(v.stable, "stable", "NOT stable"),
        yes_no(v.zeno_free, "Zeno-free", "inter-event bound VIOLATED"),
        yes_no(v.envelope_ok, "envelope held", "envelope VIOLATED")
    );
    let _ = writeln!(
        out,
        "  CPU {:.2} s over {:.2} s wall = {:.2} cores; left in /dev/shm and iceoryx2's root: {}",
        r.resources.cpu_seconds,
        r.resources.wall_seconds,
        r.resources.cores_used,
        if r.resources.leftover_resources.is_empty() {
            "none".to_string()
        } else {
            r.resources.leftover_resources.join(", ")
        }
    );
    write_stop(&mut out, r);
    let _ = writeln!(
        out,
        "  verdict: {}",
        yes_no(v.guarantee_held, "guarantee held", "guarantee NOT held")
    );
    out
}

/// The drift check's line: the first drift whenever there is one; for a plant of the user's own,
/// what was checked (etic's own plant runs the trigger's `f` itself, so its check is news only
/// if it finds something).
fn write_drift(out: &mut String, r: &RunReport) {
    let Some(d) = &r.plant_drift else {
        return;
    };
    if let Some(first) = &d.first {
        let _ = writeln!(
            out,
            "  {first} ({} of {} intervals drifted)",
            d.drifting, d.checked
        );
    } else if r.plant_command.is_some() {
        let skipped = d.across_impulses + d.after_gaps + d.over_budget + d.not_integrable;
        let alone = match d.drifting {
            0 => String::new(),
            n => format!(
                ", {n} off alone (never {} in a row)",
                etic_trigger::drift::DRIFT_PERSISTENCE
            ),
        };
        let _ = writeln!(
            out,
            "  plant against its declared f ({}): {} intervals checked, none drifted{alone} (at \
             most {:.2} % of the tolerance); {skipped} skipped (impulses, gaps, budget)",
            r.plant,
            d.checked,
            d.worst * 100.0
        );
    }
}

/// The network's lines of a run across hosts: the clocks, each hop, and what the uncertainty
/// left uncertified.
fn write_network(out: &mut String, n: &NetworkReport, v: &RunVerdict) {
    let us = |ns: f64| ns / 1e3;
    match &n.clock {
        Some(c) => {
            let _ = writeln!(
                out,
                "  network {} on {}: the plant's clock {:+.1} us +- {:.1} us from the control \
                 host's ({} round trips, quickest {:.1} us); one way {:.1} us there, {:.1} us \
                 back at p50",
                n.transport,
                n.endpoint,
                us(c.offset_ns),
                us(c.uncertainty_ns),
                c.round_trips,
                us(c.min_round_trip_ns),
                us(c.one_way_there_ns.p50 as f64),
                us(c.one_way_back_ns.p50 as f64)
            );
        }
        None => {
            let _ = writeln!(
                out,
                "  network {} on {}: the clocks were never compared, so no delay is certified",
                n.transport, n.endpoint
            );
        }
    }
    // The channels that crossed, by the split.
    for (name, summary) in [
        ("net state", &n.state_hop_ns),
        ("net snapshot", &n.snapshot_hop_ns),
        ("net impulse", &n.impulse_hop_ns),
    ] {
        if summary.is_some() {
            let _ = writeln!(out, "{}", hop(name, summary));
        }
    }
    for d in &n.link_downs {
        let _ = writeln!(
            out,
            "  link DOWN at t = {:.4}{} (seen by the {} host's bridge)",
            d.from,
            match (d.to, d.wall_seconds) {
                (Some(to), Some(wall)) => format!(", up again at t = {to:.4} ({wall:.3} wall s)"),
                _ => ", and not up again".to_string(),
            },
            d.seen_by.host_name()
        );
    }
    let (refreshed, inconsistent) = n
        .clock
        .as_ref()
        .map_or((0, 0), |c| (c.refreshed.len(), c.inconsistent));
    let _ = writeln!(
        out,
        "  clock uncertainty of an impulse at most {} model s (offset narrowed {refreshed} times \
         during the run{}); {} impulses on time by less than theirs (not certified)",
        fmt_opt(v.clock_uncertainty),
        if inconsistent > 0 {
            format!(", {inconsistent} measurements INCONSISTENT with 100 ppm of drift")
        } else {
            String::new()
        },
        v.uncertain
    );
}

/// Each process's lines: how each life ended, and what became of each scheduled process fault.
fn write_processes(out: &mut String, r: &RunReport) {
    for p in &r.processes {
        let ended = match (p.exit_code, p.signal) {
            (Some(c), _) => format!("exit {c}"),
            (None, Some(sig)) if p.killed_by_fault => format!("killed (signal {sig}) by --kill"),
            (None, Some(sig)) => format!("signal {sig}"),
            (None, None) => "exit ?".to_string(),
        };
        let life = if p.life > 0 {
            format!("  (restart {})", p.life)
        } else {
            String::new()
        };
        let _ = writeln!(out, "  {:<11} pid {:>7}  {ended}{life}", p.name, p.pid);
    }
    if let Some(pf) = &r.process_faults {
        for f in &pf.log {
            let what = match (&f.skipped, f.done_at, f.back_at) {
                (Some(why), _, _) => format!("not done: {why}"),
                (None, Some(done), Some(back)) => format!(
                    "done at t = {done:.4}, back at t = {back:.4} (pid {} -> {})",
                    f.pid.unwrap_or(0),
                    f.new_pid.or(f.pid).unwrap_or(0)
                ),
                (None, Some(done), None) => format!("done at t = {done:.4}, never back"),
                (None, None, _) => "not done".to_string(),
            };
            let _ = writeln!(out, "  fault {}: {what}", f.fault);
        }
    }
    for c in &r.replica_crashes {
        let _ = writeln!(out, "  crash: {}; {}", c.message, crash_sequel(c));
    }
}

/// What became of a replica killed from outside: its peer carried the loop, and it came back.
pub fn crash_sequel(c: &crate::launch::ReplicaCrash) -> String {
    let back = match (&c.not_restarted, c.new_pid, c.back_at) {
        (Some(why), _, _) => format!("not started again: {why}"),
        (None, Some(pid), Some(t)) => format!("started again as pid {pid} at t = {t:.4}"),
        _ => "not started again".to_string(),
    };
    format!("its peer carried the loop; {back}")
}

/// Why the run stopped, when it did not reach its horizon.
fn write_stop(out: &mut String, r: &RunReport) {
    match &r.stop {
        RunStop::Failed { message } => {
            let _ = writeln!(out, "  FAILED: {message}");
        }
        RunStop::Interrupted { signal } => {
            let by = signal.map_or(String::new(), |s| {
                format!(" by {}", etic_common::ipc::signals::signal_name(s))
            });
            let when = match r.final_time {
                Some(t) if t > 0.0 => format!(" at t = {t:.4}"),
                _ => " while the processes were starting".to_string(),
            };
            let _ = writeln!(out, "  interrupted{by}{when}: the report covers what ran");
        }
        RunStop::Diverged => {
            let _ = writeln!(out, "  the loop diverged");
        }
        RunStop::Horizon => {}
    }
}
