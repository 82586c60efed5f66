//! The options of a run's environments, each declared once with its default and doc,
//! and the one function that turns them and a preset into a `sim::EnvConfig`.
//!
//! Why here and not in `sim`: `sim` is `no_std` and has no command line, so the
//! trainer-side types below wrap its presets and encodings for clap ([`PresetName`],
//! [`EncodingName`]) and mirror [`sim::Params`] ([`PhysicsOptions`], whose defaults come
//! from `sim::Params::default()`), and [`WorldOptions`] sets each effect of the realistic
//! world ([`sim::World`]) on any preset, fixed or drawn per episode. The same values
//! configure `trainer train` and every run of `trainer table`.

use crate::algo::config::{ActionRange, ObsNorm, ShapingMetric};
use clap::{Args, ValueEnum};
use serde::{Deserialize, Serialize};
use sim::obs::Encoding;
use sim::world::{Drift, Latency, Level};
use sim::{
    Curriculum, EnvConfig, Map, Params, Preset, SimError, Target, TargetRule, TargetSampling, World,
};

/// Parses a finite `f32` (clap accepts `NaN` and `inf` otherwise).
pub fn finite_f32(s: &str) -> Result<f32, String> {
    let v: f32 = s.trim().parse().map_err(|e| format!("not a number: {e}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be a finite number, got {s}"))
    }
}

/// Parses a finite `f64`.
pub fn finite_f64(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|e| format!("not a number: {e}"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be a finite number, got {s}"))
    }
}

/// Reads a map file (JSON, the format of `sim::maps`) and checks it
/// ([`sim::Map::validate`]: finite numbers, ordered boxes, a start clear of every
/// obstacle, a reachable target box); the error names the file and what is wrong.
pub fn map_file(path: &str) -> Result<Map, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    let map: Map =
        serde_json::from_str(&text).map_err(|e| format!("{path} is not a map file: {e}"))?;
    map.validate().map_err(|e| format!("{path}: {e}"))?;
    Ok(map)
}

/// A row of the paper's Table 1 ([`sim::Preset`]), as the command line and the run
/// files spell it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, ValueEnum, Serialize, Deserialize)]
pub enum PresetName {
    /// Fixed target, full state.
    #[default]
    #[value(name = "env-0")]
    #[serde(rename = "env-0")]
    Env0,
    /// Fixed target, positions only.
    #[value(name = "env-1a")]
    #[serde(rename = "env-1a")]
    Env1a,
    /// Fixed target, mean of all swimmers.
    #[value(name = "env-1b")]
    #[serde(rename = "env-1b")]
    Env1b,
    /// Fixed target, mean of the swimmers not yet absorbed.
    #[value(name = "env-1c")]
    #[serde(rename = "env-1c")]
    Env1c,
    /// Random target, full state.
    #[value(name = "env-2")]
    #[serde(rename = "env-2")]
    Env2,
    /// Random target, full state and bearing, 4 parallel envs.
    #[value(name = "env-2-om")]
    #[serde(rename = "env-2-om")]
    Env2Om,
    /// As env-2-om with the target curriculum and 2 parallel envs.
    #[value(name = "env-2-omc")]
    #[serde(rename = "env-2-omc")]
    Env2Omc,
    /// env-2-omc in the realistic world at lab levels (thermal noise, speed spread,
    /// random drift, a noisy camera one step late; `sim::World::LAB`).
    #[value(name = "env-3")]
    #[serde(rename = "env-3")]
    Env3,
    /// env-3 at levels where the classical baseline breaks (`sim::World::HARSH`).
    #[value(name = "env-3-harsh")]
    #[serde(rename = "env-3-harsh")]
    Env3Harsh,
    /// A channel with a bend (`sim::Map::BEND`), ego-rays, random start and target.
    #[value(name = "env-4-bend")]
    #[serde(rename = "env-4-bend")]
    Env4Bend,
    /// A bifurcating vessel, the target in one branch (`sim::Map::FORK`).
    #[value(name = "env-4-fork")]
    #[serde(rename = "env-4-fork")]
    Env4Fork,
    /// A field of 20 circular posts (`sim::Map::POSTS`).
    #[value(name = "env-4-posts")]
    #[serde(rename = "env-4-posts")]
    Env4Posts,
    /// A vessel maze (`sim::Map::MAZE`).
    #[value(name = "env-4-maze")]
    #[serde(rename = "env-4-maze")]
    Env4Maze,
}

impl PresetName {
    /// The `sim` preset.
    pub const fn preset(self) -> Preset {
        match self {
            PresetName::Env0 => Preset::Env0,
            PresetName::Env1a => Preset::Env1a,
            PresetName::Env1b => Preset::Env1b,
            PresetName::Env1c => Preset::Env1c,
            PresetName::Env2 => Preset::Env2,
            PresetName::Env2Om => Preset::Env2Om,
            PresetName::Env2Omc => Preset::Env2Omc,
            PresetName::Env3 => Preset::Env3,
            PresetName::Env3Harsh => Preset::Env3Harsh,
            PresetName::Env4Bend => Preset::Env4Bend,
            PresetName::Env4Fork => Preset::Env4Fork,
            PresetName::Env4Posts => Preset::Env4Posts,
            PresetName::Env4Maze => Preset::Env4Maze,
        }
    }

    /// The name, e.g. `"env-2-omc"` ([`sim::Preset::name`]).
    pub const fn name(self) -> &'static str {
        self.preset().name()
    }
}

impl From<Preset> for PresetName {
    fn from(p: Preset) -> Self {
        match p {
            Preset::Env0 => PresetName::Env0,
            Preset::Env1a => PresetName::Env1a,
            Preset::Env1b => PresetName::Env1b,
            Preset::Env1c => PresetName::Env1c,
            Preset::Env2 => PresetName::Env2,
            Preset::Env2Om => PresetName::Env2Om,
            Preset::Env2Omc => PresetName::Env2Omc,
            Preset::Env3 => PresetName::Env3,
            Preset::Env3Harsh => PresetName::Env3Harsh,
            Preset::Env4Bend => PresetName::Env4Bend,
            Preset::Env4Fork => PresetName::Env4Fork,
            Preset::Env4Posts => PresetName::Env4Posts,
            Preset::Env4Maze => PresetName::Env4Maze,
        }
    }
}

impl std::fmt::Display for PresetName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An observation encoding ([`sim::obs::Encoding`]) on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[value(rename_all = "kebab-case")]
#[serde(rename_all = "kebab-case")]
pub enum EncodingName {
    /// Positions, orientations and the target.
    Full,
    /// Positions and the target.
    Positions,
    /// Mean position and circular mean orientation of all swimmers, and the target.
    Mean,
    /// The same over the swimmers not yet absorbed.
    MeanFree,
    /// full, then the bearing from the swarm's mean to the target.
    FullBearing,
    /// Target-relative positions and absorbed flags (ours).
    Relative,
    /// relative, turned so that the target lies along +x, with the action read as an
    /// angle from that bearing (ours).
    Ego,
    /// ego, then distances to the walls along 8 rays from the frame's origin swimmer
    /// (obstacle maps; ours).
    EgoRays,
    /// ego with the swimmers' rows sorted: free ones nearest to the target first, then
    /// the absorbed (ours).
    EgoSorted,
    /// ego-rays in the frame of the map planner's path: the origin swimmer is the one
    /// nearest to the target along the vessel, the frame points at its next waypoint
    /// (obstacle maps; ours).
    EgoPath,
    /// ego-path with the waypoint's sight lines drawn from the origin swimmer lifted
    /// 2 um off the walls it touches, so that the frame does not flip at a wall's end
    /// as the swimmer touches the wall and leaves it (obstacle maps; ours).
    EgoPathLift,
    /// ego-path with the swimmers' rows sorted: free ones nearest to the frame's origin
    /// swimmer first, then the absorbed (obstacle maps; ours).
    EgoPathSorted,
}

impl From<EncodingName> for Encoding {
    fn from(e: EncodingName) -> Encoding {
        match e {
            EncodingName::Full => Encoding::Full,
            EncodingName::Positions => Encoding::Positions,
            EncodingName::Mean => Encoding::Mean,
            EncodingName::MeanFree => Encoding::MeanFree,
            EncodingName::FullBearing => Encoding::FullBearing,
            EncodingName::Relative => Encoding::Relative,
            EncodingName::Ego => Encoding::Ego,
            EncodingName::EgoRays => Encoding::EgoRays,
            EncodingName::EgoSorted => Encoding::EgoSorted,
            EncodingName::EgoPath => Encoding::EgoPath,
            EncodingName::EgoPathLift => Encoding::EgoPathLift,
            EncodingName::EgoPathSorted => Encoding::EgoPathSorted,
        }
    }
}

/// The physical constants of [`sim::Params`]; the defaults are the paper's, from
/// `sim::Params::default()`, and the episode limits, unset, the preset's.
#[derive(Debug, Clone, Copy, PartialEq, Args, Serialize, Deserialize)]
#[command(next_help_heading = "Physics")]
pub struct PhysicsOptions {
    /// Grid spacing of the swimmers at reset (um).
    #[arg(long, value_parser = finite_f32, default_value_t = Params::default().spacing)]
    pub spacing: f32,
    /// Swimming speed v (um/s).
    #[arg(long, value_parser = finite_f32, default_value_t = Params::default().speed)]
    pub speed: f32,
    /// Time step dt (s).
    #[arg(long, value_parser = finite_f32, default_value_t = Params::default().dt)]
    pub dt: f32,
    /// Hydrodynamic coefficient in rho_i = min(cap, sum c / r_ij^2) (um^2).
    #[arg(long, value_parser = finite_f32, default_value_t = Params::default().hyd_coeff)]
    pub hyd_coeff: f32,
    /// Cap of the hydrodynamic weight rho_i.
    #[arg(long, value_parser = finite_f32, default_value_t = Params::default().rho_cap)]
    pub rho_cap: f32,
    /// Terminate when the swarm's mean is farther than this from the target (um) [default:
    /// the preset's: 200; on a map its diagonal + 1, so that only delivery or the limit ends
    /// an episode].
    #[arg(long, value_parser = finite_f32)]
    pub max_distance: Option<f32>,
    /// Truncate episodes after this many steps [default: the preset's: 500; env-4-* maps
    /// longer (`sim::Preset::episode_limit`)].
    #[arg(long)]
    pub max_steps: Option<u32>,
}

impl Default for PhysicsOptions {
    fn default() -> Self {
        // The paper's constants; the episode limits unset (the preset's).
        let p = Params::default();
        PhysicsOptions {
            spacing: p.spacing,
            speed: p.speed,
            dt: p.dt,
            hyd_coeff: p.hyd_coeff,
            rho_cap: p.rho_cap,
            max_distance: None,
            max_steps: None,
        }
    }
}

impl From<Params> for PhysicsOptions {
    fn from(p: Params) -> Self {
        let Params {
            spacing,
            speed,
            dt,
            hyd_coeff,
            rho_cap,
            max_distance,
            max_steps,
        } = p;
        PhysicsOptions {
            spacing,
            speed,
            dt,
            hyd_coeff,
            rho_cap,
            max_distance: Some(max_distance),
            max_steps: Some(max_steps),
        }
    }
}

impl PhysicsOptions {
    /// These constants, with the episode limits left unset taken from `preset`'s
    /// (`sim::EnvConfig::preset`: the paper's 500 steps and 200 um, a map's own).
    pub fn apply(&self, preset: Params) -> Params {
        let PhysicsOptions {
            spacing,
            speed,
            dt,
            hyd_coeff,
            rho_cap,
            max_distance,
            max_steps,
        } = *self;
        Params {
            spacing,
            speed,
            dt,
            hyd_coeff,
            rho_cap,
            max_distance: max_distance.unwrap_or(preset.max_distance),
            max_steps: max_steps.unwrap_or(preset.max_steps),
        }
    }
}

/// The target rule and the curriculum. Unset options keep the preset's values; options
/// of the other kind of target (fixed vs random) are an error.
#[derive(Debug, Clone, Copy, Default, PartialEq, Args, Serialize, Deserialize)]
#[command(next_help_heading = "Target and curriculum")]
pub struct TargetOptions {
    /// Fixed target centre x (um) [default: the preset's, 10.56; fixed-target presets only].
    #[arg(long, value_parser = finite_f32)]
    pub target_x: Option<f32>,
    /// Fixed target centre y (um) [default: the preset's, 41.63; fixed-target presets only].
    #[arg(long, value_parser = finite_f32)]
    pub target_y: Option<f32>,
    /// Fixed target radius (um) [default: the preset's, 9.36; fixed-target presets only].
    #[arg(long, value_parser = finite_f32)]
    pub target_r: Option<f32>,
    /// Random target: half-width of the square the centre is drawn from (um) [default: 100;
    /// random-target presets without curriculum only].
    #[arg(long, value_parser = finite_f32)]
    pub half_width: Option<f32>,
    /// Random target: smallest radius (um) [default: 5].
    #[arg(long, value_parser = finite_f32)]
    pub r_min: Option<f32>,
    /// Random target: largest radius (um) [default: 20].
    #[arg(long, value_parser = finite_f32)]
    pub r_max: Option<f32>,
    /// Curriculum: starting half-width d_s (um) [default: 20; env-2-omc only].
    #[arg(long, value_parser = finite_f32)]
    pub d_s: Option<f32>,
    /// Curriculum: final half-width d_f (um) [default: 100; env-2-omc only].
    #[arg(long, value_parser = finite_f32)]
    pub d_f: Option<f32>,
    /// Curriculum: decay constant t_d in episodes [default: the preset's, 1000, or 2000 for
    /// 25 swimmers and more; env-2-omc only].
    #[arg(long, value_parser = finite_f32)]
    pub t_d: Option<f32>,
    /// Random target: how the centre is drawn from its bound (--half-width, or the
    /// curriculum's d(e)) [default: square, per axis; random-target presets without a map].
    #[arg(long, value_enum)]
    #[serde(default)]
    pub target_sampling: Option<TargetSamplingName>,
    /// Map curriculum (env-4-* maps; ours): a path length along the vessel that grows
    /// with finished episodes as env-2-omc's half-width, d(e) = d_f - (d_f - d_s)
    /// exp(-e / t_d), until the map's own start and targets, drawn as without the
    /// curriculum (evaluation runs there) [default: off; --d-s 50 um, --d-f 1.25 times
    /// the path it must cover, --t-d as env-2-omc's].
    #[arg(long, value_enum, value_name = "KIND")]
    #[serde(default)]
    pub map_curriculum: Option<MapCurriculumName>,
}

/// The kind of `--map-curriculum`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[value(rename_all = "kebab-case")]
#[serde(rename_all = "kebab-case")]
pub enum MapCurriculumName {
    /// Targets at most d(e) from the start along the vessel (`sim::TargetSampling::Path`),
    /// up to the farthest part of the target region.
    Target,
    /// Targets in the map's region, the swarm starting at most d(e) before it along the
    /// vessel (`sim::TargetSampling::Reverse`), back to the map's start.
    Reverse,
}

/// `--map-curriculum`'s starting path length d_s (um): one lane of the maze.
pub const MAP_CURRICULUM_D_S: f32 = 50.0;

/// `--map-curriculum`'s final path length d_f as a multiple of the path it must cover (to
/// the farthest part of the target region for `target`, from the start to its nearest part
/// for `reverse`): `d(e)` covers it after `t_d ln((d_f - d_s) / (d_f - full))` episodes,
/// about 1.6 t_d on the maze.
pub const MAP_CURRICULUM_D_F: f32 = 1.25;

/// How a random target's centre is drawn ([`sim::TargetSampling`]) on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize, Deserialize)]
#[value(rename_all = "kebab-case")]
#[serde(rename_all = "kebab-case")]
pub enum TargetSamplingName {
    /// x_t, y_t ~ U(-w, w) each (SPEC; the paper's "along both x and y coordinate axes").
    Square,
    /// Uniform over the disc of radius w (the paper's "within a 100um radius").
    Disc,
    /// Distance ~ U(0, w) and direction ~ U(-pi, pi).
    Distance,
}

impl From<TargetSamplingName> for TargetSampling {
    fn from(t: TargetSamplingName) -> TargetSampling {
        match t {
            TargetSamplingName::Square => TargetSampling::Square,
            TargetSamplingName::Disc => TargetSampling::Disc,
            TargetSamplingName::Distance => TargetSampling::Distance,
        }
    }
}

/// Parses a world level: `V` (fixed) or `LO..HI` (drawn uniformly per episode), both
/// finite and non-negative (the ranges of each effect are checked with the world).
pub fn level(s: &str) -> Result<Level, String> {
    let (lo, hi) = match s.split_once("..") {
        Some((lo, hi)) => (finite_f32(lo)?, finite_f32(hi)?),
        None => {
            let v = finite_f32(s)?;
            (v, v)
        }
    };
    if lo < 0.0 {
        return Err(format!("must be non-negative, got {s}"));
    }
    if lo > hi {
        return Err(format!("LO..HI needs LO <= HI, got {s}"));
    }
    Ok(Level::range(lo, hi))
}

/// Parses a camera latency in steps: `L` or `LO..HI` (drawn per episode).
pub fn latency(s: &str) -> Result<Latency, String> {
    let int = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|e| format!("not a whole number of steps ({t}): {e}"))
    };
    let (lo, hi) = match s.split_once("..") {
        Some((lo, hi)) => (int(lo)?, int(hi)?),
        None => (int(s)?, int(s)?),
    };
    if lo > hi || hi as usize > sim::world::MAX_LATENCY {
        return Err(format!(
            "needs LO <= HI <= {} steps, got {s}",
            sim::world::MAX_LATENCY
        ));
    }
    Ok(Latency { lo, hi })
}

/// Parses a fixed drift `X,Y` (um/s).
pub fn drift_xy(s: &str) -> Result<Drift, String> {
    let (x, y) = s
        .split_once(',')
        .ok_or_else(|| format!("expected X,Y (um/s), got {s}"))?;
    Ok(Drift::Fixed {
        x: finite_f32(x)?,
        y: finite_f32(y)?,
    })
}

/// The effects of the realistic world ([`sim::World`], model and sources in `sim::world`),
/// each a fixed level `V` or a range `LO..HI` drawn at every reset (domain randomisation).
/// Unset options keep the preset's world (`sim::Preset::world`: off for the paper's
/// presets, `sim::World::LAB` for env-3, `sim::World::HARSH` for env-3-harsh).
#[derive(Debug, Clone, Copy, Default, PartialEq, Args, Serialize, Deserialize)]
#[command(next_help_heading = "Realistic world (V or LO..HI per episode)")]
pub struct WorldOptions {
    /// Translational diffusion D_t (um^2/s); 0.25 is Stokes-Einstein for a 1 um sphere in water.
    #[arg(long, value_parser = level, value_name = "V|LO..HI")]
    pub translational_diffusion: Option<Level>,
    /// Rotational diffusion D_r (1/s): heading jitter N(0, 2 D_r dt) about the field's heading.
    #[arg(long, value_parser = level, value_name = "V|LO..HI")]
    pub rotational_diffusion: Option<Level>,
    /// Speed spread delta: propulsion factors s_i ~ U(1 - delta, 1 + delta), delta in [0, 1).
    #[arg(long, value_parser = level, value_name = "V|LO..HI")]
    pub speed_spread: Option<Level>,
    /// Background drift speed |u| (um/s) in a direction drawn per episode.
    #[arg(long, value_parser = level, value_name = "V|LO..HI", conflicts_with = "drift")]
    pub drift_speed: Option<Level>,
    /// Background drift fixed at (u_x, u_y) (um/s), e.g. `--drift 0.5,-0.2`.
    #[arg(long, value_parser = drift_xy, value_name = "X,Y", allow_hyphen_values = true)]
    pub drift: Option<Drift>,
    /// Camera tracking noise sigma_obs on positions (um).
    #[arg(long, value_parser = level, value_name = "V|LO..HI")]
    pub tracking_noise: Option<Level>,
    /// Camera noise sigma_phi on orientations (rad).
    #[arg(long, value_parser = level, value_name = "V|LO..HI")]
    pub heading_noise: Option<Level>,
    /// Camera latency L (steps of dt), at most 8.
    #[arg(long, value_parser = latency, value_name = "L|LO..HI")]
    pub latency: Option<Latency>,
}

impl WorldOptions {
    /// `base` (the preset's world) with every option given put in its place.
    pub fn apply(&self, base: World) -> World {
        let mut w = base;
        let set = |slot: &mut Level, v: Option<Level>| {
            if let Some(v) = v {
                *slot = v;
            }
        };
        set(&mut w.translational_diffusion, self.translational_diffusion);
        set(&mut w.rotational_diffusion, self.rotational_diffusion);
        set(&mut w.speed_spread, self.speed_spread);
        set(&mut w.tracking_noise, self.tracking_noise);
        set(&mut w.heading_noise, self.heading_noise);
        if let Some(speed) = self.drift_speed {
            w.drift = Drift::Random { speed };
        }
        if let Some(d) = self.drift {
            w.drift = d;
        }
        if let Some(l) = self.latency {
            w.latency = l;
        }
        w
    }
}

/// The command-line flag of a [`sim::World`] field named in a [`SimError`].
fn world_flag(name: &str) -> &'static str {
    match name {
        "translational_diffusion" => "--translational-diffusion",
        "rotational_diffusion" => "--rotational-diffusion",
        "speed_spread" => "--speed-spread",
        "drift.speed" => "--drift-speed",
        "drift.x" | "drift.y" => "--drift",
        "drift" => "--drift/--drift-speed",
        "tracking_noise" => "--tracking-noise",
        "heading_noise" => "--heading-noise",
        _ => "--latency",
    }
}

/// Everything about a run's environments that is not the preset or the swarm size.
#[derive(Debug, Clone, Copy, Default, PartialEq, Args, Serialize, Deserialize)]
pub struct EnvOptions {
    /// Observation encoding [default: the preset's].
    #[arg(long, value_enum, help_heading = "Environment")]
    pub encoding: Option<EncodingName>,
    /// Distance-based reward shaping coefficient c (0 = the paper's reward): the learner
    /// also gets c * (Phi(s') - Phi(s)), Phi = minus the mean distance (um) of the free
    /// swimmers to the target disc. Episodic returns stay swimmers absorbed.
    #[arg(long, value_parser = finite_f32, default_value_t = 0.0, help_heading = "Environment")]
    pub shaping: f32,
    /// What the shaping's distance measures: straight (to the target disc) or path (along
    /// the map's vessel, grid steps to the target's cell; needs a map: the env-4-* presets
    /// or --map). Only with --shaping above 0.
    #[arg(long, value_enum, default_value_t, help_heading = "Environment")]
    #[serde(default)]
    pub shaping_metric: ShapingMetric,
    /// Per-step cost c (0 = the paper's reward): the learner's reward is reduced by c every
    /// step until the episode ends, so a faster delivery earns more (ours, issue 13).
    /// Episodic returns stay swimmers absorbed.
    #[arg(long, value_parser = finite_f32, default_value_t = 0.0, help_heading = "Environment")]
    pub step_cost: f32,
    /// What of a sampled action reaches the swarm: clip (to [-pi, pi], cleanRL's
    /// ClipAction; SPEC) or wrap (into (-pi, pi], the angle being periodic).
    #[arg(long, value_enum, default_value_t, help_heading = "Environment")]
    #[serde(default)]
    pub action_range: ActionRange,
    /// Observation statistics: update (every observation updates the running mean and
    /// variance, cleanRL's NormalizeObservation) or frozen (kept as the run starts: for a
    /// run that starts from a distilled actor, `trainer distill`, whose actor was fitted
    /// with its dataset's statistics).
    #[arg(long, value_enum, default_value_t, help_heading = "Environment")]
    #[serde(default)]
    pub obs_norm: ObsNorm,
    /// A map file (JSON, `sim::maps`) in place of the preset's built-in map (env-4-*
    /// presets only; the episode limit stays the preset's unless --max-steps is given).
    #[arg(long, value_parser = map_file, value_name = "FILE", help_heading = "Environment")]
    #[serde(default)]
    pub map: Option<Map>,
    /// With --net anysize: draw each episode's swarm size uniformly from LO..HI
    /// (inclusive; e.g. 4..25) [default: --swimmers every episode]. --swimmers is then
    /// ignored: the range's HI sets the padded observation's capacity.
    #[arg(long, value_parser = swimmers_range, value_name = "LO..HI", help_heading = "Any-size")]
    #[serde(default)]
    pub swimmers_range: Option<(usize, usize)>,
    /// With --net anysize: per-step probability that a tracked swimmer drops out of
    /// the observation (0: none; see --dropout-return).
    #[arg(long, value_parser = finite_f32, default_value_t = 0.0, help_heading = "Any-size")]
    #[serde(default)]
    pub dropout: f32,
    /// With --dropout: per-step probability that a lost swimmer is tracked again.
    #[arg(long, value_parser = finite_f32, default_value_t = 0.2, help_heading = "Any-size")]
    #[serde(default = "default_dropout_return")]
    pub dropout_return: f32,
    /// Physical constants.
    #[command(flatten)]
    pub physics: PhysicsOptions,
    /// Target and curriculum.
    #[command(flatten)]
    pub target: TargetOptions,
    /// The realistic world's effects.
    #[command(flatten)]
    pub world: WorldOptions,
}

/// `--dropout-return`'s default.
pub fn default_dropout_return() -> f32 {
    0.2
}

/// Parses `LO..HI` (two swarm sizes).
pub fn swimmers_range(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("expected LO..HI (two swarm sizes, e.g. 4..25), got {s:?}");
    let (lo, hi) = s.split_once("..").ok_or_else(bad)?;
    let hi = hi.strip_prefix('=').unwrap_or(hi);
    let lo: usize = lo.trim().parse().map_err(|_| bad())?;
    let hi: usize = hi.trim().parse().map_err(|_| bad())?;
    Ok((lo, hi))
}

/// An environment option that does not fit the preset, or is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptionError {
    /// The option is out of range or does not apply.
    #[error("{option} {why}")]
    Invalid {
        /// The option, as spelt on the command line.
        option: &'static str,
        /// What is wrong with it.
        why: String,
    },
    /// The curriculum's constants are out of range.
    #[error("bad curriculum: {0}")]
    Curriculum(SimError),
    /// A world option is out of its range under these physics.
    #[error("{option}: {reason}")]
    World {
        /// The option, as spelt on the command line.
        option: &'static str,
        /// The simulator's reason.
        reason: SimError,
    },
    /// The simulator rejects the environment.
    #[error("bad environment configuration: {0}")]
    Env(SimError),
}

fn invalid(option: &'static str, why: String) -> OptionError {
    OptionError::Invalid { option, why }
}

/// The environment and curriculum of `preset` with `swimmers` swimmers and `options`,
/// checked: every range here, and the simulator's own checks.
pub fn env_config(
    preset: Preset,
    swimmers: usize,
    options: &EnvOptions,
) -> Result<(EnvConfig, Option<Curriculum>), OptionError> {
    let mut env = EnvConfig::preset(preset, swimmers);
    let mut curriculum = preset.curriculum_for(swimmers);
    if options.shaping.is_nan() || options.shaping < 0.0 {
        return Err(invalid(
            "--shaping",
            format!("must be non-negative, got {}", options.shaping),
        ));
    }
    if options.shaping_metric != ShapingMetric::Straight && options.shaping == 0.0 {
        return Err(invalid(
            "--shaping-metric",
            "applies to the reward shaping: give --shaping a coefficient above 0".to_string(),
        ));
    }
    if options.step_cost.is_nan() || options.step_cost < 0.0 {
        return Err(invalid(
            "--step-cost",
            format!("must be non-negative, got {}", options.step_cost),
        ));
    }
    if let Some(e) = options.encoding {
        env.encoding = e.into();
    }
    if let Some(map) = options.map {
        if env.map.is_none() {
            return Err(invalid(
                "--map",
                format!(
                    "applies to the env-4-* presets (walls and ego-rays); {} is open space",
                    preset.name()
                ),
            ));
        }
        env.set_map(map);
    }
    if options.shaping_metric == ShapingMetric::Path && env.map.is_none() {
        return Err(invalid(
            "--shaping-metric",
            format!(
                "path measures along a map's vessel; {} is open space (use an env-4-* preset)",
                preset.name()
            ),
        ));
    }
    env.params = options.physics.apply(env.params);
    let t = &options.target;
    match &mut env.target {
        TargetRule::Fixed(target) => {
            let random = [
                ("--half-width", t.half_width),
                ("--r-min", t.r_min),
                ("--r-max", t.r_max),
                ("--target-sampling", t.target_sampling.map(|_| 0.0)),
            ];
            if let Some((flag, _)) = random.iter().find(|(_, v)| v.is_some()) {
                return Err(invalid(
                    flag,
                    format!(
                        "applies to random-target presets; {} has a fixed target (use --target-x/-y/-r)",
                        preset.name()
                    ),
                ));
            }
            *target = Target {
                x: t.target_x.unwrap_or(target.x),
                y: t.target_y.unwrap_or(target.y),
                r: t.target_r.unwrap_or(target.r),
            };
            if target.r <= 0.0 {
                return Err(invalid(
                    "--target-r",
                    format!("must be positive, got {}", target.r),
                ));
            }
        }
        TargetRule::Random {
            half_width,
            r_min,
            r_max,
        } => {
            let fixed = [
                ("--target-x", t.target_x),
                ("--target-y", t.target_y),
                ("--target-r", t.target_r),
            ];
            if let Some((flag, _)) = fixed.iter().find(|(_, v)| v.is_some()) {
                return Err(invalid(
                    flag,
                    format!(
                        "applies to fixed-target presets; {} draws a random target (use --half-width/--r-min/--r-max)",
                        preset.name()
                    ),
                ));
            }
            if env.map.is_some() {
                let drawn = [
                    ("--half-width", t.half_width),
                    ("--r-min", t.r_min),
                    ("--r-max", t.r_max),
                ];
                if let Some((flag, _)) = drawn.iter().find(|(_, v)| v.is_some()) {
                    return Err(invalid(
                        flag,
                        format!(
                            "does not apply to {}: the map's \"targets\" sets where targets lie (use --map FILE)",
                            preset.name()
                        ),
                    ));
                }
            }
            *r_min = t.r_min.unwrap_or(*r_min);
            *r_max = t.r_max.unwrap_or(*r_max);
            if let Some(sampling) = t.target_sampling {
                if env.map.is_some() {
                    return Err(invalid(
                        "--target-sampling",
                        format!(
                            "applies to open space; {} draws its targets in its map's target region",
                            preset.name()
                        ),
                    ));
                }
                env.target_sampling = sampling.into();
            }
            if *r_min <= 0.0 {
                return Err(invalid("--r-min", format!("must be positive, got {r_min}")));
            }
            if *r_max < *r_min {
                return Err(invalid(
                    "--r-max",
                    format!("({r_max}) must be at least --r-min ({r_min})"),
                ));
            }
            if let Some(w) = t.half_width {
                if curriculum.is_some() {
                    return Err(invalid(
                        "--half-width",
                        format!(
                            "is set by the curriculum in {}; use --d-s/--d-f/--t-d",
                            preset.name()
                        ),
                    ));
                }
                *half_width = w;
            }
        }
    }
    let full_path = match (t.map_curriculum, &env.map) {
        (None, _) => None,
        (Some(_), None) => {
            return Err(invalid(
                "--map-curriculum",
                format!(
                    "applies to the env-4-* maps; {} is open space",
                    preset.name()
                ),
            ))
        }
        (Some(kind), Some(map)) => {
            let paths = sim::maps::PathLengths::new(map).map_err(|e| OptionError::Env(e.into()))?;
            let full = match kind {
                MapCurriculumName::Target => paths.full(),
                MapCurriculumName::Reverse => paths.near(),
            };
            env.target_sampling = match kind {
                MapCurriculumName::Target => TargetSampling::Path,
                MapCurriculumName::Reverse => TargetSampling::Reverse,
            };
            curriculum = Some(Curriculum {
                d_s: MAP_CURRICULUM_D_S,
                d_f: MAP_CURRICULUM_D_F * full,
                t_d: Preset::Env2Omc
                    .curriculum_for(swimmers)
                    .map_or(Curriculum::default().t_d, |c| c.t_d),
            });
            Some(full)
        }
    };
    match &mut curriculum {
        Some(c) => {
            *c = Curriculum {
                d_s: t.d_s.unwrap_or(c.d_s),
                d_f: t.d_f.unwrap_or(c.d_f),
                t_d: t.t_d.unwrap_or(c.t_d),
            };
            c.validate().map_err(OptionError::Curriculum)?;
            if let Some(full) = full_path {
                if c.d_f < full {
                    return Err(invalid(
                        "--d-f",
                        format!(
                            "({}) must cover the map's whole path, {full} um along the vessel, with --map-curriculum: training ends and evaluation runs on the map's own start and targets",
                            c.d_f
                        ),
                    ));
                }
            }
            if let TargetRule::Random { half_width, .. } = &mut env.target {
                *half_width = c.half_width(0);
            }
        }
        None => {
            let cur = [("--d-s", t.d_s), ("--d-f", t.d_f), ("--t-d", t.t_d)];
            if let Some((flag, _)) = cur.iter().find(|(_, v)| v.is_some()) {
                return Err(invalid(
                    flag,
                    "applies to the curriculum preset env-2-omc only (and to --map-curriculum)"
                        .into(),
                ));
            }
        }
    }
    env.world = options.world.apply(env.world);
    env.world
        .validate_with(&env.params)
        .map_err(|reason| OptionError::World {
            option: match reason {
                SimError::BadLevel { name, .. } | SimError::BadParameter { name, .. } => {
                    world_flag(name)
                }
                _ => "--latency",
            },
            reason,
        })?;
    env.validate().map_err(OptionError::Env)?;
    Ok((env, curriculum))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_match_sim() {
        for p in Preset::ALL {
            assert_eq!(PresetName::from(p).preset(), p);
            let v = PresetName::from(p).to_possible_value().unwrap();
            assert_eq!(v.get_name(), p.name());
        }
        for e in EncodingName::value_variants() {
            let v = e.to_possible_value().unwrap();
            assert_eq!(v.get_name(), Encoding::from(*e).name());
        }
        assert_eq!(
            PhysicsOptions::default().apply(Params::default()),
            Params::default()
        );
    }

    #[test]
    fn the_curriculum_follows_the_swarm_size() {
        let t_d = |n| Preset::Env2Omc.curriculum_for(n).map(|c| c.t_d);
        assert_eq!(t_d(16), Some(1000.0));
        assert_eq!(t_d(25), Some(2000.0));
        assert_eq!(Preset::Env2.curriculum_for(25), None);
        let (_, c) = env_config(Preset::Env2Omc, 25, &EnvOptions::default()).unwrap();
        assert_eq!(c.map(|c| c.t_d), Some(2000.0));
    }

    #[test]
    fn world_options_override_the_preset_world() {
        // Unset: the preset's world, off for the paper's presets.
        let (env, _) = env_config(Preset::Env0, 16, &EnvOptions::default()).unwrap();
        assert!(env.world.is_off());
        let (env, _) = env_config(Preset::Env3, 16, &EnvOptions::default()).unwrap();
        assert_eq!(env.world, World::LAB);
        let mut o = EnvOptions::default();
        o.world.translational_diffusion = Some(level("0.1..0.5").unwrap());
        o.world.latency = Some(latency("2").unwrap());
        o.world.drift = Some(drift_xy("0.5,-0.2").unwrap());
        let (env, _) = env_config(Preset::Env0, 16, &o).unwrap();
        assert_eq!(env.world.translational_diffusion, Level::range(0.1, 0.5));
        assert_eq!(env.world.latency, Latency::fixed(2));
        assert_eq!(env.world.drift, Drift::Fixed { x: 0.5, y: -0.2 });
        assert!(env.world.rotational_diffusion.is_off());
        let mut o = EnvOptions::default();
        o.world.drift_speed = Some(level("2..4").unwrap());
        let (env, _) = env_config(Preset::Env3, 25, &o).unwrap();
        assert_eq!(
            env.world,
            World {
                drift: Drift::Random {
                    speed: Level::range(2.0, 4.0)
                },
                ..World::LAB
            }
        );
    }

    #[test]
    fn bad_world_values_are_clear_errors() {
        assert!(level("-1").unwrap_err().contains("non-negative"));
        assert!(level("0.5..0.1").unwrap_err().contains("LO <= HI"));
        assert!(level("nan").is_err() && level("1..inf").is_err() && level("x").is_err());
        assert!(latency("9").unwrap_err().contains("<= 8"));
        assert!(latency("3..1").is_err() && latency("1.5").is_err());
        assert!(drift_xy("1").unwrap_err().contains("X,Y"));
        let mut o = EnvOptions::default();
        o.world.speed_spread = Some(Level::fixed(1.0));
        let e = env_config(Preset::Env0, 4, &o).unwrap_err().to_string();
        assert!(e.starts_with("--speed-spread: "), "{e}");
        let mut o = EnvOptions::default();
        // Finite, but 2 dt D_t overflows under dt = 10 s.
        o.physics.dt = 10.0;
        o.world.translational_diffusion = Some(Level::fixed(f32::MAX / 10.0));
        let e = env_config(Preset::Env0, 4, &o).unwrap_err().to_string();
        assert!(e.starts_with("--translational-diffusion: "), "{e}");
    }

    #[test]
    fn target_sampling_applies_to_open_random_targets_only() {
        let (env, _) = env_config(Preset::Env2, 16, &EnvOptions::default()).unwrap();
        assert_eq!(env.target_sampling, TargetSampling::Square);
        let mut o = EnvOptions::default();
        o.target.target_sampling = Some(TargetSamplingName::Distance);
        let (env, c) = env_config(Preset::Env2Omc, 25, &o).unwrap();
        assert_eq!(env.target_sampling, TargetSampling::Distance);
        assert!(c.is_some(), "the curriculum still sets the bound");
        let e = env_config(Preset::Env0, 4, &o).unwrap_err().to_string();
        assert!(
            e.starts_with("--target-sampling applies to random-target presets"),
            "{e}"
        );
        let e = env_config(Preset::Env4Bend, 4, &o).unwrap_err().to_string();
        assert!(
            e.starts_with("--target-sampling applies to open space"),
            "{e}"
        );
        for t in TargetSamplingName::value_variants() {
            let name = t.to_possible_value().unwrap().get_name().to_string();
            assert_eq!(name, TargetSampling::from(*t).name());
        }
    }

    #[test]
    fn the_map_curriculum_is_off_by_default_and_reaches_the_target_region() {
        for p in [Preset::Env4Bend, Preset::Env4Maze] {
            let (env, c) = env_config(p, 16, &EnvOptions::default()).unwrap();
            assert_eq!((env, c), (EnvConfig::preset(p, 16), None));
        }
        let mut o = EnvOptions::default();
        o.target.map_curriculum = Some(MapCurriculumName::Target);
        let full = sim::maps::PathLengths::new(&Map::MAZE).unwrap().full();
        let (env, c) = env_config(Preset::Env4Maze, 25, &o).unwrap();
        let c = c.unwrap();
        assert_eq!(env.target_sampling, TargetSampling::Path);
        assert_eq!((c.d_s, c.d_f, c.t_d), (50.0, 1.25 * full, 2000.0));
        let TargetRule::Random { half_width, .. } = env.target else {
            panic!("a random target")
        };
        assert_eq!(half_width, 50.0);
        // d(e) passes the whole region after t_d ln((d_f - d_s) / (d_f - full)) episodes.
        let e = (c.t_d * ((c.d_f - c.d_s) / (c.d_f - full)).ln()) as u64;
        assert!(c.half_width(e) < full && c.half_width(e + 2) >= full);
        o.target.d_s = Some(20.0);
        o.target.d_f = Some(full - 1.0);
        let e = env_config(Preset::Env4Maze, 16, &o)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("--d-f ") && e.contains("whole path"), "{e}");
        o.target.d_f = Some(full);
        let (_, c) = env_config(Preset::Env4Maze, 16, &o).unwrap();
        assert_eq!(c.map(|c| (c.d_s, c.d_f, c.t_d)), Some((20.0, full, 1000.0)));
        let e = env_config(Preset::Env2, 16, &o).unwrap_err().to_string();
        assert!(
            e.starts_with("--map-curriculum applies to the env-4-* maps"),
            "{e}"
        );
        let mut o = EnvOptions::default();
        o.target.map_curriculum = Some(MapCurriculumName::Reverse);
        let near = sim::maps::PathLengths::new(&Map::MAZE).unwrap().near();
        let (env, c) = env_config(Preset::Env4Maze, 16, &o).unwrap();
        assert_eq!(env.target_sampling, TargetSampling::Reverse);
        assert_eq!(c.map(|c| (c.d_s, c.d_f)), Some((50.0, 1.25 * near)));
    }

    /// Writes `text` to a fresh file under the temp folder; returns its path.
    fn temp_map(name: &str, text: &str) -> String {
        let dir = std::env::temp_dir().join(format!("swarmnav-maps-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        std::fs::write(&path, text).unwrap();
        path.display().to_string()
    }

    const CHANNEL: &str = r#"{"bounds": [-30, -40, 230, 40],
        "obstacles": [{"circle": [80, 28, 16]}, {"segment": [140, -40, 150, 10]}],
        "start": [-15, -10, -5, 10], "targets": {"box": [190, -25, 215, 25], "r": [4, 9]}}"#;

    #[test]
    fn map_presets_keep_their_episode_limits_unless_set() {
        // Regression: the physics options once reset every preset to 500 steps and
        // 200 um, so env-4-maze (a 740 um path) trained in episodes it could not finish.
        let (env, _) = env_config(Preset::Env4Maze, 16, &EnvOptions::default()).unwrap();
        assert_eq!(env.params.max_steps, 3000);
        assert_eq!(env.params.max_distance, Map::MAZE.diagonal() + 1.0);
        assert_eq!(env, EnvConfig::preset(Preset::Env4Maze, 16));
        let (env, _) = env_config(Preset::Env2, 16, &EnvOptions::default()).unwrap();
        assert_eq!(
            (env.params.max_steps, env.params.max_distance),
            (500, 200.0)
        );
        let mut o = EnvOptions::default();
        o.physics.max_steps = Some(700);
        o.physics.max_distance = Some(50.0);
        let (env, _) = env_config(Preset::Env4Bend, 9, &o).unwrap();
        assert_eq!((env.params.max_steps, env.params.max_distance), (700, 50.0));
    }

    #[test]
    fn a_map_file_replaces_the_presets_map() {
        let map = map_file(&temp_map("channel.json", CHANNEL)).unwrap();
        assert_eq!(map.obstacles.len(), 2);
        assert_eq!(map.bounds, [-30.0, -40.0, 230.0, 40.0]);
        let o = EnvOptions {
            map: Some(map),
            ..EnvOptions::default()
        };
        let (env, _) = env_config(Preset::Env4Fork, 16, &o).unwrap();
        assert_eq!(env.map, Some(map));
        // The map's own radius range and far rule; the preset's limit and encoding.
        assert_eq!(
            env.target,
            TargetRule::Random {
                half_width: 0.0,
                r_min: 4.0,
                r_max: 9.0
            }
        );
        // Diagonal of 260 x 80 um, plus 1.
        assert!((env.params.max_distance - (260.0f32.hypot(80.0) + 1.0)).abs() < 1e-3);
        assert_eq!(env.params.max_steps, 1000);
        assert_eq!(env.encoding, Encoding::EgoRays);
        // Episodes draw from the new map: every target in its box.
        let mut sim_env = sim::SwarmEnv::new(env).unwrap();
        for seed in 0..20 {
            sim_env.reset(Some(seed)).unwrap();
            let t = sim_env.state().target;
            assert!(
                (190.0..=215.0).contains(&t.x) && (-25.0..=25.0).contains(&t.y),
                "{t:?}"
            );
            assert!((4.0..=9.0).contains(&t.r));
        }
    }

    #[test]
    fn bad_map_files_and_misplaced_map_options_are_clear_errors() {
        let e = map_file("/no/such/map.json").unwrap_err();
        assert!(e.starts_with("cannot read /no/such/map.json"), "{e}");
        let e = map_file(&temp_map("junk.json", "{\"bounds\": [0, 0, 1]")).unwrap_err();
        assert!(e.contains("is not a map file"), "{e}");
        // 1e39 overflows f32 to infinity.
        let inf = CHANNEL.replace("230", "1e39");
        let e = map_file(&temp_map("inf.json", &inf)).unwrap_err();
        assert!(e.contains("non-finite"), "{e}");
        let overlap = CHANNEL.replace("[80, 28, 16]", "[-10, 0, 6]");
        let e = map_file(&temp_map("overlap.json", &overlap)).unwrap_err();
        assert!(e.contains("start centre is within"), "{e}");
        let wall = CHANNEL.replace("[140, -40, 150, 10]", "[140, -40, 140, 40]");
        let e = map_file(&temp_map("wall.json", &wall)).unwrap_err();
        assert!(e.contains("reachable"), "{e}");
        // The centre is free, but the 25-swimmer grid around it is not.
        let tight = CHANNEL.replace("[80, 28, 16]", "[-10, 14, 6]");
        let o = EnvOptions {
            map: Some(map_file(&temp_map("tight.json", &tight)).unwrap()),
            ..EnvOptions::default()
        };
        let e = env_config(Preset::Env4Bend, 25, &o)
            .unwrap_err()
            .to_string();
        assert!(e.contains("overlaps obstacle 0"), "{e}");
        assert!(env_config(Preset::Env4Bend, 4, &o).is_ok());
        let e = env_config(Preset::Env2, 4, &o).unwrap_err().to_string();
        assert!(e.starts_with("--map applies to the env-4-* presets"), "{e}");
        let mut o = EnvOptions::default();
        o.target.r_min = Some(3.0);
        let e = env_config(Preset::Env4Posts, 4, &o)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("--r-min does not apply to env-4-posts"),
            "{e}"
        );
    }
}
