//! The trainer (being written).
