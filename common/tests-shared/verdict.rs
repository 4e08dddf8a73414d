//! What a run of the real loop promises on a busy machine, whatever its timing: the check of a
//! test whose subject is not the verdict (a recording, the run directory, a plant of the user's
//! own), so that a regression of the guarantee's accounting still fails it.

use serde_json::Value;

/// Asserts that the run's exit `code` is its report's verdict: 0 when the guarantee held, 1
/// when it did not; that every event is counted once, by its outcome; that the violations are
/// exactly the events late or lost, each late one's real delay at or past `tau_max` and each
/// on-time one's below it. A loaded machine may make an impulse late (exit 1); it cannot make
/// the report say so wrongly.
pub fn assert_exit_is_the_verdict(code: Option<i32>, r: &Value) {
    let verdict = &r["verdict"];
    let held = verdict["guarantee_held"]
        .as_bool()
        .expect("verdict.guarantee_held");
    assert_eq!(
        code,
        Some(if held { 0 } else { 1 }),
        "exit code against {verdict}"
    );
    let events = r["events"].as_array().expect("events");
    let count = |outcome: &str| events.iter().filter(|e| e["outcome"] == outcome).count();
    let a = &r["accounting"];
    let n = |field: &str| {
        a[field]
            .as_u64()
            .unwrap_or_else(|| panic!("accounting.{field}"))
    };
    assert_eq!(n("events") as usize, events.len(), "{a}");
    let outcomes = ["on_time", "late", "uncertain", "lost", "pending"];
    assert_eq!(
        outcomes.iter().map(|o| n(o)).sum::<u64>(),
        n("events"),
        "{a}"
    );
    for outcome in outcomes {
        assert_eq!(n(outcome) as usize, count(outcome), "{outcome}: {a}");
    }
    assert_eq!(
        verdict["violations"].as_u64(),
        Some(n("late") + n("lost")),
        "{verdict}"
    );
    let Some(tau_max) = verdict["tau_max"].as_f64() else {
        return;
    };
    for e in events {
        let delay = e["real_delay"].as_f64();
        match e["outcome"].as_str() {
            Some("late") => assert!(delay.is_some_and(|d| d >= tau_max), "{e}"),
            Some("on_time") => assert!(delay.is_some_and(|d| d < tau_max), "{e}"),
            _ => {}
        }
    }
    if n("late") + n("lost") > 0 {
        assert!(!held, "violations, yet the guarantee held: {verdict}");
    }
}
