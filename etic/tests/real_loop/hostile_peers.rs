//! Peers that send what no process of the protocol may (a time past the horizon, a NaN speed, an
//! epoch of another clock, numbers near `u64::MAX`): each is refused at once, naming the sender
//! and the field, and the run ends with exit 3 instead of spinning until its deadline. The hostile
//! peer is this test binary itself, over the run's real iceoryx2 services.

use super::{etic_run, json, role_bin, shm_leftovers, unique_id, wait_with_timeout};
use etic_common::ipc::clock::{monotonic_ns, sleep_until_ns};
use etic_common::ipc::ports::{
    create_node, remove_domain_if_unused, Inbox, Outbox, IMPULSE_QOS, SNAPSHOT_QOS, STATE_QOS,
};
use etic_common::ipc::run::{RunContext, IMPULSE_CHANNEL, SNAPSHOT_CHANNEL, STATE_CHANNEL};
use etic_common::ipc::signals::stop_requested;
use etic_common::ipc::wire::{ControllerSnapshot, Impulse, StateSample, INTERPOLANT_LINEAR};
use etic_spec::role::Role;
use iceoryx2::prelude::ipc;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Set for this test binary run as a plant by `--plant-cmd`: the field its sample spoils.
const HOSTILE_ENV: &str = "ETIC_HOSTILE_PLANT";

/// The test that plays the plant when run with [`HOSTILE_ENV`] set.
const HOSTILE_PLANT_TEST: &str =
    "hostile_peers::a_hostile_plant_sample_ends_the_run_at_once_naming_the_plant_and_the_field";

/// The `--plant-cmd` that runs this test binary as a plant spoiling `field`.
fn hostile_plant_command(field: &str) -> String {
    let exe = std::env::current_exe().unwrap();
    format!(
        "{HOSTILE_ENV}={field} {} {HOSTILE_PLANT_TEST} --exact --test-threads 1",
        exe.display()
    )
}

/// How long any wait of a hostile peer lasts at most.
const PEER_PATIENCE: Duration = Duration::from_secs(20);

/// Waits until `ready`, at most [`PEER_PATIENCE`]; whether it came.
fn wait_for(mut ready: impl FnMut() -> bool) -> bool {
    let give_up = Instant::now() + PEER_PATIENCE;
    while !ready() {
        if Instant::now() > give_up || stop_requested() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    true
}

/// A sample of a resting state far below the line at `t`, on the clock of `epoch_ns`.
fn resting_sample(ctx: &RunContext, seq: u64, t: f64, epoch_ns: u64) -> StateSample {
    let x = etic_model::State::<1>::new(1e-4);
    let mut s = StateSample::new(&etic_model::DenseSegment::point(t, x), &x);
    s.seq = seq;
    s.epoch_ns = epoch_ns;
    s.speed = ctx.settings.speed;
    s.dim = ctx.scenario.plant.dim() as u32;
    s.t0 = (t - 0.005).max(0.0);
    s.interpolant = INTERPOLANT_LINEAR;
    s
}

/// The plant of the run whose wire card `ETIC_WIRE` names: five good samples, then one with
/// `field` spoiled, then it stays until the trigger has left; `silent`, it joins and sends
/// nothing.
fn hostile_plant(field: &str) {
    let card = std::env::var("ETIC_WIRE").expect("run by --plant-cmd");
    let spec = std::path::Path::new(&card).with_file_name("run.toml");
    let ctx = RunContext::from_flags(&["--spec", spec.to_str().unwrap()]).unwrap();
    let node = create_node::<ipc::Service>(&ctx, &ctx.node_name(Role::Plant)).unwrap();
    let states =
        Outbox::<ipc::Service, StateSample>::open(&node, &ctx, STATE_CHANNEL, STATE_QOS).unwrap();
    let impulses =
        Inbox::<ipc::Service, Impulse>::open(&node, &ctx, IMPULSE_CHANNEL, IMPULSE_QOS).unwrap();
    if !wait_for(|| states.receivers() > 0 && impulses.senders() > 0) || field == "silent" {
        wait_for(|| states.receivers() == 0);
        return;
    }
    let epoch = monotonic_ns() + 20_000_000;
    let step_ns = (0.005 / ctx.settings.speed * 1e9) as u64;
    for seq in 0..6u64 {
        let t = seq as f64 * 0.005;
        sleep_until_ns(epoch + seq * step_ns);
        let mut s = resting_sample(&ctx, seq, t, epoch);
        if seq == 5 {
            match field {
                "t1" => s.t1 = 1e6,
                "speed" => s.speed = f64::NAN,
                "epoch_ns" => s.epoch_ns = 0,
                "last_impulse_k" => s.last_impulse_k = u64::MAX - 1,
                "seq" => s.seq = u64::MAX - 1,
                other => panic!("no hostile field {other}"),
            }
        }
        s.send_ns = monotonic_ns();
        states.send(s).unwrap();
    }
    wait_for(|| states.receivers() == 0);
}

/// `etic run --plant-cmd` with this test binary as a plant whose sixth sample spoils a field:
/// the run ends within a few seconds (it took 40 s with `t1 = 1e6`), exit 3, its failure naming
/// the plant and the field.
#[test]
fn a_hostile_plant_sample_ends_the_run_at_once_naming_the_plant_and_the_field() {
    if let Ok(field) = std::env::var(HOSTILE_ENV) {
        return hostile_plant(&field);
    }
    let cases = [
        (
            "t1",
            "t1 = 1000000, expected a model time from 0 to the run's horizon 3",
        ),
        ("speed", "speed = NaN, expected the run's speed 1"),
        ("epoch_ns", "epoch_ns = 0, expected the run's epoch"),
        (
            "last_impulse_k",
            "last_impulse_k = 18446744073709551614, expected below",
        ),
        (
            "seq",
            "sample 18446744073709551614: seq = 18446744073709551614",
        ),
    ];
    let runs: Vec<_> = cases
        .iter()
        .map(|&(field, said)| {
            let id = unique_id(&format!("hostile{}", field.replace('_', "")));
            let command = hostile_plant_command(field);
            let flags = [
                "--json",
                "--run-id",
                &id,
                "--horizon",
                "3",
                "--plant-cmd",
                &command,
            ];
            (id.clone(), said, Instant::now(), etic_run(&flags))
        })
        .collect();
    for (id, said, started, child) in runs {
        let out = wait_with_timeout(child, Duration::from_secs(60));
        let took = started.elapsed();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{id}: {stderr}");
        let stop = &json(&out)["stop"];
        let message = stop["message"].as_str().unwrap_or_default();
        assert!(
            message.contains("the plant broke the wire protocol: sample ")
                && message.contains(said),
            "{id}: {stop}"
        );
        // Five runs at once on two cores: each ends within seconds of its plant's sixth sample,
        // where a run left to its deadline lasts 40 s: half that, for a loaded machine.
        assert!(took < Duration::from_secs(20), "{id} took {took:?}");
        assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    }
}

/// The context of a run started by hand with `flags`, as its role binaries build it.
fn by_hand(flags: &[&str]) -> RunContext {
    RunContext::from_flags(flags).unwrap()
}

/// Starts role binary `role` with `flags`.
fn start_role(role: &str, flags: &[&str]) -> std::process::Child {
    Command::new(role_bin(role))
        .args(flags)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits for the role started at `started` to end on its own; its exit code and stderr, after
/// checking it took less than a few seconds.
fn ended_at_once(child: std::process::Child, started: Instant) -> (Option<i32>, String) {
    let out = wait_with_timeout(child, Duration::from_secs(40));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let took = started.elapsed();
    // Before, such a peer hung past 40 s or ran on until the loop blew up.
    assert!(took < Duration::from_secs(14), "took {took:?}: {stderr}");
    (out.status.code(), stderr)
}

// etic's plant beside this test as its trigger and actuator, whose first impulse carries a NaN
// control: the plant refuses it, naming the actuator, where it used to jump to a NaN state.
#[test]
fn an_impulse_with_a_nan_control_is_refused_naming_the_actuator() {
    let id = unique_id("hostileimp");
    let flags = ["--run-id", id.as_str(), "--horizon", "3"];
    let ctx = by_hand(&flags);
    let started = Instant::now();
    let plant = start_role("plant", &flags);
    {
        let node = create_node::<ipc::Service>(&ctx, &ctx.node_name(Role::Trigger)).unwrap();
        let states =
            Inbox::<ipc::Service, StateSample>::open(&node, &ctx, STATE_CHANNEL, STATE_QOS)
                .unwrap();
        let impulses =
            Outbox::<ipc::Service, Impulse>::open(&node, &ctx, IMPULSE_CHANNEL, IMPULSE_QOS)
                .unwrap();
        let mut first = None;
        assert!(wait_for(|| {
            first = first.or_else(|| states.try_receive().unwrap());
            first.is_some()
        }));
        let x = etic_model::State::<3>::new(f64::NAN, 0.0, 0.0);
        let mut impulse = Impulse::new(1, 0.0, ctx.scenario.tau, &x);
        impulse.send_ns = monotonic_ns();
        impulses.send(impulse).unwrap();
        let (code, stderr) = ended_at_once(plant, started);
        assert_eq!(code, Some(3), "{stderr}");
        assert!(
            stderr.contains(
                "the actuator broke the wire protocol: impulse 1: u = [NaN, 0.0, 0.0], expected \
                 finite components"
            ),
            "{stderr}"
        );
    }
    // This test's node was the run's last: the run's domain goes with it.
    remove_domain_if_unused::<ipc::Service>(&ctx);
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// etic's actuator beside this test as its trigger and plant, whose snapshot has an event number
// near u64::MAX: refused naming the trigger.
#[test]
fn a_snapshot_numbered_near_u64_max_is_refused_naming_the_trigger() {
    let id = unique_id("hostilesnap");
    let flags = ["--run-id", id.as_str(), "--horizon", "3"];
    let ctx = by_hand(&flags);
    let started = Instant::now();
    let actuator = start_role("actuator", &flags);
    {
        let node = create_node::<ipc::Service>(&ctx, &ctx.node_name(Role::Plant)).unwrap();
        let snapshots = Outbox::<ipc::Service, ControllerSnapshot>::open(
            &node,
            &ctx,
            SNAPSHOT_CHANNEL,
            SNAPSHOT_QOS,
        )
        .unwrap();
        let impulses =
            Inbox::<ipc::Service, Impulse>::open(&node, &ctx, IMPULSE_CHANNEL, IMPULSE_QOS)
                .unwrap();
        assert!(wait_for(
            || snapshots.receivers() > 0 && impulses.senders() > 0
        ));
        let x = etic_model::State::<3>::new(0.1, 0.2, -0.1);
        let mut snapshot = ControllerSnapshot::new(u64::MAX, 0.1, 0.1 + ctx.scenario.tau, &x, &x);
        snapshot.epoch_ns = monotonic_ns();
        snapshot.speed = ctx.settings.speed;
        snapshot.send_ns = monotonic_ns();
        snapshots.send(snapshot).unwrap();
        let (code, stderr) = ended_at_once(actuator, started);
        assert_eq!(code, Some(3), "{stderr}");
        assert!(
            stderr.contains(
                "the trigger broke the wire protocol: snapshot 18446744073709551615: k = \
                 18446744073709551615, expected an event number from 1"
            ),
            "{stderr}"
        );
    }
    // This test's node was the run's last: the run's domain goes with it.
    remove_domain_if_unused::<ipc::Service>(&ctx);
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// A plant command that joins and never publishes is named after the stall timeout from the moment
// its peers are all there, not after the join timeout and a stall timeout (18 s).
#[test]
fn a_plant_command_that_joins_and_stays_silent_is_named_after_the_stall_timeout() {
    let id = unique_id("hostilesilent");
    let command = hostile_plant_command("silent");
    let started = Instant::now();
    let flags = [
        "--json",
        "--run-id",
        &id,
        "--horizon",
        "3",
        "--plant-cmd",
        &command,
    ];
    let out = wait_with_timeout(etic_run(&flags), Duration::from_secs(60));
    let took = started.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let stop = &json(&out)["stop"];
    assert!(
        stop["message"]
            .as_str()
            .is_some_and(|m| m.contains("no state sample from the plant for 3.0 s")),
        "{stop}"
    );
    // The stall timeout's 3 s where the join's 18 s were waited out before.
    assert!(took < Duration::from_secs(14), "took {took:?}");
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}
