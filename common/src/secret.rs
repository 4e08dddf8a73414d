//! A run's link secret: 32 random bytes in a file only its owner can read, which the two
//! bridges of a run prove they hold (docs/hosts.md). The file is 64 hexadecimal digits and a
//! newline; it is made with `O_EXCL` and mode 0600, and read only if it is a regular file of
//! this user that no other user may read or write, as ssh treats a private key.

use std::io::{Read, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::Path;

/// How many random bytes a secret is.
pub const SECRET_BYTES: usize = 32;

/// The secret itself. Its `Debug` shows none of it.
#[derive(Clone, PartialEq, Eq)]
pub struct LinkSecret([u8; SECRET_BYTES]);

impl std::fmt::Debug for LinkSecret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LinkSecret(..)")
    }
}

/// Why a secret could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum SecretError {
    /// The kernel's random source did not answer.
    #[error("no random bytes from the kernel (getrandom): {0}")]
    NoRandom(std::io::Error),
    /// The file could not be created, opened or read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not a secret only its owner can read.
    #[error(
        "{path}: {reason}; expected a file of this user that only its owner may read (chmod 600)"
    )]
    Exposed {
        /// The file.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The file does not hold a secret.
    #[error(
        "{path}: not a link secret; expected {} hexadecimal digits, as `etic-bridge secret FILE` \
         writes", SECRET_BYTES * 2
    )]
    Malformed {
        /// The file.
        path: String,
    },
}

impl SecretError {
    /// Whether what the user gave is what failed (every case but the kernel's random source).
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, Self::NoRandom(_))
    }
}

/// Fills `buf` from `getrandom(2)`; unlike a run id, a secret has no guessable fallback.
pub fn fill_random(buf: &mut [u8]) -> Result<(), SecretError> {
    etic_spec::settings::getrandom_exact(buf).map_err(SecretError::NoRandom)
}

impl LinkSecret {
    /// A fresh secret from the kernel's random source.
    pub fn fresh() -> Result<Self, SecretError> {
        let mut bytes = [0u8; SECRET_BYTES];
        fill_random(&mut bytes)?;
        Ok(Self(bytes))
    }

    /// The secret's bytes, to key a MAC with.
    pub fn bytes(&self) -> &[u8; SECRET_BYTES] {
        &self.0
    }

    /// Writes a fresh secret into a new file `path` (never over an existing one), mode 0600.
    pub fn create(path: &Path) -> Result<Self, SecretError> {
        let secret = Self::fresh()?;
        let io = |source| SecretError::Io {
            path: path.display().to_string(),
            source,
        };
        let hex: String = secret.0.iter().map(|b| format!("{b:02x}")).collect();
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(path)
            .and_then(|mut f| f.write_all(format!("{hex}\n").as_bytes()))
            .map_err(io)?;
        Ok(secret)
    }

    /// Reads the secret in `path`, refusing a file another user could read or write.
    pub fn read(path: &Path) -> Result<Self, SecretError> {
        let shown = path.display().to_string();
        let io = |source| SecretError::Io {
            path: shown.clone(),
            source,
        };
        let exposed = |reason: String| SecretError::Exposed {
            path: shown.clone(),
            reason,
        };
        // Not blocking on a FIFO, and the checks on the file opened, not on a name that may
        // change between a look and the open.
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path)
            .map_err(io)?;
        let meta = file.metadata().map_err(io)?;
        if !meta.is_file() {
            return Err(exposed("not a regular file".into()));
        }
        // SAFETY: geteuid cannot fail.
        let uid = unsafe { libc::geteuid() };
        if meta.uid() != uid {
            return Err(exposed(format!(
                "owned by uid {}, not this user",
                meta.uid()
            )));
        }
        if meta.mode() & 0o077 != 0 {
            return Err(exposed(format!(
                "mode {:04o} lets other users at it",
                meta.mode() & 0o7777
            )));
        }
        let mut text = String::new();
        (&mut file)
            .take(1024)
            .read_to_string(&mut text)
            .map_err(|_| SecretError::Malformed {
                path: shown.clone(),
            })?;
        Self::parse(text.trim()).ok_or(SecretError::Malformed { path: shown })
    }

    fn parse(hex: &str) -> Option<Self> {
        if hex.len() != SECRET_BYTES * 2 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
        let mut bytes = [0u8; SECRET_BYTES];
        for (i, b) in bytes.iter_mut().enumerate() {
            *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).ok()?;
        }
        Some(Self(bytes))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    #[test]
    fn a_secret_is_made_private_once_and_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("link.secret");
        let made = LinkSecret::create(&path).unwrap();
        let meta = std::fs::metadata(&path).unwrap();
        assert_eq!(meta.mode() & 0o777, 0o600);
        assert_eq!(std::fs::read_to_string(&path).unwrap().len(), 65);
        assert_eq!(LinkSecret::read(&path).unwrap(), made);
        assert_ne!(LinkSecret::fresh().unwrap(), made);
        assert!(LinkSecret::create(&path).is_err(), "never overwritten");
        assert_eq!(format!("{made:?}"), "LinkSecret(..)");
    }

    #[test]
    fn a_secret_others_may_read_or_that_is_no_secret_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("link.secret");
        LinkSecret::create(&path).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let said = LinkSecret::read(&path).unwrap_err().to_string();
        assert!(said.contains("mode 0644 lets other users at it"), "{said}");
        let junk = dir.path().join("junk");
        std::fs::write(&junk, "not hex\n").unwrap();
        std::fs::set_permissions(&junk, std::fs::Permissions::from_mode(0o600)).unwrap();
        let said = LinkSecret::read(&junk).unwrap_err().to_string();
        assert!(
            said.contains("not a link secret; expected 64 hexadecimal"),
            "{said}"
        );
        let said = LinkSecret::read(dir.path()).unwrap_err().to_string();
        assert!(said.contains("not a regular file"), "{said}");
        assert!(LinkSecret::read(&dir.path().join("none"))
            .unwrap_err()
            .is_bad_input());
    }
}
