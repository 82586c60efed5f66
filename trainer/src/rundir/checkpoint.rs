//! Atomic files and the checkpoint container.
//!
//! Every file the CLI writes goes through [`write_atomic`]: a temporary file in the
//! destination's folder, `fsync`, rename over the destination, `fsync` of the folder.
//! A reader (or a run killed at any instant) sees the old file or the new one, never
//! half of one.
//!
//! # Checkpoint format
//!
//! ```text
//! offset  size  what
//! 0       8     magic b"SWNVCKPT"
//! 8       4     format version, u32 little-endian (FORMAT_VERSION)
//! 12      8     payload length in bytes, u64 little-endian
//! 20      4     CRC-32 (IEEE) of the payload, u32 little-endian
//! 24      ...   payload: postcard encoding of the checkpoint value
//! ```
//!
//! postcard writes every `f32`/`f64` as its raw little-endian bits, so a checkpoint
//! restores every float bit for bit (NaN payloads included); the CRC turns a corrupt
//! or truncated file into a clear error instead of a confusing decode failure.

use std::fs::File;
use std::io::Write;
use std::path::Path;

use anyhow::{Context, Result};
use serde::de::DeserializeOwned;
use serde::Serialize;

/// First bytes of every checkpoint.
pub const MAGIC: [u8; 8] = *b"SWNVCKPT";

/// Version of the checkpoint layout this trainer writes and reads. Bump it whenever
/// a serialized type changes shape.
pub const FORMAT_VERSION: u32 = 3;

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
    /// Written by a trainer with another checkpoint layout.
    #[error("checkpoint format version {found} cannot be read: this trainer reads version {FORMAT_VERSION}")]
    Version {
        /// The version in the file.
        found: u32,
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
pub fn encode<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let payload = postcard::to_stdvec(value).context("cannot encode the checkpoint")?;
    let mut out = Vec::with_capacity(HEADER + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// The value of a checkpoint, checked against magic, version, length and checksum.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CheckpointError> {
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
    if version != FORMAT_VERSION {
        return Err(CheckpointError::Version { found: version });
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

/// Writes `contents` to `path` atomically: temporary file in the same folder, fsync,
/// rename, fsync of the folder. Durable against power loss.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<()> {
    write_replace(path, contents, true)
}

/// Writes `contents` to `path` atomically (temporary file, rename) without `fsync`:
/// a killed process still leaves the old or the new file, never half of one, but a
/// power cut may lose the update. For files rebuilt from a durable one (the metrics
/// files, rebuilt from the checkpoint), where an fsync each would double the cost of
/// a checkpoint.
pub fn write_replace_fast(path: &Path, contents: &[u8]) -> Result<()> {
    write_replace(path, contents, false)
}

/// Removes the temporary files (`.NAME.PID.tmp`) that writers killed between create
/// and rename left in `dir`; returns how many. Called when a run directory is
/// taken over (resume, `--force`), so that no one else is writing into it.
pub fn remove_stale_temporaries(dir: &Path) -> Result<usize> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    let mut removed = 0;
    for entry in entries {
        let entry = entry.with_context(|| format!("cannot list {}", dir.display()))?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let pid = name
            .strip_prefix('.')
            .and_then(|n| n.strip_suffix(".tmp"))
            .and_then(|n| n.rsplit_once('.'))
            .map(|(_, pid)| pid);
        if pid.is_some_and(|p| !p.is_empty() && p.bytes().all(|b| b.is_ascii_digit())) {
            let path = entry.path();
            std::fs::remove_file(&path).with_context(|| {
                format!("cannot remove stale temporary file {}", path.display())
            })?;
            removed += 1;
        }
    }
    Ok(removed)
}

fn write_replace(path: &Path, contents: &[u8], durable: bool) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .with_context(|| format!("{} is not a file path", path.display()))?
        .to_string_lossy();
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = (|| -> std::io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(contents)?;
        if durable {
            f.sync_all()?;
        }
        drop(f);
        std::fs::rename(&tmp, path)?;
        // The rename itself is durable only once the folder is synced; not every
        // platform can open a folder, and the data is already safe, so skip on error.
        if durable {
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("cannot write {}", path.display()))
}

/// Writes a checkpoint holding `value` to `path` atomically.
pub fn save<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic(path, &encode(value)?)
}

/// Reads the checkpoint at `path`.
pub fn load<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path)
        .with_context(|| format!("cannot read checkpoint {}", path.display()))?;
    decode(&bytes).with_context(|| format!("bad checkpoint {}", path.display()))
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
                found: FORMAT_VERSION + 1
            }
        );
        assert!(e
            .to_string()
            .contains(&format!("version {}", FORMAT_VERSION + 1)));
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

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("f.bin");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"two");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        save(&p, &sample()).unwrap();
        assert_eq!(load::<Sample>(&p).unwrap(), sample());
        let e = write_atomic(&dir.path().join("missing/f.bin"), b"x").unwrap_err();
        assert!(format!("{e:#}").contains("cannot write"));
    }
}
