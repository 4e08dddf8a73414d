//! The MAC of the run's link secret that the handshake's proofs and the link's password are made
//! of: one place for both, so that the link (below the handshake) needs nothing of the handshake.

use etic_common::secret::LinkSecret;
use hmac::{Hmac, Mac};
use sha2::Sha256;

/// HMAC-SHA256 under `secret` of `parts`, each length-prefixed so that no two lists of parts
/// give the same input.
pub fn mac(secret: &LinkSecret, parts: &[&[u8]]) -> [u8; 32] {
    mac_of(secret, parts).finalize().into_bytes().into()
}

/// The HMAC of [`mac`] before it is finalised, for a proof to verify against in constant time.
pub fn mac_of(secret: &LinkSecret, parts: &[&[u8]]) -> Hmac<Sha256> {
    let mut mac = Hmac::<Sha256>::new_from_slice(secret.bytes()).expect("HMAC takes any key");
    for part in parts {
        mac.update(&(part.len() as u64).to_be_bytes());
        mac.update(part);
    }
    mac
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mac_covers_every_part_and_their_bounds() {
        let secret = LinkSecret::fresh().unwrap();
        let a = mac(&secret, &[b"ab", b"c"]);
        assert_eq!(a, mac(&secret, &[b"ab", b"c"]));
        assert_ne!(a, mac(&secret, &[b"a", b"bc"]), "the parts' bounds count");
        assert_ne!(a, mac(&LinkSecret::fresh().unwrap(), &[b"ab", b"c"]));
    }
}
