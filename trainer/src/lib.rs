//! swarmnav trainer: learns swarm navigation policies with PPO and RPO as cleanRL does.
//!
//! Data flow, one module each: [`vecenv`] steps the parallel `sim` environments with
//! gymnasium's wrappers ([`normalize`] holds the running statistics), [`nn`] is the actor
//! and critic MLPs with their backward passes, [`optim`] is Adam, and [`ppo`] is the
//! algorithm (rollout, GAE, minibatch epochs) behind [`ppo::Trainer`].
#![deny(missing_docs)]

mod kernels;
pub mod nn;
pub mod normalize;
pub mod optim;
pub mod ppo;
pub mod vecenv;

// The command-line edge: scenarios, run directories and checkpoints, evaluation, export.
pub mod checkpoint;
pub mod cli;
pub mod eval;
pub mod export;
pub mod run;
pub mod simulate;

// Results: the Table 1 sweep, figures and episode pictures.
pub mod plots;
pub mod render;
pub mod table;
