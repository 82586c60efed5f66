//! `trainer simulate`: replays an explicit scenario through [`sim::State::step`] so that
//! anyone can check the physics against their own model, optionally in the
//! realistic world of [`sim::world`].
//!
//! # Scenario (JSON)
//!
//! ```json
//! {
//!   "swimmers": [[0.0, 0.0, 0.0], [6.0, 0.0, 1.57]],
//!   "target": [20.0, 0.0, 2.5],
//!   "actions": [0.0, 0.0, 0.1],
//!   "params": { "speed": 10.0, "max_steps": 500 }
//! }
//! ```
//!
//! - `swimmers`: `[x, y, phi]` per swimmer (um, um, rad), at least one, at most
//!   [`sim::MAX_SWIMMERS`]; none starts absorbed, and `phi` is wrapped into `(-pi, pi]`.
//! - `target`: `[x, y, r]` (um), `r > 0`.
//! - `actions`: `theta_m` of each step (rad), any finite angle (the sim does not clip).
//! - `obstacles` (optional): static obstacles ([`sim::obstacles`]), at most
//!   [`sim::obstacles::MAX_OBSTACLES`]: `{"circle": [x, y, r]}` (a post, `r > 0`) and
//!   `{"segment": [x0, y0, x1, y1]}` (a wall, two distinct ends), in um. No swimmer
//!   may start inside a post or within the contact margin
//!   ([`sim::obstacles::CONTACT_MARGIN`]) of an obstacle. A step that would cross an
//!   obstacle is cut at it and slides along it ([`sim::obstacles::slide`]).
//! - `params` (optional): overrides of [`sim::Params`] by field name: `spacing`,
//!   `speed`, `dt`, `hyd_coeff`, `rho_cap`, `max_distance`, `max_steps`. `spacing`
//!   only matters for a grid reset and is accepted for completeness. The realistic
//!   world's effects ([`sim::world`], each off by default, fixed levels):
//!   `translational_diffusion` (um^2/s), `rotational_diffusion` (1/s),
//!   `speed_spread` (in `[0, 1)`), `drift` (`[u_x, u_y]`, um/s), `tracking_noise`
//!   (um), `heading_noise` (rad), `latency` (steps, at most
//!   [`sim::world::MAX_LATENCY`]), and `seed` (u64, default 0), which seeds the
//!   world's noise generator ([`sim::world::Noise::new`]).
//! - `--map FILE` (optional): a map file (JSON, [`sim::maps`]) whose obstacles,
//!   bounds (walls too) and flow ([`sim::maps::Flow`]) the scenario runs among,
//!   as an `env-4-*` environment does ([`sim::State::step_in`]); its start and
//!   target regions are not used. A scenario with `--map` has no `obstacles` of
//!   its own, and no swimmer may start outside the bounds or against a wall; a
//!   map with a flow needs the ideal world (no `params` effect).
//!
//! Unknown keys, wrong types, strings or `null` in place of numbers, numbers that
//! overflow `f32`, no swimmer, a non-positive radius and bad parameters are errors,
//! reported before anything is printed.
//!
//! # Output (JSON Lines on stdout)
//!
//! One object per step `k = 1, 2, ...`, after the `k`-th action:
//! `{"step": k, "positions": [[x, y], ...], "orientations": [phi, ...],
//! "absorbed": [bool, ...], "reward": n, "terminated": b, "truncated": b}`, the true
//! state. When a camera effect (`tracking_noise`, `heading_noise`, `latency`) is on,
//! each line also carries what the camera reported after that step:
//! `"camera": {"positions": ..., "orientations": ..., "absorbed": ...}`.
//! The replay stops after the step that terminates or truncates the episode, or when
//! the actions run out. Floats are printed as the shortest decimal that parses back
//! to the same `f32`.

use std::io::Write;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};
use sim::obstacles::{Obstacle, Obstacles, CONTACT_MARGIN};
use sim::world::{Drift, Latency, Level, WorldState};
use sim::{Map, Params, State, Target, World};

/// The scenario as it appears in the file, before validation.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    swimmers: Vec<Vec<f64>>,
    target: Vec<f64>,
    actions: Vec<f64>,
    #[serde(default)]
    obstacles: Obstacles,
    #[serde(default)]
    params: RawParams,
}

/// Overrides of [`sim::Params`]; every field optional, unknown fields rejected.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawParams {
    spacing: Option<f64>,
    speed: Option<f64>,
    dt: Option<f64>,
    hyd_coeff: Option<f64>,
    rho_cap: Option<f64>,
    max_distance: Option<f64>,
    max_steps: Option<u32>,
    translational_diffusion: Option<f64>,
    rotational_diffusion: Option<f64>,
    speed_spread: Option<f64>,
    drift: Option<[f64; 2]>,
    tracking_noise: Option<f64>,
    heading_noise: Option<f64>,
    latency: Option<u32>,
    seed: Option<u64>,
}

/// A validated scenario: an initial [`State`], the physics and the actions.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The initial state (step 0, nothing absorbed).
    pub state: State,
    /// The physical constants.
    pub params: Params,
    /// `theta_m` of each step (rad), all finite.
    pub actions: Vec<f32>,
    /// The realistic world (fixed levels; [`World::OFF`] unless `params` set one).
    pub world: World,
    /// Seed of the world's noise generator.
    pub seed: u64,
    /// Static obstacles (none unless the scenario has `obstacles`).
    pub obstacles: Obstacles,
    /// The map the scenario runs in (`--map`): its obstacles, bounds and flow.
    pub map: Option<Map>,
}

/// One line of the output.
#[derive(Debug, Serialize)]
pub struct StepLine {
    /// Steps done, from 1.
    pub step: u32,
    /// `[x, y]` of every swimmer (um).
    pub positions: Vec<[f32; 2]>,
    /// `phi` of every swimmer (rad).
    pub orientations: Vec<f32>,
    /// Absorbed flags.
    pub absorbed: Vec<bool>,
    /// Swimmers absorbed in this step.
    pub reward: u32,
    /// The episode terminated in this step.
    pub terminated: bool,
    /// The episode was truncated in this step.
    pub truncated: bool,
    /// What the camera reported, when a camera effect is on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraLine>,
}

/// What the camera reported after a step (noisy, late).
#[derive(Debug, Serialize)]
pub struct CameraLine {
    /// `[x, y]` of every swimmer as the camera saw them (um).
    pub positions: Vec<[f32; 2]>,
    /// `phi` of every swimmer as the camera saw them (rad).
    pub orientations: Vec<f32>,
    /// Absorbed flags as the camera saw them.
    pub absorbed: Vec<bool>,
}

/// `v` as an `f32`, or an error naming `what` when it is not a finite `f32`.
fn finite_f32(v: f64, what: &str) -> Result<f32> {
    let x = v as f32;
    if !x.is_finite() {
        bail!("{what} = {v} is not a finite 32-bit float");
    }
    Ok(x)
}

impl Scenario {
    /// Parses and validates a scenario from JSON text.
    ///
    /// ```
    /// let s = trainer::commands::simulate::Scenario::parse(
    ///     r#"{"swimmers": [[0, 0, 0]], "target": [5, 0, 1], "actions": [0]}"#).unwrap();
    /// assert_eq!(s.state.len(), 1);
    /// assert!(trainer::commands::simulate::Scenario::parse(r#"{"swimmers": []}"#).is_err());
    /// ```
    pub fn parse(text: &str) -> Result<Scenario> {
        Scenario::parse_in(text, None)
    }

    /// [`Scenario::parse`] among the walls of `map` (`--map`, module docs).
    pub fn parse_in(text: &str, map: Option<Map>) -> Result<Scenario> {
        let raw: RawScenario = serde_json::from_str(text).context("malformed scenario JSON")?;
        if raw.swimmers.is_empty() {
            bail!("`swimmers` is empty: a scenario needs at least 1 swimmer");
        }
        if raw.swimmers.len() > sim::MAX_SWIMMERS {
            bail!(
                "`swimmers` has {} entries, at most {} are supported",
                raw.swimmers.len(),
                sim::MAX_SWIMMERS
            );
        }
        let n = raw.swimmers.len();
        let (mut x, mut y, mut phi) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for (i, s) in raw.swimmers.iter().enumerate() {
            let [sx, sy, sp] = s[..] else {
                bail!(
                    "swimmer {i} must be [x, y, phi] (3 numbers), got {} numbers",
                    s.len()
                );
            };
            x.push(finite_f32(sx, &format!("swimmer {i} x"))?);
            y.push(finite_f32(sy, &format!("swimmer {i} y"))?);
            phi.push(finite_f32(sp, &format!("swimmer {i} phi"))?);
        }
        let [tx, ty, tr] = raw.target[..] else {
            bail!(
                "`target` must be [x, y, r] (3 numbers), got {} numbers",
                raw.target.len()
            );
        };
        let target = Target {
            x: finite_f32(tx, "target x")?,
            y: finite_f32(ty, "target y")?,
            r: finite_f32(tr, "target r")?,
        };
        if target.r <= 0.0 {
            bail!("target radius must be positive, got {}", target.r);
        }
        let actions = raw
            .actions
            .iter()
            .enumerate()
            .map(|(k, &a)| finite_f32(a, &format!("action {k} (theta_m)")))
            .collect::<Result<Vec<f32>>>()?;
        let mut params = Params::default();
        let p = &raw.params;
        for (field, value, name) in [
            (&mut params.spacing, p.spacing, "spacing"),
            (&mut params.speed, p.speed, "speed"),
            (&mut params.dt, p.dt, "dt"),
            (&mut params.hyd_coeff, p.hyd_coeff, "hyd_coeff"),
            (&mut params.rho_cap, p.rho_cap, "rho_cap"),
            (&mut params.max_distance, p.max_distance, "max_distance"),
        ] {
            if let Some(v) = value {
                *field = finite_f32(v, &format!("params.{name}"))?;
            }
        }
        if let Some(m) = p.max_steps {
            params.max_steps = m;
        }
        params.validate().context("bad `params`")?;
        let mut world = World::OFF;
        for (level, value, name) in [
            (
                &mut world.translational_diffusion,
                p.translational_diffusion,
                "translational_diffusion",
            ),
            (
                &mut world.rotational_diffusion,
                p.rotational_diffusion,
                "rotational_diffusion",
            ),
            (&mut world.speed_spread, p.speed_spread, "speed_spread"),
            (
                &mut world.tracking_noise,
                p.tracking_noise,
                "tracking_noise",
            ),
            (&mut world.heading_noise, p.heading_noise, "heading_noise"),
        ] {
            if let Some(v) = value {
                *level = Level::fixed(finite_f32(v, &format!("params.{name}"))?);
            }
        }
        if let Some([x, y]) = p.drift {
            world.drift = Drift::Fixed {
                x: finite_f32(x, "params.drift[0] (u_x)")?,
                y: finite_f32(y, "params.drift[1] (u_y)")?,
            };
        }
        if let Some(l) = p.latency {
            world.latency = Latency::fixed(l);
        }
        world.validate_with(&params).context("bad `params`")?;
        let state = State::new(&x, &y, &phi, target).context("bad scenario")?;
        check_obstacles(&raw.obstacles, &x, &y)?;
        if let Some(m) = &map {
            if !raw.obstacles.is_empty() {
                bail!("the scenario has `obstacles` and --map gives a map: use one of the two");
            }
            m.validate().context("bad --map")?;
            if m.flow.is_some() && !world.is_off() {
                bail!("the map has a flow, which needs the ideal world: remove the world effects from `params`");
            }
            check_obstacles(&m.obstacles, &x, &y).context("the swimmers do not fit the map")?;
            let [x0, y0, x1, y1] = m.bounds;
            let inside = |&(&xi, &yi): &(&f32, &f32)| {
                xi - x0 > CONTACT_MARGIN
                    && x1 - xi > CONTACT_MARGIN
                    && yi - y0 > CONTACT_MARGIN
                    && y1 - yi > CONTACT_MARGIN
            };
            if let Some(i) = x.iter().zip(&y).position(|p| !inside(&p)) {
                bail!(
                    "swimmer {i} starts outside the map's bounds {:?} or within {CONTACT_MARGIN} um of them",
                    m.bounds
                );
            }
        }
        Ok(Scenario {
            state,
            params,
            actions,
            world,
            seed: p.seed.unwrap_or(0),
            obstacles: raw.obstacles,
            map,
        })
    }

    /// Steps the scenario to its end, writing one JSON line per step to `out`.
    /// Returns the number of steps taken.
    pub fn run(mut self, out: &mut dyn Write) -> Result<u32> {
        let mut steps = 0;
        let mut world = WorldState::off();
        world.reset(&self.world, Some(self.seed), &self.state);
        let camera_on = !world.conditions().camera_is_ideal();
        for (k, &theta_m) in self.actions.iter().enumerate() {
            let result = if let Some(map) = &self.map {
                if self.world.is_off() {
                    self.state.step_in(&self.params, map, theta_m)
                } else {
                    world.step_among(
                        &mut self.state,
                        &self.params,
                        map.obstacles.as_slice(),
                        Some(&map.bounds),
                        theta_m,
                    )
                }
            } else if self.obstacles.is_empty() {
                world.step(&mut self.state, &self.params, theta_m)
            } else {
                world.step_among(
                    &mut self.state,
                    &self.params,
                    self.obstacles.as_slice(),
                    None,
                    theta_m,
                )
            }
            .with_context(|| format!("step {} (action {k})", k + 1))?;
            steps += 1;
            let s = &self.state;
            let line = StepLine {
                step: s.steps,
                positions: s.x().iter().zip(s.y()).map(|(&x, &y)| [x, y]).collect(),
                orientations: s.phi().to_vec(),
                absorbed: s.absorbed().to_vec(),
                reward: result.reward,
                terminated: result.terminated,
                truncated: result.truncated,
                camera: camera_on.then(|| {
                    let v = world.camera_view(s);
                    CameraLine {
                        positions: v.x.iter().zip(v.y).map(|(&x, &y)| [x, y]).collect(),
                        orientations: v.phi.to_vec(),
                        absorbed: v.absorbed.to_vec(),
                    }
                }),
            };
            serde_json::to_writer(&mut *out, &line).context("writing a step to stdout")?;
            out.write_all(b"\n").context("writing a step to stdout")?;
            if result.terminated || result.truncated {
                break;
            }
        }
        out.flush().context("writing to stdout")?;
        Ok(steps)
    }
}

/// Every obstacle is finite and well formed, and no swimmer starts inside one or
/// within the contact margin of one.
fn check_obstacles(obstacles: &Obstacles, x: &[f32], y: &[f32]) -> Result<()> {
    for (j, o) in obstacles.as_slice().iter().enumerate() {
        let (what, values, ok) = match *o {
            Obstacle::Circle(c) => ("circle", vec![c.x, c.y, c.r], c.r > 0.0),
            Obstacle::Segment(s) => (
                "segment",
                vec![s.x0, s.y0, s.x1, s.y1],
                s.x0 != s.x1 || s.y0 != s.y1,
            ),
        };
        if let Some(v) = values.iter().find(|v| !v.is_finite()) {
            bail!("obstacle {j} ({what}) has a number that is not a finite 32-bit float: {v}");
        }
        if !ok {
            bail!(
                "obstacle {j} ({what}) is degenerate: {}",
                if what == "circle" {
                    "its radius must be positive"
                } else {
                    "its two ends must differ"
                }
            );
        }
        if let Some(i) = x
            .iter()
            .zip(y)
            .position(|(&xi, &yi)| !(o.distance(xi, yi) > CONTACT_MARGIN))
        {
            bail!(
                "swimmer {i} starts inside or touching obstacle {j} ({what}): swimmers must start at least {CONTACT_MARGIN} um clear of every obstacle"
            );
        }
    }
    Ok(())
}

/// `trainer simulate --scenario FILE`: reads, validates and replays the scenario,
/// printing JSON Lines to stdout.
/// With `map`, among the walls of that map file.
pub fn simulate_file(path: &std::path::Path, map: Option<&std::path::Path>) -> Result<()> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read scenario file {}", path.display()))?;
    let map = map
        .map(|m| crate::env::options::map_file(&m.display().to_string()))
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let scenario = Scenario::parse_in(&text, map)
        .with_context(|| format!("invalid scenario {}", path.display()))?;
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    scenario.run(&mut out)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(text: &str) -> Vec<serde_json::Value> {
        let mut out = Vec::new();
        Scenario::parse(text).unwrap().run(&mut out).unwrap();
        String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| serde_json::from_str(l).unwrap())
            .collect()
    }

    #[test]
    fn lone_swimmer_moves_one_um_per_step_and_is_absorbed() {
        // One swimmer: rho = 0, so it moves v*dt = 1 um along theta_m = 0 each step.
        // Target at x = 10, r = 2.5: x = 8 is the first position inside (10 - 8 = 2 <= 2.5).
        let out = lines(
            r#"{"swimmers": [[0, 0, 0.5]], "target": [10, 0, 2.5], "actions": [0,0,0,0,0,0,0,0,0,0,0,0]}"#,
        );
        assert_eq!(out.len(), 8, "stops at the terminating step");
        for (k, l) in out.iter().enumerate() {
            assert_eq!(l["step"], k as u64 + 1);
            assert_eq!(
                l["positions"][0][0].as_f64().unwrap() as f32,
                (k + 1) as f32
            );
            assert_eq!(l["positions"][0][1], 0.0);
            assert_eq!(l["orientations"][0], 0.0);
        }
        let last = &out[7];
        assert_eq!(last["absorbed"][0], true);
        assert_eq!(last["reward"], 1);
        assert_eq!(last["terminated"], true);
        assert_eq!(last["truncated"], false);
        assert_eq!(out[6]["absorbed"][0], false);
        assert_eq!(out[6]["reward"], 0);
    }

    #[test]
    fn stops_when_actions_run_out_and_honours_params() {
        // speed 20 -> 2 um per step along +y; max_steps 2 truncates after step 2.
        let out = lines(
            r#"{"swimmers": [[0, 0, 0]], "target": [100, 0, 1], "actions": [1.5707964, 1.5707964, 1.5707964],
                "params": {"speed": 20, "max_steps": 2}}"#,
        );
        assert_eq!(out.len(), 2);
        assert_eq!(out[1]["truncated"], true);
        assert!((out[1]["positions"][0][1].as_f64().unwrap() - 4.0).abs() < 1e-5);
        let few = lines(r#"{"swimmers": [[0, 0, 0]], "target": [100, 0, 1], "actions": [0]}"#);
        assert_eq!(few.len(), 1);
        assert_eq!(few[0]["terminated"], false);
    }

    #[test]
    fn floats_round_trip_as_f32() {
        let text = r#"{"swimmers": [[0.1, 0.2, 0.3], [6.1, 0.7, -3]], "target": [30, 40, 5], "actions": [0.123, 2.5, -1.1]}"#;
        let mut sc = Scenario::parse(text).unwrap();
        let out = lines(text);
        for (k, &a) in sc.actions.clone().iter().enumerate() {
            sc.state.step(&sc.params, a).unwrap();
            let s = &sc.state;
            for (i, ((x, y), phi)) in s.x().iter().zip(s.y()).zip(s.phi()).enumerate() {
                let got = |v: &serde_json::Value| (v.as_f64().unwrap() as f32).to_bits();
                assert_eq!(got(&out[k]["positions"][i][0]), x.to_bits());
                assert_eq!(got(&out[k]["positions"][i][1]), y.to_bits());
                assert_eq!(got(&out[k]["orientations"][i]), phi.to_bits());
            }
        }
    }

    fn run_text(text: &str) -> String {
        let mut out = Vec::new();
        Scenario::parse(text).unwrap().run(&mut out).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn world_params_drift_and_camera() {
        // Drift (2, 0) um/s adds 0.2 um per step on top of v dt = 1 um; no camera
        // effect, so no camera report.
        let out = lines(
            r#"{"swimmers": [[0, 0, 0]], "target": [100, 0, 1], "actions": [0, 0, 0],
                "params": {"drift": [2, 0]}}"#,
        );
        assert_eq!(out[0]["positions"][0][0].as_f64().unwrap() as f32, 1.2f32);
        assert_eq!(
            out[1]["positions"][0][0].as_f64().unwrap() as f32,
            1.2f32 + 1.2
        );
        assert!(out[0].get("camera").is_none());

        // A camera 2 steps late with 0.5 um tracking noise: step k shows step k - 2
        // (the start before that), blurred; seeded by `seed`.
        let text = |seed: u64| {
            format!(
                r#"{{"swimmers": [[0, 0, 0], [6, 0, 0]], "target": [100, 0, 1], "actions": [0, 0, 0, 0, 0],
                    "params": {{"tracking_noise": 0.5, "latency": 2, "seed": {seed},
                                "translational_diffusion": 0.25, "rotational_diffusion": 0.05,
                                "speed_spread": 0.1, "heading_noise": 0.1}}}}"#
            )
        };
        let out = lines(&text(3));
        assert_eq!(out.len(), 5);
        for (k, l) in out.iter().enumerate() {
            let cam = &l["camera"];
            let shown_x = if k < 2 {
                [0.0, 6.0]
            } else {
                let p = &out[k - 2]["positions"];
                [p[0][0].as_f64().unwrap(), p[1][0].as_f64().unwrap()]
            };
            for (i, &x) in shown_x.iter().enumerate() {
                let seen = cam["positions"][i][0].as_f64().unwrap();
                assert!(
                    (seen - x).abs() < 2.5,
                    "step {k} swimmer {i}: {seen} vs {x}"
                );
                assert_ne!(seen, x);
            }
            assert_eq!(cam["absorbed"], serde_json::json!([false, false]));
        }
        assert_eq!(run_text(&text(3)), run_text(&text(3)));
        assert_ne!(run_text(&text(3)), run_text(&text(4)));
        // Without `seed`, the noise stream is seed 0's.
        assert_eq!(
            run_text(&text(0)),
            run_text(&text(0).replace(r#""seed": 0,"#, ""))
        );
    }

    #[test]
    fn bad_world_params_name_the_problem() {
        let with = |params: &str| {
            err(&format!(
                r#"{{"swimmers": [[0,0,0]], "target": [10, 0, 1], "actions": [0], "params": {params}}}"#
            ))
        };
        assert!(with(r#"{"speed_spread": 1}"#).contains("`speed_spread` = [1, 1] is invalid"));
        assert!(with(r#"{"translational_diffusion": -0.5}"#).contains("must be non-negative"));
        assert!(with(r#"{"latency": 9}"#).contains("needs lo <= hi <= 8"));
        assert!(with(r#"{"drift": [1e39, 0]}"#).contains("params.drift[0]"));
        assert!(with(r#"{"drift": [1]}"#).contains("invalid length 1"));
        assert!(with(r#"{"tracking_noise": "a"}"#).contains("invalid type: string"));
        assert!(with(r#"{"seed": -1}"#).contains("invalid value"));
    }

    fn err(text: &str) -> String {
        format!("{:#}", Scenario::parse(text).unwrap_err())
    }

    #[test]
    fn malformed_scenarios_name_the_problem() {
        let ok_tail = r#""target": [10, 0, 1], "actions": [0]"#;
        assert!(err("{").contains("malformed scenario JSON"));
        assert!(
            err(r#"{"swimmers": [[0,0,0]], "actions": [0]}"#).contains("missing field `target`")
        );
        assert!(err(&format!(r#"{{"swimmers": [], {ok_tail}}}"#)).contains("at least 1 swimmer"));
        assert!(err(&format!(r#"{{"swimmers": [[0, 0]], {ok_tail}}}"#))
            .contains("swimmer 0 must be [x, y, phi]"));
        assert!(
            err(&format!(r#"{{"swimmers": [[0, "NaN", 0]], {ok_tail}}}"#))
                .contains("invalid type: string")
        );
        assert!(
            err(&format!(r#"{{"swimmers": [[0, null, 0]], {ok_tail}}}"#))
                .contains("invalid type: null")
        );
        assert!(
            err(&format!(r#"{{"swimmers": [[0, 1e39, 0]], {ok_tail}}}"#)).contains("swimmer 0 y")
        );
        assert!(
            err(r#"{"swimmers": [[0,0,0]], "target": [10, 0, -1], "actions": [0]}"#)
                .contains("radius must be positive")
        );
        assert!(
            err(r#"{"swimmers": [[0,0,0]], "target": [10, 0, 0], "actions": [0]}"#)
                .contains("radius must be positive")
        );
        assert!(
            err(r#"{"swimmers": [[0,0,0]], "target": [10, 0], "actions": [0]}"#)
                .contains("`target` must be [x, y, r]")
        );
        assert!(
            err(r#"{"swimmers": [[0,0,0]], "target": [10, 0, 1], "actions": [0, 1e300]}"#)
                .contains("action 1")
        );
        assert!(err(r#"{"swimmers": [[0,0,0]], "target": [10, 0, 1], "actions": [0], "params": {"sped": 1}}"#)
            .contains("unknown field `sped`"));
        assert!(err(
            r#"{"swimmers": [[0,0,0]], "target": [10, 0, 1], "actions": [0], "params": {"dt": -1}}"#
        )
        .contains("dt"));
        assert!(err(
            r#"{"swimmers": [[0,0,0]], "target": [10, 0, 1], "actions": [0], "extra": 1}"#
        )
        .contains("unknown field `extra`"));
        let many = vec!["[0,0,0]"; 65].join(",");
        assert!(err(&format!(r#"{{"swimmers": [{many}], {ok_tail}}}"#)).contains("at most 64"));
    }

    /// Positions of swimmer 0 after every step.
    fn track(text: &str) -> Vec<(f64, f64)> {
        lines(text)
            .iter()
            .map(|l| {
                let p = &l["positions"][0];
                (p[0].as_f64().unwrap(), p[1].as_f64().unwrap())
            })
            .collect()
    }

    #[test]
    fn obstacles_stop_and_slide_swimmers_by_hand() {
        // One swimmer (rho = 0) heading straight up (theta_m = pi/2) at 1 um a step,
        // a wall along y = 2.5: after 2 steps it is at y = 2, the third step is cut at
        // the wall (less the contact margin), and it stays there.
        let head_on = track(
            r#"{"swimmers": [[0, 0, 0]], "target": [50, 50, 1], "actions": [1.5707964, 1.5707964, 1.5707964, 1.5707964],
                "obstacles": [{"segment": [-10, 2.5, 10, 2.5]}]}"#,
        );
        assert!((head_on[1].1 - 2.0).abs() < 1e-5, "{head_on:?}");
        for &(x, y) in &head_on[2..] {
            assert!(y < 2.5 && y > 2.5 - 2e-3, "{head_on:?}");
            assert!(x.abs() < 1e-5);
        }
        // At 45 degrees into the same wall: the part along the wall is kept, so x
        // keeps growing by cos(45 deg) a step while y stays at the wall.
        let c = std::f64::consts::FRAC_1_SQRT_2;
        let slide = track(
            r#"{"swimmers": [[0, 2, 0]], "target": [50, 50, 1], "actions": [0.7853982, 0.7853982, 0.7853982],
                "obstacles": [{"segment": [-10, 2.5, 10, 2.5]}]}"#,
        );
        let (x1, y1) = slide[0];
        assert!(y1 < 2.5 && y1 > 2.498, "{slide:?}");
        assert!(x1 > c - 1e-3 && x1 <= c + 1e-5, "{slide:?}");
        for w in slide.windows(2) {
            assert!((w[1].0 - w[0].0 - c).abs() < 1e-3, "{slide:?}");
            assert!(w[1].1 < 2.5, "{slide:?}");
        }
        // A post dead ahead: the swimmer never enters it.
        for (x, y) in track(
            r#"{"swimmers": [[0, 0, 0]], "target": [50, 50, 1], "actions": [0, 0, 0, 0, 0, 0, 0, 0],
                "obstacles": [{"circle": [5, 0, 2]}]}"#,
        ) {
            assert!(((x - 5.0).powi(2) + y * y).sqrt() > 2.0, "({x}, {y})");
        }
        // Obstacles nowhere near: the same bits as without them.
        let free = r#"{"swimmers": [[0, 0, 0], [6, 0, 1]], "target": [50, 50, 1], "actions": [0.3, 0.1, -0.2]"#;
        assert_eq!(
            lines(&format!("{free}}}")),
            lines(&format!(
                r#"{free}, "obstacles": [{{"circle": [-100, -100, 1]}}]}}"#
            ))
        );
    }

    #[test]
    fn bad_obstacles_are_clear_errors() {
        let err = |t: &str| format!("{:#}", Scenario::parse(t).unwrap_err());
        let s = |o: &str| {
            format!(
                r#"{{"swimmers": [[0, 0, 0]], "target": [50, 50, 1], "actions": [0], "obstacles": [{o}]}}"#
            )
        };
        assert!(err(&s(r#"{"circle": [0.5, 0, 1]}"#))
            .contains("swimmer 0 starts inside or touching obstacle 0"));
        assert!(err(&s(r#"{"segment": [-1, 0, 1, 0]}"#))
            .contains("swimmer 0 starts inside or touching obstacle 0"));
        assert!(err(&s(r#"{"circle": [9, 9, 0]}"#)).contains("radius must be positive"));
        assert!(err(&s(r#"{"segment": [9, 9, 9, 9]}"#)).contains("two ends must differ"));
        assert!(err(&s(r#"{"circle": [9, 9, 1e39]}"#)).contains("not a finite"));
        assert!(err(&s(r#"{"square": [9, 9, 1]}"#)).contains("malformed scenario JSON"));
        assert!(err(&s(r#"{"circle": [9, 9]}"#)).contains("malformed scenario JSON"));
        let many = vec![r#"{"circle": [90, 90, 1]}"#; 33].join(",");
        assert!(err(&s(&many)).contains("at most 32 obstacles"));
    }

    fn track_in(text: &str, map: &str) -> Result<Vec<(f64, f64)>> {
        let map: Map = serde_json::from_str(map).unwrap();
        let mut out = Vec::new();
        Scenario::parse_in(text, Some(map))?.run(&mut out)?;
        Ok(String::from_utf8(out)
            .unwrap()
            .lines()
            .map(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                (
                    v["positions"][0][0].as_f64().unwrap(),
                    v["positions"][0][1].as_f64().unwrap(),
                )
            })
            .collect())
    }

    const BOX: &str = r#"{"bounds": [-5, -5, 5, 5], "obstacles": [{"circle": [0, -3, 1]}],
        "start": [0, 0], "targets": {"box": [2, 2, 4, 4], "r": [0.5, 1]}}"#;

    #[test]
    fn a_map_file_walls_the_scenario_in() {
        let map = BOX;
        // Heading +x at 1 um a step from x = 0: the bound at x = 5 stops it just short
        // (the contact margin), head-on, and it stays there.
        let t = track_in(
            r#"{"swimmers": [[0, 0, 0]], "target": [3, 3, 0.5], "actions": [0, 0, 0, 0, 0, 0, 0, 0]}"#,
            map,
        )
        .unwrap();
        assert!((t[3].0 - 4.0).abs() < 1e-5, "{t:?}");
        for &(x, y) in &t[4..] {
            assert!(x < 5.0 && x > 5.0 - 2e-3 && y.abs() < 1e-6, "{t:?}");
        }
        // Straight down onto the post at (0, -3), r = 1: never inside it.
        let down = r#"{"swimmers": [[0, 0, 0]], "target": [3, 3, 0.5], "actions": [-1.5707964, -1.5707964, -1.5707964, -1.5707964]}"#;
        for (x, y) in track_in(down, map).unwrap() {
            assert!((x * x + (y + 3.0).powi(2)).sqrt() > 1.0, "({x}, {y})");
        }
        // Bad combinations are errors naming the problem.
        let err = |text: &str| format!("{:#}", track_in(text, map).unwrap_err());
        let e = err(
            r#"{"swimmers": [[0, 0, 0]], "target": [3, 3, 0.5], "actions": [0], "obstacles": [{"circle": [-3, 3, 1]}]}"#,
        );
        assert!(e.contains("use one of the two"), "{e}");
        let e = err(r#"{"swimmers": [[6, 0, 0]], "target": [3, 3, 0.5], "actions": [0]}"#);
        assert!(
            e.contains("swimmer 0 starts outside the map's bounds"),
            "{e}"
        );
        let e = err(r#"{"swimmers": [[0, -2.5, 0]], "target": [3, 3, 0.5], "actions": [0]}"#);
        assert!(e.contains("do not fit the map"), "{e}");
    }
}
