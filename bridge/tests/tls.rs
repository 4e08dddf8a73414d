//! The bridge's link over Zenoh's TLS with mutual authentication, between two real
//! `etic-bridge` processes on 127.0.0.1: with certificates one authority signed the clock
//! exchange runs; a host whose certificate another authority signed is refused the link; and
//! the TLS flags are checked before anything opens. The certificates are made for each test
//! with the `openssl` command, in a private directory.

#![cfg(feature = "tls")]

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod support;
use support::{
    bridge, clock_server, free_port, main_binary, private_dir, refused_in_one_line, secret_file,
    secret_flags, spawn, tcp_trust, wait_with_timeout,
};

fn openssl(dir: &Path, args: &[&str]) {
    let out = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the openssl command, to make the test's certificates");
    assert!(
        out.status.success(),
        "openssl {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// In `dir`: authority `ca` (`ca.pem`, `ca.key`) and host `name`'s key and certificate
/// (`name.key`, `name.pem`) signed by it, for IP 127.0.0.1.
fn authority(dir: &Path, ca: &str) {
    openssl(
        dir,
        &[
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-keyout",
            &format!("{ca}.key"),
            "-out",
            &format!("{ca}.pem"),
            "-days",
            "2",
            "-subj",
            &format!("/CN=etic test {ca}"),
        ],
    );
}

fn host(dir: &Path, ca: &str, name: &str) {
    openssl(
        dir,
        &[
            "req",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-keyout",
            &format!("{name}.key"),
            "-out",
            &format!("{name}.csr"),
            "-subj",
            &format!("/CN=etic test {name}"),
        ],
    );
    std::fs::write(
        dir.join(format!("{name}.ext")),
        "subjectAltName=IP:127.0.0.1\n",
    )
    .unwrap();
    openssl(
        dir,
        &[
            "x509",
            "-req",
            "-in",
            &format!("{name}.csr"),
            "-CA",
            &format!("{ca}.pem"),
            "-CAkey",
            &format!("{ca}.key"),
            "-CAcreateserial",
            "-out",
            &format!("{name}.pem"),
            "-days",
            "2",
            "-extfile",
            &format!("{name}.ext"),
        ],
    );
}

/// The TLS flags of host `name` under authority `ca` in `dir`.
fn tls_flags(dir: &Path, ca: &str, name: &str) -> Vec<String> {
    let file = |f: String| dir.join(f).display().to_string();
    vec![
        "--tls-ca".into(),
        file(format!("{ca}.pem")),
        "--tls-cert".into(),
        file(format!("{name}.pem")),
        "--tls-key".into(),
        file(format!("{name}.key")),
    ]
}

fn clock(run_id: &str, endpoint: &str, tls: &[String]) -> std::process::Output {
    wait_with_timeout(
        bridge()
            .args(["clock", "--run-id", run_id, "--connect", endpoint])
            .args(["--rounds", "50", "--interval-ms", "0", "--json"])
            .args(tls)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
        Duration::from_secs(60),
    )
}

fn stop(mut server: Child) {
    let _ = server.kill();
    let _ = server.wait();
}

#[test]
fn over_tls_the_hosts_one_authority_signed_exchange_and_another_is_refused() {
    let dir = private_dir("tls-test");
    authority(&dir, "ca");
    authority(&dir, "rogue");
    for (ca, name) in [("ca", "plant"), ("ca", "control"), ("rogue", "intruder")] {
        host(&dir, ca, name);
    }
    let run_id = format!("ttls{}", std::process::id());
    let secret_kept = secret_file("tls");
    let secret = secret_flags(&secret_kept);
    let with_secret = |mut flags: Vec<String>| {
        flags.extend(secret.iter().cloned());
        flags
    };
    let (server, endpoint) =
        clock_server(&run_id, "tls", &with_secret(tls_flags(&dir, "ca", "plant")));
    let out = clock(
        &run_id,
        &endpoint,
        &with_secret(tls_flags(&dir, "ca", "control")),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["round_trips"], 50, "{r}");
    assert!(
        r["offset_ns"].as_f64().unwrap().abs() <= r["uncertainty_ns"].as_f64().unwrap(),
        "{r}"
    );
    // A host whose certificate another authority signed gets no link (mutual authentication:
    // the listener checks the connecting host's certificate too), said as the TLS handshake
    // refused, not as probes unanswered; exit 3.
    let rogue = vec![
        "--tls-ca".to_string(),
        dir.join("ca.pem").display().to_string(),
        "--tls-cert".into(),
        dir.join("intruder.pem").display().to_string(),
        "--tls-key".into(),
        dir.join("intruder.key").display().to_string(),
    ];
    let out = clock(&run_id, &endpoint, &with_secret(rogue));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "no link: {endpoint} gave none within 10 s; the TLS handshake failed or was refused: \
             check that both certificates are signed by --tls-ca"
        )),
        "{stderr}"
    );
    assert!(!stderr.contains("clock probes"), "{stderr}");
    assert!(out.stdout.is_empty());
    stop(server);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A control host whose certificate another authority signed, its trigger and actuator run
/// by hand as on a real host: the bridge names the refused TLS handshake (exit 3), the trigger
/// gives up on the plant it never heard of (exit 3), and the actuator, whose trigger failed,
/// ends as a failure too (exit 3), not "completed": a run that never linked is no success on
/// the control host.
#[test]
fn a_control_host_that_never_linked_ends_every_process_with_exit_3() {
    let dir = private_dir("tls-nolink");
    authority(&dir, "ca");
    authority(&dir, "rogue");
    host(&dir, "ca", "plant");
    host(&dir, "rogue", "intruder");
    let run_id = format!("ttlsnolink{}", std::process::id());
    let secret_kept = secret_file("tlsnolink");
    let secret = secret_flags(&secret_kept);
    let mut plant_flags = tls_flags(&dir, "ca", "plant");
    plant_flags.extend(secret.iter().cloned());
    let (server, endpoint) = clock_server(&run_id, "tls", &plant_flags);
    let run = ["--run-id", &run_id, "--stall-timeout", "1"];
    let mut control = bridge();
    control
        .args([
            "run",
            "--side",
            "control",
            "--host",
            "b",
            "--connect",
            &endpoint,
        ])
        .args(tls_flags(&dir, "ca", "intruder"))
        .args(&secret)
        .args(["--json", "--"])
        .args(run);
    let role = |name: &str| {
        let mut c = Command::new(main_binary(name));
        c.args(run).args(["--host", "b", "--json"]);
        spawn(c)
    };
    let children = [
        ("control bridge", spawn(control)),
        ("trigger", role("trigger")),
        ("actuator", role("actuator")),
    ];
    for (name, child) in children {
        let out = wait_with_timeout(child, Duration::from_secs(90));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{name}: {stderr}");
        match name {
            "control bridge" => assert!(
                stderr.contains("the TLS handshake failed or was refused"),
                "{stderr}"
            ),
            "actuator" => {
                let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
                assert_ne!(report["status"]["kind"], "completed", "{report}");
                // Whichever it gave up on first: the plant its host's bridge never stood in
                // for (every role's join give-up), or the trigger that failed without an end
                // marker.
                assert!(
                    stderr.contains("the plant did not join") || stderr.contains("trigger"),
                    "{stderr}"
                );
            }
            _ => {}
        }
    }
    stop(server);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_tls_flags_are_checked_in_one_line_with_exit_2() {
    let dir = private_dir("tls-test");
    let missing = dir.join("nowhere.pem").display().to_string();
    let trust = tcp_trust("tlsflags");
    let trust: Vec<&str> = trust.iter().map(String::as_str).collect();
    for (args, expected) in [
        (
            vec!["--connect", "tls/127.0.0.1:7447"],
            "the TLS endpoint tls/127.0.0.1:7447 without --tls-ca",
        ),
        (
            vec!["--connect", "tcp/127.0.0.1:7447", "--tls-ca", &missing],
            "--tls-ca with the endpoint tcp/127.0.0.1:7447",
        ),
        (
            vec![
                "--connect",
                "tls/127.0.0.1:7447",
                "--tls-ca",
                &missing,
                "--tls-cert",
                &missing,
                "--tls-key",
                &missing,
            ],
            "--tls-ca ",
        ),
    ] {
        let mut all = vec!["clock", "--run-id", "r1"];
        all.extend_from_slice(&args);
        all.extend_from_slice(&trust);
        let stderr = refused_in_one_line(&all);
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
    }
    // Files that are there but cannot serve, on either side: Zenoh would find them out only
    // when a listener starts, and on the connecting side never (it retries the link in
    // silence), so the bridge reads them first and names the flag and the file.
    authority(&dir, "ca");
    host(&dir, "ca", "plant");
    host(&dir, "ca", "control");
    let file = |name: &str| dir.join(name).display().to_string();
    std::fs::write(dir.join("junk.pem"), "not a certificate\n").unwrap();
    let (ca, cert, key) = (file("ca.pem"), file("plant.pem"), file("plant.key"));
    let (junk, other_key, subdir) = (file("junk.pem"), file("control.key"), file(""));
    let free = format!("tls/127.0.0.1:{}", free_port());
    for (side, files, expected) in [
        (
            "--connect",
            [&junk, &cert, &key],
            "--tls-ca ".to_string() + &junk + ": it is not PEM",
        ),
        (
            "--listen",
            [&subdir, &cert, &key],
            "--tls-ca ".to_string() + &subdir + ": cannot read it",
        ),
        (
            "--connect",
            [&ca, &key, &key],
            "--tls-cert ".to_string() + &key + ": it holds a private key",
        ),
        (
            "--listen",
            [&ca, &cert, &cert],
            "--tls-key ".to_string() + &cert + ": it holds a certificate",
        ),
        // A key of another certificate is PEM: Zenoh refuses it when it listens.
        (
            "--listen",
            [&ca, &cert, &other_key],
            "KeyMismatch".to_string(),
        ),
    ] {
        let stderr = refused_in_one_line(&[
            "clock-serve",
            "--run-id",
            "r1",
            side,
            &free,
            "--tls-ca",
            files[0],
            "--tls-cert",
            files[1],
            "--tls-key",
            files[2],
            trust[0],
            trust[1],
        ]);
        assert!(stderr.contains(&expected), "{files:?}: {stderr}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
