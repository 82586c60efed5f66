//! A trainer's actor as the controller's owned arrays ([`OwnedPolicy`]): the weights
//! transposed into the controller's input-major layout, with the observation statistics
//! of all environments merged and frozen.

use super::trainer::Trainer;
use controller::OwnedPolicy;

/// The actor does not take the observations its configuration produces, or is not
/// of the kind asked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PolicyShapeError {
    /// The MLP's input does not fit the observation.
    #[error("the policy takes {inputs} inputs, but `{encoding}` observations of {swimmers} swimmers have {obs_len}")]
    Inputs {
        /// Inputs of the actor.
        inputs: usize,
        /// The configured encoding.
        encoding: &'static str,
        /// The configured swarm size.
        swimmers: usize,
        /// Length of the configured observation.
        obs_len: usize,
    },
    /// An MLP policy was asked of an any-size run, or the other way round.
    #[error("the run's actor is {found}, not {wanted}")]
    Kind {
        /// The network asked for.
        wanted: &'static str,
        /// The run's network.
        found: &'static str,
    },
}

/// The any-size actor of an `--net anysize` run as the controller's owned arrays.
pub fn owned_anysize(
    trainer: &Trainer,
) -> Result<controller::anysize::OwnedAnySize, PolicyShapeError> {
    match trainer.actor().as_anysize() {
        Some(a) => Ok(controller::anysize::OwnedAnySize::from_parts(&a.parts())),
        None => Err(PolicyShapeError::Kind {
            wanted: "the any-size network (--net anysize)",
            found: "an MLP",
        }),
    }
}

/// The run's actor as the controller's owned arrays: the MLP's ([`owned_policy`]) or,
/// for an `--net anysize` run, the set network's ([`owned_anysize`]); exactly one is
/// `Some`.
pub fn owned_actor(
    trainer: &Trainer,
) -> Result<
    (
        Option<OwnedPolicy>,
        Option<controller::anysize::OwnedAnySize>,
    ),
    PolicyShapeError,
> {
    if trainer.actor().as_anysize().is_some() {
        Ok((None, Some(owned_anysize(trainer)?)))
    } else {
        Ok((Some(owned_policy(trainer)?), None))
    }
}

/// The controller's weight layout: `w[j * out + i]` is the weight from input `j` to
/// unit `i` (an `out x in` matrix stored column by column).
fn controller_layout(m: nalgebra::DMatrixView<'_, f32>) -> Vec<f32> {
    (0..m.ncols())
        .flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)]))
        .collect()
}

/// The trainer's actor mean and merged observation statistics, in the controller's
/// layout.
pub fn owned_policy(trainer: &Trainer) -> Result<OwnedPolicy, PolicyShapeError> {
    let Some(actor) = trainer.actor().as_mlp() else {
        return Err(PolicyShapeError::Kind {
            wanted: "an MLP",
            found: "the any-size network (--net anysize)",
        });
    };
    let env = &trainer.config().env;
    if actor.input_len() != env.obs_len() || actor.output_len() != 1 {
        return Err(PolicyShapeError::Inputs {
            inputs: actor.input_len(),
            encoding: env.encoding.name(),
            swimmers: env.swimmers,
            obs_len: env.obs_len(),
        });
    }
    let (obs_mean, obs_var) = trainer.obs_mean_var();
    let w3 = controller_layout(actor.weight(2));
    Ok(OwnedPolicy {
        encoding: env.encoding,
        swimmers: env.swimmers,
        hidden: w3.len(),
        w1: controller_layout(actor.weight(0)),
        b1: actor.bias(0).iter().copied().collect(),
        w2: controller_layout(actor.weight(1)),
        b2: actor.bias(1).iter().copied().collect(),
        w3,
        b3: actor.bias(2)[0],
        obs_mean,
        obs_var,
    })
}
