//! PPO and RPO: configuration, the run state and its iteration (rollout, GAE, update),
//! the networks with their hand-derived backward passes, the kernels under them, Adam.
pub mod config;
pub mod error;
pub mod gae;
pub(crate) mod kernels;
pub mod nn;
pub mod optim;
pub mod owned_policy;
pub mod policy;
pub mod rollout;
mod state;
pub mod trainer;
mod update;
