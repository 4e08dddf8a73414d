//! The proof two bridges of a run give each other before anything of the run is carried: that
//! they hold the run's secret, and that they were started for the same run (its id) with the same
//! spec (its fingerprint).
//!
//! Each side sends a hello, its host side, the run id, the spec's fingerprint and summary, and a
//! fresh nonce of 32 random bytes, until it has the other's proof. To each hello of the other it
//! answers with a proof: HMAC-SHA256 under the secret over the prover's side, the hello's nonce
//! (the verifier's), its own nonce, the run id and the fingerprint. So a proof answers one
//! challenge only (nothing to replay: a new hello has a new nonce), a side's proof cannot be
//! reflected back as the other's (the side is in it), and the secret never crosses. A hello of
//! another spec is refused, naming both summaries, as the roles refuse to join a run of another
//! spec. After its own proof has been checked a side goes on answering the other's hellos to the
//! run's end: the other may still be waiting for its answer, or be a bridge started again there.

use crate::link::{publisher, subscriber, Subscriber};
use crate::secret_mac::mac_of;
use etic_common::ipc::bridge_report::HostSide;
use etic_common::ipc::signals::stop_requested;
use etic_common::secret::{fill_random, LinkSecret, SecretError};
use hmac::{Hmac, Mac};
use serde_json::{json, Value};
use sha2::Sha256;
use std::time::{Duration, Instant};
use zenoh::Wait;

/// How many bytes a nonce is.
pub const NONCE_BYTES: usize = 32;

/// How long a side waits for the other's proof.
pub const PROOF_TIMEOUT: Duration = Duration::from_secs(30);

/// How often a side says its hello until it has the other's proof.
const HELLO_EVERY: Duration = Duration::from_millis(50);

/// What a proof's MAC begins with: a MAC of this handshake is worth nothing elsewhere.
const PROOF_CONTEXT: &[u8] = b"etic-bridge handshake v1";

/// Who a bridge says it is: its host side, and the run it was started for.
#[derive(Debug, Clone)]
pub struct Party {
    /// Its host side.
    pub side: HostSide,
    /// The run id.
    pub run_id: String,
    /// The run's spec fingerprint ([`etic_spec::run_spec::RunSpec::fingerprint`]).
    pub fingerprint: String,
    /// The run's summary line, to name in a refusal.
    pub summary: String,
}

/// Why the other host's bridge was not taken.
#[derive(Debug, thiserror::Error)]
pub enum HandshakeError {
    /// Zenoh failed to declare or move a message.
    #[error("Zenoh: {0}")]
    Zenoh(String),
    /// No random nonce.
    #[error(transparent)]
    Random(#[from] SecretError),
    /// The other host's bridge was started with another spec.
    #[error(
        "refused the other host's bridge: its run spec ({theirs}) is not this bridge's ({ours}); \
         start both hosts' bridges and processes with the same scenario, settings and faults (one \
         --spec FILE)"
    )]
    SpecMismatch {
        /// This bridge's summary and fingerprint.
        ours: String,
        /// The other's.
        theirs: String,
    },
    /// The other host's bridge answered the challenge with a wrong proof.
    #[error(
        "refused the other host's bridge: its proof of run {run_id}'s secret is wrong; give both \
         bridges the same --secret-file"
    )]
    WrongProof {
        /// The run.
        run_id: String,
    },
    /// No bridge of the run connected in time.
    #[error(
        "no bridge of run {run_id} connected within {waited_s} s (a bridge without this run's \
         secret gets no link: give both the same --secret-file)"
    )]
    NoPeer {
        /// The run.
        run_id: String,
        /// How long was waited [s].
        waited_s: f64,
    },
    /// No proof came in time from the bridge connected.
    #[error(
        "the other host's bridge did not prove within {waited_s} s that it belongs to run {run_id}"
    )]
    NoProof {
        /// The run.
        run_id: String,
        /// How long was waited [s].
        waited_s: f64,
    },
    /// A stop was requested.
    #[error("stopped")]
    Stopped,
}

impl HandshakeError {
    /// Whether what the user gave is what failed (the two hosts' specs differ).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Self::SpecMismatch { .. })
    }
}

fn zenoh_error(e: impl std::fmt::Display) -> HandshakeError {
    HandshakeError::Zenoh(e.to_string())
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Option<[u8; NONCE_BYTES]> {
    if text.len() != 2 * NONCE_BYTES {
        return None;
    }
    let mut out = [0u8; NONCE_BYTES];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(text.get(2 * i..2 * i + 2)?, 16).ok()?;
    }
    Some(out)
}

fn key(run_id: &str, what: &str, side: HostSide) -> String {
    format!("etic/{run_id}/bridge/handshake/{what}-{}", side.as_str())
}

/// One side of the handshake on a session: its hello and proofs out, the other's in.
pub struct Handshake<'a> {
    session: &'a zenoh::Session,
    party: Party,
    secret: &'a LinkSecret,
    nonce: [u8; NONCE_BYTES],
    hellos_out: zenoh::pubsub::Publisher<'a>,
    proofs_out: zenoh::pubsub::Publisher<'a>,
    hellos_in: Subscriber,
    proofs_in: Subscriber,
}

impl<'a> Handshake<'a> {
    /// Declares this side's keys on `session`, with a fresh nonce.
    pub fn new(
        session: &'a zenoh::Session,
        party: Party,
        secret: &'a LinkSecret,
    ) -> Result<Self, HandshakeError> {
        let mut nonce = [0u8; NONCE_BYTES];
        fill_random(&mut nonce)?;
        let (run, me, other) = (&party.run_id, party.side, party.side.other());
        Ok(Self {
            hellos_out: publisher(session, key(run, "hello", me)).map_err(zenoh_error)?,
            proofs_out: publisher(session, key(run, "proof", me)).map_err(zenoh_error)?,
            hellos_in: subscriber(session, key(run, "hello", other), 64).map_err(zenoh_error)?,
            proofs_in: subscriber(session, key(run, "proof", other), 64).map_err(zenoh_error)?,
            session,
            party,
            secret,
            nonce,
        })
    }

    fn named(&self, fingerprint: &str, summary: &str) -> String {
        format!("{summary} [{fingerprint}]")
    }

    fn proof_mac(
        &self,
        prover: HostSide,
        verifier_nonce: &[u8],
        prover_nonce: &[u8],
    ) -> Hmac<Sha256> {
        mac_of(
            self.secret,
            &[
                PROOF_CONTEXT,
                prover.as_str().as_bytes(),
                verifier_nonce,
                prover_nonce,
                self.party.run_id.as_bytes(),
                self.party.fingerprint.as_bytes(),
            ],
        )
    }

    fn say_hello(&self) -> Result<(), HandshakeError> {
        let hello = json!({
            "side": self.party.side.as_str(),
            "run_id": self.party.run_id,
            "fingerprint": self.party.fingerprint,
            "summary": self.party.summary,
            "nonce": hex(&self.nonce),
        });
        self.hellos_out
            .put(hello.to_string())
            .wait()
            .map_err(zenoh_error)
    }

    /// Answers each hello of the other side that came: refuses another spec, proves the secret
    /// to a hello of this run.
    fn answer_hellos(&self) -> Result<(), HandshakeError> {
        while let Ok(Some(sample)) = self.hellos_in.try_recv() {
            let Ok(hello) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) else {
                continue;
            };
            let text = |k: &str| hello[k].as_str().unwrap_or_default().to_string();
            let Some(their_nonce) = unhex(&text("nonce")) else {
                continue;
            };
            if text("side") != self.party.side.other().as_str() {
                continue;
            }
            if text("run_id") != self.party.run_id || text("fingerprint") != self.party.fingerprint
            {
                // Once more, so that the other side, whose subscriber is declared (its hello
                // came after it), sees the mismatch too rather than waiting for a proof.
                let _ = self.say_hello();
                return Err(HandshakeError::SpecMismatch {
                    ours: self.named(&self.party.fingerprint, &self.party.summary),
                    theirs: self.named(&text("fingerprint"), &text("summary")),
                });
            }
            let proof = json!({
                "for_nonce": hex(&their_nonce),
                "nonce": hex(&self.nonce),
                "mac": hex(&self
                    .proof_mac(self.party.side, &their_nonce, &self.nonce)
                    .finalize()
                    .into_bytes()),
            });
            self.proofs_out
                .put(proof.to_string())
                .wait()
                .map_err(zenoh_error)?;
        }
        Ok(())
    }

    /// Whether a proof that came answers this side's nonce rightly; `Err` for a wrong one.
    fn proven(&self) -> Result<bool, HandshakeError> {
        let Some(sample) = self
            .proofs_in
            .recv_timeout(Duration::from_millis(10))
            .map_err(zenoh_error)?
        else {
            return Ok(false);
        };
        let Ok(proof) = serde_json::from_slice::<Value>(&sample.payload().to_bytes()) else {
            return Ok(false);
        };
        let field = |k: &str| unhex(proof[k].as_str().unwrap_or_default());
        let (Some(for_nonce), Some(their_nonce), Some(their_mac)) =
            (field("for_nonce"), field("nonce"), field("mac"))
        else {
            return Ok(false);
        };
        if for_nonce != self.nonce {
            // An answer to an earlier bridge's hello, or not meant for this one.
            return Ok(false);
        }
        // verify_slice compares in constant time: a comparison byte by byte would say how much
        // of a guess was right.
        let expected = self.proof_mac(self.party.side.other(), &self.nonce, &their_nonce);
        if expected.verify_slice(&their_mac).is_ok() {
            Ok(true)
        } else {
            Err(HandshakeError::WrongProof {
                run_id: self.party.run_id.clone(),
            })
        }
    }

    /// Says this side's hello and answers the other's until the other has proved itself, or
    /// fails after [`PROOF_TIMEOUT`].
    pub fn prove(&self) -> Result<(), HandshakeError> {
        let give_up = Instant::now() + PROOF_TIMEOUT;
        let mut next_hello = Instant::now();
        loop {
            if stop_requested() {
                return Err(HandshakeError::Stopped);
            }
            if Instant::now() >= next_hello {
                self.say_hello()?;
                next_hello += HELLO_EVERY;
            }
            self.answer_hellos()?;
            if self.proven()? {
                return Ok(());
            }
            if Instant::now() > give_up {
                let (run_id, waited_s) = (self.party.run_id.clone(), PROOF_TIMEOUT.as_secs_f64());
                let connected = self.session.info().peers_zid().wait().next().is_some();
                return Err(if connected {
                    HandshakeError::NoProof { run_id, waited_s }
                } else {
                    HandshakeError::NoPeer { run_id, waited_s }
                });
            }
        }
    }

    /// Answers the other side's hellos until `done` (the other may not have had this side's
    /// proof yet, or be a bridge started again over there).
    pub fn answer_until(&self, done: &dyn Fn() -> bool) -> Result<(), HandshakeError> {
        while !done() && !stop_requested() {
            self.answer_hellos()?;
            // Proofs for this side no longer matter; their queue must not fill (a full queue
            // blocks Zenoh's receiving thread).
            while let Ok(Some(_)) = self.proofs_in.try_recv() {}
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two sessions of run `run_id` on a Unix socket of a private directory, the plant's
    /// listening, each with its secret.
    fn two_sessions(
        run_id: &str,
        secrets: [&LinkSecret; 2],
    ) -> (tempfile::TempDir, zenoh::Session, zenoh::Session) {
        use crate::link::{open, Endpoint, Side};
        let dir = tempfile::tempdir().unwrap();
        let endpoint = Endpoint::Unix(dir.path().join("s.sock"));
        let plant = open(&Side::Listen(endpoint.clone()), None, secrets[0], run_id).unwrap();
        let control = open(&Side::Connect(endpoint), None, secrets[1], run_id).unwrap();
        (dir, plant, control)
    }

    fn party(side: HostSide, fingerprint: &str) -> Party {
        Party {
            side,
            run_id: "thandshake".into(),
            fingerprint: fingerprint.into(),
            summary: format!("etm1: {fingerprint}"),
        }
    }

    /// Each side's outcome of the handshake, both run at once; each answers the other's hellos
    /// until both are done.
    fn both_prove(
        sessions: (&zenoh::Session, &zenoh::Session),
        fingerprints: [&str; 2],
        secret: &LinkSecret,
    ) -> [Result<(), HandshakeError>; 2] {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let done = AtomicUsize::new(0);
        let sides = [
            (sessions.0, HostSide::Plant, fingerprints[0]),
            (sessions.1, HostSide::Control, fingerprints[1]),
        ];
        std::thread::scope(|scope| {
            let runs: Vec<_> = sides
                .into_iter()
                .map(|(session, side, fingerprint)| {
                    let done = &done;
                    scope.spawn(move || {
                        let h = Handshake::new(session, party(side, fingerprint), secret)?;
                        let proved = h.prove();
                        done.fetch_add(1, Ordering::Relaxed);
                        h.answer_until(&|| done.load(Ordering::Relaxed) == 2)?;
                        proved
                    })
                })
                .collect();
            let mut out = runs.into_iter().map(|r| r.join().unwrap());
            [out.next().unwrap(), out.next().unwrap()]
        })
    }

    #[test]
    fn two_bridges_of_one_run_prove_themselves_and_another_spec_is_refused_by_both() {
        let secret = LinkSecret::fresh().unwrap();
        let (_dir, plant, control) = two_sessions("thandshake", [&secret, &secret]);
        let [a, b] = both_prove((&plant, &control), ["spec-1", "spec-1"], &secret);
        assert!(a.is_ok() && b.is_ok(), "{a:?} {b:?}");
        let (_dir, plant, control) = two_sessions("thandshake", [&secret, &secret]);
        for refused in both_prove((&plant, &control), ["spec-1", "spec-2"], &secret) {
            let said = refused.unwrap_err().to_string();
            assert!(
                said.contains("etm1: spec-1 [spec-1]") && said.contains("etm1: spec-2 [spec-2]"),
                "{said}"
            );
        }
    }

    #[test]
    fn nonces_go_over_as_hex_and_back() {
        let nonce = [7u8; NONCE_BYTES];
        assert_eq!(unhex(&hex(&nonce)), Some(nonce));
        assert_eq!(unhex("zz"), None);
        assert_eq!(unhex(&"é".repeat(NONCE_BYTES)), None);
    }
}
