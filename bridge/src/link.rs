//! One Zenoh session on one explicit endpoint (a Unix socket, TLS, or TCP when asked for): peer
//! mode, multicast and gossip scouting off, so the bridge talks to the endpoint it is given and
//! to nothing else on the network; and a session only a holder of the run's secret can open
//! (Zenoh's user-password authentication, the password derived from the secret).

use etic_common::secret::LinkSecret;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;
use zenoh::Wait;

/// An endpoint the bridge listens on or connects to: `unixsock-stream/PATH` (one machine, a
/// socket only its directory's owner can reach), `tcp/IP:PORT` (refused without
/// `--insecure-tcp`), or `tls/IP:PORT` (a bridge built with the `tls` feature), IPv6 in brackets.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// A Unix-domain stream socket at this path.
    Unix(PathBuf),
    /// Plain TCP: neither encrypted nor authenticated by the network.
    Tcp(SocketAddr),
    /// TLS over TCP with mutual authentication.
    Tls(SocketAddr),
}

/// Whether this bridge was built with Zenoh's TLS link.
pub const TLS_BUILT: bool = cfg!(feature = "tls");

/// The longest path a Unix-domain socket's address holds (`sun_path`, its NUL aside).
const UNIX_PATH_MAX: usize = 107;

/// An endpoint that is not one of [`Endpoint`]'s.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{flag} {given:?}: {expected}")]
pub struct BadEndpoint {
    /// The flag it was given to.
    pub flag: &'static str,
    /// What was given.
    pub given: String,
    /// What was expected.
    pub expected: &'static str,
}

impl Endpoint {
    /// Parses `text` given to `flag`.
    pub fn parse(flag: &'static str, text: &str) -> Result<Self, BadEndpoint> {
        let bad = |expected| BadEndpoint {
            flag,
            given: text.to_string(),
            expected,
        };
        let expected = "expected unixsock-stream/PATH, tls/IP:PORT or tcp/IP:PORT with an IP \
                        address and a port from 1 to 65535, e.g. tls/127.0.0.1:7447 or \
                        tcp/[::1]:7447";
        if let Some(path) = text.strip_prefix("unixsock-stream/") {
            if path.is_empty() || path.len() > UNIX_PATH_MAX || path.contains(['\0', '?', '#']) {
                return Err(bad(
                    "expected unixsock-stream/PATH with a path of at most 107 bytes (a Unix \
                     socket's limit), e.g. unixsock-stream//run/user/1000/etic.sock",
                ));
            }
            return Ok(Self::Unix(PathBuf::from(path)));
        }
        let (tls, address) =
            match (text.strip_prefix("tcp/"), text.strip_prefix("tls/")) {
                (Some(address), _) => (false, address),
                (_, Some(_)) if !TLS_BUILT => return Err(bad(
                    "this etic-bridge is built without TLS; build it with `cargo build --release \
                     --manifest-path bridge/Cargo.toml --features tls`, or use tcp/IP:PORT",
                )),
                (_, Some(address)) => (true, address),
                _ => return Err(bad(expected)),
            };
        let address: SocketAddr = address.parse().map_err(|_| bad(expected))?;
        if address.port() == 0 {
            return Err(bad(expected));
        }
        Ok(if tls {
            Self::Tls(address)
        } else {
            Self::Tcp(address)
        })
    }

    /// Whether the link is TLS.
    pub fn is_tls(&self) -> bool {
        matches!(self, Self::Tls(_))
    }

    /// Whether the link is plain TCP, which only `--insecure-tcp` allows.
    pub fn is_plain_tcp(&self) -> bool {
        matches!(self, Self::Tcp(_))
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Unix(path) => write!(f, "unixsock-stream/{}", path.display()),
            Self::Tcp(address) => write!(f, "tcp/{address}"),
            Self::Tls(address) => write!(f, "tls/{address}"),
        }
    }
}

/// The files of a TLS link with mutual authentication: each host presents its certificate
/// and takes the other's only if the one certificate authority signed it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// The certificate authority's certificate (PEM).
    pub ca: PathBuf,
    /// This host's certificate (PEM), signed by the authority, naming its IP address.
    pub cert: PathBuf,
    /// This host's private key (PEM).
    pub key: PathBuf,
}

/// What a file of a TLS link must hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PemKind {
    /// A certificate (the authority's, or this host's).
    Certificate,
    /// A private key.
    PrivateKey,
}

/// A TLS file that cannot serve: unreadable (a directory, ...) or not the PEM it should be.
#[derive(Debug, thiserror::Error)]
#[error("{flag} {path}: {reason}; expected {expected}")]
pub struct BadTlsFile {
    /// The flag that named it.
    pub flag: &'static str,
    /// The file.
    pub path: String,
    /// What is wrong with it.
    pub reason: String,
    /// What the flag takes.
    pub expected: &'static str,
}

/// Checks that `path` (given as `flag`) is a readable PEM file holding a `kind`, before Zenoh
/// reads it: a bad file given to Zenoh fails only when a listener starts, in words of its own,
/// and on the connecting side not at all (the link is retried in silence).
pub fn check_pem(flag: &'static str, path: &Path, kind: PemKind) -> Result<(), BadTlsFile> {
    let (marker, expected) = match kind {
        PemKind::Certificate => (
            "-----BEGIN CERTIFICATE-----",
            "a PEM certificate (-----BEGIN CERTIFICATE-----)",
        ),
        PemKind::PrivateKey => (
            "PRIVATE KEY-----",
            "a PEM private key (-----BEGIN PRIVATE KEY----- or of RSA or EC)",
        ),
    };
    let bad = |reason: String| BadTlsFile {
        flag,
        path: path.display().to_string(),
        reason,
        expected,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read it ({e})")))?;
    let text = String::from_utf8_lossy(&bytes);
    let holds = match kind {
        PemKind::Certificate => text.contains(marker),
        PemKind::PrivateKey => text
            .lines()
            .any(|l| l.starts_with("-----BEGIN ") && l.ends_with(marker)),
    };
    if holds {
        Ok(())
    } else if bytes.is_empty() {
        Err(bad("the file is empty".into()))
    } else {
        let holds_instead = if text.contains("-----BEGIN CERTIFICATE-----") {
            "it holds a certificate"
        } else if text.contains("PRIVATE KEY-----") {
            "it holds a private key"
        } else {
            "it is not PEM"
        };
        Err(bad(holds_instead.into()))
    }
}

/// Zenoh's error text without the source locations it appends (` at /path/to/file.rs:61.`),
/// which name the crate's sources on the machine that built it, not anything the user gave.
pub fn without_source_locations(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(at) = rest.find(" at ") {
        let after = &rest[at + 4..];
        let token = &after[..after.find(char::is_whitespace).unwrap_or(after.len())];
        let location_end = token.rfind(".rs:").and_then(|rs| {
            let digits = token[rs + 4..]
                .bytes()
                .take_while(u8::is_ascii_digit)
                .count();
            (digits > 0).then_some(rs + 4 + digits)
        });
        out.push_str(&rest[..at]);
        match location_end {
            Some(end) => {
                let end = if token[end..].starts_with('.') {
                    end + 1
                } else {
                    end
                };
                rest = &after[end..];
            }
            None => {
                out.push_str(" at ");
                rest = after;
            }
        }
    }
    out.push_str(rest);
    out
}

/// Which way a session meets its peer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Side {
    /// Listens on the endpoint; the other host connects.
    Listen(Endpoint),
    /// Connects to the other host's endpoint.
    Connect(Endpoint),
}

/// Why a session could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// Zenoh refused the configuration or could not open the session.
    #[error("cannot open the Zenoh session ({side}): {reason}")]
    Open {
        /// The endpoint, with listen or connect.
        side: String,
        /// Zenoh's reason.
        reason: String,
    },
    /// The link's password file could not be written.
    #[error("cannot write the link's password file: {0}")]
    Auth(std::io::Error),
    /// No session came up with the other host's bridge on the endpoint connected to.
    #[error("no link: {endpoint} gave none within {waited_s} s; {why}")]
    NoLink {
        /// The endpoint connected to.
        endpoint: String,
        /// How long was waited [s].
        waited_s: f64,
        /// What may have refused it, by the endpoint's kind.
        why: &'static str,
    },
}

impl LinkError {
    /// Whether what the user gave is what failed: a listening endpoint whose port is taken or
    /// whose address is not this host's, or a key that is not the certificate's.
    pub fn is_bad_input(&self) -> bool {
        let Self::Open { reason, .. } = self else {
            return false;
        };
        [
            "Address already in use",
            "Cannot assign requested address",
            "KeyMismatch",
        ]
        .iter()
        .any(|cause| reason.contains(cause))
    }
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Listen(e) => write!(f, "listening on {e}"),
            Self::Connect(e) => write!(f, "connecting to {e}"),
        }
    }
}

impl Side {
    /// Its endpoint.
    pub fn endpoint(&self) -> &Endpoint {
        match self {
            Self::Listen(e) | Self::Connect(e) => e,
        }
    }
}

/// The Zenoh configuration of `side`: peer mode, that one endpoint, no scouting of any kind,
/// with `tls` mutual authentication on a TLS endpoint, and `auth`'s password required of the
/// other host's bridge and given to it.
pub fn config(
    side: &Side,
    tls: Option<&TlsFiles>,
    auth: &LinkAuth,
) -> Result<zenoh::Config, LinkError> {
    let refused = |reason: String| LinkError::Open {
        side: side.to_string(),
        reason,
    };
    let (listen, connect) = match side {
        Side::Listen(e) => (vec![e.to_string()], vec![]),
        Side::Connect(e) => (vec![], vec![e.to_string()]),
    };
    let mut config = zenoh::Config::default();
    let mut settings = vec![
        ("mode", "\"peer\"".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/gossip/enabled", "false".to_string()),
        (
            "listen/endpoints",
            serde_json::to_string(&listen).unwrap_or_default(),
        ),
        (
            "connect/endpoints",
            serde_json::to_string(&connect).unwrap_or_default(),
        ),
        // A link that drops (the other host's bridge restarted, a cable pulled) is connected
        // again within a few tenths of a second, not Zenoh's default 1-4 s: the roles give up
        // on a silent peer after the stall timeout (3 s by default).
        (
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 400, period_increase_factor: 1.5 }".to_string(),
        ),
    ];
    let quoted = |text: &str| serde_json::to_string(text).unwrap_or_default();
    settings.push((
        "transport/auth/usrpwd",
        format!(
            "{{ user: {user}, password: {password}, dictionary_file: {dictionary} }}",
            user = quoted(LINK_USER),
            password = quoted(&auth.password),
            dictionary = quoted(&auth.dictionary_file().display().to_string()),
        ),
    ));
    if let Some(tls) = tls {
        let path =
            |p: &PathBuf| serde_json::to_string(&p.display().to_string()).unwrap_or_default();
        settings.push((
            "transport/link/tls",
            format!(
                "{{ root_ca_certificate: {ca}, listen_private_key: {key}, listen_certificate: \
                 {cert}, connect_private_key: {key}, connect_certificate: {cert}, enable_mtls: \
                 true, verify_name_on_connect: true, close_link_on_expiration: true }}",
                ca = path(&tls.ca),
                key = path(&tls.key),
                cert = path(&tls.cert),
            ),
        ));
    }
    for (key, value) in settings {
        config
            .insert_json5(key, &value)
            .map_err(|e| refused(format!("{key} = {value}: {e}")))?;
    }
    Ok(config)
}

/// The user name every bridge gives Zenoh: the password is what is proven.
const LINK_USER: &str = "etic-bridge";

/// What a session proves itself with at the link, and requires of the other host's: Zenoh's
/// user-password authentication (a challenge-response: a fresh nonce from the accepting side,
/// an HMAC of the password under it back), so that a peer without the run's secret gets no
/// session at all, no declaration and no message of the run. The password is an HMAC of the
/// run id under the secret, so the secret itself is not handed to Zenoh and a password seen in
/// one run is worth nothing in another. Zenoh reads it from a dictionary file: a private
/// directory holds it until the session is open.
pub struct LinkAuth {
    password: String,
    dictionary: tempfile::TempDir,
}

impl LinkAuth {
    /// The link's password for run `run_id` under `secret`, its dictionary file written.
    pub fn of(secret: &LinkSecret, run_id: &str) -> Result<Self, LinkError> {
        let mac = crate::secret_mac::mac(
            secret,
            &[b"etic-bridge link password v1", run_id.as_bytes()],
        );
        let password: String = mac.iter().map(|b| format!("{b:02x}")).collect();
        // A directory of mode 0700 (exactly: the mode given is narrowed by the umask) and
        // random name; tempfile makes the file in it 0600.
        use std::os::unix::fs::PermissionsExt;
        let private = std::fs::Permissions::from_mode(0o700);
        let dictionary = tempfile::Builder::new()
            .prefix("etic-bridge-link-")
            .permissions(private.clone())
            .tempdir()
            .map_err(LinkError::Auth)?;
        std::fs::set_permissions(dictionary.path(), private).map_err(LinkError::Auth)?;
        let mut file = tempfile::Builder::new()
            .tempfile_in(dictionary.path())
            .map_err(LinkError::Auth)?;
        std::io::Write::write_all(&mut file, format!("{LINK_USER}:{password}\n").as_bytes())
            .map_err(LinkError::Auth)?;
        file.persist(dictionary.path().join("users"))
            .map_err(|e| LinkError::Auth(e.error))?;
        Ok(Self {
            password,
            dictionary,
        })
    }

    fn dictionary_file(&self) -> PathBuf {
        self.dictionary.path().join("users")
    }
}

/// A subscriber's queue of the samples that came for it.
pub type Subscriber =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

/// A publisher on `key` as every message of the bridge is sent: sent at once (no batching), and
/// waiting rather than dropping when the link is congested (nothing of the loop is lost silently).
pub fn publisher<'a>(
    session: &'a zenoh::Session,
    key: String,
) -> zenoh::Result<zenoh::pubsub::Publisher<'a>> {
    session
        .declare_publisher(key)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
}

/// A subscriber on `key` whose queue holds `depth` samples.
pub fn subscriber(
    session: &zenoh::Session,
    key: String,
    depth: usize,
) -> zenoh::Result<Subscriber> {
    session
        .declare_subscriber(key)
        .with(zenoh::handlers::FifoChannel::new(depth))
        .wait()
}

/// Opens the session of `side` (with `tls` on a TLS endpoint), proving `secret` of run
/// `run_id` to the other host's bridge and requiring it of it.
pub fn open(
    side: &Side,
    tls: Option<&TlsFiles>,
    secret: &LinkSecret,
    run_id: &str,
) -> Result<zenoh::Session, LinkError> {
    let auth = LinkAuth::of(secret, run_id)?;
    // Zenoh has read the dictionary once the session is open; `auth` removes it when it goes.
    zenoh::open(config(side, tls, &auth)?)
        .wait()
        .map_err(|e| LinkError::Open {
            side: side.to_string(),
            reason: without_source_locations(&e.to_string()),
        })
}

/// How long a connecting bridge waits for the link to come up.
pub const LINK_TIMEOUT: Duration = Duration::from_secs(10);

/// On the connecting side, waits up to [`LINK_TIMEOUT`] for a session with the other host's
/// bridge; the error names what may have refused it. Zenoh retries a refused link in silence:
/// without this a TLS handshake refused, or a secret not the other's, would show only as
/// unanswered clock probes.
pub fn wait_for_link(session: &zenoh::Session, side: &Side) -> Result<(), LinkError> {
    let Side::Connect(endpoint) = side else {
        return Ok(());
    };
    let give_up = std::time::Instant::now() + LINK_TIMEOUT;
    while std::time::Instant::now() < give_up {
        if etic_common::ipc::signals::stop_requested() {
            return Ok(());
        }
        if session.info().peers_zid().wait().next().is_some() {
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let why = match endpoint {
        Endpoint::Tls(_) => {
            "the TLS handshake failed or was refused: check that both certificates are signed by \
             --tls-ca and name their host's IP address, that the other host's bridge listens \
             there, and that both bridges have the same --secret-file"
        }
        Endpoint::Unix(_) => {
            "no bridge listens on that socket, this user may not open it, or the bridge there \
             refused this one's link secret (both need the same --secret-file)"
        }
        Endpoint::Tcp(_) => {
            "no bridge listens there, or it refused this one's link secret (both need the same \
             --secret-file)"
        }
    };
    Err(LinkError::NoLink {
        endpoint: endpoint.to_string(),
        waited_s: LINK_TIMEOUT.as_secs_f64(),
        why,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_auth() -> LinkAuth {
        LinkAuth::of(&LinkSecret::fresh().unwrap(), "r1").unwrap()
    }

    #[test]
    fn source_locations_leave_zenoh_s_errors() {
        let zenoh = "Can not create a new TCP listener bound to tcp/127.0.0.1:47030: \
                     [127.0.0.1:47030: Address already in use (os error 98) at \
                     /root/.cargo/registry/src/x/zenoh-link-commons-1.10.2/src/tcp.rs:61.] at \
                     /root/.cargo/registry/src/x/zenoh-link-tcp-1.10.2/src/unicast.rs:338.";
        assert_eq!(
            without_source_locations(zenoh),
            "Can not create a new TCP listener bound to tcp/127.0.0.1:47030: \
             [127.0.0.1:47030: Address already in use (os error 98)]"
        );
        // An "at" that is not a location stays.
        let plain = "no answer at 127.0.0.1:7447 at all";
        assert_eq!(without_source_locations(plain), plain);
    }

    #[test]
    fn a_tls_file_must_be_the_pem_its_flag_takes() {
        let private = tempfile::Builder::new()
            .prefix("etic-pem-")
            .tempdir()
            .unwrap();
        let dir = private.path().to_path_buf();
        let write = |name: &str, text: &str| {
            let path = dir.join(name);
            std::fs::write(&path, text).unwrap();
            path
        };
        let cert = write(
            "c.pem",
            "-----BEGIN CERTIFICATE-----\nMII\n-----END CERTIFICATE-----\n",
        );
        let key = write(
            "k.pem",
            "-----BEGIN EC PRIVATE KEY-----\nMHc\n-----END EC PRIVATE KEY-----\n",
        );
        let junk = write("j.pem", "not a certificate\n");
        let empty = write("e.pem", "");
        assert!(check_pem("--tls-cert", &cert, PemKind::Certificate).is_ok());
        assert!(check_pem("--tls-key", &key, PemKind::PrivateKey).is_ok());
        let said = |flag, path: &Path, kind| check_pem(flag, path, kind).unwrap_err().to_string();
        let swapped = said("--tls-key", &cert, PemKind::PrivateKey);
        assert!(swapped.starts_with("--tls-key "), "{swapped}");
        assert!(
            swapped.contains("it holds a certificate; expected a PEM private key"),
            "{swapped}"
        );
        assert!(said("--tls-cert", &key, PemKind::Certificate).contains("it holds a private key"));
        assert!(said("--tls-ca", &junk, PemKind::Certificate).contains("it is not PEM"));
        assert!(said("--tls-ca", &empty, PemKind::Certificate).contains("the file is empty"));
        let directory = said("--tls-ca", &dir, PemKind::Certificate);
        assert!(
            directory.contains("cannot read it (Is a directory"),
            "{directory}"
        );
    }

    #[test]
    fn endpoints_are_tcp_ip_and_port() {
        let e = Endpoint::parse("--listen", "tcp/127.0.0.1:7447").unwrap();
        assert!(e.is_plain_tcp());
        assert_eq!(e.to_string(), "tcp/127.0.0.1:7447");
        let unix = Endpoint::parse("--listen", "unixsock-stream//tmp/etic-x/bridge.sock").unwrap();
        assert_eq!(unix, Endpoint::Unix("/tmp/etic-x/bridge.sock".into()));
        assert_eq!(unix.to_string(), "unixsock-stream//tmp/etic-x/bridge.sock");
        assert!(!unix.is_plain_tcp() && !unix.is_tls());
        let long = format!("unixsock-stream//{}", "d".repeat(120));
        assert!(Endpoint::parse("--listen", &long)
            .unwrap_err()
            .to_string()
            .contains("at most 107 bytes"));
        assert_eq!(
            Endpoint::parse("--listen", "tcp/[::1]:7447")
                .unwrap()
                .to_string(),
            "tcp/[::1]:7447"
        );
        for bad in [
            "127.0.0.1:7447",
            "udp/127.0.0.1:7447",
            "tcp/localhost:7447",
            "tcp/127.0.0.1",
            "tcp/127.0.0.1:0",
            "tcp/127.0.0.1:70000",
        ] {
            let e = Endpoint::parse("--connect", bad).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!(
                    "--connect {bad:?}: expected unixsock-stream/PATH, tls/IP:PORT or tcp/"
                )),
                "{e}"
            );
        }
    }

    #[test]
    fn a_tls_endpoint_needs_a_bridge_built_with_tls() {
        let parsed = Endpoint::parse("--listen", "tls/127.0.0.1:7447");
        if TLS_BUILT {
            let e = parsed.unwrap();
            assert!(e.is_tls());
            assert_eq!(e.to_string(), "tls/127.0.0.1:7447");
            let files = TlsFiles {
                ca: "ca.pem".into(),
                cert: "a.pem".into(),
                key: "a.key".into(),
            };
            let json = format!(
                "{}",
                config(&Side::Listen(e), Some(&files), &test_auth()).unwrap()
            );
            let value: serde_json::Value = serde_json::from_str(&json).unwrap();
            let tls = &value["transport"]["link"]["tls"];
            assert_eq!(tls["enable_mtls"], true, "{tls}");
            assert_eq!(tls["root_ca_certificate"], "ca.pem", "{tls}");
            assert_eq!(tls["listen_certificate"], "a.pem", "{tls}");
            assert_eq!(tls["connect_private_key"], "a.key", "{tls}");
        } else {
            let e = parsed.unwrap_err().to_string();
            assert!(
                e.contains("built without TLS") && e.contains("--features tls"),
                "{e}"
            );
        }
    }

    #[test]
    fn the_configuration_names_one_endpoint_and_scouts_nothing() {
        let side = Side::Connect(Endpoint::parse("--connect", "tcp/127.0.0.1:7447").unwrap());
        let auth = test_auth();
        let json = format!("{}", config(&side, None, &auth).unwrap());
        let value: serde_json::Value = serde_json::from_str(&json).unwrap();
        // The other host's bridge must prove the password, derived from the secret, not it.
        let usrpwd = &value["transport"]["auth"]["usrpwd"];
        assert_eq!(usrpwd["user"], LINK_USER, "{usrpwd}");
        assert_eq!(usrpwd["password"].as_str().unwrap().len(), 64, "{usrpwd}");
        let dictionary = PathBuf::from(usrpwd["dictionary_file"].as_str().unwrap());
        let listed = std::fs::read_to_string(&dictionary).unwrap();
        assert_eq!(listed.trim(), format!("{LINK_USER}:{}", auth.password));
        use std::os::unix::fs::PermissionsExt;
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&dictionary), 0o600);
        assert_eq!(mode(dictionary.parent().unwrap()), 0o700);
        drop(auth);
        assert!(
            !dictionary.exists(),
            "the password file goes with the session's opening"
        );
        assert_eq!(value["mode"], "peer");
        assert_eq!(value["scouting"]["multicast"]["enabled"], false);
        assert_eq!(value["scouting"]["gossip"]["enabled"], false);
        assert_eq!(
            value["connect"]["endpoints"],
            serde_json::json!(["tcp/127.0.0.1:7447"])
        );
        assert_eq!(value["listen"]["endpoints"], serde_json::json!([]));
    }
}
