//! Why training stops.

use sim::SimError;

/// Why training stopped.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A hyperparameter is out of range.
    #[error("invalid `{field}`: {why}")]
    Config {
        /// Name of the field.
        field: &'static str,
        /// What is wrong with it.
        why: String,
    },
    /// The simulator rejected an input or a configuration.
    #[error("simulator: {0}")]
    Sim(#[from] SimError),
    /// A loss, gradient, weight or action became NaN or infinite; the trainer was put
    /// back to its state before the iteration.
    #[error("{what} became non-finite in iteration {iteration} (epoch {epoch}, minibatch {minibatch}); the trainer state was left as before this iteration")]
    NonFinite {
        /// What went non-finite.
        what: &'static str,
        /// The iteration (from 1) that failed.
        iteration: u64,
        /// Update epoch (0 during the rollout).
        epoch: usize,
        /// Minibatch within the epoch.
        minibatch: usize,
    },
    /// All iterations are done.
    #[error("the run is complete: all {0} iterations are done")]
    Finished(u64),
    /// An observation of the wrong length was given to the policy.
    #[error("observation has {got} values, the policy expects {expected}")]
    ObsLength {
        /// Expected length.
        expected: usize,
        /// Given length.
        got: usize,
    },
}
