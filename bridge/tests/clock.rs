//! The clock exchange between two real `etic-bridge` processes over Zenoh on 127.0.0.1 (plain
//! TCP, asked for): on one machine both share CLOCK_MONOTONIC, so the true offset is zero and
//! must lie inside the bounds the round trips give; and what the command line refuses.

use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

mod support;
use support::{
    bridge, clock_server, refused_in_one_line, secret_file, secret_flags, tcp_trust,
    wait_with_timeout,
};

fn stop(mut server: Child) {
    // SAFETY: signalling our own child.
    unsafe { libc::kill(server.id() as i32, libc::SIGTERM) };
    let start = Instant::now();
    while server.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the server did not stop"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(server.wait().unwrap().code(), Some(0));
}

#[test]
fn two_bridges_on_loopback_bound_a_zero_offset_and_time_each_way() {
    let run_id = format!("tclock{}", std::process::id());
    let trust = tcp_trust("clock");
    let (server, endpoint) = clock_server(&run_id, "tcp", &trust);
    let started = Instant::now();
    let out = wait_with_timeout(
        bridge()
            .args(["clock", "--run-id", &run_id, "--connect", &endpoint])
            .args(trust.iter())
            .args(["--rounds", "100", "--interval-ms", "0.5", "--json"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        Duration::from_secs(60),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["round_trips"], 100);
    let (offset, uncertainty) = (
        r["offset_ns"].as_f64().unwrap(),
        r["uncertainty_ns"].as_f64().unwrap(),
    );
    // One clock: zero is inside the bounds, and the bounds are no wider than the quickest round
    // trip, but for the clocks' allowed drift (100 ppm) over the exchange.
    let drift = 100e-6 * started.elapsed().as_nanos() as f64;
    assert!(offset.abs() <= uncertainty, "{r}");
    assert!(
        uncertainty > 0.0 && uncertainty <= r["min_round_trip_ns"].as_f64().unwrap() / 2.0 + drift,
        "{r}"
    );
    for way in ["one_way_there_ns", "one_way_back_ns"] {
        assert_eq!(r[way]["count"], 100, "{way}");
        assert!(r[way]["p50"].as_u64().unwrap() > 0, "{way}: {r}");
    }
    stop(server);
}

#[test]
fn bad_input_is_one_line_and_exit_2_and_no_link_is_exit_3() {
    let secret = secret_file("clockbad");
    let trust = tcp_trust("clockbad");
    let trust: Vec<&str> = trust.iter().map(String::as_str).collect();
    let with_trust = |args: &[&str]| -> Vec<String> {
        let (head, tail) = match args.iter().position(|a| *a == "--") {
            Some(at) => args.split_at(at),
            None => (args, &[][..]),
        };
        head.iter()
            .chain(&trust)
            .chain(tail)
            .map(|a| a.to_string())
            .collect()
    };
    for (args, expected) in [
        (
            vec!["clock", "--run-id", "r1", "--connect", "127.0.0.1:7447"],
            "--connect \"127.0.0.1:7447\": expected unixsock-stream/PATH, tls/IP:PORT or tcp/",
        ),
        (
            vec![
                "clock",
                "--run-id",
                "a/b",
                "--connect",
                "tcp/127.0.0.1:7447",
            ],
            "a/b",
        ),
        (
            vec![
                "clock",
                "--run-id",
                "r1",
                "--connect",
                "tcp/127.0.0.1:7447",
                "--rounds",
                "0",
            ],
            "--rounds 0: expected 1 to 100000",
        ),
        (vec!["clock-serve", "--run-id", "r1"], "--listen"),
        // The run flags after `--` are the roles': without the run's id no role would meet
        // the bridge, and clap's many lines about them come out as one.
        (
            vec![
                "run",
                "--side",
                "plant",
                "--listen",
                "tcp/127.0.0.1:7447",
                "--",
                "--speed",
                "10",
            ],
            "the run flags after -- give no run id",
        ),
        (
            vec![
                "run",
                "--side",
                "plant",
                "--listen",
                "tcp/127.0.0.1:7447",
                "--",
                "--run-id",
                "r1",
                "--split",
                "bogus",
            ],
            "in the run flags after --: invalid value 'bogus' for '--split <SPLIT>'",
        ),
    ] {
        let args = with_trust(&args);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let stderr = refused_in_one_line(&args);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    // Plain TCP only when asked for, naming the risk; a link without the secret's file, or
    // with one that other users may read, is none.
    let secret_arg = secret.display().to_string();
    let tcp = ["--listen", "tcp/127.0.0.1:7447"];
    let serve = |extra: &[&str]| {
        let mut args = vec!["clock-serve", "--run-id", "r1"];
        args.extend_from_slice(&tcp);
        args.extend_from_slice(extra);
        refused_in_one_line(&args)
    };
    let stderr = serve(&["--secret-file", &secret_arg]);
    assert!(
        stderr.contains("tcp/127.0.0.1:7447: plain TCP is neither encrypted nor authenticated")
            && stderr.contains("or --insecure-tcp to take that risk"),
        "{stderr}"
    );
    let stderr = serve(&["--insecure-tcp"]);
    assert!(stderr.contains("--secret-file"), "{stderr}");
    let exposed = secret.with_file_name("exposed.secret");
    std::fs::copy(&*secret, &exposed).unwrap();
    let readable: std::fs::Permissions = std::os::unix::fs::PermissionsExt::from_mode(0o644);
    std::fs::set_permissions(&exposed, readable).unwrap();
    let stderr = serve(&[
        "--insecure-tcp",
        "--secret-file",
        &exposed.display().to_string(),
    ]);
    assert!(
        stderr.contains("mode 0644 lets other users at it"),
        "{stderr}"
    );
    let unix = format!(
        "unixsock-stream/{}",
        secret.with_file_name("s.sock").display()
    );
    let stderr = refused_in_one_line(&[
        "clock-serve",
        "--run-id",
        "r1",
        "--listen",
        &unix,
        "--secret-file",
        &secret_arg,
        "--insecure-tcp",
    ]);
    assert!(
        stderr.contains("--insecure-tcp with unixsock-stream/"),
        "{stderr}"
    );
    let stderr = refused_in_one_line(&["secret", &secret_arg]);
    assert!(
        stderr.contains("File exists"),
        "never over a secret: {stderr}"
    );
    // A port another process holds is a bad --listen, said without Zenoh's source locations.
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let endpoint = format!("tcp/{}", taken.local_addr().unwrap());
    let mut args = vec!["clock-serve", "--run-id", "r1", "--listen", &endpoint];
    args.extend_from_slice(&trust);
    let stderr = refused_in_one_line(&args);
    assert!(
        stderr.contains(&format!("listening on {endpoint}"))
            && stderr.contains("Address already in use"),
        "{stderr}"
    );
    drop(taken);
    // A server of another run gives this one no link (its password is the run's), and one
    // with another secret none either: each is named as no link, exit 3, not as probes
    // unanswered.
    let trust_strings: Vec<String> = trust.iter().map(|a| a.to_string()).collect();
    let (server, endpoint) = clock_server(
        &format!("tother{}", std::process::id()),
        "tcp",
        &trust_strings,
    );
    let other_kept = secret_file("clockother");
    let mut other_secret = secret_flags(&other_kept);
    other_secret.push("--insecure-tcp".into());
    for (run_id, flags) in [("tnobody", &trust_strings), ("tother", &other_secret)] {
        let run_id = if run_id == "tother" {
            format!("tother{}", std::process::id())
        } else {
            run_id.to_string()
        };
        let out = wait_with_timeout(
            bridge()
                .args([
                    "clock",
                    "--run-id",
                    &run_id,
                    "--connect",
                    &endpoint,
                    "--json",
                ])
                .args(flags)
                .stderr(Stdio::piped())
                .stdout(Stdio::piped())
                .spawn()
                .unwrap(),
            Duration::from_secs(60),
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{stderr}");
        assert!(
            stderr.contains(&format!("no link: {endpoint} gave none within 10 s"))
                && stderr.contains("refused this one's link secret"),
            "{stderr}"
        );
        assert!(out.stdout.is_empty(), "no half a report");
    }
    stop(server);
}
