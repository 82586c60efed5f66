//! swarmnav trainer: learns swarm navigation policies with PPO and RPO as cleanRL does.
#![deny(missing_docs)]

pub mod algo;
pub mod cli;
pub mod commands;
pub mod env;
pub mod rundir;

pub(crate) use algo::kernels;
pub use algo::{nn, optim, trainer as ppo};
pub use commands::{eval, export, plots, render, simulate, table, train as run};
pub use env::{normalize, vecenv};
pub use rundir::checkpoint;
