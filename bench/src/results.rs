//! `etic-bench results`: runs every benchmark, one after the other on this machine, and writes
//! `bench/RESULTS.md` from their JSON: the date, the machine, the commands and the figures. Each
//! benchmark runs as a child `etic-bench NAME --json`, so what is written is exactly what a user
//! gets from the same command.

use anyhow::{bail, Context, Result};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Flags of `etic-bench results`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Where to write the results.
    #[arg(long, default_value = "bench/RESULTS.md", value_name = "FILE.md")]
    out: PathBuf,
    /// Impulses per speed of the loop benchmark.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1000)]
    impulses: u64,
    /// Speeds of the loop benchmark.
    #[arg(long, allow_hyphen_values = true, default_value = "1,10,100,300,1000")]
    speeds: String,
    /// Replica counts of the loop benchmark (each speed runs with each, alternated; R/P with P
    /// plant replicas).
    #[arg(long, allow_hyphen_values = true, default_value = "1,2/1,2")]
    replicas: String,
    /// iceoryx2's own `benchmark-publish-subscribe`, run beside the latency rows as their
    /// reference (see `etic-bench latency --iceoryx2-benchmark`).
    #[arg(long, value_name = "PATH")]
    iceoryx2_benchmark: Option<PathBuf>,
}

/// One benchmark to run: its arguments after `etic-bench`.
struct Step {
    title: &'static str,
    args: Vec<String>,
}

/// The latency step: five interleaved rounds (the figures drift between minutes on a VM), with
/// iceoryx2's own benchmark among them when given.
fn latency_args(iceoryx2_benchmark: Option<&std::path::Path>) -> Vec<String> {
    let mut a = strings(&["latency", "--rounds", "5"]);
    if let Some(path) = iceoryx2_benchmark {
        a.push("--iceoryx2-benchmark".into());
        a.push(path.display().to_string());
    }
    a
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

fn run_child(step: &Step) -> Result<Value> {
    let exe = std::env::current_exe().context("locating etic-bench")?;
    let out = Command::new(exe)
        .args(&step.args)
        .arg("--json")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .output()
        .with_context(|| format!("running etic-bench {}", step.args.join(" ")))?;
    if !out.status.success() {
        bail!(
            "etic-bench {} failed with {}",
            step.args.join(" "),
            out.status
        );
    }
    serde_json::from_slice(&out.stdout)
        .with_context(|| format!("etic-bench {} printed no JSON", step.args.join(" ")))
}

/// Today's date (UTC) as YYYY-MM-DD, from the system clock.
fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    // Days since 1970-01-01 to a civil date (Howard Hinnant's algorithm).
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

fn machine() -> String {
    let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
    let model = cpuinfo
        .lines()
        .find_map(|l| l.strip_prefix("model name"))
        .and_then(|l| l.split(':').nth(1))
        .map_or("unknown CPU".to_string(), |m| m.trim().to_string());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map_or("unknown".to_string(), |k| k.trim().to_string());
    let allowed = etic_common::ipc::clock::allowed_cpus();
    let cores = allowed.len();
    let mem_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|m| {
            m.lines()
                .find_map(|l| l.strip_prefix("MemTotal:"))
                .and_then(|v| v.split_whitespace().next()?.parse::<f64>().ok())
        })
        .map_or(String::new(), |kib| format!(", {:.0} GiB", kib / 1048576.0));
    format!(
        "{cores} CPUs usable ({}), {model}{mem_gib}, Linux {kernel}",
        etic_common::ipc::clock::cpu_list(allowed)
    )
}

fn commit() -> Option<String> {
    let out = Command::new("git")
        .args(["rev-parse", "--short", "HEAD"])
        .stderr(Stdio::null())
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn us(v: &Value) -> String {
    format!("{:.1}", f(v) / 1e3)
}

/// A share in percent to 3 decimals, "-" where there is none (an invalid probe's).
fn percent(v: &Value) -> String {
    v.as_f64()
        .map_or("-".to_string(), |x| format!("{:.3}%", x * 100.0))
}

fn opt(v: &Value, digits: usize) -> String {
    v.as_f64()
        .map_or("-".to_string(), |x| format!("{x:.digits$}"))
}

fn jitter_section(out: &mut String, j: &Value) {
    let _ = writeln!(
        out,
        "A thread spinning alone on each CPU records every gap between two clock reads (the CPU \
         taken from it by the hypervisor, interrupts or kernel threads); then a thread per CPU \
         sleeps to absolute deadlines 1 ms apart. No wait strategy does better than this floor.\n"
    );
    let _ = writeln!(
        out,
        "| CPU | stalls/s > 20 us | > 78 us | > 400 us | > 782 us | > 1 ms | longest stall | sleep late p50 | p99 | p99.9 | max |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|");
    let spinning = j["spinning"].as_array().cloned().unwrap_or_default();
    let sleeping = j["sleeping"].as_array().cloned().unwrap_or_default();
    for (s, z) in spinning.iter().zip(&sleeping) {
        let r = &s["stalls_per_second"];
        let l = &z["late_ns"];
        let _ = writeln!(
            out,
            "| {} (ran on {} / {}) | {:.0} | {:.0} | {:.1} | {:.1} | {:.1} | {} us | {} us | {} us | {} us | {} us |",
            s["cpu"],
            cpus(&s["ran_on"]),
            cpus(&z["ran_on"]),
            f(&r[0]),
            f(&r[1]),
            f(&r[2]),
            f(&r[3]),
            f(&r[4]),
            us(&s["max_ns"]),
            us(&l["p50"]),
            us(&l["p99"]),
            us(&l["p999"]),
            us(&l["max"])
        );
    }
    overlap_table(out, j);
    let _ = writeln!(
        out,
        "\nAgainst the paper's ETM1 slack `tau_max - tau` = {:.6} model s:\n",
        f(&j["slack_model_s"])
    );
    let _ = writeln!(
        out,
        "| speed | wall slack | stalls longer, per second (worst CPU) | share of time inside them |"
    );
    let _ = writeln!(out, "|---|---|---|---|");
    for p in j["per_speed"].as_array().cloned().unwrap_or_default() {
        let _ = writeln!(
            out,
            "| {} | {:.1} us | {:.2} | {:.4}% |",
            p["speed"],
            f(&p["slack_wall_ns"]) / 1e3,
            f(&p["stalls_longer_than_slack_per_second"]),
            f(&p["share_of_time_inside"]) * 100.0
        );
    }
}

/// Per pair of CPUs and threshold: the share of time both were stalled and the stalls that met.
fn overlap_table(out: &mut String, j: &Value) {
    for o in j["overlap"].as_array().cloned().unwrap_or_default() {
        let (a, b) = (&o["cpus"][0], &o["cpus"][1]);
        let _ = writeln!(
            out,
            "\nCPUs {a} and {b} spinning at once for {:.1} s: two stalls meet when their intervals \
             intersect, both longer than the threshold.\n",
            f(&o["seconds"])
        );
        let _ = writeln!(
            out,
            "| stalls longer than | both stalled, share of time | CPU {a} stalls | of them meeting CPU {b}'s | CPU {b} stalls | of them meeting CPU {a}'s |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|");
        for t in o["per_threshold"].as_array().cloned().unwrap_or_default() {
            let _ = writeln!(
                out,
                "| {} us | {:.4}% | {} | {} | {} | {} |",
                f(&t["threshold_ns"]) / 1e3,
                f(&t["share_of_time_both_inside"]) * 100.0,
                t["a_stalls"],
                t["a_meeting_b"],
                t["b_stalls"],
                t["b_meeting_a"]
            );
        }
    }
}

fn latency_section(out: &mut String, l: &Value) {
    let _ = writeln!(
        out,
        "One-way latency between two threads pinned to CPUs {} and {} carrying etic's {}-byte \
         state sample, every transport measured {} times, interleaved. p50 to max: each round \
         trip timed alone and halved, all rounds together; mean: one batch of round trips timed \
         together over twice their number (how iceoryx2's own benchmark reports), the median of \
         the rounds; ratios are p50 over the floor's p50; ran on: the CPUs the ping / pong \
         thread was seen on.\n",
        l["cpus"][0],
        l["cpus"][1],
        l["payload_bytes"],
        l["rounds"].as_u64().unwrap_or(1)
    );
    let _ = writeln!(
        out,
        "| transport | p50 | p99 | p99.9 | max | mean | p50 / floor | ran on |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
    for r in l["rows"].as_array().cloned().unwrap_or_default() {
        let o = &r["one_way_ns"];
        let _ = writeln!(
            out,
            "| {} | {:.3} us | {:.3} us | {} us | {} us | {:.3} us | {:.2} | {} / {} |",
            r["transport"].as_str().unwrap_or("?"),
            f(&o["p50"]) / 1e3,
            f(&o["p99"]) / 1e3,
            us(&o["p999"]),
            us(&o["max"]),
            f(&r["batch_mean_one_way_ns"]) / 1e3,
            f(&r["p50_ratio_to_floor"]),
            cpus(&r["ping_cpus"]),
            cpus(&r["pong_cpus"])
        );
    }
    let _ = writeln!(
        out,
        "\netic's port layer doing what bare iceoryx2 does (spin, payload untouched) over bare \
         iceoryx2: **{:.2}** at p50, **{:.2}** in batch mean (target at most 1.2). With the \
         sample copied out (spin): **{:.2}** at p50, **{:.2}** in batch mean over bare iceoryx2, \
         **{:.2}** and **{:.2}** over iceoryx2 with the payload written and read. Bare iceoryx2 \
         over the Unix-domain socket, p50: **{:.3}** (target at most 0.5).",
        f(&l["etic_untouched_over_bare"]),
        f(&l["etic_untouched_over_bare_batch_mean"]),
        f(&l["etic_spin_over_bare"]),
        f(&l["etic_spin_over_bare_batch_mean"]),
        f(&l["etic_spin_over_bare_with_payload"]),
        f(&l["etic_spin_over_bare_with_payload_batch_mean"]),
        f(&l["bare_over_socket"])
    );
    let own = &l["iceoryx2_own"];
    if own.is_object() {
        let _ =
            writeln!(
            out,
            "\niceoryx2's own benchmark, run in the same rounds (`{}`): **{:.0} ns** mean one-way \
             (median; rounds {}). Batch means over it: bare iceoryx2 **{:.2}**, etic's ports \
             with the payload untouched **{:.2}** (target at most 1.2), one field read in place \
             **{:.2}**, the sample copied out **{:.2}**.",
            own["command"].as_str().unwrap_or("?"),
            f(&own["mean_one_way_ns"]),
            own["mean_one_way_ns_per_round"]
                .as_array()
                .map(|a| a.iter().map(|v| format!("{:.0}", f(v))).collect::<Vec<_>>().join(", "))
                .unwrap_or_default(),
            f(&own["bare_over_own"]),
            f(&own["etic_untouched_over_own"]),
            f(&own["etic_in_place_over_own"]),
            f(&own["etic_spin_over_own"])
        );
    } else {
        let _ = writeln!(
            out,
            "\niceoryx2's own benchmark was not run beside these rows (`etic bench results \
             --iceoryx2-benchmark PATH` runs it)."
        );
    }
}

/// A JSON list of CPU numbers as `0,1`, `?` when absent.
fn cpus(v: &Value) -> String {
    match v.as_array() {
        Some(a) if !a.is_empty() => a
            .iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(","),
        _ => "?".to_string(),
    }
}

fn loop_section(out: &mut String, l: &Value) {
    let _ = writeln!(
        out,
        "The real three-process loop on the paper's ETM1 case at each speed until at least {} \
         impulses. Tails in wall microseconds (p99.99 / max); `machine` is the share of time a \
         spinning thread spent inside stalls longer than that speed's wall slack, probed for 10 s right \
         after the run; `both` the share of time both CPUs, spinning at once, were inside such \
         stalls together; `amp1` and `amp2` the violation share of events divided by `machine` \
         and by `both` (above 1, the loop turns the machine's stalls into more violations than \
         the time they take; `-` where the probe saw no such stall). With 2 replicas, the fire \
         error is that of the copy the plant applied; replicas 2/1: without the plant's shadow.\n",
        l["impulses_per_speed"]
    );
    let _ = writeln!(
        out,
        "| speed | replicas | wait | events | impulses | violations (of events) | of them snapshot late | max delay | slack used | fire error | state | snapshot | impulse | cores | machine | both | amp1 | amp2 |"
    );
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in l["rows"].as_array().cloned().unwrap_or_default() {
        let tail = |t: &Value| format!("{} / {}", us(&t["p9999"]), us(&t["max"]));
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} ({:.2}%) | {} | {} | {} | {} | {} | {} | {} | {:.2} | {} | {} | {} | {} |",
            r["speed"],
            match (
                r["replicas"].as_u64().unwrap_or(1),
                r["plant_replicas"].as_u64().unwrap_or(1),
            ) {
                (replicas, plants) if replicas == plants => replicas.to_string(),
                (replicas, plants) => format!("{replicas}/{plants}"),
            },
            r["wait"].as_str().unwrap_or("?"),
            r["events"],
            r["impulses"],
            r["violations"],
            f(&r["violation_rate"]) * 100.0,
            r["late_snapshot"],
            opt(&r["max_delay"], 5),
            r["slack_used"]
                .as_f64()
                .map_or("-".into(), |s| format!("{:.0}%", s * 100.0)),
            tail(if r["applied_fire_error_ns"].is_object() {
                &r["applied_fire_error_ns"]
            } else {
                &r["fire_error_ns"]
            }),
            tail(&r["state_ns"]),
            tail(&r["snapshot_ns"]),
            tail(&r["impulse_ns"]),
            f(&r["cores_used"]),
            percent(&r["machine_share_inside_stalls_longer_than_slack"]),
            r["machine_both_share_inside_stalls_longer_than_slack"]
                .as_f64()
                .map_or("-".into(), |s| format!("{:.3}%", s * 100.0)),
            opt(&r["amplification_vs_single_cpu"], 2),
            opt(&r["amplification_vs_both_cpus"], 2)
        );
    }
    write_highest(out, l, crate::loop_bench::kind_in_words);
}

/// The highest speed without a violation of each kind of run of the loop benchmark `l`, each
/// kind as `name` says it.
fn write_highest(out: &mut String, l: &Value, name: impl Fn(&str) -> String) {
    for (kind, highest) in l["highest_speed_without_violations_by_replicas"]
        .as_object()
        .cloned()
        .unwrap_or_default()
    {
        let _ = writeln!(
            out,
            "\nHighest speed with zero violations over {} impulses, {}: **{}**.",
            l["impulses_per_speed"],
            name(&kind),
            highest
                .as_f64()
                .map_or("none".to_string(), |s| s.to_string())
        );
    }
}

fn faults_section(out: &mut String, campaigns: &[(String, Value)]) {
    let _ = writeln!(
        out,
        "Extra impulse delay injected in virtual time (the one-process loop, exact timing), from 0 \
         to 3x the slack and beyond, and drop rates. The empirical boundary is the smallest total \
         delay that destabilises the loop.\n"
    );
    let _ = writeln!(
        out,
        "| trigger | tau | tau_max (theorem) | empirical boundary (total delay) | ratio |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|");
    for (name, c) in campaigns {
        let boundary = c["empirical_tau"].as_f64();
        let _ = writeln!(
            out,
            "| {name} | {} | {} | {} | {} |",
            opt(&c["tau"], 3),
            opt(&c["tau_max"], 6),
            boundary.map_or("not reached".to_string(), |b| format!("{b:.4}")),
            boundary
                .zip(c["tau_max"].as_f64())
                .map_or("-".to_string(), |(b, m)| format!("{:.1}x", b / m))
        );
    }
    if let Some((name, c)) = campaigns.first() {
        let _ = writeln!(
            out,
            "\nThe {name} campaign row by row (ran on CPU {}):\n",
            cpus(&c["ran_on"])
        );
        let _ = writeln!(
            out,
            "| extra delay | drop rate | impulses | violations | final V | stable |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|");
        for r in c["rows"].as_array().cloned().unwrap_or_default() {
            let _ = writeln!(
                out,
                "| {:.4} | {} | {} | {} | {:.3e} | {} |",
                f(&r["extra_delay"]),
                r["drop"],
                r["impulses"],
                r["violations"],
                f(&r["final_norm"]),
                if r["stable"].as_bool() == Some(true) {
                    "yes"
                } else {
                    "no"
                }
            );
        }
    }
}

fn sim_section(out: &mut String, s: &Value) {
    let e = &s["etic"];
    let _ = writeln!(
        out,
        "ETM1 for {} model s at rtol {}: median **{:.3} ms** over {} runs ({:.3} ms per 10 model s, \
         {} impulses, {} steps, {:.0} ns per step; ran on CPU {}).",
        e["horizon"],
        e["rtol"],
        f(&e["median_ms"]),
        e["runs"],
        f(&e["ms_per_10_model_s"]),
        e["impulses"],
        e["steps"],
        f(&e["ns_per_step"]),
        cpus(&s["ran_on"])
    );
    if s["formula"].is_object() {
        let _ = writeln!(
            out,
            "The same case written as formulas (`examples/paper-formula.toml`): {:.3} ms per 10 \
             model s, **{:.2}x** the built-in plant's (target at most 2x).",
            f(&s["formula"]["ms_per_10_model_s"]),
            f(&s["formula_over_built_in"])
        );
    }
    match s["scipy"].as_object() {
        Some(sc) => {
            let _ = writeln!(
                out,
                "SciPy's {} driving the same events at the same rtol, side by side: {:.2} ms per 10 \
                 model s, so etic is **{:.0}x** faster (target 200x). Event times agree to {:.1e} \
                 over the first 10.",
                sc.get("solver").and_then(Value::as_str).unwrap_or("DOP853"),
                sc.get("ms_per_10_model_s").map_or(f64::NAN, f),
                f(&s["speedup_vs_scipy"]),
                f(&s["cross_check"]["max_abs_diff_first_10"])
            );
        }
        None => {
            let _ = writeln!(out, "SciPy was not available: no reference figure.");
        }
    }
    comparisons_table(out, s);
}

/// DOPRI5, DOP853 and SciPy side by side at each pair of tolerances `sim-speed` compared.
fn comparisons_table(out: &mut String, s: &Value) {
    let Some(rows) = s["comparisons"].as_array() else {
        return;
    };
    let _ = writeln!(
        out,
        "\nAt equal tolerances, side by side in one run (ms per 10 model s, medians; SciPy's \
         DOP853 over its first 10 model s, etic's over the whole run; event times are the first \
         10 against SciPy's at rtol 1e-13; root evaluations are the root finder's per event):\n"
    );
    let _ = writeln!(
        out,
        "| rtol | atol | DOPRI5 | steps | DOP853 | steps | SciPy | DOPRI5 vs SciPy | DOP853 vs SciPy | root evaluations per event | events to SciPy, DOPRI5 / DOP853 |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|---|");
    let diff = |c: &Value, i: usize| {
        c["cross_check"][i]["max_abs_diff_first_10"]
            .as_f64()
            .map_or("-".into(), |d| format!("{d:.1e}"))
    };
    let times = |v: &Value| v.as_f64().map_or("-".into(), |x| format!("{x:.0}x"));
    for c in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {:.4} | {} | {:.4} | {} | {} | {} | {} | {:.1} / {:.1} | {} / {} |",
            c["rtol"],
            c["atol"],
            f(&c["dopri5"]["ms_per_10_model_s"]),
            c["dopri5"]["steps"],
            f(&c["dop853"]["ms_per_10_model_s"]),
            c["dop853"]["steps"],
            c["scipy"]["ms_per_10_model_s"]
                .as_f64()
                .map_or("-".into(), |x| format!("{x:.2}")),
            times(&c["dopri5_speedup_vs_scipy"]),
            times(&c["dop853_speedup_vs_scipy"]),
            f(&c["dopri5"]["root_evals_per_event"]),
            f(&c["dop853"]["root_evals_per_event"]),
            diff(c, 0),
            diff(c, 1)
        );
    }
}

/// A row per family (systems per second over the jobs, the projected time of 10 000 systems, the
/// workers' seconds per part), then the projection for the campaign's mix against its target.
fn campaign_section(out: &mut String, c: &Value) {
    let _ = writeln!(
        out,
        "{} systems per family of dimension {}, horizon {} model s, every trigger, constants \
         certified (formula plants within {} boxes per constant), on {} jobs:\n",
        c["families"][0]["systems"], c["dims"]["min"], c["horizon"], c["certify_boxes"], c["jobs"]
    );
    let _ = writeln!(
        out,
        "| family | systems/s | wall s | 10 000 systems in | certify s | simulate s | longer horizons s | classify s | process CPU s |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    for t in c["families"].as_array().into_iter().flatten() {
        let w = &t["worker_seconds"];
        let _ = writeln!(
            out,
            "| {} | **{:.2}** | {:.2} | {:.0} s | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} |",
            t["family"].as_str().unwrap_or("?"),
            f(&t["systems_per_second"]),
            f(&t["wall_seconds"]),
            f(&t["projected_seconds"]),
            f(&w["certification"]) + f(&w["parameters"]),
            f(&w["simulation"]),
            f(&w["longer_horizons"]),
            f(&w["classification"]) + f(&w["files"]),
            f(&t["process_cpu_seconds"])
        );
    }
    if let Some(mix) = c["projected_mix_seconds"].as_f64() {
        let met = c["target_met"].as_bool() == Some(true);
        let _ = writeln!(
            out,
            "\n10 000 systems of both families, half each as `etic campaign` draws them: **{:.0} s** \
             ({:.1} min; target under {:.0} min: {}). The seconds per part are the workers' wall \
             seconds, summed over the jobs.",
            mix,
            mix / 60.0,
            f(&c["target_seconds"]) / 60.0,
            if met { "met" } else { "missed" }
        );
    }
}

fn write_atomically(path: &Path, text: &str) -> Result<()> {
    // A random-named temporary file created exclusively beside the destination, then renamed: a
    // fixed `.partial` name could be a symlink someone planted.
    etic_spec::output_file::write_atomically(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))
}

/// Runs every benchmark and writes the results file.
pub fn run(args: &Args) -> Result<()> {
    check_args(args)?;
    let steps = steps(args);
    let started = std::time::Instant::now();
    let outputs = run_steps(&steps, started)?;
    let text = results_text(args, &outputs, started);
    write_atomically(&args.out, &text)?;
    etic_common::eprintln_whole!(
        "wrote {} in {:.0} s",
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Refuses flags that would fail only after minutes of benchmarks.
fn check_args(args: &Args) -> Result<()> {
    crate::parse_speeds(&args.speeds)?;
    if args.impulses == 0 {
        return Err(crate::BadInput("--impulses must be at least 1".into()).into());
    }
    if etic::launch::find_binary(etic::launch::BRIDGE_BINARY).is_err() {
        return Err(crate::BadInput(
            "the results include the loop across hosts, which needs etic-bridge beside \
             etic-bench: build it with `cargo build --release --manifest-path bridge/Cargo.toml \
             --target-dir target`"
                .into(),
        )
        .into());
    }
    match args.out.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => Err(crate::BadInput(format!(
            "--out {}: the directory {} does not exist",
            args.out.display(),
            dir.display()
        ))
        .into()),
        _ => Ok(()),
    }
}

/// The benchmarks in the order they run; [`results_text`] reads their outputs by this order.
fn steps(args: &Args) -> Vec<Step> {
    let impulses = args.impulses.to_string();
    let mut steps = vec![
        Step {
            title: "machine noise",
            args: strings(&["jitter"]),
        },
        Step {
            title: "latency of one hop",
            args: latency_args(args.iceoryx2_benchmark.as_deref()),
        },
        Step {
            title: "simulation speed",
            args: strings(&["sim-speed"]),
        },
    ];
    for trigger in ["etm1", "etm2", "etm3"] {
        steps.push(Step {
            title: "fault campaign",
            args: strings(&["faults", "--trigger", trigger]),
        });
    }
    steps.push(Step {
        title: "the real loop",
        args: strings(&[
            "loop",
            "--speeds",
            &args.speeds,
            "--replicas",
            &args.replicas,
            "--probe-seconds",
            "10",
            "--impulses",
            &impulses,
        ]),
    });
    steps.push(Step {
        title: "observers",
        args: strings(&["observers", "--speeds", "10,100", "--rounds", "2"]),
    });
    steps.push(Step {
        title: "the loop across hosts",
        args: strings(&[
            "loop",
            "--speeds",
            NETWORK_SPEEDS,
            "--transport",
            NETWORK_TRANSPORTS,
            "--replicas",
            NETWORK_REPLICAS,
            "--probe-seconds",
            "10",
            "--impulses",
            &impulses,
        ]),
    });
    steps.push(Step {
        title: "campaign throughput",
        args: strings(&["campaign", "--jobs", "2"]),
    });
    steps
}

/// Speeds of the shm-against-zenoh loop: past 100 no delay across the network is certified (the
/// clock uncertainty alone is as wide as the slack); speed 1, whose slack the network hops fit
/// far inside (`bench/bridge-ab.sh` at `SPEED=1`: docs/benchmarks.md) and whose runs take
/// minutes of wall time each, is left to the tests.
const NETWORK_SPEEDS: &str = "10,100";

/// Without and with replicas: one actuator caught in a CPU's stall fires late, two on the two
/// CPUs rarely both.
const NETWORK_REPLICAS: &str = "1,2";

/// The transports the results set side by side: shared memory, the plant alone on its host, and
/// the actuator beside it (the network's latency out of tau instead of the slack).
const NETWORK_TRANSPORTS: &str = "shm,zenoh,zenoh:plant-actuator";

/// Runs each step in turn, saying on stderr which one and how long the run has taken so far.
fn run_steps(steps: &[Step], started: std::time::Instant) -> Result<Vec<Value>> {
    let mut outputs = Vec::new();
    for (i, step) in steps.iter().enumerate() {
        etic_common::eprintln_whole!(
            "[{}/{}] {} (etic bench {}), {:.0} s so far",
            i + 1,
            steps.len(),
            step.title,
            step.args.join(" "),
            started.elapsed().as_secs_f64()
        );
        outputs.push(run_child(step)?);
    }
    Ok(outputs)
}

/// The results file: a header with the date, the machine and the commit, then one section per
/// benchmark (`outputs` in the order of [`steps`]).
fn results_text(args: &Args, outputs: &[Value], started: std::time::Instant) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# etic benchmark results\n");
    let _ = writeln!(
        out,
        "Written by `./target/release/etic bench results` on {} ({}), commit {}, in {:.0} s. Every \
         figure below comes from the command shown with its section, run one after the other in \
         that one invocation; latency is wall time on CLOCK_MONOTONIC, delays are model time.\n",
        today(),
        machine(),
        commit().unwrap_or_else(|| "unknown".into()),
        started.elapsed().as_secs_f64()
    );
    let _ = writeln!(out, "## Machine noise (`etic bench jitter`)\n");
    jitter_section(&mut out, &outputs[0]);
    let _ = writeln!(out, "\n## Latency of one hop (`etic bench latency`)\n");
    latency_section(&mut out, &outputs[1]);
    let _ = writeln!(
        out,
        "\n## The real loop (`etic bench loop --speeds {} --replicas {} --probe-seconds 10 --impulses {}`)\n",
        args.speeds, args.replicas, args.impulses
    );
    loop_section(&mut out, &outputs[6]);
    let _ = writeln!(
        out,
        "\n## How conservative the theorem is (`etic bench faults --trigger etm1|etm2|etm3`)\n"
    );
    let campaigns: Vec<(String, Value)> = ["ETM1", "ETM2", "ETM3"]
        .iter()
        .zip(&outputs[3..6])
        .map(|(n, v)| (n.to_string(), v.clone()))
        .collect();
    faults_section(&mut out, &campaigns);
    let _ = writeln!(
        out,
        "\n## Speed of the one-process simulation (`etic bench sim-speed`)\n"
    );
    sim_section(&mut out, &outputs[2]);
    let _ = writeln!(
        out,
        "\n## Recording and watching the loop (`etic bench observers --speeds 10,100 --rounds 2`)\n"
    );
    observers_section(&mut out, &outputs[7]);
    let _ = writeln!(
        out,
        "\n## The loop across hosts against shared memory (`etic bench loop --speeds {NETWORK_SPEEDS} --transport {NETWORK_TRANSPORTS} --replicas {NETWORK_REPLICAS} --probe-seconds 10 --impulses {}`)\n",
        args.impulses
    );
    network_section(&mut out, &outputs[8]);
    let _ = writeln!(
        out,
        "\n## Throughput of the campaign (`etic bench campaign --jobs 2`)\n"
    );
    campaign_section(&mut out, &outputs[9]);
    out
}

/// The loop over one iceoryx2 domain and across two host domains over the Zenoh bridge, per
/// speed, side by side.
fn network_section(out: &mut String, l: &Value) {
    let _ = writeln!(
        out,
        "The real loop at each speed over shared memory (shm) and across two host domains of this \
         machine bridged over Zenoh on a Unix socket (`etic run --hosts`: zenoh, the plant alone on its \
         host; zenoh:plant-actuator, the actuator beside it and the trigger alone across, with \
         `--split plant-actuator`), with one replica of the trigger and the actuator and with two \
         (and the plant's shadow; the two of a role on the two CPUs), alternated, each until at least {} impulses. Violations are late or lost impulses; `uncertain` are on time by less \
         than the clock uncertainty (not certified); the state and impulse hops are end to end \
         (over the network for zenoh), the network hops one way between the bridges (the \
         impulses' for zenoh, the snapshots' for zenoh:plant-actuator), p50 / p99 / max in wall \
         microseconds; `clock` the uncertainty of the plant's clock at the end of the \
         run (wall us).\n",
        l["impulses_per_speed"]
    );
    let _ = writeln!(
        out,
        "| speed | via | replicas | events | violations (of events) | uncertain | max delay | state p50 / p99 | impulse p50 / p99 | net state | net snapshot or impulse | clock | cores | machine |"
    );
    let _ = writeln!(
        out,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let hop = |h: &Value| {
        if h.is_object() {
            format!("{} / {} / {}", us(&h["p50"]), us(&h["p99"]), us(&h["max"]))
        } else {
            "-".into()
        }
    };
    for r in l["rows"].as_array().cloned().unwrap_or_default() {
        let _ =
            writeln!(
            out,
            "| {} | {} | {} | {} | {} ({:.2}%) | {} | {} | {} / {} | {} / {} | {} | {} | {} | {:.2} | {} |",
            r["speed"],
            r["transport"].as_str().unwrap_or("?"),
            if r["plant_replicas"] == r["replicas"] {
                r["replicas"].to_string()
            } else {
                format!("{}/{}", r["replicas"], r["plant_replicas"])
            },
            r["events"],
            r["violations"],
            f(&r["violation_rate"]) * 100.0,
            r["uncertain"],
            opt(&r["max_delay"], 5),
            us(&r["state_p50_ns"]),
            us(&r["state_p99_ns"]),
            us(&r["impulse_p50_ns"]),
            us(&r["impulse_p99_ns"]),
            hop(&r["net_state_ns"]),
            hop(if r["net_snapshot_ns"].is_object() {
                &r["net_snapshot_ns"]
            } else {
                &r["net_impulse_ns"]
            }),
            opt(&r["clock_uncertainty_us"], 0),
            f(&r["cores_used"]),
            percent(&r["machine_share_inside_stalls_longer_than_slack"]),
        );
    }
    write_highest(out, l, crate::loop_bench::kind_in_words);
}

/// Without an observer, recorded and watched, per speed: the summary over the rounds.
fn observers_section(out: &mut String, o: &Value) {
    let _ = writeln!(
        out,
        "The real loop for 300 model s per run without an observer, with `etic run --record` and with \
         `etic watch` attached from a process of its own, alternated round by round. Violations are \
         late or lost impulses over all rounds; the fire error is the plant's (applied against aimed \
         at), the median over the rounds of each run's p99; the launcher's cores hold the \
         recorder's threads (in the idle scheduling class, as the watcher); missed is what the \
         observer could not take (the recorder's drops, the watcher's missed samples).\n"
    );
    let _ = writeln!(
        out,
        "| speed | observer | violations / events | fire error p99 | roles' cores | launcher's cores | watcher's cores | missed |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|");
    for s in o["summary"].as_array().into_iter().flatten() {
        let _ = writeln!(
            out,
            "| {} | {} | {} / {} | {:.1} us | {:.3} | {:.4} | {} | {} |",
            s["speed"],
            s["observer"].as_str().unwrap_or("?"),
            s["violations"],
            s["events"],
            f(&s["median_fire_error_p99_us"]),
            f(&s["median_cores"]),
            f(&s["median_launcher_cores"]),
            opt(&s["median_watcher_cores"], 4),
            s["missed"]
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_simulation_section_sets_the_formula_plant_beside_the_built_in() {
        let mut out = String::new();
        let s: Value = serde_json::json!({
            "etic": {"horizon": 100.0, "rtol": 1e-10, "median_ms": 1.1, "runs": 31,
                     "ms_per_10_model_s": 0.11, "impulses": 153, "steps": 6741, "ns_per_step": 163.0},
            "formula": {"ms_per_10_model_s": 0.2478},
            "formula_over_built_in": 2.25,
            "ran_on": {"start": 0, "end": 0},
        });
        sim_section(&mut out, &s);
        assert!(
            out.contains("written as formulas (`examples/paper-formula.toml`): 0.248 ms per 10 model s, **2.25x**"),
            "{out}"
        );
    }

    #[test]
    fn the_simulation_section_sets_dopri5_dop853_and_scipy_side_by_side_per_tolerance() {
        let mut out = String::new();
        let timing = |ms: f64, steps: u64| serde_json::json!({"ms_per_10_model_s": ms, "steps": steps, "root_evals_per_event": 9.5});
        let check = |d: f64| serde_json::json!({"max_abs_diff_first_10": d});
        let s: Value = serde_json::json!({
            "etic": {"horizon": 100.0, "rtol": 1e-10, "median_ms": 1.1, "runs": 31,
                     "ms_per_10_model_s": 0.11, "impulses": 153, "steps": 6741, "ns_per_step": 163.0},
            "ran_on": {"start": 0, "end": 0},
            "comparisons": [{
                "rtol": 1e-12, "atol": 1e-14,
                "dopri5": timing(0.3, 9447), "dop853": timing(0.1, 2000),
                "scipy": {"ms_per_10_model_s": 50.0},
                "dopri5_speedup_vs_scipy": 166.7, "dop853_speedup_vs_scipy": 500.0,
                "cross_check": [check(3.3e-12), check(2.0e-11)],
            }],
        });
        sim_section(&mut out, &s);
        assert!(
            out.contains("| 1e-12 | 1e-14 | 0.3000 | 9447 | 0.1000 | 2000 | 50.00 | 167x | 500x | 9.5 / 9.5 | 3.3e-12 / 2.0e-11 |"),
            "{out}"
        );
    }

    #[test]
    fn the_campaign_section_has_a_row_per_family_and_the_projection() {
        let mut out = String::new();
        let family = |name: &str, rate: f64| {
            serde_json::json!({"family": name, "systems": 100, "systems_per_second": rate,
                "wall_seconds": 100.0 / rate, "projected_seconds": 10_000.0 / rate,
                "process_cpu_seconds": 1.0,
                "worker_seconds": {"certification": 1.5, "parameters": 0.0, "simulation": 0.5,
                    "longer_horizons": 0.25, "classification": 0.0, "files": 0.0}})
        };
        let c = serde_json::json!({"dims": {"min": 3, "max": 3}, "horizon": 100.0,
            "certify_boxes": 20000, "jobs": 2, "target_seconds": 600.0,
            "families": [family("linear", 200.0), family("formula", 20.0)],
            "projected_mix_seconds": 275.0, "target_met": true});
        campaign_section(&mut out, &c);
        assert!(
            out.contains("| formula | **20.00** | 5.00 | 500 s | 1.50 | 0.50 | 0.25 |"),
            "{out}"
        );
        assert!(
            out.contains("**275 s** (4.6 min; target under 10 min: met)"),
            "{out}"
        );
    }

    #[test]
    fn the_date_is_a_civil_date() {
        let d = today();
        assert_eq!(d.len(), 10);
        let (y, rest) = d.split_at(4);
        assert!(y.parse::<u32>().unwrap() >= 2024);
        assert!(rest.starts_with('-'));
    }

    #[test]
    fn the_latency_section_names_the_cpus_each_row_ran_on() {
        let mut out = String::new();
        let l: Value = serde_json::json!({
            "cpus": [2, 3], "payload_bytes": 464,
            "rows": [{"transport": "etic ports, spin", "key": "spin",
                      "one_way_ns": {"p50": 640, "p99": 900, "p999": 5000, "max": 9000},
                      "batch_mean_one_way_ns": 700.0, "p50_ratio_to_floor": 6.0,
                      "ping_cpus": [2], "pong_cpus": [3]}],
            "rounds": 3, "etic_untouched_over_bare": 1.05,
            "etic_untouched_over_bare_batch_mean": 1.04,
            "iceoryx2_own": {"command": "own -p 464", "mean_one_way_ns": 330.0,
                             "mean_one_way_ns_per_round": [320.0, 330.0, 340.0],
                             "bare_over_own": 0.97, "etic_untouched_over_own": 1.16,
                             "etic_in_place_over_own": 1.18, "etic_spin_over_own": 1.21},
            "etic_spin_over_bare": 1.5, "etic_spin_over_bare_batch_mean": 1.4,
            "etic_spin_over_bare_with_payload": 1.1,
            "etic_spin_over_bare_with_payload_batch_mean": 1.05, "bare_over_socket": 0.02
        });
        latency_section(&mut out, &l);
        assert!(out.contains("pinned to CPUs 2 and 3"), "{out}");
        assert!(
            out.contains("| etic ports, spin | 0.640 us | 0.900 us | 5.0 us | 9.0 us | 0.700 us | 6.00 | 2 / 3 |"),
            "{out}"
        );
        assert!(out.contains("**1.10** and **1.05**"), "{out}");
        assert!(out.contains("measured 3 times, interleaved"), "{out}");
        assert!(
            out.contains("payload untouched) over bare iceoryx2: **1.05** at p50"),
            "{out}"
        );
        assert!(
            out.contains("**330 ns** mean one-way (median; rounds 320, 330, 340)"),
            "{out}"
        );
        assert!(
            out.contains("payload untouched **1.16** (target at most 1.2)"),
            "{out}"
        );
    }

    #[test]
    fn the_overlap_table_gives_both_directions_per_threshold() {
        let mut out = String::new();
        let j: Value = serde_json::json!({
            "overlap": [{"cpus": [0, 1], "seconds": 20.0, "per_threshold": [
                {"threshold_ns": 78000, "share_of_time_both_inside": 0.0098, "a_stalls": 664,
                 "a_meeting_b": 88, "b_stalls": 700, "b_meeting_a": 90}]}]
        });
        overlap_table(&mut out, &j);
        assert!(
            out.contains("| 78 us | 0.9800% | 664 | 88 | 700 | 90 |"),
            "{out}"
        );
        assert!(out.contains("of them meeting CPU 1's"), "{out}");
    }

    #[test]
    fn sections_render_the_figures_they_are_given() {
        let mut out = String::new();
        let l: Value = serde_json::json!({
            "impulses_per_speed": 10,
            "rows": [{"speed": 10.0, "replicas": 2, "plant_replicas": 2, "wait": "hybrid",
                      "events": 12, "impulses": 12,
                      "violations": 3, "violation_rate": 0.25, "late_snapshot": 0,
                      "max_delay": 0.0501, "slack_used": 0.02,
                      "fire_error_ns": {"p9999": 1000, "max": 2000},
                      "applied_fire_error_ns": {"p9999": 500, "max": 700},
                      "state_ns": {"p9999": 1000, "max": 2000},
                      "snapshot_ns": {"p9999": 1000, "max": 2000},
                      "impulse_ns": {"p9999": 1000, "max": 2000}, "cores_used": 0.2,
                      "machine_share_inside_stalls_longer_than_slack": 0.001,
                      "machine_both_share_inside_stalls_longer_than_slack": 0.0005,
                      "amplification_vs_single_cpu": 250.0, "amplification_vs_both_cpus": 500.0}],
            "highest_speed_without_violations": null,
            "highest_speed_without_violations_by_replicas": {"2": null}
        });
        loop_section(&mut out, &l);
        assert!(
            out.contains(
                "| 10.0 | 2 | hybrid | 12 | 12 | 3 (25.00%) | 0 | 0.05010 | 2% | 0.5 / 0.7 |"
            ),
            "{out}"
        );
        assert!(out.contains("| 0.050% | 250.00 | 500.00 |"), "{out}");
        assert!(
            out.contains("zero violations over 10 impulses, 2 replica(s): **none**"),
            "{out}"
        );
    }

    #[test]
    fn the_network_section_sets_zenoh_beside_shm_with_the_network_hops() {
        let mut out = String::new();
        let row = |via: &str, net: Value| {
            serde_json::json!({"speed": 10.0, "transport": via, "replicas": 1,
                "plant_replicas": 1, "events": 300,
                "violations": 3, "violation_rate": 0.01, "uncertain": 1, "max_delay": 0.0601,
                "state_p50_ns": 150000, "state_p99_ns": 900000,
                "impulse_p50_ns": 320000, "impulse_p99_ns": 1200000,
                "net_state_ns": net.clone(), "net_impulse_ns": net,
                "clock_uncertainty_us": 61.4, "cores_used": 0.61,
                "machine_share_inside_stalls_longer_than_slack": 0.02})
        };
        let l: Value = serde_json::json!({
            "impulses_per_speed": 300,
            "rows": [row("shm", Value::Null),
                     row("zenoh", serde_json::json!({"p50": 140000, "p99": 800000, "max": 2000000}))],
            "highest_speed_without_violations_by_replicas": {"1": 1.0, "1 zenoh": null,
                "2 zenoh:plant-actuator": 10.0}
        });
        network_section(&mut out, &l);
        assert!(
            out.contains("| 10.0 | shm | 1 | 300 | 3 (1.00%) | 1 | 0.06010 | 150.0 / 900.0 | 320.0 / 1200.0 | - | - | 61 | 0.61 | 2.000% |"),
            "{out}"
        );
        assert!(
            out.contains("| 10.0 | zenoh | 1 | 300 | 3 (1.00%) | 1 | 0.06010 | 150.0 / 900.0 | 320.0 / 1200.0 | 140.0 / 800.0 / 2000.0 | 140.0 / 800.0 / 2000.0 |"),
            "{out}"
        );
        assert!(
            out.contains("over 300 impulses, 1 replica(s) over zenoh: **none**"),
            "{out}"
        );
        assert!(
            out.contains("over 300 impulses, 2 replica(s) over zenoh:plant-actuator: **10**"),
            "{out}"
        );
        assert!(
            out.contains("over 300 impulses, 1 replica(s): **1**"),
            "{out}"
        );
    }

    #[test]
    fn the_observers_section_has_a_row_per_speed_and_observer() {
        let mut out = String::new();
        let o: Value = serde_json::json!({"summary": [
            {"speed": 10.0, "observer": "none", "violations": 1, "events": 400,
             "median_fire_error_p99_us": 11.7, "median_cores": 0.128,
             "median_launcher_cores": 0.0083, "median_watcher_cores": null, "missed": 0},
            {"speed": 10.0, "observer": "watch", "violations": 3, "events": 401,
             "median_fire_error_p99_us": 15.9, "median_cores": 0.134,
             "median_launcher_cores": 0.0085, "median_watcher_cores": 0.0021, "missed": 2}
        ]});
        observers_section(&mut out, &o);
        assert!(
            out.contains("| 10.0 | none | 1 / 400 | 11.7 us | 0.128 | 0.0083 | - | 0 |"),
            "{out}"
        );
        assert!(
            out.contains("| 10.0 | watch | 3 / 401 | 15.9 us | 0.134 | 0.0085 | 0.0021 | 2 |"),
            "{out}"
        );
    }
}
