//! The training environments.
pub mod normalize;
pub mod options;
pub mod vecenv;
