//! `etic-bridge`: the command line over the bridge library; exit 0 done, 2 bad input, 3 when the
//! link or the other host failed (no link at all included).

use clap::{Parser, Subcommand};
use etic_bridge::clock_sync;
use etic_bridge::link::{self, Endpoint, PemKind, Side, TlsFiles};
use etic_common::secret::LinkSecret;
use std::process::ExitCode;
use std::time::Duration;

/// Carries an etic run between hosts over Zenoh (a Unix socket, TLS, or TCP when asked for, on
/// explicit endpoints, no scouting), with the other host's bridge only once it has proved it
/// holds the run's secret.
#[derive(Debug, Parser)]
#[command(name = "etic-bridge", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// Where the session meets the other host: one of the two.
#[derive(Debug, clap::Args)]
#[group(required = true, multiple = false)]
struct SideArgs {
    /// Listen on this endpoint (the other host connects to it): tls/IP:PORT,
    /// unixsock-stream/PATH on one machine, or tcp/IP:PORT with --insecure-tcp.
    #[arg(long, value_name = "ENDPOINT")]
    listen: Option<String>,
    /// Connect to the other host's endpoint (as --listen takes it).
    #[arg(long, value_name = "ENDPOINT")]
    connect: Option<String>,
}

/// What the two bridges prove to each other, and the risk a plain TCP link takes.
#[derive(Debug, clap::Args)]
struct TrustArgs {
    /// The run's link secret (`etic-bridge secret FILE` makes one), the same file on both
    /// hosts, readable by its owner only: a bridge that does not hold it gets no link.
    #[arg(long, value_name = "FILE")]
    secret_file: std::path::PathBuf,
    /// Allow a tcp/IP:PORT endpoint: plain TCP, which anyone on the network path can read.
    #[arg(long)]
    insecure_tcp: bool,
}

/// The files of a TLS link (a `tls/IP:PORT` endpoint): mutual authentication, each host
/// presenting its certificate and taking only the other's that the one authority signed.
#[derive(Debug, clap::Args)]
struct TlsArgs {
    /// The certificate authority's certificate (PEM) both hosts' certificates are signed by.
    #[arg(long, value_name = "PEM")]
    tls_ca: Option<std::path::PathBuf>,
    /// This host's certificate (PEM), naming its IP address (subjectAltName IP:...).
    #[arg(long, value_name = "PEM")]
    tls_cert: Option<std::path::PathBuf>,
    /// This host's private key (PEM).
    #[arg(long, value_name = "PEM")]
    tls_key: Option<std::path::PathBuf>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Carry the run's channels that cross (by its --split) between this host and the other
    /// over Zenoh, standing in, in this host's domain, for the processes of the other; ends when
    /// the run has. The run flags after `--` are the role binaries' (`--run-id`, `--spec`, ...).
    Run {
        /// Which host this is: the plant's, or the other (the control host).
        #[arg(long, value_enum)]
        side: etic_common::ipc::bridge_report::HostSide,
        /// The host's domain when one machine plays both hosts (as the role binaries' --host).
        #[arg(long, value_name = "TAG")]
        host: Option<String>,
        #[command(flatten)]
        link: SideArgs,
        #[command(flatten)]
        tls: TlsArgs,
        #[command(flatten)]
        trust: TrustArgs,
        /// Print the bridge's report as one JSON document at the end.
        #[arg(long)]
        json: bool,
        /// The run's flags, as the role binaries take them.
        #[arg(last = true, required = true, value_name = "RUN FLAGS")]
        run: Vec<String>,
    },
    /// Answer the clock probes of run ID until stopped (SIGINT or SIGTERM), on the host whose
    /// clock the other measures against.
    ClockServe {
        /// The run whose probes to answer.
        #[arg(long)]
        run_id: String,
        #[command(flatten)]
        side: SideArgs,
        #[command(flatten)]
        tls: TlsArgs,
        #[command(flatten)]
        trust: TrustArgs,
    },
    /// Time round trips with the other host's `clock-serve` and print the offset of its clock
    /// from this one's, the uncertainty, and the one-way latency each way.
    Clock {
        /// The run whose probes these are.
        #[arg(long)]
        run_id: String,
        #[command(flatten)]
        side: SideArgs,
        #[command(flatten)]
        tls: TlsArgs,
        #[command(flatten)]
        trust: TrustArgs,
        /// Round trips to time, 1 to 100000.
        #[arg(long, default_value_t = 200, allow_hyphen_values = true)]
        rounds: usize,
        /// Wall milliseconds between two round trips, 0 to 1000.
        #[arg(long, default_value_t = 1.0, allow_hyphen_values = true)]
        interval_ms: f64,
        /// Print one JSON document instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write a fresh link secret (32 random bytes, as hexadecimal) into FILE, a new file of
    /// mode 0600; copy it to the other host (scp) and give both bridges --secret-file FILE.
    Secret {
        /// The file to create (never over an existing one).
        file: std::path::PathBuf,
    },
}

/// A user mistake, said in one line with exit 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct BadInput(String);

/// The link a bridge opens: its side and endpoint, its TLS files on a TLS endpoint, and the
/// run's secret.
struct LinkChoice {
    side: Side,
    tls: Option<TlsFiles>,
    secret: LinkSecret,
}

fn link_of(args: &SideArgs, tls: &TlsArgs, trust: &TrustArgs) -> Result<LinkChoice, BadInput> {
    let (side, tls) = side_of(args, tls)?;
    let endpoint = side.endpoint();
    match (endpoint.is_plain_tcp(), trust.insecure_tcp) {
        (true, false) => {
            return Err(BadInput(format!(
                "{endpoint}: plain TCP is neither encrypted nor authenticated (anyone on the \
                 network path can read the run); use tls/IP:PORT with --tls-ca, --tls-cert and \
                 --tls-key, unixsock-stream/PATH on one machine, or --insecure-tcp to take that risk"
            )))
        }
        (false, true) => {
            return Err(BadInput(format!(
                "--insecure-tcp with {endpoint}: it allows tcp/IP:PORT endpoints only; leave it out"
            )))
        }
        (true, true) | (false, false) => {}
    }
    let secret =
        LinkSecret::read(&trust.secret_file).map_err(|e| BadInput(format!("--secret-file {e}")))?;
    Ok(LinkChoice { side, tls, secret })
}

fn side_of(args: &SideArgs, tls: &TlsArgs) -> Result<(Side, Option<TlsFiles>), BadInput> {
    let bad = |e: link::BadEndpoint| BadInput(e.to_string());
    let side = match (&args.listen, &args.connect) {
        (Some(l), _) => Side::Listen(Endpoint::parse("--listen", l).map_err(bad)?),
        (_, Some(c)) => Side::Connect(Endpoint::parse("--connect", c).map_err(bad)?),
        (None, None) => return Err(BadInput("expected --listen or --connect".into())),
    };
    let files = [
        ("--tls-ca", &tls.tls_ca, PemKind::Certificate),
        ("--tls-cert", &tls.tls_cert, PemKind::Certificate),
        ("--tls-key", &tls.tls_key, PemKind::PrivateKey),
    ];
    let endpoint = side.endpoint().to_string();
    if !side.endpoint().is_tls() {
        if let Some((flag, ..)) = files.iter().find(|(_, f, _)| f.is_some()) {
            return Err(BadInput(format!(
                "{flag} with the endpoint {endpoint}: the files are for a TLS link; use \
                 tls/IP:PORT or leave them out"
            )));
        }
        return Ok((side, None));
    }
    for (flag, file, kind) in files {
        let Some(file) = file else {
            return Err(BadInput(format!(
                "the TLS endpoint {endpoint} without {flag}: a TLS link needs --tls-ca, \
                 --tls-cert and --tls-key (PEM files)"
            )));
        };
        link::check_pem(flag, file, kind).map_err(|e| BadInput(e.to_string()))?;
    }
    let path = |f: &Option<std::path::PathBuf>| f.clone().expect("checked above");
    let files = TlsFiles {
        ca: path(&tls.tls_ca),
        cert: path(&tls.tls_cert),
        key: path(&tls.tls_key),
    };
    Ok((side, Some(files)))
}

/// Opens the session of run `run_id` and, on the connecting side, waits for the link; what
/// failed for what the user gave (a port taken, an address not this host's, a key not the
/// certificate's) is bad input.
fn open(link: &LinkChoice, run_id: &str) -> anyhow::Result<zenoh::Session> {
    let session = link::open(&link.side, link.tls.as_ref(), &link.secret, run_id).map_err(
        |e| -> anyhow::Error {
            if e.is_bad_input() {
                BadInput(e.to_string()).into()
            } else {
                e.into()
            }
        },
    )?;
    let endpoint = link.side.endpoint();
    if endpoint.is_plain_tcp() {
        etic_common::eprintln_whole!(
            "etic-bridge: warning: --insecure-tcp: {endpoint} is plain TCP: anyone on the network \
             path can read every sample and impulse of the run, and alter them once the bridges \
             have proved themselves (the messages carry no MAC); only the link secret keeps \
             another peer out (across hosts use tls/IP:PORT)"
        );
    }
    if let Err(e) = link::wait_for_link(&session, &link.side) {
        let _ = zenoh::Wait::wait(session.close());
        return Err(e.into());
    }
    Ok(session)
}

fn run_id_of(text: &str) -> Result<String, BadInput> {
    etic_common::ipc::run::RunId::parse(text)
        .map(|id| id.to_string())
        .map_err(|e| BadInput(e.to_string()))
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Run {
            side,
            host,
            link: link_args,
            tls,
            trust,
            json,
            run,
        } => {
            let link = link_of(&link_args, &tls, &trust)?;
            let host = host
                .map(|h| etic_common::ipc::run::HostTag::new(&h))
                .transpose()
                .map_err(|e| BadInput(e.to_string()))?;
            let flags: Vec<&str> = run.iter().map(String::as_str).collect();
            let run = etic_spec::resolve::ResolvedRun::from_flags(&flags).map_err(|e| {
                BadInput(format!(
                    "in the run flags after --: {}",
                    etic_common::causes::clap_one_line(&etic_common::causes::with_causes(&e))
                ))
            })?;
            // Without one (a flag or the spec's run.run_id) the run flags make up a fresh id,
            // which no role of the run has: the bridge would wait for no one.
            if !run.run_id_given {
                return Err(BadInput(
                    "the run flags after -- give no run id: expected --run-id ID, or a --spec \
                     or --scenario file with run.run_id, as the run's roles get it"
                        .into(),
                )
                .into());
            }
            let ctx = etic_common::ipc::run::RunContext::of(run)?.on_host(host);
            etic_common::ipc::run::quiet_transport_logs();
            // Around each impulse the plant and the actuator spin (nice -10) on the two CPUs: a
            // bridge of normal priority then waits out their slices before it can carry the
            // impulse (the impulse hop `bench/bridge-ab.sh` prints across hosts shows it:
            // docs/benchmarks.md).
            etic_common::ipc::clock::favour_this_process();
            // The link first: a bridge that gets none touches nothing of the host's domain.
            let session = open(&link, &ctx.settings.run_id.to_string())?;
            // A peer killed outright leaves its ports behind until someone removes them: only
            // then does its count drop, which is how the bridge sees it gone.
            let janitor =
                etic_common::ipc::ports::Janitor::start::<iceoryx2::prelude::ipc::Service>(&ctx);
            etic_common::eprintln_whole!(
                "etic-bridge: carrying run {} on the {} host, {}",
                ctx.settings.run_id,
                side.host_name(),
                link.side
            );
            let report = etic_bridge::forward::carry(side, &session, &ctx, &link.secret);
            let _ = zenoh::Wait::wait(session.close());
            // The bridge's nodes are gone: the last of the host's processes to leave takes the
            // domain's segment with it, whichever it is.
            drop(janitor);
            etic_common::ipc::ports::remove_dead_nodes::<iceoryx2::prelude::ipc::Service>(
                &ctx.config,
            );
            etic_common::ipc::ports::remove_domain_if_unused::<iceoryx2::prelude::ipc::Service>(
                &ctx,
            );
            let report = report?;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                etic_common::eprintln_whole!(
                    "etic-bridge: carried {} samples and {} impulses",
                    report.states,
                    report.impulses
                );
            }
            Ok(())
        }
        Command::ClockServe {
            run_id,
            side,
            tls,
            trust,
        } => {
            let run_id = run_id_of(&run_id)?;
            let link = link_of(&side, &tls, &trust)?;
            let session = open(&link, &run_id)?;
            etic_common::eprintln_whole!(
                "etic-bridge: answering the clock probes of run {run_id}, {}",
                link.side
            );
            clock_sync::serve(&session, &run_id, &|| false)?;
            let _ = zenoh::Wait::wait(session.close());
            Ok(())
        }
        Command::Clock {
            run_id,
            side,
            tls,
            trust,
            rounds,
            interval_ms,
            json,
        } => {
            let run_id = run_id_of(&run_id)?;
            let link = link_of(&side, &tls, &trust)?;
            if !(1..=100_000).contains(&rounds) {
                return Err(BadInput(format!("--rounds {rounds}: expected 1 to 100000")).into());
            }
            if !(interval_ms.is_finite() && (0.0..=1000.0).contains(&interval_ms)) {
                return Err(BadInput(format!(
                    "--interval-ms {interval_ms}: expected 0 to 1000 wall milliseconds"
                ))
                .into());
            }
            let session = open(&link, &run_id)?;
            let measured = clock_sync::measure(
                &session,
                &run_id,
                rounds,
                Duration::from_secs_f64(interval_ms / 1e3),
            )?;
            let _ = zenoh::Wait::wait(session.close());
            let report = measured.report;
            if json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                let us = |ns: u64| ns as f64 / 1e3;
                println!(
                    "clock of the other host: {:+.1} us +- {:.1} us over {} round trips (quickest {:.1} us)",
                    report.offset_ns / 1e3,
                    report.uncertainty_ns / 1e3,
                    report.round_trips,
                    report.min_round_trip_ns / 1e3
                );
                for (way, s) in [
                    ("there", &report.one_way_there_ns),
                    ("back", &report.one_way_back_ns),
                ] {
                    println!(
                        "one way {way}: p50 {:.1} us, p99 {:.1} us, max {:.1} us (+- the clock's uncertainty)",
                        us(s.p50),
                        us(s.p99),
                        us(s.max)
                    );
                }
            }
            Ok(())
        }
        Command::Secret { file } => {
            LinkSecret::create(&file).map_err(|e| -> anyhow::Error {
                if e.is_bad_input() {
                    BadInput(e.to_string()).into()
                } else {
                    e.into()
                }
            })?;
            etic_common::eprintln_whole!(
                "etic-bridge: wrote a link secret to {} (mode 0600): copy it to the other host \
                 and give both bridges --secret-file",
                file.display()
            );
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    // A bridge started by a launcher or a test dies with it; a reader that closes the pipe early
    // (`| head`) ends it quietly, as it does any Unix tool, not with a panic on the next print.
    // SAFETY: prctl(PR_SET_PDEATHSIG) and signal() set this process's own dispositions, before
    // any thread exists.
    unsafe {
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    etic_common::ipc::signals::install_stop_handler();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            etic_common::eprintln_whole!(
                "etic-bridge: {}",
                etic_common::causes::clap_one_line(&e.render().to_string())
            );
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(_) if etic_common::ipc::signals::stop_requested() => {
            // Stopped (SIGINT, SIGTERM) before the end: no failure, and exit 128 + the signal
            // as `etic run` and a shell say it.
            use etic_common::ipc::signals::{interrupted_exit_code, signal_name, stop_signal};
            let by = stop_signal().map_or_else(|| "a stop request".to_string(), signal_name);
            etic_common::eprintln_whole!("etic-bridge: stopped by {by}");
            ExitCode::from(interrupted_exit_code(stop_signal()))
        }
        Err(e) => {
            etic_common::eprintln_whole!("etic-bridge: {e}");
            let root = e.downcast_ref::<etic_common::ipc::run::PrivateRootError>();
            let spec_refused = e
                .downcast_ref::<etic_bridge::forward::BridgeError>()
                .is_some_and(etic_bridge::forward::BridgeError::is_bad_input);
            if e.downcast_ref::<BadInput>().is_some() || spec_refused {
                ExitCode::from(2)
            } else {
                ExitCode::from(root.map_or(3, |e| e.exit_code()))
            }
        }
    }
}
