//! The one error type of the simulator.

use crate::MAX_SWIMMERS;

/// Everything that can be wrong with a simulator input. The state a failed call
/// was given is left untouched.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The action was NaN or infinite.
    #[error("theta_m must be a finite angle in radians, got {0}")]
    NonFiniteAction(f32),
    /// A swarm needs at least one swimmer.
    #[error("the swarm needs at least 1 swimmer, got 0")]
    NoSwimmers,
    /// More swimmers than the fixed storage holds.
    #[error("at most {max} swimmers are supported, got {got}", max = MAX_SWIMMERS)]
    TooManySwimmers {
        /// The count asked for.
        got: usize,
    },
    /// The per-swimmer slices handed in have different lengths.
    #[error("swimmer arrays differ in length: {x} x, {y} y, {phi} phi")]
    LengthMismatch {
        /// Length of the x slice.
        x: usize,
        /// Length of the y slice.
        y: usize,
        /// Length of the phi slice.
        phi: usize,
    },
    /// A swimmer's position or orientation is NaN or infinite.
    #[error("swimmer {index} has a non-finite {what}")]
    NonFiniteSwimmer {
        /// Index of the swimmer.
        index: usize,
        /// `"x"`, `"y"` or `"phi"`.
        what: &'static str,
    },
    /// The target's centre is not finite.
    #[error("target centre must be finite, got ({x}, {y})")]
    NonFiniteTarget {
        /// Target x.
        x: f32,
        /// Target y.
        y: f32,
    },
    /// The target radius is zero, negative or not finite.
    #[error("target radius must be positive and finite, got {0}")]
    BadRadius(f32),
    /// A physical or environment parameter is out of its allowed range.
    #[error("parameter `{name}` = {value} is invalid: {why}")]
    BadParameter {
        /// The parameter's name as in [`crate::Params`] or [`crate::Curriculum`].
        name: &'static str,
        /// The offending value.
        value: f32,
        /// The rule it breaks.
        why: &'static str,
    },
    /// No target that leaves every swimmer outside could be drawn.
    #[error("no target containing no swimmer found in {0} draws: widen the target area or shrink the radius")]
    TargetUnplaceable(u32),
    /// The fixed target contains a swimmer at reset.
    #[error("the fixed target contains swimmer {0} at reset")]
    TargetContainsSwimmer(usize),
    /// A step would move a swimmer out of f32's range (a position or heading
    /// overflowing to infinity): the state's values or the action are too large.
    #[error("swimmer {index} would leave the range of f32 in this step: positions or theta_m are too large")]
    OutOfRange {
        /// Index of the first such swimmer.
        index: usize,
    },
    /// `step` was called after the episode ended (or before the first reset).
    #[error("the episode is over (or was never started): call reset first")]
    EpisodeOver,
    /// A level of the realistic world ([`crate::World`]) is out of its range.
    #[error("world level `{name}` = [{lo}, {hi}] is invalid: {why}")]
    BadLevel {
        /// The field of [`crate::World`], e.g. `"speed_spread"`.
        name: &'static str,
        /// The level's `lo`.
        lo: f32,
        /// The level's `hi`.
        hi: f32,
        /// The rule it breaks.
        why: &'static str,
    },
    /// The camera latency range is reversed or above [`crate::world::MAX_LATENCY`].
    #[error("world `latency` = [{lo}, {hi}] steps is invalid: needs lo <= hi <= {max}", max = crate::world::MAX_LATENCY)]
    BadLatency {
        /// Fewest steps asked for.
        lo: u32,
        /// Most steps asked for.
        hi: u32,
    },
    /// The map of the environment is invalid, or a reset found no free start or
    /// target in it.
    #[error("map: {0}")]
    Map(#[from] crate::maps::MapError),
    /// The observation buffer is the wrong size or the view is inconsistent.
    #[error("observation: {0}")]
    Obs(#[from] crate::obs::ObsError),
}
