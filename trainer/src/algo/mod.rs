//! PPO and RPO as cleanRL's `ppo_continuous_action.py` and `rpo_continuous_action.py`.
//! Why these files: [`trainer::Trainer::iterate`] reads as the algorithm does, and each
//! step it calls is a file of its own: [`rollout`] (collect), [`gae`] (advantages),
//! `update` (epochs of minibatch updates with the losses and their hand-derived
//! gradients). Under them: the networks ([`nn`]) on fixed-order kernels, Adam
//! ([`optim`]), the hyperparameters ([`config`]) and errors ([`error`]); beside them, the
//! actor as the controller's `OwnedPolicy` ([`policy`]), behaviour cloning of the
//! actor's mean ([`distill`]) to start a run from a teacher's actions, and the thread
//! pool that splits the update without changing its bits ([`pool`]).
pub mod anysize;
pub mod config;
pub mod distill;
pub mod error;
pub mod gae;
pub(crate) mod kernels;
pub mod net;
pub mod nn;
pub mod optim;
pub mod policy;
pub mod pool;
pub mod rollout;
mod state;
pub mod trainer;
mod update;
