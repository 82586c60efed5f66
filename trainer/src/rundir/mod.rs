//! A run directory on disk.
pub mod checkpoint;
