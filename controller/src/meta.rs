//! What training recorded about an exported policy, and the digest that ties the
//! exported weights to the reference rollout.

use sim::obs::Encoding;

/// The learning algorithm that produced a policy (SPEC section 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Algorithm {
    /// Proximal policy optimisation (cleanRL `ppo_continuous_action`).
    Ppo,
    /// Robust policy optimisation (cleanRL `rpo_continuous_action`).
    Rpo,
}

impl Algorithm {
    /// `"ppo"` or `"rpo"`.
    ///
    /// ```
    /// use controller::Algorithm;
    /// assert_eq!(Algorithm::from_name(Algorithm::Rpo.name()), Some(Algorithm::Rpo));
    /// ```
    pub const fn name(self) -> &'static str {
        match self {
            Algorithm::Ppo => "ppo",
            Algorithm::Rpo => "rpo",
        }
    }

    /// Parses [`Algorithm::name`].
    pub fn from_name(s: &str) -> Option<Algorithm> {
        [Algorithm::Ppo, Algorithm::Rpo]
            .into_iter()
            .find(|a| a.name() == s)
    }
}

/// The deterministic evaluation run at export (policy mean, seeds disjoint from
/// training; SPEC section 4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalSummary {
    /// Episodes evaluated.
    pub episodes: u32,
    /// Seed of the first episode; episode `k` uses `first_seed + k`.
    pub first_seed: u64,
    /// Mean number of swimmers absorbed per episode.
    pub mean_absorbed: f32,
    /// Fraction of episodes in which every swimmer was absorbed.
    pub success_rate: f32,
}

/// One evaluation episode recorded at export, replayed by the tests through `sim`
/// to prove the compiled-in weights act exactly as the exported ones did.
///
/// The episode: `sim::SwarmEnv::new(EnvConfig::preset(preset, swimmers))` (with the
/// policy's `encoding`, which a policy trained with `--encoding` changes), then
/// `set_target_half_width(w)` if `target_half_width` is `Some(w)`, then
/// `reset(Some(seed))`, then until the episode ends: act on `state().view()` with
/// [`crate::PolicyRef::act_view`] and `step(theta_m)`. See [`crate::rollout`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceRollout<'a> {
    /// Seed given to `reset`.
    pub seed: u64,
    /// Curriculum half-width used for the target (um), for curriculum presets.
    pub target_half_width: Option<f32>,
    /// Steps until the episode ended.
    pub steps: u32,
    /// Swimmers absorbed at the end.
    pub absorbed: u32,
    /// [`ActionDigest`] of every `theta_m` of the episode, in order.
    pub digest: u64,
    /// `to_bits()` of the first actions (any number, possibly none), for a
    /// readable first difference when the digest does not match.
    pub first_actions: &'a [u32],
}

/// Everything recorded about an exported policy. An exported file holds one
/// `pub const META: PolicyMeta<'static>`.
///
/// ```
/// use controller::{Algorithm, EvalSummary, PolicyMeta, ReferenceRollout};
/// use controller::sim::obs::Encoding;
/// const META: PolicyMeta<'static> = PolicyMeta {
///     name: "example", preset: "env-2-om", swimmers: 4, encoding: Encoding::FullBearing,
///     hidden: 64, algorithm: Algorithm::Ppo, seed: 1, total_steps: 1_000_000,
///     train_return: 3.5,
///     eval: EvalSummary { episodes: 100, first_seed: 1_000_000, mean_absorbed: 3.6, success_rate: 0.7 },
///     reference: ReferenceRollout {
///         seed: 1_000_000, target_half_width: None, steps: 120, absorbed: 4,
///         digest: 0x1234, first_actions: &[],
///     },
/// };
/// assert_eq!(META.obs_len(), 16);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolicyMeta<'a> {
    /// Export name: the module name under `controller::policies`.
    pub name: &'a str,
    /// `sim` preset name (`"env-0"`, ..., `"env-2-omc"`).
    pub preset: &'a str,
    /// Swarm size trained for.
    pub swimmers: usize,
    /// Observation encoding.
    pub encoding: Encoding,
    /// Hidden layer width.
    pub hidden: usize,
    /// Learning algorithm.
    pub algorithm: Algorithm,
    /// Training seed.
    pub seed: u64,
    /// Environment steps of training.
    pub total_steps: u64,
    /// Mean undiscounted return (swimmers absorbed) of the last 100 finished
    /// training episodes.
    pub train_return: f32,
    /// Deterministic evaluation at export.
    pub eval: EvalSummary,
    /// The recorded reference episode.
    pub reference: ReferenceRollout<'a>,
}

impl PolicyMeta<'_> {
    /// Observation length implied by `encoding` and `swimmers`.
    pub const fn obs_len(&self) -> usize {
        self.encoding.len(self.swimmers)
    }
}

/// FNV-1a 64-bit over the little-endian bytes of `theta_m.to_bits()` for every
/// action in order: a digest of a whole episode's actions that any platform can
/// recompute.
///
/// ```
/// use controller::ActionDigest;
/// let mut d = ActionDigest::new();
/// assert_eq!(d.finish(), 0xcbf2_9ce4_8422_2325); // FNV-1a 64 offset basis
/// d.push(1.0);
/// let mut e = ActionDigest::new();
/// e.push(-1.0);
/// assert_ne!(d.finish(), e.finish());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ActionDigest {
    state: u64,
    count: u32,
}

impl Default for ActionDigest {
    fn default() -> Self {
        ActionDigest::new()
    }
}

impl ActionDigest {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    /// An empty digest.
    pub const fn new() -> ActionDigest {
        ActionDigest {
            state: Self::OFFSET,
            count: 0,
        }
    }

    /// Adds one action.
    pub const fn push(&mut self, theta_m: f32) {
        let bytes = theta_m.to_bits().to_le_bytes();
        let mut i = 0;
        while i < 4 {
            self.state ^= bytes[i] as u64;
            self.state = self.state.wrapping_mul(Self::PRIME);
            i += 1;
        }
        self.count = self.count.saturating_add(1);
    }

    /// Actions pushed so far.
    pub const fn count(&self) -> u32 {
        self.count
    }

    /// The digest of the actions pushed so far.
    pub const fn finish(&self) -> u64 {
        self.state
    }
}
