//! The environments the learner sees: `sim`'s environments in parallel with cleanRL's
//! wrappers (action clip, observation and reward normalisation, episode statistics), and
//! the options that configure them. Below the algorithm so that the same environments
//! and options serve training, evaluation and the sweep.
pub mod anysize;
pub mod normalize;
pub mod options;
pub mod vecenv;
