//! The wire codec: [`Envelope`] <-> bytes.
//!
//! Layout of a message:
//!
//! ```text
//! +------+------+-------------------------------------------------+
//! | 'A'  | 'F'  | bincode 2 (standard: little endian, varint) of   |
//! |   magic     | Envelope { header: Header { protocol_version, ..}|
//! |             |            body: Body }                         |
//! +------+------+-------------------------------------------------+
//! ```
//!
//! A sealed message ([`crate::auth`]) has a 16-byte tag after this.
//!
//! The protocol version is the first header field, so [`decode`] reads it first and
//! refuses a message of another version with [`Error::VersionMismatch`] before
//! trying to make sense of the rest. Decoding is bounded: a message over
//! [`MAX_MESSAGE_BYTES`] is refused outright, and bincode's `with_limit` stops any
//! length prefix from making the decoder allocate past that limit. Decoding
//! arbitrary bytes returns an error, never panics (a property test checks it).

use bincode::config::{Configuration, Limit, LittleEndian, Varint};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::error::{Error, Result};
use crate::msg::{Envelope, Header, PROTOCOL_VERSION};

/// The two bytes every agrifleet message starts with.
pub const MAGIC: [u8; 2] = *b"AF";

/// Largest message the codec encodes or decodes: 32 MiB. A 4000 x 4000 field map
/// (16 MB) fits; anything larger should be split.
pub const MAX_MESSAGE_BYTES: usize = 32 << 20;

type Config = Configuration<LittleEndian, Varint, Limit<MAX_MESSAGE_BYTES>>;

const CONFIG: Config = bincode::config::standard().with_limit::<MAX_MESSAGE_BYTES>();

/// Encodes an envelope into a new buffer.
///
/// The header is written as given (this build's [`crate::msg::Stamper`] always sets
/// [`PROTOCOL_VERSION`]). Fails with [`Error::TooLarge`] past [`MAX_MESSAGE_BYTES`].
pub fn encode(envelope: &Envelope) -> Result<Vec<u8>> {
    let mut buf = Vec::new();
    encode_into(envelope, &mut buf)?;
    Ok(buf)
}

/// Encodes an envelope, replacing the content of `buf` (reuse it to avoid
/// allocating per message).
pub fn encode_into(envelope: &Envelope, buf: &mut Vec<u8>) -> Result<()> {
    buf.clear();
    buf.extend_from_slice(&MAGIC);
    bincode::serde::encode_into_std_write(envelope, buf, CONFIG).map_err(|e| Error::Encode {
        what: "envelope",
        detail: e.to_string(),
    })?;
    if buf.len() > MAX_MESSAGE_BYTES {
        return Err(Error::TooLarge {
            len: buf.len(),
            limit: MAX_MESSAGE_BYTES,
        });
    }
    Ok(())
}

/// Checks size, magic and version; returns the bincode part.
fn check_prefix(bytes: &[u8]) -> Result<&[u8]> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(Error::TooLarge {
            len: bytes.len(),
            limit: MAX_MESSAGE_BYTES,
        });
    }
    let Some(rest) = bytes.strip_prefix(&MAGIC) else {
        return Err(Error::BadMagic {
            found: bytes.iter().take(MAGIC.len()).copied().collect(),
            expected: MAGIC,
        });
    };
    let (version, _): (u16, usize) =
        bincode::serde::decode_from_slice(rest, CONFIG).map_err(|e| Error::Malformed {
            detail: format!("no protocol version after the magic: {e}"),
        })?;
    if version != PROTOCOL_VERSION {
        return Err(Error::VersionMismatch {
            found: version,
            expected: PROTOCOL_VERSION,
        });
    }
    Ok(rest)
}

/// Decodes a message, sealed ([`crate::auth`]: a tag after it, not checked here) or
/// not. Never panics; allocates at most about [`MAX_MESSAGE_BYTES`].
///
/// Errors: [`Error::TooLarge`], [`Error::BadMagic`], [`Error::VersionMismatch`],
/// [`Error::Malformed`] (including trailing bytes after the message that are not one
/// tag).
pub fn decode(bytes: &[u8]) -> Result<Envelope> {
    decode_with(bytes, true)
}

/// [`decode`] of exactly one message with nothing after it: what a receiver decodes
/// once [`crate::auth::FleetKey::open`] has taken the tag off.
pub fn decode_unsealed(bytes: &[u8]) -> Result<Envelope> {
    decode_with(bytes, false)
}

fn decode_with(bytes: &[u8], tag_allowed: bool) -> Result<Envelope> {
    let rest = check_prefix(bytes)?;
    let (envelope, used): (Envelope, usize) = bincode::serde::decode_from_slice(rest, CONFIG)
        .map_err(|e| Error::Malformed {
            detail: e.to_string(),
        })?;
    let trailing = rest.len() - used;
    if trailing != 0 && !(tag_allowed && trailing == crate::auth::TAG_BYTES) {
        return Err(Error::Malformed {
            detail: format!(
                "{trailing} trailing bytes after a {}-byte message",
                used + MAGIC.len()
            ),
        });
    }
    Ok(envelope)
}

/// Decodes only the header, without the body: what a recorder needs to time-stamp
/// a message it stores as raw bytes.
pub fn decode_header(bytes: &[u8]) -> Result<Header> {
    let rest = check_prefix(bytes)?;
    let (header, _): (Header, usize) =
        bincode::serde::decode_from_slice(rest, CONFIG).map_err(|e| Error::Malformed {
            detail: format!("header: {e}"),
        })?;
    Ok(header)
}

/// Encodes any serde value with the codec's bincode configuration (no magic, no
/// header). Planner crates use it for [`crate::msg::PlanningRecord`] inputs and
/// outputs, so records decode with the same rules and limits.
pub fn encode_value<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let bytes = bincode::serde::encode_to_vec(value, CONFIG).map_err(|e| Error::Encode {
        what: std::any::type_name::<T>(),
        detail: e.to_string(),
    })?;
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(Error::TooLarge {
            len: bytes.len(),
            limit: MAX_MESSAGE_BYTES,
        });
    }
    Ok(bytes)
}

/// Decodes a value written by [`encode_value`]; the whole slice must be used.
pub fn decode_value<T: DeserializeOwned>(bytes: &[u8]) -> Result<T> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(Error::TooLarge {
            len: bytes.len(),
            limit: MAX_MESSAGE_BYTES,
        });
    }
    let (value, used): (T, usize) =
        bincode::serde::decode_from_slice(bytes, CONFIG).map_err(|e| Error::Malformed {
            detail: format!("{}: {e}", std::any::type_name::<T>()),
        })?;
    if used != bytes.len() {
        return Err(Error::Malformed {
            detail: format!(
                "{}: {} trailing bytes",
                std::any::type_name::<T>(),
                bytes.len() - used
            ),
        });
    }
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Clock, Stamper};
    use crate::topic::FleetId;

    fn clock_message() -> Envelope {
        let fleet = FleetId::new("codec").expect("valid");
        Stamper::new(&fleet, "coordinator")
            .expect("valid")
            .stamp_at(
                1.5,
                42,
                Clock {
                    sim_time_s: 1.5,
                    time_factor: 10.0,
                    paused: false,
                    step: None,
                },
            )
    }

    #[test]
    fn round_trip_and_header_peek() {
        let m = clock_message();
        let bytes = encode(&m).expect("encodes");
        assert_eq!(&bytes[..2], b"AF");
        assert_eq!(decode(&bytes).expect("decodes"), m);
        assert_eq!(decode_header(&bytes).expect("header"), m.header);
    }

    #[test]
    fn version_mismatch_is_reported_with_both_versions() {
        let mut m = clock_message();
        m.header.protocol_version = PROTOCOL_VERSION + 1;
        let bytes = encode(&m).expect("encodes");
        match decode(&bytes) {
            Err(Error::VersionMismatch { found, expected }) => {
                assert_eq!((found, expected), (PROTOCOL_VERSION + 1, PROTOCOL_VERSION));
            }
            other => panic!("expected a version mismatch, got {other:?}"),
        }
        let text = decode(&bytes).expect_err("mismatch").to_string();
        let (theirs, ours) = (
            format!("version {}", PROTOCOL_VERSION + 1),
            format!("version {PROTOCOL_VERSION}"),
        );
        assert!(text.contains(&theirs) && text.contains(&ours), "{text}");
    }

    #[test]
    fn bad_magic_trailing_bytes_and_size_limit() {
        assert!(matches!(
            decode(b"{\"json\": 1}"),
            Err(Error::BadMagic { .. })
        ));
        assert!(matches!(decode(b""), Err(Error::BadMagic { .. })));
        let mut bytes = encode(&clock_message()).expect("encodes");
        bytes.push(0);
        let e = decode(&bytes).expect_err("trailing byte");
        assert!(e.to_string().contains("1 trailing bytes"), "{e}");
        let huge = vec![0u8; MAX_MESSAGE_BYTES + 1];
        assert!(matches!(decode(&huge), Err(Error::TooLarge { .. })));
    }

    #[test]
    fn length_prefixes_cannot_force_huge_allocations() {
        // A field map claiming 2^60 cells: bincode's limit refuses the claim.
        let mut bytes = encode(&clock_message()).expect("encodes");
        bytes.truncate(2);
        bytes.extend_from_slice(&[1]); // version 1
        bytes.extend_from_slice(&[251, 0xff, 0xff]); // absurd string length (varint u16)
        assert!(decode(&bytes).is_err());
        let mut v = vec![253u8];
        v.extend_from_slice(&(1u64 << 60).to_le_bytes());
        assert!(decode_value::<Vec<u64>>(&v).is_err());
        assert!(decode_value::<String>(&v).is_err());
    }

    #[test]
    fn values_round_trip() {
        let v = (vec![1u32, 2, 3], "ega".to_string(), Some(2.5f64));
        let bytes = encode_value(&v).expect("encodes");
        assert_eq!(
            decode_value::<(Vec<u32>, String, Option<f64>)>(&bytes).expect("decodes"),
            v
        );
    }
}
