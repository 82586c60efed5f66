//! The checkpoint container: a header that turns a damaged, truncated or foreign file
//! into a clear error instead of a confusing decode failure, around the postcard
//! encoding of the value (a run's `Checkpoint`).
//!
//! # Checkpoint format
//!
//! ```text
//! offset  size  what
//! 0       8     magic b"SWNVCKPT"
//! 8       4     format version, u32 little-endian (FORMAT_VERSION for a checkpoint;
//!               a file of another layout in the same container, such as a
//!               distillation's labels, carries its own)
//! 12      8     payload length in bytes, u64 little-endian
//! 20      4     CRC-32 (IEEE) of the payload, u32 little-endian
//! 24      ...   payload: postcard encoding of the checkpoint value
//! ```
//!
//! postcard writes every `f32`/`f64` as its raw little-endian bits, so a checkpoint
//! restores every float bit for bit (NaN payloads included); the CRC turns a corrupt
//! or truncated file into a clear error instead of a confusing decode failure.

use std::path::Path;

use serde::de::DeserializeOwned;
use serde::Serialize;

use super::atomic::write_atomic;
use super::RunDirError;

/// First bytes of every checkpoint.
pub const MAGIC: [u8; 8] = *b"SWNVCKPT";

/// Version of the checkpoint layout this trainer writes and reads. Bump it whenever
/// a serialized type changes shape.
///
/// 4: `num_envs` became optional (`--num-envs` unset: the preset's), and the run's
/// preset an enum. 5: the run's `step_cost` (`--step-cost`). 6: the environment's
/// `target_sampling` (`--target-sampling`) and the run's `action_range` (`--action-range`).
/// 7: the networks as `Net` (`--net anysize`) and the any-size environments. 8: the
/// run's `shaping_metric` (`--shaping-metric`). 9: the run's and the environments'
/// `obs_norm` (`--obs-norm`).
pub const FORMAT_VERSION: u32 = 9;

const HEADER: usize = 24;

/// Why a checkpoint cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CheckpointError {
    /// Shorter than the header, or shorter than the header says.
    #[error("checkpoint is truncated: {got} bytes, expected {expected}")]
    Truncated {
        /// Bytes expected.
        expected: u64,
        /// Bytes present.
        got: u64,
    },
    /// The magic bytes are wrong: not a checkpoint of this trainer.
    #[error("not a swarmnav checkpoint (bad magic bytes)")]
    BadMagic,
    /// Written by a trainer with another layout.
    #[error("format version {found} cannot be read: this trainer reads version {expected}")]
    Version {
        /// The version in the file.
        found: u32,
        /// The version this trainer reads.
        expected: u32,
    },
    /// Longer than the header says.
    #[error("checkpoint has {extra} unexpected trailing bytes")]
    TrailingBytes {
        /// Bytes after the payload.
        extra: u64,
    },
    /// The payload's checksum does not match.
    #[error("checkpoint is corrupt: CRC-32 {found:08x}, expected {expected:08x}")]
    Corrupt {
        /// Checksum in the header.
        expected: u32,
        /// Checksum of the payload read.
        found: u32,
    },
    /// The payload decodes to something else than expected.
    #[error("checkpoint payload does not decode (written by an incompatible trainer build?): {0}")]
    Decode(String),
}

/// The bytes of a checkpoint holding `value`.
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>, RunDirError> {
    encode_version(value, FORMAT_VERSION)
}

/// The bytes of a container of layout `version` holding `value`.
pub fn encode_version<T: Serialize>(value: &T, version: u32) -> Result<Vec<u8>, RunDirError> {
    let payload = postcard::to_stdvec(value).map_err(RunDirError::Encode)?;
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// The value of a checkpoint, checked against magic, version, length and checksum.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CheckpointError> {
    decode_version(bytes, FORMAT_VERSION)
}

/// The value of a container of layout `expected`, checked as [`decode`] checks it.
pub fn decode_version<T: DeserializeOwned>(
    bytes: &[u8],
    expected: u32,
) -> Result<T, CheckpointError> {
    let got = bytes.len() as u64;
    if bytes.len() < 8 || bytes[..8] != MAGIC {
        if bytes.len() < 8 && MAGIC.starts_with(bytes) {
            return Err(CheckpointError::Truncated {
                expected: HEADER as u64,
                got,
            });
        }
        return Err(CheckpointError::BadMagic);
    }
    if bytes.len() < HEADER {
        return Err(CheckpointError::Truncated {
            expected: HEADER as u64,
            got,
        });
    }
    let word =
        |at: usize| u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    let version = word(8);
    if version != expected {
        return Err(CheckpointError::Version {
            found: version,
            expected,
        });
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&bytes[12..20]);
    let len = u64::from_le_bytes(len);
    let expected = (HEADER as u64).saturating_add(len);
    if got < expected {
        return Err(CheckpointError::Truncated { expected, got });
    }
    if got > expected {
        return Err(CheckpointError::TrailingBytes {
            extra: got - expected,
        });
    }
    let payload = &bytes[HEADER..];
    let (crc, found) = (word(20), crc32fast::hash(payload));
    if crc != found {
        return Err(CheckpointError::Corrupt {
            expected: crc,
            found,
        });
    }
    postcard::from_bytes(payload).map_err(|e| CheckpointError::Decode(e.to_string()))
}

/// Writes a checkpoint holding `value` to `path` atomically.
pub fn save<T: Serialize>(path: &Path, value: &T) -> Result<(), RunDirError> {
    save_version(path, value, FORMAT_VERSION)
}

/// Writes a container of layout `version` holding `value` to `path` atomically.
pub fn save_version<T: Serialize>(path: &Path, value: &T, version: u32) -> Result<(), RunDirError> {
    write_atomic(path, &encode_version(value, version)?)
}

/// Reads the checkpoint at `path`.
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T, RunDirError> {
    load_version(path, FORMAT_VERSION)
}

/// Reads the container of layout `expected` at `path`.
pub fn load_version<T: DeserializeOwned>(path: &Path, expected: u32) -> Result<T, RunDirError> {
    let bytes = std::fs::read(path).map_err(|source| RunDirError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    decode_version(&bytes, expected).map_err(|source| RunDirError::Container {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use serde::Deserialize;

    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    struct Sample {
        name: String,
        a: Vec<f32>,
        b: Vec<f64>,
        n: u64,
    }

    fn sample() -> Sample {
        Sample {
            name: "x".into(),
            a: vec![1.5, -0.0, f32::MIN_POSITIVE / 4.0],
            b: vec![0.1, 1e300],
            n: 7,
        }
    }

    proptest! {
        #[test]
        fn every_float_bit_round_trips(a in proptest::collection::vec(any::<u32>(), 0..200),
                                       b in proptest::collection::vec(any::<u64>(), 0..50)) {
            let s = Sample {
                name: "p".into(),
                a: a.iter().map(|&x| f32::from_bits(x)).collect(),
                b: b.iter().map(|&x| f64::from_bits(x)).collect(),
                n: a.len() as u64,
            };
            let back: Sample = decode(&encode(&s).unwrap()).unwrap();
            let bits: Vec<u32> = back.a.iter().map(|x| x.to_bits()).collect();
            let bits64: Vec<u64> = back.b.iter().map(|x| x.to_bits()).collect();
            prop_assert_eq!(bits, a);
            prop_assert_eq!(bits64, b);
        }
    }

    #[test]
    fn damaged_checkpoints_give_clear_errors() {
        let good = encode(&sample()).unwrap();
        assert_eq!(decode::<Sample>(&good).unwrap(), sample());
        let cut = &good[..good.len() - 3];
        assert!(matches!(
            decode::<Sample>(cut),
            Err(CheckpointError::Truncated { .. })
        ));
        assert!(matches!(
            decode::<Sample>(&good[..10]),
            Err(CheckpointError::Truncated { .. })
        ));
        assert!(matches!(
            decode::<Sample>(&good[..3]),
            Err(CheckpointError::Truncated { .. })
        ));
        assert!(matches!(
            decode::<Sample>(&[]),
            Err(CheckpointError::Truncated { .. })
        ));
        let mut flipped = good.clone();
        *flipped.last_mut().unwrap() ^= 0x10;
        assert!(matches!(
            decode::<Sample>(&flipped),
            Err(CheckpointError::Corrupt { .. })
        ));
        let mut other = good.clone();
        other[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
        let e = decode::<Sample>(&other).unwrap_err();
        assert_eq!(
            e,
            CheckpointError::Version {
                found: FORMAT_VERSION + 1,
                expected: FORMAT_VERSION
            }
        );
        assert!(e
            .to_string()
            .contains(&format!("version {}", FORMAT_VERSION + 1)));
        // A container of another layout keeps its own version, apart from a checkpoint's.
        let labels = encode_version(&sample(), 3).unwrap();
        assert_eq!(decode_version::<Sample>(&labels, 3).unwrap(), sample());
        assert_eq!(
            decode::<Sample>(&labels).unwrap_err(),
            CheckpointError::Version {
                found: 3,
                expected: FORMAT_VERSION
            }
        );
        assert_eq!(
            decode::<Sample>(b"{\"json\": true}xxxxxxxxxxxxxxxxxx"),
            Err(CheckpointError::BadMagic)
        );
        let mut longer = good.clone();
        longer.push(0);
        assert!(matches!(
            decode::<Sample>(&longer),
            Err(CheckpointError::TrailingBytes { extra: 1 })
        ));
        // A valid container of another type.
        let wrong = encode(&(1u8,)).unwrap();
        assert!(matches!(
            decode::<Sample>(&wrong),
            Err(CheckpointError::Decode(_))
        ));
    }
}
