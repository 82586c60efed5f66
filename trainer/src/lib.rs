//! swarmnav trainer: learns swarm navigation policies with PPO and RPO as cleanRL does.
#![deny(missing_docs)]

pub mod algo;
pub mod cli;
pub mod commands;
pub mod env;
pub mod rundir;
