//! The coil-driver policy (being written).
#![no_std]
