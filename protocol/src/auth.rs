//! Message authentication for links no TLS protects (iceoryx2 on one host, zenoh on
//! a link the fleet trusts): a keyed MAC on every message, as MAVLink 2 signing does.
//!
//! The fleet key is 32 random bytes `agrifleet keys init` writes to `fleet.key`
//! (hex). A sealed message is the codec's bytes followed by a [`TAG_BYTES`]-byte tag,
//! HMAC-SHA256 of those bytes truncated to its first 16 bytes:
//!
//! ```text
//! +-------+---------------------------+------------------------+
//! | magic | bincode Envelope           | tag (16 bytes, keyed)  |
//! +-------+---------------------------+------------------------+
//! ```
//!
//! The codec reads the envelope's end from the envelope itself, so a reader without
//! the key (a log inspector) decodes a sealed message and ignores the tag. What the
//! tag does not stop (a replayed message keeps a valid tag; every holder of the key
//! can seal) is left to the epoch and sequence checks of [`crate::guard`] and to
//! TLS access control; docs/SECURITY.md has the whole model.

use hmac::{Hmac, Mac};
use sha2::Sha256;
use std::fmt;
use std::path::Path;

use crate::error::{Error, Result};

/// Length of the tag after a sealed message.
pub const TAG_BYTES: usize = 16;

/// Length of the fleet key.
pub const KEY_BYTES: usize = 32;

type HmacSha256 = Hmac<Sha256>;

/// The fleet's message key. Its `Debug` output does not show it.
#[derive(Clone, PartialEq, Eq)]
pub struct FleetKey([u8; KEY_BYTES]);

impl FleetKey {
    /// A key from raw bytes (draw them from a cryptographic generator).
    pub fn from_bytes(bytes: [u8; KEY_BYTES]) -> Self {
        FleetKey(bytes)
    }

    /// The key as 64 lower-case hex digits, how `fleet.key` stores it.
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// Parses 64 hex digits (surrounding white space allowed).
    pub fn from_hex(text: &str) -> Result<Self> {
        let text = text.trim();
        let bad = |reason: String| Error::InvalidOption {
            option: "fleet key",
            reason,
        };
        if text.len() != 2 * KEY_BYTES || !text.is_ascii() {
            return Err(bad(format!(
                "expected {} hex digits, found {} characters",
                2 * KEY_BYTES,
                text.chars().count()
            )));
        }
        let mut key = [0u8; KEY_BYTES];
        for (i, b) in key.iter_mut().enumerate() {
            *b = u8::from_str_radix(&text[2 * i..2 * i + 2], 16)
                .map_err(|_| bad(format!("{:?} is not a hex byte", &text[2 * i..2 * i + 2])))?;
        }
        Ok(FleetKey(key))
    }

    /// Reads a key file written by `agrifleet keys init`.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_hex(&text).map_err(|e| Error::InvalidOption {
            option: "fleet key",
            reason: format!("{}: {e}", path.display()),
        })
    }

    fn mac(&self) -> HmacSha256 {
        // HMAC takes a key of any length; 32 bytes cannot fail.
        #[allow(clippy::expect_used)]
        HmacSha256::new_from_slice(&self.0).expect("HMAC takes any key length")
    }

    /// Appends the tag of `message` (the codec's bytes) to it.
    pub fn seal(&self, message: &mut Vec<u8>) {
        let mut mac = self.mac();
        mac.update(message);
        let tag = mac.finalize().into_bytes();
        message.extend_from_slice(&tag[..TAG_BYTES]);
    }

    /// The message without its tag, if `sealed` ends with this key's tag of the rest;
    /// `None` when it is too short or the tag is wrong. Compares in constant time.
    pub fn open<'a>(&self, sealed: &'a [u8]) -> Option<&'a [u8]> {
        let split = sealed.len().checked_sub(TAG_BYTES)?;
        let (message, tag) = sealed.split_at(split);
        let mut mac = self.mac();
        mac.update(message);
        mac.verify_truncated_left(tag).ok()?;
        Some(message)
    }
}

impl fmt::Debug for FleetKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("FleetKey(..)")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(b: u8) -> FleetKey {
        FleetKey::from_bytes([b; KEY_BYTES])
    }

    #[test]
    fn a_sealed_message_opens_with_its_key_only() {
        let mut m = b"AF some message".to_vec();
        key(1).seal(&mut m);
        assert_eq!(m.len(), 15 + TAG_BYTES);
        assert_eq!(key(1).open(&m), Some(&b"AF some message"[..]));
        assert_eq!(key(2).open(&m), None, "another fleet's key");
        let mut flipped = m.clone();
        flipped[3] ^= 1;
        assert_eq!(key(1).open(&flipped), None, "a changed byte");
        assert_eq!(key(1).open(&m[..m.len() - 1]), None, "a cut tag");
        assert_eq!(key(1).open(&m[..5]), None, "shorter than a tag");
    }

    #[test]
    fn hex_round_trips_and_bad_text_is_refused() {
        let k = FleetKey::from_bytes(std::array::from_fn(|i| i as u8 * 7));
        assert_eq!(
            FleetKey::from_hex(&format!(" {}\n", k.to_hex())).ok(),
            Some(k)
        );
        assert!(FleetKey::from_hex("abcd").is_err());
        assert!(FleetKey::from_hex(&"zz".repeat(KEY_BYTES)).is_err());
        assert!(FleetKey::from_hex(&"é".repeat(KEY_BYTES)).is_err());
        assert_eq!(format!("{:?}", key(9)), "FleetKey(..)");
    }
}
