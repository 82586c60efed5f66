//! The paper's environments (SPEC section 3) behind Gymnasium's API.

use core::f32::consts::PI;

use rand_core::SeedableRng;

use crate::maps::{Map, Reach};
use crate::obs::{Encoding, Observation};
use crate::rng::{self, EpisodeRng};
use crate::world::WorldState;
use crate::{angle, Params, SimError, State, StepResult, Target, World};

/// Draws of a random target before [`SimError::TargetUnplaceable`].
const MAX_TARGET_DRAWS: u32 = 10_000;

/// Where the target of an episode comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum TargetRule {
    /// The same target every episode.
    Fixed(Target),
    /// `x_t, y_t ~ U(-half_width, half_width)` each, then `r_t ~ U(r_min, r_max)`,
    /// drawn again while the target contains a swimmer.
    Random {
        /// Half-width of the square the centre is drawn from (um).
        half_width: f32,
        /// Smallest radius (um).
        r_min: f32,
        /// Largest radius (um).
        r_max: f32,
    },
}

/// How a random target's centre is drawn from its bound `w` (the rule's
/// `half_width`, or the curriculum's `d(e)`), around the swarm's mean initial
/// position (the origin). The radius is drawn after the centre in every case.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "kebab-case"))]
pub enum TargetSampling {
    /// Per axis: `x_t, y_t ~ U(-w, w)` each, a square of half-width `w` (SPEC,
    /// the paper's "within a 100um distance ... along both x and y coordinate axes").
    #[default]
    Square,
    /// Uniform over the disc of radius `w`: distance `w * sqrt(u)`, `u ~ U(0, 1)`,
    /// then direction `~ U(-pi, pi)` (the paper's "within a 100um radius").
    Disc,
    /// Distance and direction each uniform: `d ~ U(0, w)`, then direction
    /// `~ U(-pi, pi)`; near targets are more likely than on the disc.
    Distance,
    /// On a map only (the map curriculum): a centre at most `w` um from the
    /// start along the vessel ([`crate::maps::PathLengths`]), and the map's own
    /// target region, drawn as without this rule, once `w` covers it. An error
    /// in open space ([`EnvConfig::validate`]).
    Path,
    /// On a map only (the reverse curriculum): the target from the map's own
    /// region, and the swarm's start centre at most `w` um before that region
    /// along the vessel; the map's own start box once `w` covers the path from
    /// it ([`crate::maps::PathLengths::near`]). An error in open space.
    Reverse,
}

impl TargetSampling {
    /// Every rule, the default first.
    pub const ALL: [TargetSampling; 3] = [
        TargetSampling::Square,
        TargetSampling::Disc,
        TargetSampling::Distance,
    ];

    /// The name as the trainer's command line spells it.
    pub const fn name(self) -> &'static str {
        match self {
            TargetSampling::Square => "square",
            TargetSampling::Disc => "disc",
            TargetSampling::Distance => "distance",
            TargetSampling::Path => "path",
            TargetSampling::Reverse => "reverse",
        }
    }

    /// A centre drawn by this rule with bound `w` in open space (where
    /// [`EnvConfig::validate`] refuses `Path`, drawn here as `Square`).
    fn centre(self, rng: &mut EpisodeRng, w: f32) -> (f32, f32) {
        match self {
            TargetSampling::Square | TargetSampling::Path | TargetSampling::Reverse => {
                let x = rng::uniform(rng, -w, w);
                (x, rng::uniform(rng, -w, w))
            }
            TargetSampling::Disc | TargetSampling::Distance => {
                let u = rng::uniform(rng, 0.0, 1.0);
                let d = if self == TargetSampling::Disc {
                    w * libm::sqrtf(u)
                } else {
                    w * u
                };
                let (s, c) = libm::sincosf(rng::uniform(rng, -PI, PI));
                (d * c, d * s)
            }
        }
    }
}

impl TargetRule {
    /// The paper's fixed target `(10.56, 41.63, 9.36)`.
    pub const PAPER_FIXED: TargetRule = TargetRule::Fixed(Target {
        x: 10.56,
        y: 41.63,
        r: 9.36,
    });
    /// The paper's random target: centre in `[-100, 100]^2`, radius in `[5, 20]`.
    pub const PAPER_RANDOM: TargetRule = TargetRule::Random {
        half_width: 100.0,
        r_min: 5.0,
        r_max: 20.0,
    };

    fn validate(&self) -> Result<(), SimError> {
        match *self {
            TargetRule::Fixed(t) => t.validate(),
            TargetRule::Random {
                half_width,
                r_min,
                r_max,
            } => {
                let bad = |name, value, why| Err(SimError::BadParameter { name, value, why });
                if !half_width_ok(half_width) {
                    return bad("half_width", half_width, HALF_WIDTH_RULE);
                }
                if !(r_min.is_finite() && r_min > 0.0) {
                    return Err(SimError::BadRadius(r_min));
                }
                if !(r_max.is_finite() && r_max >= r_min) {
                    return bad("r_max", r_max, "must be finite and at least r_min");
                }
                Ok(())
            }
        }
    }
}

/// The target curriculum of `env-2-omc`: the centre is drawn from a square of
/// half-width `d(e) = d_f - (d_f - d_s) exp(-e / t_d)` after `e` finished episodes.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Curriculum {
    /// Starting half-width `d_s` (um). Default 20.
    pub d_s: f32,
    /// Final half-width `d_f` (um). Default 100.
    pub d_f: f32,
    /// Decay constant `t_d` in episodes. Default 1000 (SPEC section 3);
    /// [`Preset::curriculum_for`] gives the paper's value for a swarm size.
    pub t_d: f32,
}

impl Default for Curriculum {
    fn default() -> Self {
        Curriculum {
            d_s: 20.0,
            d_f: 100.0,
            t_d: 1000.0,
        }
    }
}

impl Curriculum {
    /// Half-width of the target square after `episodes_finished` episodes.
    ///
    /// ```
    /// let c = sim::Curriculum::default();
    /// assert_eq!(c.half_width(0), 20.0);
    /// assert!((c.half_width(1_000_000) - 100.0).abs() < 1e-4);
    /// ```
    pub fn half_width(&self, episodes_finished: u64) -> f32 {
        let e = episodes_finished as f32;
        self.d_f - (self.d_f - self.d_s) * libm::expf(-e / self.t_d)
    }

    /// Checks that all three constants are finite, `d_s, d_f >= 0` and `t_d > 0`.
    pub fn validate(&self) -> Result<(), SimError> {
        for (name, value, ok) in [
            ("d_s", self.d_s, self.d_s >= 0.0),
            ("d_f", self.d_f, self.d_f >= 0.0),
            ("t_d", self.t_d, self.t_d > 0.0),
        ] {
            if !(value.is_finite() && ok) {
                return Err(SimError::BadParameter {
                    name,
                    value,
                    why: "must be finite and non-negative (t_d positive)",
                });
            }
        }
        Ok(())
    }
}

/// The rows of the paper's Table 1.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum Preset {
    /// Fixed target, full state.
    Env0,
    /// Fixed target, positions only.
    Env1a,
    /// Fixed target, mean of all swimmers.
    Env1b,
    /// Fixed target, mean of the swimmers not yet absorbed.
    Env1c,
    /// Random target, full state.
    Env2,
    /// Random target, full state and bearing, 4 parallel envs.
    Env2Om,
    /// As `Env2Om` with the target curriculum and 2 parallel envs.
    Env2Omc,
    /// Not in the paper: `Env2Omc` in the realistic world [`World::LAB`].
    Env3,
    /// Not in the paper: `Env2Omc` in the harsh world [`World::HARSH`].
    Env3Harsh,
    /// Not in the paper: the L-shaped channel [`Map::BEND`], `ego-rays`.
    Env4Bend,
    /// Not in the paper: the bifurcating vessel [`Map::FORK`], `ego-rays`.
    Env4Fork,
    /// Not in the paper: the field of posts [`Map::POSTS`], `ego-rays`.
    Env4Posts,
    /// Not in the paper: the serpentine vessel [`Map::MAZE`], `ego-rays`.
    Env4Maze,
}

impl Preset {
    /// Every preset, in the order of Table 1, then the realistic ones, then
    /// the maps.
    pub const ALL: [Preset; 13] = [
        Preset::Env0,
        Preset::Env1a,
        Preset::Env1b,
        Preset::Env1c,
        Preset::Env2,
        Preset::Env2Om,
        Preset::Env2Omc,
        Preset::Env3,
        Preset::Env3Harsh,
        Preset::Env4Bend,
        Preset::Env4Fork,
        Preset::Env4Posts,
        Preset::Env4Maze,
    ];

    /// The name used by the paper and the CLI, e.g. `"env-2-omc"`.
    pub const fn name(self) -> &'static str {
        match self {
            Preset::Env0 => "env-0",
            Preset::Env1a => "env-1a",
            Preset::Env1b => "env-1b",
            Preset::Env1c => "env-1c",
            Preset::Env2 => "env-2",
            Preset::Env2Om => "env-2-om",
            Preset::Env2Omc => "env-2-omc",
            Preset::Env3 => "env-3",
            Preset::Env3Harsh => "env-3-harsh",
            Preset::Env4Bend => "env-4-bend",
            Preset::Env4Fork => "env-4-fork",
            Preset::Env4Posts => "env-4-posts",
            Preset::Env4Maze => "env-4-maze",
        }
    }

    /// Parses a name produced by [`Preset::name`].
    ///
    /// ```
    /// assert_eq!(sim::Preset::from_name("env-1c"), Some(sim::Preset::Env1c));
    /// ```
    pub fn from_name(s: &str) -> Option<Self> {
        Preset::ALL.into_iter().find(|p| p.name() == s)
    }

    /// The observation the policy sees.
    pub const fn encoding(self) -> Encoding {
        match self {
            Preset::Env0 | Preset::Env2 => Encoding::Full,
            Preset::Env1a => Encoding::Positions,
            Preset::Env1b => Encoding::Mean,
            Preset::Env1c => Encoding::MeanFree,
            Preset::Env2Om | Preset::Env2Omc | Preset::Env3 | Preset::Env3Harsh => {
                Encoding::FullBearing
            }
            Preset::Env4Bend | Preset::Env4Fork | Preset::Env4Posts | Preset::Env4Maze => {
                Encoding::EgoRays
            }
        }
    }

    /// Where targets come from (for `env-2-omc`, the curriculum sets the
    /// half-width). For the `env-4-*` maps a random target is drawn from the
    /// map's target region ([`crate::maps`]); the rule then carries the map's
    /// radius range and a half-width of 0, which a map does not use.
    pub const fn target_rule(self) -> TargetRule {
        match self {
            Preset::Env0 | Preset::Env1a | Preset::Env1b | Preset::Env1c => TargetRule::PAPER_FIXED,
            Preset::Env2 | Preset::Env2Om | Preset::Env2Omc | Preset::Env3 | Preset::Env3Harsh => {
                TargetRule::PAPER_RANDOM
            }
            Preset::Env4Bend | Preset::Env4Fork | Preset::Env4Posts | Preset::Env4Maze => {
                let [r_min, r_max] = match self.map() {
                    Some(m) => m.targets.r,
                    None => [5.0, 20.0],
                };
                TargetRule::Random {
                    half_width: 0.0,
                    r_min,
                    r_max,
                }
            }
        }
    }

    /// The map the preset runs in: none (open space) but for the `env-4-*` presets.
    ///
    /// The `env-4-*` presets have no curriculum ([`Preset::curriculum`] is
    /// `None`): each map fixes where the swarm starts and where targets lie, and
    /// a curriculum on the straight distance (`env-2-omc`'s) means nothing
    /// behind walls; one on the path distance is left to the trainer.
    pub const fn map(self) -> Option<Map> {
        match self {
            Preset::Env4Bend => Some(Map::BEND),
            Preset::Env4Fork => Some(Map::FORK),
            Preset::Env4Posts => Some(Map::POSTS),
            Preset::Env4Maze => Some(Map::MAZE),
            Preset::Env0
            | Preset::Env1a
            | Preset::Env1b
            | Preset::Env1c
            | Preset::Env2
            | Preset::Env2Om
            | Preset::Env2Omc
            | Preset::Env3
            | Preset::Env3Harsh => None,
        }
    }

    /// The episode limit `max_steps`: the paper's 500, longer on the maps. A
    /// swimmer covers `v dt = 1` um per step; the paper's 500 steps are 3.5 times
    /// the farthest straight distance of `env-2` (141 um). A map's path bends
    /// and swimmers lose time sliding along walls and waiting for stragglers,
    /// so each map gets 4 to 5 times its shortest path length `L` (um) in steps:
    /// bend `L = 265`: 1200; fork `L = 200`: 1000; posts `L = 190`: 1000;
    /// maze `L = 740`: 3000.
    pub const fn episode_limit(self) -> u32 {
        match self {
            Preset::Env4Bend => 1200,
            Preset::Env4Fork | Preset::Env4Posts => 1000,
            Preset::Env4Maze => 3000,
            Preset::Env0
            | Preset::Env1a
            | Preset::Env1b
            | Preset::Env1c
            | Preset::Env2
            | Preset::Env2Om
            | Preset::Env2Omc
            | Preset::Env3
            | Preset::Env3Harsh => 500,
        }
    }

    /// Parallel environments the paper trained with.
    pub const fn num_envs(self) -> usize {
        match self {
            Preset::Env2Om => 4,
            Preset::Env2Omc | Preset::Env3 | Preset::Env3Harsh => 2,
            Preset::Env4Bend | Preset::Env4Fork | Preset::Env4Posts | Preset::Env4Maze => 2,
            Preset::Env0 | Preset::Env1a | Preset::Env1b | Preset::Env1c | Preset::Env2 => 1,
        }
    }

    /// The target curriculum with SPEC section 3's defaults (`t_d = 1000` for
    /// every swarm size), for `env-2-omc` and `env-3*` only.
    /// [`Preset::curriculum_for`] is the paper's curriculum for a given swarm size.
    pub fn curriculum(self) -> Option<Curriculum> {
        match self {
            Preset::Env2Omc | Preset::Env3 | Preset::Env3Harsh => Some(Curriculum::default()),
            Preset::Env0
            | Preset::Env1a
            | Preset::Env1b
            | Preset::Env1c
            | Preset::Env2
            | Preset::Env2Om
            | Preset::Env4Bend
            | Preset::Env4Fork
            | Preset::Env4Posts
            | Preset::Env4Maze => None,
        }
    }

    /// The world the preset runs in: the paper's ideal one ([`World::OFF`]) for
    /// the paper's presets; see [`crate::world`] for the levels of the others.
    pub const fn world(self) -> World {
        match self {
            Preset::Env3 => World::LAB,
            Preset::Env3Harsh => World::HARSH,
            Preset::Env0
            | Preset::Env1a
            | Preset::Env1b
            | Preset::Env1c
            | Preset::Env2
            | Preset::Env2Om
            | Preset::Env2Omc
            | Preset::Env4Bend
            | Preset::Env4Fork
            | Preset::Env4Posts
            | Preset::Env4Maze => World::OFF,
        }
    }

    /// The target curriculum the paper used with `swimmers` swimmers, for
    /// `env-2-omc` (and `env-3*`, which borrow it): `d_s = 20`, `d_f = 100` um and `t_d = 2000` episodes for
    /// 25 swimmers or more, `t_d = 1000` for fewer. The paper reports `t_d = 1000`
    /// for its 16-swimmer runs and `2000` for its 25-swimmer runs; sizes it did
    /// not train are given the value of the nearest size it did (up to 24: 1000).
    ///
    /// ```
    /// use sim::Preset;
    /// assert_eq!(Preset::Env2Omc.curriculum_for(16).map(|c| c.t_d), Some(1000.0));
    /// assert_eq!(Preset::Env2Omc.curriculum_for(25).map(|c| c.t_d), Some(2000.0));
    /// assert_eq!(Preset::Env2.curriculum_for(25), None);
    /// ```
    pub fn curriculum_for(self, swimmers: usize) -> Option<Curriculum> {
        let t_d = if swimmers >= 25 { 2000.0 } else { 1000.0 };
        self.curriculum().map(|c| Curriculum { t_d, ..c })
    }
}

/// Everything that defines an environment.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct EnvConfig {
    /// Number of swimmers, `1..=MAX_SWIMMERS`.
    pub swimmers: usize,
    /// Physical constants.
    pub params: Params,
    /// Observation encoding.
    pub encoding: Encoding,
    /// Target of each episode.
    pub target: TargetRule,
    /// The realistic world's effects; default all off (the paper's world).
    #[cfg_attr(feature = "serde", serde(default))]
    pub world: World,
    /// Obstacles, bounds, start and target regions ([`crate::maps`]); default
    /// none: the paper's open space, on exactly the paper's code path.
    #[cfg_attr(feature = "serde", serde(default))]
    pub map: Option<Map>,
    /// How a random target's centre is drawn (open space only; a map draws its
    /// own); default per axis, SPEC's reading.
    #[cfg_attr(feature = "serde", serde(default))]
    pub target_sampling: TargetSampling,
}

impl EnvConfig {
    /// The configuration of a preset with `swimmers` swimmers and default physics.
    /// With a curriculum ([`Preset::curriculum_for`]), the half-width starts at
    /// the curriculum's `d(0) = d_s`.
    pub fn preset(preset: Preset, swimmers: usize) -> Self {
        let mut target = preset.target_rule();
        if let (Some(c), TargetRule::Random { half_width, .. }) =
            (preset.curriculum_for(swimmers), &mut target)
        {
            *half_width = c.half_width(0);
        }
        let params = Params {
            max_steps: preset.episode_limit(),
            ..Params::default()
        };
        let mut config = EnvConfig {
            swimmers,
            params,
            encoding: preset.encoding(),
            target,
            world: preset.world(),
            map: None,
            target_sampling: TargetSampling::Square,
        };
        if let Some(m) = preset.map() {
            config.set_map(m);
        }
        config
    }

    /// Length of the observation vector.
    pub fn obs_len(&self) -> usize {
        self.encoding.len(self.swimmers)
    }

    /// Checks swimmer count, physics and target rule.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.swimmers == 0 {
            return Err(SimError::NoSwimmers);
        }
        if self.swimmers > crate::MAX_SWIMMERS {
            return Err(SimError::TooManySwimmers { got: self.swimmers });
        }
        self.params.validate()?;
        // The reset grid spans about ceil(sqrt(N)) * spacing in each direction:
        // found by fuzzing, a larger span put swimmers at infinity.
        let span = self.params.spacing * crate::state::ceil_sqrt(self.swimmers) as f32;
        if !span.is_finite() {
            return Err(SimError::BadParameter {
                name: "spacing",
                value: self.params.spacing,
                why: "the reset grid, spacing * ceil(sqrt(N)), must be finite",
            });
        }
        self.world.validate_with(&self.params)?;
        self.target.validate()?;
        let on_path = matches!(
            self.target_sampling,
            TargetSampling::Path | TargetSampling::Reverse
        );
        if on_path && self.map.is_none() {
            return Err(SimError::BadParameter {
                name: "target_sampling",
                value: f32::NAN,
                why: "`path` and `reverse` (the map curricula) need a map; open space has no vessel to follow",
            });
        }
        if let Some(map) = &self.map {
            map.validate()?;
            // The reset grid at the start box's centre must fit.
            let (cx, cy) = map.start_centre();
            let t = Target {
                x: 0.0,
                y: 0.0,
                r: 1.0,
            };
            let mut s = State::grid(self.swimmers, self.params.spacing, t, |_| 0.0)?;
            crate::maps::shift(&mut s, cx, cy);
            map.check_grid(s.x(), s.y(), cx, cy)?;
        }
        Ok(())
    }
}

/// What [`SwarmEnv::step`] returns, in Gymnasium's names and order.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The observation after the step, in the environment's encoding.
    pub observation: Observation,
    /// Swimmers absorbed by the target in this step.
    pub reward: u32,
    /// Every swimmer is absorbed, or the swarm's mean is farther than
    /// [`Params::max_distance`] from the target centre.
    pub terminated: bool,
    /// [`Params::max_steps`] steps are done and the episode did not terminate.
    pub truncated: bool,
}

/// One environment with Gymnasium's API: `reset(seed)` returns the first
/// [`Observation`], `step(theta_m)` a [`Step`].
///
/// Each reset lays the swimmers on the grid, draws their orientations and the
/// target from the environment's own RNG; `reset(Some(seed))` reseeds it first,
/// `reset(None)` continues its stream (as Gymnasium's vector environments do
/// after the first seeded reset).
///
/// For callers that encode into their own buffer (the trainer steps millions of
/// times and normalises in place), [`SwarmEnv::step_state`] steps without
/// building an observation and [`SwarmEnv::observe`] writes one into a slice;
/// `step` is exactly `step_state` followed by the observation of the new state.
///
/// ```
/// use sim::{EnvConfig, Preset, SwarmEnv};
/// let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2, 9)).unwrap();
/// let mut obs = env.reset(Some(3)).unwrap();
/// loop {
///     // A policy maps `obs` to an angle; this one steers at the target's x side.
///     let theta_m = if obs[obs.len() - 3] > 0.0 { 0.0 } else { 3.0 };
///     let step = env.step(theta_m).unwrap();
///     if step.terminated || step.truncated {
///         break;
///     }
///     obs = step.observation;
/// }
/// assert!(env.step(0.0).is_err()); // reset first
/// ```
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(from = "SwarmEnvFields"))]
pub struct SwarmEnv {
    config: EnvConfig,
    state: State,
    rng: EpisodeRng,
    /// True between a reset and the end of its episode.
    running: bool,
    /// The realistic world of this episode (ideal unless `config.world` is on).
    world: WorldState,
    /// The cells reachable from the map's start (none without a map).
    #[cfg_attr(feature = "serde", serde(default))]
    reach: Option<Reach>,
    /// The map and its grid for the `ego-path` frame and the planner, built
    /// once (none without a map). Not serialized: deserialization builds it
    /// again ([`SwarmEnvFields`]).
    #[cfg_attr(feature = "serde", serde(skip))]
    nav: Option<crate::nav::Navigator>,
}

/// What a [`SwarmEnv`] serializes, in its order: every field but the
/// navigator. Read back, the environment builds its navigator again, with the
/// distances to the episode's target once there has been a reset, as
/// [`SwarmEnv::reset`] leaves it; without this a resumed run would build the
/// map's grid for every observation.
#[cfg(feature = "serde")]
#[derive(serde::Deserialize)]
#[serde(rename = "SwarmEnv")]
struct SwarmEnvFields {
    config: EnvConfig,
    state: State,
    rng: EpisodeRng,
    running: bool,
    world: WorldState,
    #[serde(default)]
    reach: Option<Reach>,
}

#[cfg(feature = "serde")]
impl From<SwarmEnvFields> for SwarmEnv {
    fn from(f: SwarmEnvFields) -> SwarmEnv {
        let reset_before = f.running || f.state.steps > 0;
        let nav = f.config.map.as_ref().map(|m| {
            let mut nav = crate::nav::Navigator::new(m);
            if reset_before {
                nav.set_target(&f.state.target);
            }
            nav
        });
        SwarmEnv {
            config: f.config,
            state: f.state,
            rng: f.rng,
            running: f.running,
            world: f.world,
            reach: f.reach,
            nav,
        }
    }
}

impl SwarmEnv {
    /// A new environment; call [`SwarmEnv::reset`] before stepping it.
    pub fn new(config: EnvConfig) -> Result<Self, SimError> {
        config.validate()?;
        let target = match config.target {
            TargetRule::Fixed(t) => t,
            TargetRule::Random { r_max, .. } => Target {
                x: 0.0,
                y: 0.0,
                r: r_max,
            },
        };
        let state = State::grid(config.swimmers, config.params.spacing, target, |_| 0.0)?;
        Ok(SwarmEnv {
            config,
            state,
            rng: EpisodeRng::seed_from_u64(0),
            running: false,
            world: WorldState::off(),
            reach: match &config.map {
                Some(m) => Some(Reach::new(m)?),
                None => None,
            },
            nav: config.map.as_ref().map(crate::nav::Navigator::new),
        })
    }

    /// Starts an episode and returns its first observation. On error nothing
    /// changes.
    pub fn reset(&mut self, seed: Option<u64>) -> Result<Observation, SimError> {
        let mut rng = match seed {
            Some(s) => EpisodeRng::seed_from_u64(s),
            None => self.rng.clone(),
        };
        let cfg = &self.config;
        let placeholder = Target {
            x: 0.0,
            y: 0.0,
            r: 1.0,
        };
        let mut state = State::grid(cfg.swimmers, cfg.params.spacing, placeholder, |_| {
            angle::wrap(rng::uniform(&mut rng, -PI, PI))
        })?;
        if let (Some(map), Some(reach)) = (&cfg.map, &self.reach) {
            match (cfg.target_sampling, cfg.target) {
                (TargetSampling::Reverse, TargetRule::Random { half_width, .. }) => {
                    crate::maps::place_start_along(map, reach, half_width, &mut rng, &mut state)?
                }
                _ => crate::maps::place_start(map, reach, &mut rng, &mut state)?,
            }
        }
        state.target = match cfg.target {
            TargetRule::Fixed(t) => {
                let inside = state
                    .x()
                    .iter()
                    .zip(state.y())
                    .position(|(&x, &y)| t.contains(x, y));
                if let Some(i) = inside {
                    return Err(SimError::TargetContainsSwimmer(i));
                }
                t
            }
            TargetRule::Random {
                half_width,
                r_min,
                r_max,
            } => match (&cfg.map, &self.reach) {
                (Some(map), Some(reach)) => match cfg.target_sampling {
                    TargetSampling::Path => {
                        crate::maps::draw_target_along(map, reach, half_width, &mut rng, &state)?
                    }
                    _ => crate::maps::draw_target(map, reach, &mut rng, &state)?,
                },
                _ => draw_target(
                    &mut rng,
                    &state,
                    cfg.target_sampling,
                    half_width,
                    r_min,
                    r_max,
                )?,
            },
        };
        // A grid state always encodes (it has swimmers and equal-length columns),
        // so nothing below fails once the world is reset.
        self.encoded(&state.view())?;
        self.world.reset(&self.config.world, seed, &state);
        let first = self.encoded(&self.world.camera_view(&state))?;
        // The distances to this episode's target, kept for every step's aim.
        if let Some(nav) = &mut self.nav {
            nav.set_target(&state.target);
        }
        self.state = state;
        self.rng = rng;
        self.running = true;
        Ok(first)
    }

    /// One step with field angle `theta_m` (rad, any finite value): the
    /// observation after it, the reward and the end flags. After the episode
    /// ends, reset first. On error nothing changes.
    pub fn step(&mut self, theta_m: f32) -> Result<Step, SimError> {
        // The only ways the encoding can fail (no swimmer, slices of different
        // lengths: a deserialized state) are checked before the state moves.
        self.state.view().len()?;
        let StepResult {
            reward,
            terminated,
            truncated,
        } = self.step_state(theta_m)?;
        Ok(Step {
            observation: self.observation()?,
            reward,
            terminated,
            truncated,
        })
    }

    /// [`SwarmEnv::step`] without building the observation: reward and end flags
    /// only. For callers that read the observation with [`SwarmEnv::observe`]
    /// into their own buffer. On error nothing changes.
    pub fn step_state(&mut self, theta_m: f32) -> Result<StepResult, SimError> {
        if !self.running {
            return Err(SimError::EpisodeOver);
        }
        let (params, state) = (&self.config.params, &mut self.state);
        let result = match &self.config.map {
            None => self.world.step(state, params, theta_m)?,
            Some(map) => {
                // Ideal moves are `v dt` long: one broad phase for the step.
                // Noisy ones have no bound: every obstacle is tested.
                let reach = if self.world.conditions().moves_ideally() {
                    map.reach(params)
                } else {
                    f32::INFINITY
                };
                let broad = map.broad(reach);
                let dt = params.dt;
                self.world
                    .step_with(state, params, theta_m, |x0, y0, x1, y1| {
                        map.carry(&broad, dt, x0, y0, x1, y1)
                    })?
            }
        };
        self.running = !(result.terminated || result.truncated);
        Ok(result)
    }

    /// The observation of what the camera shows ([`SwarmEnv::camera_view`]), in
    /// the configured encoding.
    pub fn observation(&self) -> Result<Observation, SimError> {
        self.encoded(&self.camera_view())
    }

    /// The configured observation of `view` in this environment's map.
    fn encoded(&self, view: &crate::obs::SwarmView<'_>) -> Result<Observation, SimError> {
        let enc = self.config.encoding;
        Ok(match &self.nav {
            Some(nav) => Observation::encode_nav(enc, view, Some(nav))?,
            None => Observation::encode_in(enc, view, self.config.map.as_ref())?,
        })
    }

    /// Encodes `view` into `out` with this environment's encoding and map.
    fn encode_into(
        &self,
        view: &crate::obs::SwarmView<'_>,
        out: &mut [f32],
    ) -> Result<usize, crate::obs::ObsError> {
        let enc = self.config.encoding;
        match &self.nav {
            Some(nav) => crate::obs::encode_nav(enc, view, Some(nav), out),
            None => crate::obs::encode_in(enc, view, self.config.map.as_ref(), out),
        }
    }

    /// The map and its grid (built once), `None` without a map. Pass it to
    /// [`crate::obs::field_angle_nav`] to turn an `ego-path` policy's action into
    /// `theta_m`, or to a controller.
    pub fn navigator(&self) -> Option<&crate::nav::Navigator> {
        self.nav.as_ref()
    }

    /// `theta_m` for the policy's action `a` (clipped to `[-pi, pi]`) in the
    /// frame of this environment's encoding, for the swarm in `view` (what the
    /// policy saw): [`crate::obs::field_angle_nav`] with this environment's map.
    pub fn field_angle(&self, view: &crate::obs::SwarmView<'_>, a: f32) -> f32 {
        let enc = self.config.encoding;
        match &self.nav {
            Some(nav) => crate::obs::field_angle_nav(enc, view, Some(nav), a),
            None => crate::obs::field_angle_in(enc, view, self.config.map.as_ref(), a),
        }
    }

    /// Writes the configured observation of what the camera shows
    /// ([`SwarmEnv::camera_view`]) into `out`; returns its length.
    pub fn observe(&self, out: &mut [f32]) -> Result<usize, SimError> {
        Ok(self.encode_into(&self.camera_view(), out)?)
    }

    /// What the camera shows: the swarm `L` steps late with tracking noise
    /// ([`crate::world`]), the true state's view when the camera is ideal. A
    /// policy or the baseline must act on this, not on [`SwarmEnv::state`].
    pub fn camera_view(&self) -> crate::obs::SwarmView<'_> {
        self.world.camera_view(&self.state)
    }

    /// This episode's world: its drawn levels, speeds and camera.
    pub fn world(&self) -> &WorldState {
        &self.world
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.state
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// Sets the number of swimmers from the next reset on (a swarm size drawn per
    /// episode). The configuration with `swimmers` must validate (1 to
    /// [`crate::MAX_SWIMMERS`], a grid that fits the map); on error nothing changes.
    /// The current episode is over: reset before stepping again.
    ///
    /// ```
    /// use sim::{EnvConfig, Preset, SwarmEnv};
    /// let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2, 4)).unwrap();
    /// env.set_swimmers(9).unwrap();
    /// env.reset(Some(1)).unwrap();
    /// assert_eq!(env.state().len(), 9);
    /// assert!(env.set_swimmers(0).is_err() && env.set_swimmers(65).is_err());
    /// ```
    pub fn set_swimmers(&mut self, swimmers: usize) -> Result<(), SimError> {
        let mut config = self.config;
        config.swimmers = swimmers;
        config.validate()?;
        self.config = config;
        self.running = false;
        Ok(())
    }

    /// Sets the half-width of the random target square from the next reset on
    /// (the curriculum's `d(e)`). An error for a fixed target or a bad value.
    pub fn set_target_half_width(&mut self, d: f32) -> Result<(), SimError> {
        match &mut self.config.target {
            TargetRule::Random { half_width, .. } => {
                if !half_width_ok(d) {
                    return Err(SimError::BadParameter {
                        name: "half_width",
                        value: d,
                        why: HALF_WIDTH_RULE,
                    });
                }
                *half_width = d;
                Ok(())
            }
            TargetRule::Fixed(_) => Err(SimError::BadParameter {
                name: "half_width",
                value: d,
                why: "this environment's target is fixed",
            }),
        }
    }
}

/// Why a half-width was refused.
const HALF_WIDTH_RULE: &str = "must be non-negative and at most f32::MAX / 2";

/// A half-width the target draw can use: the draw spans `2 * half_width`,
/// which must stay finite (found by fuzzing: a larger one drew an infinite
/// target centre).
fn half_width_ok(d: f32) -> bool {
    d >= 0.0 && (2.0 * d).is_finite()
}

fn draw_target(
    rng: &mut EpisodeRng,
    state: &State,
    sampling: TargetSampling,
    half_width: f32,
    r_min: f32,
    r_max: f32,
) -> Result<Target, SimError> {
    for _ in 0..MAX_TARGET_DRAWS {
        let (x, y) = sampling.centre(rng, half_width);
        let r = rng::uniform(rng, r_min, r_max);
        let t = Target { x, y, r };
        if !state
            .x()
            .iter()
            .zip(state.y())
            .any(|(&sx, &sy)| t.contains(sx, sy))
        {
            return Ok(t);
        }
    }
    Err(SimError::TargetUnplaceable(MAX_TARGET_DRAWS))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curriculum_schedule() {
        let c = Curriculum::default();
        assert_eq!(c.half_width(0), 20.0);
        let at_td = 100.0 - 80.0 * libm::expf(-1.0);
        assert_eq!(c.half_width(1000), at_td);
        assert!((at_td - (100.0 - 80.0 / core::f32::consts::E)).abs() < 1e-4);
        assert!((c.half_width(100_000) - 100.0).abs() < 1e-5);
        let c = Curriculum {
            d_s: 10.0,
            d_f: 50.0,
            t_d: 2000.0,
        };
        assert!((c.half_width(2000) - (50.0 - 40.0 / core::f32::consts::E)).abs() < 1e-4);
        assert!(Curriculum { t_d: 0.0, ..c }.validate().is_err());
    }

    #[test]
    fn curriculum_for_follows_the_paper() {
        for (n, t_d) in [
            (1, 1000.0),
            (4, 1000.0),
            (16, 1000.0),
            (24, 1000.0),
            (25, 2000.0),
            (64, 2000.0),
        ] {
            let c = Preset::Env2Omc.curriculum_for(n).unwrap();
            assert_eq!((c.d_s, c.d_f, c.t_d), (20.0, 100.0, t_d), "{n} swimmers");
            assert!(c.validate().is_ok());
        }
        for p in Preset::ALL {
            let expected = p.curriculum().map(|c| Curriculum { t_d: 2000.0, ..c });
            assert_eq!(p.curriculum_for(25), expected, "{}", p.name());
        }
        for p in [
            Preset::Env0,
            Preset::Env1a,
            Preset::Env1b,
            Preset::Env1c,
            Preset::Env2,
            Preset::Env2Om,
        ] {
            assert_eq!(p.curriculum(), None);
        }
        // Only t_d differs, and the first half-width d(0) = d_s does not depend on it.
        assert_eq!(
            EnvConfig::preset(Preset::Env2Omc, 16).target,
            EnvConfig::preset(Preset::Env2Omc, 25).target
        );
    }

    #[test]
    fn step_returns_what_observe_writes() {
        for p in Preset::ALL {
            let mut env = SwarmEnv::new(EnvConfig::preset(p, 9)).unwrap();
            let mut buf = [0.0f32; crate::MAX_OBS];
            let first = env.reset(Some(4)).unwrap();
            let len = env.observe(&mut buf).unwrap();
            assert_eq!(first.as_slice(), &buf[..len]);
            assert_eq!(first.len(), env.config().obs_len());
            let mut twin = env.clone();
            for k in 0..600 {
                let theta_m = (k % 7) as f32 - 3.0;
                let step = env.step(theta_m).unwrap();
                let state_only = twin.step_state(theta_m).unwrap();
                assert_eq!(env, twin);
                assert_eq!(
                    (step.reward, step.terminated, step.truncated),
                    (
                        state_only.reward,
                        state_only.terminated,
                        state_only.truncated
                    )
                );
                let len = env.observe(&mut buf).unwrap();
                assert_eq!(step.observation.as_slice(), &buf[..len], "{}", p.name());
                assert_eq!(step.observation, env.observation().unwrap());
                if step.terminated || step.truncated {
                    break;
                }
            }
        }
    }

    #[test]
    fn presets_match_table_1() {
        assert_eq!(Preset::ALL.len(), 13);
        for p in Preset::ALL {
            assert_eq!(Preset::from_name(p.name()), Some(p));
        }
        assert_eq!(EnvConfig::preset(Preset::Env0, 16).obs_len(), 51);
        assert_eq!(EnvConfig::preset(Preset::Env1a, 9).obs_len(), 21);
        assert_eq!(EnvConfig::preset(Preset::Env1b, 16).obs_len(), 6);
        assert_eq!(EnvConfig::preset(Preset::Env2Om, 16).obs_len(), 52);
        assert_eq!(Preset::Env2Om.num_envs(), 4);
        assert_eq!(Preset::Env2Omc.num_envs(), 2);
        let TargetRule::Random { half_width, .. } = EnvConfig::preset(Preset::Env2Omc, 25).target
        else {
            panic!("env-2-omc has a random target")
        };
        assert_eq!(half_width, 20.0);
        assert_eq!(Preset::Env1c.target_rule(), TargetRule::PAPER_FIXED);
    }

    #[test]
    fn reset_draws_targets_without_swimmers_inside() {
        let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2Omc, 25)).unwrap();
        env.reset(Some(1)).unwrap();
        for _ in 0..200 {
            env.reset(None).unwrap();
            let s = env.state();
            let t = s.target;
            assert!(t.x.abs() <= 20.0 && t.y.abs() <= 20.0 && (5.0..=20.0).contains(&t.r));
            assert!(!s.x().iter().zip(s.y()).any(|(&x, &y)| t.contains(x, y)));
            assert!(s
                .phi()
                .iter()
                .all(|&p| p > -core::f32::consts::PI && p <= core::f32::consts::PI));
        }
    }

    #[test]
    fn reset_reports_impossible_targets() {
        let mut cfg = EnvConfig::preset(Preset::Env2, 4);
        cfg.target = TargetRule::Random {
            half_width: 0.0,
            r_min: 5.0,
            r_max: 6.0,
        };
        let mut env = SwarmEnv::new(cfg).unwrap();
        assert_eq!(
            env.reset(Some(0)),
            Err(SimError::TargetUnplaceable(MAX_TARGET_DRAWS))
        );
        cfg.target = TargetRule::Fixed(Target {
            x: 0.0,
            y: 0.0,
            r: 50.0,
        });
        let mut env = SwarmEnv::new(cfg).unwrap();
        assert_eq!(env.reset(Some(0)), Err(SimError::TargetContainsSwimmer(0)));
        assert_eq!(env.step(0.0), Err(SimError::EpisodeOver));
    }

    #[test]
    fn same_seed_same_episode_and_stream_continues() {
        let cfg = EnvConfig::preset(Preset::Env2, 9);
        let (mut a, mut b) = (SwarmEnv::new(cfg).unwrap(), SwarmEnv::new(cfg).unwrap());
        a.reset(Some(5)).unwrap();
        b.reset(Some(5)).unwrap();
        assert_eq!(a.state(), b.state());
        a.reset(None).unwrap();
        assert_ne!(a.state(), b.state());
        b.reset(Some(6)).unwrap();
        assert_ne!(a.state(), b.state());
    }

    #[test]
    fn step_after_end_is_an_error() {
        let mut cfg = EnvConfig::preset(Preset::Env0, 4);
        cfg.params.max_steps = 2;
        let mut env = SwarmEnv::new(cfg).unwrap();
        assert_eq!(env.step(0.0), Err(SimError::EpisodeOver));
        env.reset(Some(0)).unwrap();
        env.step(0.0).unwrap();
        assert!(env.step(0.0).unwrap().truncated);
        assert_eq!(env.step(0.0), Err(SimError::EpisodeOver));
    }

    #[test]
    fn bad_configs_are_rejected() {
        let mut cfg = EnvConfig::preset(Preset::Env0, 0);
        assert_eq!(SwarmEnv::new(cfg).unwrap_err(), SimError::NoSwimmers);
        cfg.swimmers = 4;
        cfg.target = TargetRule::Fixed(Target {
            x: 0.0,
            y: 0.0,
            r: -2.0,
        });
        assert_eq!(SwarmEnv::new(cfg).unwrap_err(), SimError::BadRadius(-2.0));
        let mut huge_grid = EnvConfig::preset(Preset::Env0, 16);
        huge_grid.params.spacing = 1.0e38;
        assert!(matches!(
            SwarmEnv::new(huge_grid),
            Err(SimError::BadParameter {
                name: "spacing",
                ..
            })
        ));
        let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env0, 4)).unwrap();
        assert!(env.set_target_half_width(50.0).is_err());
        let mut env = SwarmEnv::new(EnvConfig::preset(Preset::Env2, 4)).unwrap();
        assert!(env.set_target_half_width(f32::NAN).is_err());
        // Finite but so large that the drawing square's width overflows.
        assert!(env.set_target_half_width(f32::MAX).is_err());
        let before = env.clone();
        assert!(env.set_target_half_width(-1.0).is_err());
        assert_eq!(env, before);
        let mut wide = EnvConfig::preset(Preset::Env2, 4);
        wide.target = TargetRule::Random {
            half_width: 3.0e38,
            r_min: 5.0,
            r_max: 20.0,
        };
        assert!(matches!(
            SwarmEnv::new(wide),
            Err(SimError::BadParameter {
                name: "half_width",
                ..
            })
        ));
        assert!(env.set_target_half_width(50.0).is_ok());
    }

    extern crate std;

    /// Centres of the first targets of `episodes` resets under `sampling` with bound
    /// `w`: one swimmer (at the origin) and radius 0.01, so that a redraw (a target
    /// over the swimmer) is rare enough not to bias the distribution.
    fn centres(sampling: TargetSampling, w: f32, episodes: u64) -> std::vec::Vec<(f32, f32)> {
        let mut cfg = EnvConfig::preset(Preset::Env2, 1);
        cfg.target = TargetRule::Random {
            half_width: w,
            r_min: 0.01,
            r_max: 0.01,
        };
        cfg.target_sampling = sampling;
        let mut env = SwarmEnv::new(cfg).unwrap();
        env.set_target_half_width(w).unwrap();
        (0..episodes)
            .map(|s| {
                env.reset(Some(s)).unwrap();
                (env.state().target.x, env.state().target.y)
            })
            .collect()
    }

    #[test]
    fn target_sampling_rules_draw_where_they_say() {
        let n = 4000;
        let w = 100.0;
        use std::vec::Vec;
        let dist =
            |c: &[(f32, f32)]| -> Vec<f32> { c.iter().map(|&(x, y)| libm::hypotf(x, y)).collect() };
        let mean = |v: &[f32]| v.iter().map(|&d| d as f64).sum::<f64>() / v.len() as f64;
        // Square: inside the square, and some corners beyond the radius w.
        let sq = centres(TargetSampling::Square, w, n);
        assert!(sq.iter().all(|&(x, y)| x.abs() <= w && y.abs() <= w));
        assert!(dist(&sq).iter().any(|&d| d > w * 1.2));
        // Disc: within the radius; uniform over the area, so the mean distance is
        // 2w/3 and a quarter of the centres lie within w/2. Standard error of the
        // mean about 0.4 um for 4000 draws; the bounds are 5 of them.
        let disc = dist(&centres(TargetSampling::Disc, w, n));
        assert!(disc.iter().all(|&d| d <= w * (1.0 + 1e-6)));
        assert!(
            (mean(&disc) - 2.0 * w as f64 / 3.0).abs() < 2.0,
            "{}",
            mean(&disc)
        );
        let inner = disc.iter().filter(|&&d| d < w / 2.0).count() as f64 / n as f64;
        assert!((inner - 0.25).abs() < 0.035, "{inner}");
        // Distance: d ~ U(0, w): mean w/2, half within w/2.
        let d = dist(&centres(TargetSampling::Distance, w, n));
        assert!(d.iter().all(|&x| x <= w * (1.0 + 1e-6)));
        assert!((mean(&d) - w as f64 / 2.0).abs() < 2.5, "{}", mean(&d));
        let inner = d.iter().filter(|&&x| x < w / 2.0).count() as f64 / n as f64;
        assert!((inner - 0.5).abs() < 0.04, "{inner}");
        // Directions cover every quadrant about equally.
        for c in [
            centres(TargetSampling::Disc, w, n),
            centres(TargetSampling::Distance, w, n),
        ] {
            for q in 0..4 {
                let k = c
                    .iter()
                    .filter(|&&(x, y)| (x >= 0.0) == (q % 2 == 0) && (y >= 0.0) == (q < 2))
                    .count() as f64;
                assert!((k / n as f64 - 0.25).abs() < 0.035, "quadrant {q}: {k}");
            }
        }
    }

    #[test]
    fn square_sampling_is_the_default_and_the_old_draw() {
        let cfg = EnvConfig::preset(Preset::Env2, 9);
        assert_eq!(cfg.target_sampling, TargetSampling::Square);
        // The centre is x then y, each U(-w, w) from the episode's stream after the
        // orientations, exactly as before the option existed.
        let mut env = SwarmEnv::new(cfg).unwrap();
        env.reset(Some(7)).unwrap();
        let mut rng = EpisodeRng::seed_from_u64(7);
        for _ in 0..9 {
            rng::uniform(&mut rng, -PI, PI);
        }
        let x = rng::uniform(&mut rng, -100.0, 100.0);
        let y = rng::uniform(&mut rng, -100.0, 100.0);
        let r = rng::uniform(&mut rng, 5.0, 20.0);
        let t = env.state().target;
        // The first draw may have been rejected (a swimmer inside); seed 7 is not.
        assert_eq!((t.x, t.y, t.r), (x, y, r));
        assert_eq!(
            TargetSampling::ALL.map(TargetSampling::name),
            ["square", "disc", "distance"]
        );
    }
}
