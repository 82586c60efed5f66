//! swarmnav trainer: learns swarm navigation policies with PPO and RPO as cleanRL does,
//! and evaluates, exports and draws them.
//!
//! # Layout
//!
//! The folders are layers, and every import runs down them, never up or around:
//!
//! ```text
//! cli                       the command line: argv in, values out (the only module that sees argv)
//!  └ commands/              train (the loop, with its progress bar), eval, export, render,
//!     │                     simulate, table (the Table 1 sweep), robustness, plots, speed (fastest delivery),
//!     │                     distill (the planner distilled into a run's actor)
//!     └ rundir/             a run on disk: config (RunConfig built from a RunSpec), checkpoint,
//!        │                  container (the file format), metrics (CSV rows), atomic writes
//!        └ algo/            PPO/RPO: config (cleanRL's Args), trainer (one iteration, top to
//!           │               bottom), rollout, gae, update (losses, hand-derived gradients),
//!           │               nn, kernels, optim (Adam), policy (the actor in the controller's layout),
//!           │               distill (behaviour cloning of the actor's mean)
//!           │  plan         the planning reference (search over theta_m on copies of the state)
//!           └ env/          the vector environment with gymnasium's wrappers, normalisation,
//!              │            and the environment options (presets, encodings, physics, target)
//!              └ sim, controller (crates)
//! ```
//!
//! Why: a module has one reason to change. The algorithm knows nothing of files or
//! terminals, the run directory nothing of progress bars or argv, and each setting is
//! declared once, on the configuration type that carries it (every one derives
//! `clap::Args`, as cleanRL's `Args` dataclass holds each hyperparameter with its default
//! and doc); `trainer train` parses those types, `trainer table` builds them as values.
#![deny(missing_docs)]

pub mod algo;
pub mod cli;
pub mod commands;
pub mod env;
pub mod plan;
pub mod rundir;
