//! The training environments.
pub mod normalize;
pub mod vecenv;
