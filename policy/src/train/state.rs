//! What a training checkpoint holds besides the weights: every optimiser's
//! moment estimates and DAgger's aggregate of labelled decisions. With them
//! `aim train --resume` takes the steps the uninterrupted run would have
//! taken; without them (a checkpoint written before they were kept) Adam and
//! the aggregate start afresh.
//!
//! One file, `<out>/trainer-state.bin`: a magic tag, then the state in
//! postcard. It is written before the weights, so a checkpoint whose model
//! and state disagree on the rounds done is one a crash cut in two.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::adam::AdamState;
use super::rollout::Transition;
use crate::PolicyError;

const MAGIC: &[u8; 8] = b"AIMTRN01";

pub fn state_path(out: &Path) -> PathBuf {
    out.join("trainer-state.bin")
}

/// The state as saved (borrowing the trainer's).
#[derive(Serialize)]
pub struct SavedState<'a> {
    /// Cloning, DAgger and PPO rounds done when it was written.
    pub rounds_done: usize,
    pub optimizer: &'a AdamState,
    /// Each companion's name and optimiser, in the config's order.
    pub companions: &'a [(String, AdamState)],
    pub replay: &'a VecDeque<Transition>,
}

/// The state as loaded: the fields of [`SavedState`], owned.
#[derive(Deserialize)]
pub struct TrainerState {
    pub rounds_done: usize,
    pub optimizer: AdamState,
    pub companions: Vec<(String, AdamState)>,
    pub replay: VecDeque<Transition>,
}

pub fn save(path: &Path, state: &SavedState<'_>) -> Result<(), PolicyError> {
    write_tagged(path, MAGIC, state)
}

pub fn load(path: &Path) -> Result<TrainerState, PolicyError> {
    read_tagged(path, MAGIC)
}

/// `magic`, then `value` in postcard, written through a temporary file so a
/// crash leaves the previous file whole: the one format of the training
/// state files (this one and the predictor's `optimizer.bin`).
pub(crate) fn write_tagged<T: Serialize + ?Sized>(
    path: &Path,
    magic: &[u8; 8],
    value: &T,
) -> Result<(), PolicyError> {
    let mut bytes = magic.to_vec();
    bytes.extend(
        postcard::to_allocvec(value)
            .map_err(|e| PolicyError::Train(format!("encoding {}: {e}", path.display())))?,
    );
    let tmp = path.with_extension("bin.tmp");
    std::fs::write(&tmp, &bytes)?;
    std::fs::rename(&tmp, path)?;
    Ok(())
}

/// What [`write_tagged`] wrote with the same `magic`.
pub(crate) fn read_tagged<T: serde::de::DeserializeOwned>(
    path: &Path,
    magic: &[u8; 8],
) -> Result<T, PolicyError> {
    let bytes = std::fs::read(path)?;
    let body = bytes.strip_prefix(magic.as_slice()).ok_or_else(|| {
        PolicyError::Train(format!(
            "{} is not a state file of this version",
            path.display()
        ))
    })?;
    postcard::from_bytes(body).map_err(|e| PolicyError::Train(format!("{}: {e}", path.display())))
}

/// A raster's values are 0 or 1 (occupancy, robots, frontiers, trails): one
/// bit each on disk. Any other value keeps the whole raster as `f32`s.
pub(crate) mod raster {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    enum Stored {
        Bits { len: u32, bits: Vec<u8> },
        Floats(Vec<f32>),
    }

    fn binary(v: f32) -> bool {
        v.to_bits() == 0 || v == 1.0
    }

    pub fn serialize<S: Serializer>(values: &[f32], s: S) -> Result<S::Ok, S::Error> {
        if values.iter().all(|&v| binary(v)) {
            let mut bits = vec![0u8; values.len().div_ceil(8)];
            for (i, &v) in values.iter().enumerate() {
                if v == 1.0 {
                    bits[i / 8] |= 1 << (i % 8);
                }
            }
            Stored::Bits {
                len: values.len() as u32,
                bits,
            }
            .serialize(s)
        } else {
            Stored::Floats(values.to_vec()).serialize(s)
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
        Ok(match Stored::deserialize(d)? {
            Stored::Bits { len, bits } => {
                let len = len as usize;
                if bits.len() != len.div_ceil(8) {
                    return Err(serde::de::Error::custom(format!(
                        "a raster of {len} values in {} bytes",
                        bits.len()
                    )));
                }
                (0..len)
                    .map(|i| f32::from(u8::from(bits[i / 8] & (1 << (i % 8)) != 0)))
                    .collect()
            }
            Stored::Floats(v) => v,
        })
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct R(#[serde(with = "super::raster")] Vec<f32>);

    #[test]
    fn a_raster_of_zeros_and_ones_takes_a_bit_a_value_and_comes_back_whole() {
        let binary = R((0..1000).map(|i| f32::from(u8::from(i % 3 == 0))).collect());
        let bytes = postcard::to_allocvec(&binary).unwrap();
        assert!(bytes.len() < 140, "{} bytes", bytes.len());
        assert_eq!(postcard::from_bytes::<R>(&bytes).unwrap(), binary);
        let other = R(vec![0.0, 0.5, 1.0, -0.0]);
        let back: R = postcard::from_bytes(&postcard::to_allocvec(&other).unwrap()).unwrap();
        assert_eq!(
            back.0.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            other.0.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
    }
}
