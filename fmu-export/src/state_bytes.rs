//! The byte format of a serialised FMU state (`fmi2SerializeFMUstate`).
//!
//! ```text
//! offset  size  content
//! 0       8     magic "RotorFMU"
//! 8       4     format version, u32 little-endian (FORMAT_VERSION)
//! 12      8     payload length n, u64 little-endian
//! 20      38    GUID of the model description, ASCII "{8-4-4-4-12}"
//! 58      n     payload: the saved state, postcard-encoded
//! 58+n    32    SHA-256 of bytes 0..58+n
//! ```
//!
//! Decoding checks every field, so that truncated, corrupted or foreign bytes
//! give an error and never a half-restored instance.

use sha2::{Digest, Sha256};

/// The first eight bytes.
pub const MAGIC: &[u8; 8] = b"RotorFMU";
/// Version of this layout and of the payload's fields. Bump it whenever
/// either changes; older bytes are then rejected with a clear message.
pub const FORMAT_VERSION: u32 = 1;
const GUID_LEN: usize = 38;
const HEADER: usize = 8 + 4 + 8 + GUID_LEN;
const DIGEST: usize = 32;

/// Why bytes could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("{got} bytes are too short for a serialized FMU state (at least {min})")]
    TooShort { got: usize, min: usize },
    #[error("the bytes do not start with the magic \"RotorFMU\": not a serialized state of this FMU")]
    BadMagic,
    #[error("format version {got} is not supported (this FMU reads version {FORMAT_VERSION})")]
    Version { got: u32 },
    #[error("the state belongs to the model with GUID {got}, not {expected}")]
    Guid { got: String, expected: String },
    #[error("the length field says {declared} payload bytes but {actual} are present (truncated or padded)")]
    Length { declared: u64, actual: usize },
    #[error("checksum mismatch: the bytes are corrupted")]
    Checksum,
    #[error("the payload cannot be decoded: {0}")]
    Payload(String),
}

/// Frames `payload` for the model with `guid`.
pub fn encode(guid: &str, payload: &[u8]) -> Vec<u8> {
    assert_eq!(guid.len(), GUID_LEN, "GUID must be {{8-4-4-4-12}}");
    let mut out = Vec::with_capacity(HEADER + payload.len() + DIGEST);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(guid.as_bytes());
    out.extend_from_slice(payload);
    let digest = Sha256::digest(&out);
    out.extend_from_slice(&digest);
    out
}

/// Checks the frame and returns the payload.
pub fn decode<'a>(guid: &str, bytes: &'a [u8]) -> Result<&'a [u8], DecodeError> {
    let min = HEADER + DIGEST;
    if bytes.len() < min {
        return Err(DecodeError::TooShort { got: bytes.len(), min });
    }
    if &bytes[0..8] != MAGIC {
        return Err(DecodeError::BadMagic);
    }
    let version = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
    if version != FORMAT_VERSION {
        return Err(DecodeError::Version { got: version });
    }
    let declared = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
    let actual = bytes.len() - min;
    if declared != actual as u64 {
        return Err(DecodeError::Length { declared, actual });
    }
    let (body, digest) = bytes.split_at(bytes.len() - DIGEST);
    if Sha256::digest(body).as_slice() != digest {
        return Err(DecodeError::Checksum);
    }
    let got = &bytes[20..HEADER];
    if got != guid.as_bytes() {
        return Err(DecodeError::Guid {
            got: String::from_utf8_lossy(got).into_owned(),
            expected: guid.to_owned(),
        });
    }
    Ok(&body[HEADER..])
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: &str = "{01234567-89ab-cdef-0123-456789abcdef}";

    #[test]
    fn round_trip() {
        let bytes = encode(G, b"payload");
        assert_eq!(decode(G, &bytes).unwrap(), b"payload");
    }

    #[test]
    fn every_corruption_is_detected() {
        let bytes = encode(G, b"some payload bytes");
        for i in 0..bytes.len() {
            let mut b = bytes.clone();
            b[i] ^= 0x40;
            assert!(decode(G, &b).is_err(), "flipped byte {i} not detected");
        }
        for n in 0..bytes.len() {
            assert!(decode(G, &bytes[..n]).is_err(), "truncation to {n} not detected");
        }
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(matches!(decode(G, &longer), Err(DecodeError::Length { .. })));
        let other = "{11111111-89ab-cdef-0123-456789abcdef}";
        assert!(matches!(decode(other, &bytes), Err(DecodeError::Guid { .. })));
    }

    #[test]
    fn other_versions_are_rejected() {
        let mut b = encode(G, b"x");
        b[8..12].copy_from_slice(&2u32.to_le_bytes());
        assert_eq!(decode(G, &b), Err(DecodeError::Version { got: 2 }));
    }
}
