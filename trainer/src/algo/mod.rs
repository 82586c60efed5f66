//! PPO and RPO.
pub(crate) mod kernels;
pub mod nn;
pub mod optim;
pub mod trainer;
