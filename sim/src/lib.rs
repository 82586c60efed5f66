//! Float-exact model of a swarm of magnetic helical micro-swimmers, and the
//! environments of Jagadish & Varma's swarm-navigation experiments.
//!
//! # Why it is built this way
//!
//! A policy trained against this simulator is flashed onto a coil-driver
//! microcontroller, and the project's tests replay exported policies through it
//! to prove that the firmware sees what training saw. That only works if the
//! same seed and the same actions give the same bits everywhere, so:
//!
//! - everything is `f32`, every transcendental function comes from the `libm`
//!   crate (never `f32::sin`, which calls the platform's math library), every sum
//!   runs in a fixed order, and nothing is fused or reordered;
//! - randomness comes from a seeded [`rand_pcg::Pcg32`] and is turned into floats
//!   by fixed bit manipulation (see [`rng`]);
//! - there is no allocation (capacity [`MAX_SWIMMERS`]) and no panic: every bad
//!   input is a [`SimError`] and leaves the state untouched.
//!
//! The observation encodings ([`obs`]) live here, not in the trainer or the
//! controller: both depend on this crate, so the bytes a policy was trained on and
//! the bytes the firmware feeds it come from one function and cannot drift apart.
//!
//! # Layout
//!
//! - [`State`]: the swimmers and the target, and one physics step ([`State::step`]).
//! - [`obs`]: the twelve observation encodings ([`obs::Encoding::ALL`]: the
//!   five of SPEC section 2, and `relative`, `ego`, `ego-rays`, `ego-sorted`,
//!   `ego-path`, `ego-path-lift` and `ego-path-sorted`) shared by training and
//!   deployment, and the fixed-capacity
//!   [`Observation`].
//! - [`SwarmEnv`], [`EnvConfig`], [`Preset`], [`Curriculum`]: the paper's
//!   environments with Gymnasium's API: [`SwarmEnv::reset`] returns the first
//!   [`Observation`], [`SwarmEnv::step`] a [`Step`] (observation, reward,
//!   terminated, truncated). [`SwarmEnv::step_state`] and
//!   [`SwarmEnv::observe`] are the path for callers that encode into their own
//!   buffer.
//! - [`world`], [`World`]: the realistic world (thermal noise, speed spread, drift,
//!   a noisy, late camera), off by default.
//! - [`obstacles`], [`maps`], [`Map`]: static obstacles with a sliding contact
//!   rule, and the maps (vessels) of the `env-4-*` presets; off by default.
//! - [`nav`]: where to aim among walls (the map planner's path rule), shared by
//!   `controller::Planner` and the `ego-path` frame.
//!
//! # Example
//!
//! ```
//! use sim::{EnvConfig, Preset, SwarmEnv};
//!
//! let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env0, 4)).unwrap();
//! let first = env.reset(Some(7)).unwrap();
//! assert_eq!(first.len(), 15); // `full`: 3N + 3
//! let step = env.step(1.2).unwrap();
//! assert!(!step.terminated && !step.truncated);
//! assert_eq!(step.reward, 0);
//! let mut obs = [0.0f32; 15];
//! assert_eq!(env.observe(&mut obs).unwrap(), 15);
//! assert_eq!(step.observation.as_slice(), &obs);
//! ```
#![no_std]
#![forbid(unsafe_code)]
#![deny(missing_docs)]

pub mod angle;
mod env;
mod error;
pub mod maps;
pub mod nav;
pub mod obs;
pub mod obstacles;
mod params;
pub mod rng;
mod state;
pub mod world;

pub use env::{Curriculum, EnvConfig, Preset, Step, SwarmEnv, TargetRule, TargetSampling};
pub use error::SimError;
pub use maps::Map;
pub use obs::Observation;
pub use params::{Params, Target};
pub use state::{rho_i, State, StepResult};
pub use world::World;

/// Largest swarm a [`State`] holds: storage is fixed-size, nothing is allocated.
pub const MAX_SWIMMERS: usize = 64;

/// Longest observation of any encoding for [`MAX_SWIMMERS`] swimmers
/// (`ego-rays`, `3 * 64 + 1 + 8 = 201` values): the capacity of an
/// [`Observation`].
pub const MAX_OBS: usize = obs::Encoding::max_len(MAX_SWIMMERS);
