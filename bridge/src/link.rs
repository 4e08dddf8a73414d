//! One Zenoh session on explicit TCP endpoints: peer mode, multicast and gossip scouting off, so
//! the bridge talks to the endpoints it is given and to nothing else on the network.

use std::net::SocketAddr;
use zenoh::Wait;

/// A TCP endpoint the bridge listens on or connects to: `tcp/IP:PORT`, IPv6 in brackets.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint(SocketAddr);

/// An endpoint that is not `tcp/IP:PORT`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{flag} {given:?}: expected tcp/IP:PORT with an IP address and a port from 1 to 65535, e.g. \
     tcp/127.0.0.1:7447 or tcp/[::1]:7447"
)]
pub struct BadEndpoint {
    /// The flag it was given to.
    pub flag: &'static str,
    /// What was given.
    pub given: String,
}

impl Endpoint {
    /// Parses `text` given to `flag`.
    pub fn parse(flag: &'static str, text: &str) -> Result<Self, BadEndpoint> {
        let bad = || BadEndpoint {
            flag,
            given: text.to_string(),
        };
        let address = text.strip_prefix("tcp/").ok_or_else(bad)?;
        let address: SocketAddr = address.parse().map_err(|_| bad())?;
        if address.port() == 0 {
            return Err(bad());
        }
        Ok(Self(address))
    }

    /// Whether it is on this machine's loopback interface.
    pub fn is_loopback(&self) -> bool {
        self.0.ip().is_loopback()
    }

    /// The socket address.
    pub fn address(&self) -> SocketAddr {
        self.0
    }
}

impl std::fmt::Display for Endpoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "tcp/{}", self.0)
    }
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
    /// Zenoh refused the configuration or could not open the session (the port taken, ...).
    #[error("cannot open the Zenoh session ({side}): {reason}")]
    Open {
        /// The endpoint, with listen or connect.
        side: String,
        /// Zenoh's reason.
        reason: String,
    },
}

impl std::fmt::Display for Side {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Listen(e) => write!(f, "listening on {e}"),
            Self::Connect(e) => write!(f, "connecting to {e}"),
        }
    }
}

/// The Zenoh configuration of `side`: peer mode, that one endpoint, no scouting of any kind.
pub fn config(side: &Side) -> Result<zenoh::Config, LinkError> {
    let refused = |reason: String| LinkError::Open {
        side: side.to_string(),
        reason,
    };
    let (listen, connect) = match side {
        Side::Listen(e) => (vec![e.to_string()], vec![]),
        Side::Connect(e) => (vec![], vec![e.to_string()]),
    };
    let mut config = zenoh::Config::default();
    let settings = [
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
    for (key, value) in settings {
        config
            .insert_json5(key, &value)
            .map_err(|e| refused(format!("{key} = {value}: {e}")))?;
    }
    Ok(config)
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

/// Opens the session of `side`.
pub fn open(side: &Side) -> Result<zenoh::Session, LinkError> {
    zenoh::open(config(side)?)
        .wait()
        .map_err(|e| LinkError::Open {
            side: side.to_string(),
            reason: e.to_string(),
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_tcp_ip_and_port() {
        let e = Endpoint::parse("--listen", "tcp/127.0.0.1:7447").unwrap();
        assert!(e.is_loopback());
        assert_eq!(e.to_string(), "tcp/127.0.0.1:7447");
        assert_eq!(
            Endpoint::parse("--listen", "tcp/[::1]:7447")
                .unwrap()
                .to_string(),
            "tcp/[::1]:7447"
        );
        assert!(!Endpoint::parse("--connect", "tcp/10.0.0.2:7447")
            .unwrap()
            .is_loopback());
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
                e.starts_with(&format!("--connect {bad:?}: expected tcp/IP:PORT")),
                "{e}"
            );
        }
    }

    #[test]
    fn the_configuration_names_one_endpoint_and_scouts_nothing() {
        let side = Side::Connect(Endpoint::parse("--connect", "tcp/127.0.0.1:7447").unwrap());
        let json = format!("{}", config(&side).unwrap());
        let value: serde_json::Value = serde_json::from_str(&json).unwrap();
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
