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
/// The episode: `sim::SwarmEnv::new(EnvConfig::preset(preset, swimmers))` with the
/// policy's `encoding` (which a policy trained with `--encoding` changes) and the
/// recorded `world`, then `set_target_half_width(w)` if `target_half_width` is
/// `Some(w)`, then `reset(Some(seed))`, then until the episode ends: act on
/// `camera_view()` with [`crate::PolicyRef::act_view`] and `step(theta_m)`. See
/// [`crate::rollout`].
///
/// # Noise in a replay
///
/// With a realistic `world` the episode has thermal noise, drift and a noisy, late
/// camera, all drawn from `sim`'s own seeded generator (`sim::world::Noise`, reseeded
/// by `reset(Some(seed))`), in f32 with `libm`: the host, the tests and the firmware
/// draw the same numbers, so the replay is bit for bit with the noise on. The camera
/// model lives in `sim` because in a replay it is part of the simulated world: the
/// firmware's replay harness simulates the camera and hands the policy the frame a
/// camera would. On a real rig the camera *is* the noise and the delay: the
/// controller is handed the latest frame, as here. Whatever a policy needs beyond one
/// frame (a history of frames, a filter, a latency compensator) would be state of
/// the controller, in `controller`, fed the same frames in both settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceRollout<'a> {
    /// Seed given to `reset`.
    pub seed: u64,
    /// Curriculum half-width used for the target (um), for curriculum presets.
    pub target_half_width: Option<f32>,
    /// The realistic world the episode ran in ([`sim::World::OFF`]: the paper's
    /// ideal world); the run's own, which a run trained with world options changes
    /// from its preset's.
    pub world: sim::World,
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
///         seed: 1_000_000, target_half_width: None, world: controller::sim::World::OFF,
///         steps: 120, absorbed: 4,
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

    /// The environment of the reference episode ([`ReferenceRollout`]): the preset's
    /// with the policy's encoding, the recorded world and target half-width. `None`
    /// for a preset name `sim` does not know. Every replay (the tests, the firmware)
    /// builds its environment here, so they all run the episode the export recorded.
    ///
    /// ```
    /// let p = &controller::policies::ALL[0];
    /// let config = p.meta.reference_config().unwrap();
    /// assert_eq!(config.world, p.meta.reference.world);
    /// assert!(controller::sim::SwarmEnv::new(config).is_ok());
    /// ```
    pub fn reference_config(&self) -> Option<sim::EnvConfig> {
        let preset = sim::Preset::from_name(self.preset)?;
        let mut config = sim::EnvConfig::preset(preset, self.swimmers);
        config.encoding = self.encoding;
        config.world = self.reference.world;
        if let (Some(w), sim::TargetRule::Random { half_width, .. }) =
            (self.reference.target_half_width, &mut config.target)
        {
            *half_width = w;
        }
        Some(config)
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
