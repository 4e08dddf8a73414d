//! Why a role's process could not run its part: the role's error, a peer's failure, and the
//! watch on a peer that may be away for a while (restarted) but not for good.

pub use etic_common::causes::with_causes;
use etic_common::ipc::journal::JournalError;
use etic_common::ipc::ports::{ConnectError, TransferError};
use etic_common::ipc::run::{RunArgsError, JOIN_TIMEOUT_NS};

/// Why a role could not run.
#[derive(Debug, thiserror::Error)]
pub enum RoleError {
    /// Bad flags or a bad run spec.
    #[error(transparent)]
    Spec(#[from] etic_spec::resolve::RunSpecError),
    /// Run settings the loop cannot serve.
    #[error(transparent)]
    Run(#[from] RunArgsError),
    /// No run id, neither as a flag nor in the run spec.
    #[error(
        "--run-id is required: the plant, trigger and actuator of a run meet by it (choose one \
         other users cannot guess; `etic run` makes a random one)"
    )]
    NoRunId,
    /// `--replica` names a replica the run does not have.
    #[error("--replica {replica}: expected an index below {replicas} (the run's --replicas; the plant has none)")]
    NoSuchReplica {
        /// The index given.
        replica: u32,
        /// How many the role has.
        replicas: u32,
    },
    /// `--realtime`, and this process may not use SCHED_FIFO.
    #[error("--realtime: {0}")]
    RealtimeRefused(String),
    /// Ports could not be opened (includes a scenario that differs from the run's).
    #[error(transparent)]
    Connect(#[from] ConnectError),
    /// A message could not be moved.
    #[error(transparent)]
    Transfer(#[from] TransferError),
    /// A peer did not show up or went silent.
    #[error(transparent)]
    Peer(#[from] PeerError),
    /// The plant's integrator failed.
    #[error("integrator failed")]
    Integrator(#[from] etic_model::integrator::StepError),
    /// The journal could not be written or resumed from.
    #[error(transparent)]
    Journal(#[from] JournalError),
    /// A peer sent a message no process of the protocol may send (docs/wire.md): a plant of the
    /// user's own that publishes a NaN, goes back in time, or has another dimension.
    #[error("the {peer} broke the wire protocol: {reason}")]
    BadMessage {
        /// The peer's process name (`plant`, `plant.1`).
        peer: String,
        /// What was wrong, with the values.
        reason: String,
    },
}

/// How a peer let a role down.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PeerError {
    /// The peer was there and left.
    #[error(
        "the {peer} is gone (its process died or closed its port) and did not come back within \
         {grace_s:.1} s"
    )]
    Gone {
        /// The peer's role.
        peer: &'static str,
        /// How long it was waited for [wall s].
        grace_s: f64,
    },
    /// No state sample arrived for too long.
    #[error("no state sample from the plant for {silent_s:.1} s (hung or stopped)")]
    Silent {
        /// How long nothing came [wall s].
        silent_s: f64,
    },
    /// Peers never joined.
    #[error("the {missing} did not join within {timeout_s} s")]
    DidNotJoin {
        /// The roles missing, joined by "and".
        missing: String,
        /// How long they were waited for [wall s].
        timeout_s: u64,
    },
}

impl RoleError {
    /// Exit code: 2 for bad input (including a refused scenario), 3 for failures.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Spec(_)
            | Self::Run(_)
            | Self::NoRunId
            | Self::NoSuchReplica { .. }
            | Self::RealtimeRefused(_) => 2,
            Self::Connect(ConnectError::ScenarioMismatch { .. }) => 2,
            // Another release's process, or one of the user's own that speaks another version.
            Self::Connect(ConnectError::ProtocolMismatch { .. }) => 2,
            Self::Connect(ConnectError::PayloadMismatch { .. }) => 2,
            Self::Journal(JournalError::NothingToResume { .. }) => 2,
            _ => 3,
        }
    }
}

/// Watches whether a peer's port is there. A peer may be absent for a while (it is being
/// restarted after a kill); only one gone for longer than the grace period has died for good.
#[derive(Debug, Clone)]
pub struct PeerPresence {
    peer: &'static str,
    grace_ns: u64,
    absent_since: Option<u64>,
    seen: bool,
}

impl PeerPresence {
    /// Watches `peer`, tolerating `grace_ns` of absence once it has been seen.
    pub fn new(peer: &'static str, grace_ns: u64) -> Self {
        Self {
            peer,
            grace_ns,
            absent_since: None,
            seen: false,
        }
    }

    /// Records whether the peer is there at wall time `now_ns`; fails once it has been gone for
    /// longer than the grace period.
    pub fn observe(&mut self, present: bool, now_ns: u64) -> Result<(), RoleError> {
        if present {
            self.seen = true;
            self.absent_since = None;
            return Ok(());
        }
        if !self.seen {
            return Ok(());
        }
        let since = *self.absent_since.get_or_insert(now_ns);
        if now_ns.saturating_sub(since) > self.grace_ns {
            return Err(PeerError::Gone {
                peer: self.peer,
                grace_s: self.grace_ns as f64 / 1e9,
            }
            .into());
        }
        Ok(())
    }

    /// Whether the peer is absent right now.
    pub fn is_absent(&self) -> bool {
        self.absent_since.is_some()
    }

    /// Whether the peer has been there at least once.
    pub fn has_joined(&self) -> bool {
        self.seen
    }
}

/// How every role gives up on peers that never came: once [`JOIN_TIMEOUT_NS`] has passed since
/// the role started at `started_ns`, each peer `(name, joined)` not yet joined is named, in the
/// order given. A role started alone by hand ends so instead of waiting for ever.
pub fn give_up_unless_joined(
    peers: &[(&'static str, bool)],
    started_ns: u64,
    now_ns: u64,
) -> Result<(), PeerError> {
    if now_ns.saturating_sub(started_ns) <= JOIN_TIMEOUT_NS || peers.iter().all(|&(_, j)| j) {
        return Ok(());
    }
    let missing: Vec<&str> = peers.iter().filter(|(_, j)| !j).map(|(p, _)| *p).collect();
    Err(PeerError::DidNotJoin {
        missing: missing.join(" and "),
        timeout_s: JOIN_TIMEOUT_NS / 1_000_000_000,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_peer_may_be_away_for_the_grace_period_but_not_longer() {
        let mut peer = PeerPresence::new("trigger", 1_000);
        // Not there yet: still joining, never an error.
        assert!(peer.observe(false, 0).is_ok());
        assert!(peer.observe(false, 5_000).is_ok());
        assert!(peer.observe(true, 6_000).is_ok());
        // Gone: tolerated for the grace period, then an error naming the peer.
        assert!(peer.observe(false, 7_000).is_ok());
        assert!(peer.is_absent());
        assert!(peer.observe(false, 8_000).is_ok());
        // Back again (restarted): the clock starts over.
        assert!(peer.observe(true, 8_500).is_ok());
        assert!(peer.observe(false, 9_000).is_ok());
        let err = peer.observe(false, 10_001).unwrap_err().to_string();
        assert!(err.contains("the trigger is gone"), "{err}");
    }

    #[test]
    fn peers_that_never_joined_are_named_after_the_join_timeout() {
        let start = 1_000;
        let end = start + JOIN_TIMEOUT_NS;
        let peers = [("plant", false), ("trigger", true)];
        assert!(give_up_unless_joined(&peers, start, end).is_ok());
        let err = give_up_unless_joined(&peers, start, end + 1).unwrap_err();
        assert_eq!(err.to_string(), "the plant did not join within 15 s");
        let none = [("plant", false), ("trigger", false)];
        let err = give_up_unless_joined(&none, start, end + 1).unwrap_err();
        assert_eq!(
            err.to_string(),
            "the plant and trigger did not join within 15 s"
        );
        // Once both have joined, never again.
        assert!(give_up_unless_joined(&[("plant", true)], start, u64::MAX).is_ok());
    }
}
