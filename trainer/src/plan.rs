//! A planning reference for fastest delivery: a controller that knows the model
//! exactly and searches over `theta_m` on copies of the simulator's state, and the
//! lower bound no controller can beat.
//!
//! # Why
//!
//! A learned policy and the classical baseline can only be called fast or slow against
//! something. The lower bound ([`lower_bound`]) says what physics allows at best: every
//! swimmer moves exactly `v dt` per step, so none can be absorbed before
//! `(|p_i - c| - r) / (v dt)` steps. The planner says what a controller with full
//! knowledge of the model reaches within a bounded search per step; the gap between the
//! two is what the single global control costs (hydrodynamic coupling turns the swimmers
//! that touch by up to 90 degrees, so they cannot all head straight in at once).
//!
//! # The search (lookahead rollout)
//!
//! At every control step, from the true state:
//!
//! 1. candidates: the baseline's angle `a_b` ([`controller::Baseline`]: the nearest free
//!    swimmer straight in), a fan `a_b + k * fan_step` for `k = -fan..=fan`, and for the
//!    `straight_in` free swimmers farthest from the target the angle that sends each
//!    straight in, `bearing_i + rho_i pi/2`;
//! 2. each candidate is held for `hold` steps on a copy of the state, then the baseline
//!    steers the copy for up to `horizon` more steps (by default to the episode's end);
//!    the baseline's angle is also tried held for one step only, which is exactly the
//!    baseline's own continuation;
//! 3. the candidate's cost is the steps the copy took plus, when swimmers are still
//!    free at the horizon, the terminal cost `max_i d_i + sum_weight * mean_i d_i` over
//!    the free swimmers, `d_i = max(0, |p_i - c| - r) / (v dt)` (the max term is the
//!    lower bound of what is left); a copy that leaves the 200 um range costs
//!    [`OUT_OF_RANGE_COST`];
//! 4. the first step of the cheapest candidate is applied (the baseline's on ties), and
//!    the search starts again at the next step.
//!
//! [`Planner::candidates_under`] runs the same search with another base policy in the
//! baseline's place (`trainer distill --rollout-base policy`: the policy being
//! distilled).
//!
//! # Among walls
//!
//! [`Planner::on_map`] runs the same search on a map (issue 12; `trainer distill
//! --map-teacher search`): the map planner ([`controller::Planner`]) takes the
//! baseline's place as base policy and centre of the fan, the copies step by the
//! contact rule ([`State::step_in`], the environment's own bits), and the terminal
//! cost measures each free swimmer's distance along the vessel (the grid's path,
//! [`Navigator::path_length`]) instead of the straight line. Its straight-in
//! candidates aim through walls; the runs here turn them off (`--straight-in 0`).
//! Tuning episodes (`cargo run --release -p trainer --example map_plan_tune --
//! MAP N 10`, evaluation seed 7, not the reported seed 1; `--straight-in 0`), mean
//! steps, every swimmer in unless said:
//!
//! | map, N | map planner | horizon 120 | horizon 250 | horizon 500 |
//! | --- | --- | --- | --- | --- |
//! | `env-4-posts`, 16 | 557.8 | 364.5 (2.8 ms) | | 372.2 (5.3 ms) |
//! | `env-4-posts`, 25 | 598.8 | 566.8 (7.5 ms) | 456.8 (11.2 ms) | 438.4 (14.8 ms) |
//! | `env-4-bend`, 25 | 474.6 | 470.9 (4.2 ms) | | |
//! | `env-4-maze`, 16 | 1929.1 | 1841.7, 90% all in (3.0 ms) | | |
//!
//! (wall time per control step on one of 2 threads of the loaded machine). On the maze
//! a horizon of 60 steps gives 2161.8 steps, 80% all in. Our reading (not tested):
//! cut off far from the target, the terminal cost misleads the search.
//!
//! This is the rollout algorithm of approximate dynamic programming with the baseline
//! as base policy: with the horizon reaching the episode's end a candidate's cost is
//! exactly what it would take, and the baseline's own continuation is always among the
//! candidates. Holding a candidate for several steps lets the search compare sustained
//! turns, which one-step deviations (quickly undone by the baseline) cannot show.
//!
//! Variants compared on tuning episodes (evaluation seed 7, not the reported seed 1;
//! `cargo run --release -p trainer --example plan_tune -- env-2 16 20`), env-2, 16
//! swimmers, 20 episodes, mean steps (baseline 169.2, lower bound 74.2): horizon 20
//! with the terminal cost 348 (40% all-in), horizon 60: 160 (95%), horizon 120: 143,
//! to the end (500): 143; held 3 steps 127, 5 steps 125 (the default), 8 steps 127,
//! 12 steps 176 (85% all-in); a wider fan (6 x 0.15 rad) 124, a narrower one (2 x 0.3)
//! 142, 12 straight-in candidates 123, none 128; also rolling out under a
//! farthest-first rule ([`PlannerConfig::farthest_base`]) 143 against 143 at 4.8 times
//! the cost. env-2-omc, 25 swimmers, 10 episodes: baseline 234, planner 181.
//!
//! # Cost
//!
//! At most `(2 fan + 2 + straight_in) * (hold + horizon)` simulator steps and as many
//! baseline calls per control step ([`PlannerConfig::max_sim_steps`]: 8,080 with the
//! defaults); rollouts stop when the copy's episode ends, so the mean is far lower
//! (about 1,300 over the speed table's episodes, 2-3 ms of wall time per control step
//! on a loaded 2-core machine). `trainer speed` measures and reports both.

use core::f32::consts::FRAC_PI_2;

use clap::Args;
use controller::{Baseline, Controller};
use serde::{Deserialize, Serialize};
use sim::maps::Map;
use sim::nav::Navigator;
use sim::obs::SwarmView;
use sim::{Params, SimError, State};

use crate::env::options::finite_f32;

/// The cost of a candidate whose copy ran out of range (terminated with swimmers
/// left): larger than any finishing time.
pub const OUT_OF_RANGE_COST: f64 = 1.0e9;

/// The planner's search, each setting with its default.
#[derive(Debug, Clone, Copy, PartialEq, Args, Serialize, Deserialize)]
#[command(next_help_heading = "Planner")]
pub struct PlannerConfig {
    /// Steps the baseline steers each candidate's copy after the candidate (0: stop
    /// after the candidate itself).
    #[arg(long, default_value_t = PlannerConfig::DEFAULT.horizon)]
    pub horizon: u32,
    /// Steps each candidate angle is held before the baseline takes over (at least 1).
    #[arg(long, default_value_t = PlannerConfig::DEFAULT.hold)]
    pub hold: u32,
    /// Fan half-size: candidates a_b + k * fan_step for k = -fan..=fan.
    #[arg(long, default_value_t = PlannerConfig::DEFAULT.fan)]
    pub fan: u32,
    /// Angle between neighbouring fan candidates (rad).
    #[arg(long, value_parser = finite_f32, default_value_t = PlannerConfig::DEFAULT.fan_step)]
    pub fan_step: f32,
    /// Straight-in candidates: for this many of the free swimmers farthest from the
    /// target, the angle that sends each straight in.
    #[arg(long, default_value_t = PlannerConfig::DEFAULT.straight_in)]
    pub straight_in: usize,
    /// Weight of the mean remaining distance in the terminal cost (beside the max).
    #[arg(long, value_parser = finite_f32, default_value_t = PlannerConfig::DEFAULT.sum_weight)]
    pub sum_weight: f32,
    /// Also roll every candidate out under the farthest-first rule (the farthest free
    /// swimmer straight in) and keep the cheaper of the two rollouts (doubles the cost).
    #[arg(long, action = clap::ArgAction::Set, default_value_t = PlannerConfig::DEFAULT.farthest_base)]
    pub farthest_base: bool,
}

impl PlannerConfig {
    /// The defaults (chosen on evaluation seeds other than the reported ones).
    pub const DEFAULT: PlannerConfig = PlannerConfig {
        horizon: 500,
        hold: 5,
        fan: 4,
        fan_step: 0.2,
        straight_in: 6,
        sum_weight: 0.25,
        farthest_base: false,
    };

    /// Checks every field; the error names the option.
    pub fn validate(&self) -> Result<(), String> {
        if self.hold == 0 {
            return Err("--hold must be at least 1".into());
        }
        if !(self.fan_step.is_finite() && self.fan_step > 0.0) {
            return Err(format!(
                "--fan-step must be positive, got {}",
                self.fan_step
            ));
        }
        if !(self.sum_weight.is_finite() && self.sum_weight >= 0.0) {
            return Err(format!(
                "--sum-weight must be non-negative, got {}",
                self.sum_weight
            ));
        }
        if self.fan > 64 || self.straight_in > sim::MAX_SWIMMERS {
            return Err(format!(
                "--fan must be at most 64 and --straight-in at most {}",
                sim::MAX_SWIMMERS
            ));
        }
        if self.horizon > 10_000 {
            return Err(format!(
                "--horizon must be at most 10000, got {}",
                self.horizon
            ));
        }
        Ok(())
    }

    /// The command-line flags that set this search, for the settings that differ from
    /// [`PlannerConfig::DEFAULT`] (none for the default), in the order of the fields.
    pub fn flags(&self) -> Vec<String> {
        let d = PlannerConfig::DEFAULT;
        let mut out = Vec::new();
        let mut flag = |differs: bool, name: &str, value: String| {
            if differs {
                out.push(format!("--{name} {value}"));
            }
        };
        flag(
            self.horizon != d.horizon,
            "horizon",
            self.horizon.to_string(),
        );
        flag(self.hold != d.hold, "hold", self.hold.to_string());
        flag(self.fan != d.fan, "fan", self.fan.to_string());
        flag(
            self.fan_step != d.fan_step,
            "fan-step",
            self.fan_step.to_string(),
        );
        flag(
            self.straight_in != d.straight_in,
            "straight-in",
            self.straight_in.to_string(),
        );
        flag(
            self.sum_weight != d.sum_weight,
            "sum-weight",
            self.sum_weight.to_string(),
        );
        flag(
            self.farthest_base != d.farthest_base,
            "farthest-base",
            self.farthest_base.to_string(),
        );
        out
    }

    /// Candidates per control step, at most.
    pub fn max_candidates(&self) -> usize {
        2 * self.fan as usize + 2 + self.straight_in
    }

    /// Simulator steps per control step, at most.
    pub fn max_sim_steps(&self) -> u64 {
        let bases = if self.farthest_base { 2 } else { 1 };
        bases * self.max_candidates() as u64 * (self.hold as u64 + self.horizon as u64)
    }
}

impl Default for PlannerConfig {
    fn default() -> Self {
        PlannerConfig::DEFAULT
    }
}

/// `ceil(max_i (|p_i - c| - r) / (v dt))` over the free swimmers of `state`: no
/// controller delivers every swimmer in fewer steps (each moves exactly `v dt` per
/// step). 0 when every swimmer is in.
///
/// ```
/// use sim::{Params, State, Target};
/// let s = State::new(&[0.0, 0.0], &[0.0, -3.0], &[0.0; 2], Target { x: 10.0, y: 0.0, r: 2.0 }).unwrap();
/// // The farther swimmer is sqrt(109) - 2 = 8.44 um out: 9 steps of 1 um.
/// assert_eq!(trainer::plan::lower_bound(&s, &Params::default()), 9);
/// ```
pub fn lower_bound(state: &State, params: &Params) -> u32 {
    let step = params.speed as f64 * params.dt as f64;
    let t = state.target;
    let far = state
        .x()
        .iter()
        .zip(state.y())
        .zip(state.absorbed())
        .filter(|(_, &a)| !a)
        .map(|((&x, &y), _)| {
            let d = (x as f64 - t.x as f64).hypot(y as f64 - t.y as f64) - t.r as f64;
            d.max(0.0)
        })
        .fold(0.0f64, f64::max);
    // A swimmer on the rim is in after one more step at most; one strictly inside
    // would be absorbed already.
    (far / step).ceil() as u32
}

/// One field angle the planner tried, and what it costs (module docs, step 3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Candidate {
    /// The angle (rad).
    pub angle: f32,
    /// Its cost: steps until every swimmer is in, or the estimate at the horizon.
    pub cost: f64,
}

/// The candidate [`Planner::plan`] applies: the cheapest, the first of the cheapest on
/// ties (the baseline's angle comes first); a zero angle of infinite cost for none.
pub fn choose(candidates: &[Candidate]) -> Candidate {
    let mut best = Candidate {
        angle: candidates.first().map_or(0.0, |c| c.angle),
        cost: f64::INFINITY,
    };
    for c in candidates {
        // Strictly cheaper only: the first wins ties.
        if c.cost < best.cost {
            best = *c;
        }
    }
    best
}

/// The planner (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct Planner {
    config: PlannerConfig,
    params: Params,
    baseline: Baseline,
    /// Among walls ([`Planner::on_map`]): the map planner that steers the copies (it
    /// holds the map's grid, built once).
    map: Option<Box<controller::Planner>>,
}

/// [`controller::Planner`] on a navigator that keeps one target's distances (the
/// same angles, bit for bit, without a breadth-first search per call).
struct OnNav<'a> {
    planner: &'a controller::Planner,
    nav: &'a Navigator,
}

impl Controller for OnNav<'_> {
    fn act_view(&self, view: &SwarmView<'_>) -> controller::Action {
        self.planner.act_nav(view, self.nav)
    }
}

impl Planner {
    /// A planner for the physics `params`.
    pub fn new(config: PlannerConfig, params: Params) -> Result<Planner, String> {
        config.validate()?;
        params.validate().map_err(|e| format!("bad physics: {e}"))?;
        Ok(Planner {
            config,
            params,
            baseline: Baseline::from_params(&params),
            map: None,
        })
    }

    /// The search among the walls of `map` (issue 12): the copies step by the
    /// contact rule ([`State::step_in`]), the map planner ([`controller::Planner`])
    /// is the base policy in the baseline's place, and the terminal cost measures
    /// each free swimmer's distance along the vessel ([`Navigator::path_length`])
    /// instead of the straight line. The farthest-first rollouts are refused: a
    /// swimmer sent straight at the target among walls meets them.
    pub fn on_map(config: PlannerConfig, params: Params, map: &Map) -> Result<Planner, String> {
        if config.farthest_base {
            return Err("--farthest-base cannot be used on a map".into());
        }
        map.validate().map_err(|e| format!("bad map: {e}"))?;
        let mut planner = Planner::new(config, params)?;
        planner.map = Some(Box::new(controller::Planner::new(map, &params)));
        Ok(planner)
    }

    /// The map the search steps among, if any.
    pub fn map(&self) -> Option<&Map> {
        self.map.as_ref().map(|m| m.map())
    }

    /// The search's settings.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// The field angle to apply in `state` (rad, in `(-pi, pi]`), and the simulator
    /// steps the search took.
    pub fn plan(&self, state: &State) -> Result<(f32, u64), SimError> {
        let (candidates, sim_steps) = self.candidates(state)?;
        Ok((choose(&candidates).angle, sim_steps))
    }

    /// Every candidate of the search in `state` with its cost, the baseline's angle
    /// first (what [`Planner::plan`] chooses from), and the simulator steps taken.
    pub fn candidates(&self, state: &State) -> Result<(Vec<Candidate>, u64), SimError> {
        match &self.map {
            None => self.candidates_under(state, &self.baseline),
            Some(m) => {
                let nav = target_nav(m, state);
                let base = OnNav {
                    planner: m,
                    nav: &nav,
                };
                self.search(state, &base, Some(&nav))
            }
        }
    }

    /// [`Planner::candidates`] with another base policy in the baseline's place: its
    /// angle is the first candidate and the centre of the fan, and it steers every
    /// candidate's copy after the hold. With a learned policy as `base`, the cheapest
    /// candidate is what is best if that policy steers on (the rollout algorithm's
    /// improvement of it: its own continuation is the first candidate, so the choice
    /// is never worse than it, by the search's own count). `base` sees the true state
    /// (these presets' camera is ideal).
    pub fn candidates_under(
        &self,
        state: &State,
        base: &dyn Controller,
    ) -> Result<(Vec<Candidate>, u64), SimError> {
        let nav = self.map.as_ref().map(|m| target_nav(m, state));
        self.search(state, base, nav.as_ref())
    }

    /// [`Planner::candidates_under`], the terminal cost measured along `nav`'s
    /// vessel when there is one.
    fn search(
        &self,
        state: &State,
        base: &dyn Controller,
        nav: Option<&Navigator>,
    ) -> Result<(Vec<Candidate>, u64), SimError> {
        let candidates = self.candidate_angles(state, base);
        let mut sim_steps = 0u64;
        let mut costed = Vec::with_capacity(candidates.len());
        for &(angle, hold) in &candidates {
            let (mut cost, steps) = self.cost(state, angle, hold, false, base, nav)?;
            sim_steps += steps;
            if self.config.farthest_base {
                let (c, steps) = self.cost(state, angle, hold, true, base, nav)?;
                sim_steps += steps;
                cost = cost.min(c);
            }
            costed.push(Candidate { angle, cost });
        }
        Ok((costed, sim_steps))
    }

    /// The candidates of the search in `state` without their costs: `(angle, steps
    /// held)` in the search's order. First `base`'s angle held one step (its own
    /// continuation, so that ties keep its choice) and, when `hold > 1`, held `hold`
    /// steps; then the fan `a_b + k fan_step`, `k = -fan..=fan` but 0; then the
    /// straight-in angles of the farthest free swimmers, farthest first (fewer when
    /// fewer are free).
    pub fn candidate_angles(&self, state: &State, base: &dyn Controller) -> Vec<(f32, u32)> {
        let a_b = base.act_view(&state.view()).theta_m;
        let hold = self.config.hold;
        let mut candidates: Vec<(f32, u32)> = Vec::with_capacity(self.config.max_candidates());
        candidates.push((a_b, 1));
        if hold > 1 {
            candidates.push((a_b, hold));
        }
        let fan = self.config.fan as i32;
        for k in (-fan..=fan).filter(|&k| k != 0) {
            candidates.push((
                sim::angle::wrap(a_b + k as f32 * self.config.fan_step),
                hold,
            ));
        }
        candidates.extend(self.straight_in(state).into_iter().map(|a| (a, hold)));
        candidates
    }

    /// The baseline the search rolls out under by default.
    pub fn baseline(&self) -> &Baseline {
        &self.baseline
    }

    /// The farthest-first rule: the angle that sends the free swimmer farthest from
    /// the target straight in (0 when none is free).
    fn farthest_first(&self, state: &State) -> f32 {
        let t = state.target;
        let far = state
            .x()
            .iter()
            .zip(state.y())
            .zip(state.absorbed())
            .enumerate()
            .filter(|(_, (_, &a))| !a)
            .map(|(i, ((&x, &y), _))| ((x - t.x) * (x - t.x) + (y - t.y) * (y - t.y), i))
            .fold(None, |best: Option<(f32, usize)>, c| match best {
                Some(b) if b.0 >= c.0 => Some(b),
                _ => Some(c),
            });
        far.map_or(0.0, |(_, i)| self.straight_in_angle(state, i))
    }

    /// The angle that sends swimmer `i` straight at the target centre:
    /// `bearing_i + rho_i pi/2`.
    fn straight_in_angle(&self, state: &State, i: usize) -> f32 {
        let t = state.target;
        let (x, y) = (state.x()[i], state.y()[i]);
        let rho = sim::rho_i(
            state.x(),
            state.y(),
            i,
            self.params.hyd_coeff,
            self.params.rho_cap,
        );
        sim::angle::wrap(libm::atan2f(t.y - y, t.x - x) + rho * FRAC_PI_2)
    }

    /// The angles that send each of the `straight_in` free swimmers farthest from the
    /// target straight at its centre.
    fn straight_in(&self, state: &State) -> Vec<f32> {
        let t = state.target;
        let mut free: Vec<(f32, usize)> = state
            .x()
            .iter()
            .zip(state.y())
            .zip(state.absorbed())
            .enumerate()
            .filter(|(_, (_, &a))| !a)
            .map(|(i, ((&x, &y), _))| ((x - t.x) * (x - t.x) + (y - t.y) * (y - t.y), i))
            .collect();
        free.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        free.iter()
            .take(self.config.straight_in)
            .map(|&(_, i)| self.straight_in_angle(state, i))
            .collect()
    }

    /// Cost of applying `a` in `state` (see the module docs), `base` steering after
    /// the hold (the farthest-first rule instead when `farthest`), and the steps
    /// simulated; among the walls of the search's map, with `nav`'s distances for the
    /// terminal cost.
    fn cost(
        &self,
        state: &State,
        a: f32,
        hold: u32,
        farthest: bool,
        base: &dyn Controller,
        nav: Option<&Navigator>,
    ) -> Result<(f64, u64), SimError> {
        let map = self.map();
        let mut s = state.clone();
        let start = s.steps;
        let mut taken = 0u64;
        let mut out_of_range = false;
        for k in 0..(hold + self.config.horizon) {
            let theta = if k < hold {
                a
            } else if farthest {
                self.farthest_first(&s)
            } else {
                base.act_view(&s.view()).theta_m
            };
            let r = match map {
                Some(map) => s.step_in(&self.params, map, theta)?,
                None => s.step(&self.params, theta)?,
            };
            taken += 1;
            if r.terminated || r.truncated {
                // Terminated with swimmers left: the swarm's mean went out of range.
                out_of_range = r.terminated && s.absorbed_count() < s.len();
                break;
            }
        }
        let elapsed = (s.steps - start) as f64;
        let free = s.absorbed().iter().filter(|&&x| !x).count();
        if free == 0 {
            return Ok((elapsed, taken));
        }
        if out_of_range {
            return Ok((OUT_OF_RANGE_COST, taken));
        }
        let step = self.params.speed as f64 * self.params.dt as f64;
        let t = s.target;
        let along = nav.and_then(|n| n.path_lengths(&t));
        let (mut max, mut sum) = (0.0f64, 0.0f64);
        for ((&x, &y), _) in s
            .x()
            .iter()
            .zip(s.y())
            .zip(s.absorbed())
            .filter(|(_, &a)| !a)
        {
            // Along the vessel where the grid has a path from the swimmer's cell, else
            // the straight line.
            let length = match along.as_ref().and_then(|f| f(x, y)) {
                Some(l) => l as f64,
                None => (x as f64 - t.x as f64).hypot(y as f64 - t.y as f64),
            };
            let d = (length - t.r as f64).max(0.0) / step;
            max = max.max(d);
            sum += d;
        }
        let mean = sum / free as f64;
        Ok((elapsed + max + self.config.sum_weight as f64 * mean, taken))
    }
}

/// One episode the planner steered ([`Planner::steer`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Planned {
    /// Steps until the episode ended.
    pub steps: u32,
    /// Swimmers absorbed at the end.
    pub absorbed: u32,
    /// Every swimmer absorbed.
    pub all_in: bool,
    /// Control steps planned (one search each).
    pub control_steps: u64,
    /// Simulator steps the searches took, in all.
    pub sim_steps: u64,
    /// Simulator steps of the dearest search.
    pub max_sim_steps: u64,
}

impl Planner {
    /// Steers `env`'s episode, reset by the caller, to its end: every step the
    /// planner's angle in the true state (the presets it runs on have an ideal
    /// camera).
    pub fn steer(&self, env: &mut sim::SwarmEnv) -> Result<Planned, SimError> {
        let (mut control_steps, mut sim_steps, mut max_sim_steps) = (0u64, 0u64, 0u64);
        loop {
            let (theta_m, n) = self.plan(env.state())?;
            control_steps += 1;
            sim_steps += n;
            max_sim_steps = max_sim_steps.max(n);
            let r = env.step_state(theta_m)?;
            if r.terminated || r.truncated {
                break;
            }
        }
        let s = env.state();
        Ok(Planned {
            steps: s.steps,
            absorbed: s.absorbed_count() as u32,
            all_in: s.absorbed_count() == s.len(),
            control_steps,
            sim_steps,
            max_sim_steps,
        })
    }
}

/// `planner`'s navigator with `state`'s target's distances kept.
fn target_nav(planner: &controller::Planner, state: &State) -> Navigator {
    let mut nav = planner.navigator().clone();
    nav.set_target(&state.target);
    nav
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::rollout;
    use sim::{EnvConfig, Preset, SwarmEnv};

    #[test]
    fn bad_settings_are_errors() {
        let p = Params::default();
        let d = PlannerConfig::DEFAULT;
        assert!(Planner::new(PlannerConfig { hold: 0, ..d }, p).is_err());
        assert!(Planner::new(
            PlannerConfig {
                fan_step: f32::NAN,
                ..d
            },
            p
        )
        .is_err());
        assert!(Planner::new(
            PlannerConfig {
                sum_weight: -1.0,
                ..d
            },
            p
        )
        .is_err());
        assert!(Planner::new(
            PlannerConfig {
                horizon: 20_000,
                ..d
            },
            p
        )
        .is_err());
        let bad = Params {
            speed: -1.0,
            ..Params::default()
        };
        assert!(Planner::new(d, bad).is_err());
        assert_eq!(d.max_candidates(), 16);
        assert_eq!(d.max_sim_steps(), 16 * 505);
    }

    #[test]
    fn the_planner_is_never_slower_than_the_bound_and_beats_the_baseline_here() {
        let env = EnvConfig::preset(Preset::Env0, 9);
        let planner = Planner::new(PlannerConfig::DEFAULT, env.params).unwrap();
        let mut e = SwarmEnv::new(env).unwrap();
        e.reset(Some(5)).unwrap();
        let bound = lower_bound(e.state(), &env.params);
        let mut max_steps = 0;
        loop {
            let (a, n) = planner.plan(e.state()).unwrap();
            assert!(n <= PlannerConfig::DEFAULT.max_sim_steps());
            max_steps = max_steps.max(n);
            let r = e.step_state(a).unwrap();
            if r.terminated || r.truncated {
                break;
            }
        }
        let planned = e.state().steps;
        assert_eq!(e.state().absorbed_count(), 9);
        let base = rollout(&Baseline::from_params(&env.params), &mut e, 5, &mut []).unwrap();
        assert!(
            bound <= planned && planned < base.steps,
            "{bound} {planned} {}",
            base.steps
        );
        assert!(max_steps > 0);
    }

    /// A controller that always asks for one angle.
    struct Fixed(f32);

    impl Controller for Fixed {
        fn act_view(&self, _: &sim::obs::SwarmView<'_>) -> controller::Action {
            controller::Action {
                theta_m: self.0,
                status: controller::Status::Ok,
            }
        }
    }

    /// Under the baseline the search is `candidates`' (and `plan` its cheapest, the
    /// first of equals); under another base policy its angle comes first and its
    /// first candidate costs exactly what that policy's own rollout takes to finish.
    #[test]
    fn the_search_under_a_base_policy_starts_from_its_continuation() {
        let env = EnvConfig::preset(Preset::Env2, 9);
        let planner = Planner::new(PlannerConfig::DEFAULT, env.params).unwrap();
        let mut e = SwarmEnv::new(env).unwrap();
        e.reset(Some(11)).unwrap();
        let state = e.state().clone();
        let (c, n) = planner.candidates(&state).unwrap();
        let baseline = Baseline::from_params(&env.params);
        assert_eq!(
            (c.clone(), n),
            planner.candidates_under(&state, &baseline).unwrap()
        );
        let (a, m) = planner.plan(&state).unwrap();
        assert_eq!((a.to_bits(), m), (choose(&c).angle.to_bits(), n));
        assert!(c.iter().all(|x| x.cost >= choose(&c).cost));
        // Steering straight at the target from the swarm's side of it: a base that
        // finishes, slowly.
        let t = state.target;
        let (mx, my) = sim::obs::mean_position(state.x(), state.y());
        let toward = libm::atan2f(t.y - my, t.x - mx);
        let fixed = Fixed(toward);
        let (cu, _) = planner.candidates_under(&state, &fixed).unwrap();
        assert_eq!(cu[0].angle, toward);
        let mut s = state.clone();
        let mut steps = 0u32;
        loop {
            let r = s.step(&env.params, toward).unwrap();
            steps += 1;
            if r.terminated || r.truncated {
                break;
            }
        }
        if s.absorbed_count() == s.len() {
            assert_eq!(cu[0].cost, steps as f64);
        } else {
            assert!(
                cu[0].cost > steps as f64,
                "unfinished copies cost more than their steps"
            );
        }
        assert_ne!(cu, c);
    }

    /// Among walls the search's copies step by the contact rule and roll out under the
    /// map planner: the map planner's own continuation (the first candidate) costs
    /// exactly the steps the map planner takes to finish the episode from there in the
    /// environment, and the chosen angle is never dearer. The terminal cost measures
    /// along the vessel (a copy cut off at the horizon costs more than its steps).
    #[test]
    #[cfg_attr(
        debug_assertions,
        ignore = "slow in a debug build; run cargo test --release"
    )]
    fn among_walls_the_first_candidate_is_the_map_planners_own_episode() {
        let env = EnvConfig::preset(Preset::Env4Bend, 4);
        let map = env.map.unwrap();
        let d = PlannerConfig {
            straight_in: 0,
            ..PlannerConfig::DEFAULT
        };
        let planner = Planner::on_map(d, env.params, &map).unwrap();
        assert_eq!(planner.map(), Some(&map));
        let map_planner = controller::Planner::new(&map, &env.params);
        let mut e = SwarmEnv::new(env).unwrap();
        e.reset(Some(3)).unwrap();
        // Some steps in, so that the state is not a reset's.
        for _ in 0..40 {
            let a = map_planner
                .act_view_in(&e.state().view(), Some(&map))
                .theta_m;
            e.step_state(a).unwrap();
        }
        let state = e.state().clone();
        let (c, n) = planner.candidates(&state).unwrap();
        assert_eq!(c.len(), 2 + 2 * d.fan as usize);
        assert!(n > 0);
        let first = map_planner.act_view_in(&state.view(), Some(&map)).theta_m;
        assert_eq!(c[0].angle.to_bits(), first.to_bits());
        let done = state.steps;
        let r = rollout(&map_planner, &mut e, 3, &mut []).unwrap();
        assert!(r.all_absorbed);
        assert!(
            r.steps - done < d.horizon,
            "the bend finishes within the horizon"
        );
        assert_eq!(c[0].cost, f64::from(r.steps - done));
        assert!(choose(&c).cost <= c[0].cost);
        // Cut off after 10 steps (held 1, then 9 more), the copy costs its 10 steps
        // plus the terminal cost along the vessel, computed here by hand from the
        // environment's state 10 steps on.
        let short = Planner::on_map(PlannerConfig { horizon: 9, ..d }, env.params, &map).unwrap();
        let (cut, _) = short.candidates(&state).unwrap();
        let mut e = SwarmEnv::new(env).unwrap();
        e.reset(Some(3)).unwrap();
        for _ in 0..(done + 10) {
            let a = map_planner
                .act_view_in(&e.state().view(), Some(&map))
                .theta_m;
            e.step_state(a).unwrap();
        }
        let later = e.state();
        let mut nav = Navigator::new(&map);
        nav.set_target(&later.target);
        let step = f64::from(env.params.speed) * f64::from(env.params.dt);
        let (mut max, mut sum, mut free, mut straight_max) = (0.0f64, 0.0f64, 0, 0.0f64);
        for i in (0..later.len()).filter(|&i| !later.absorbed()[i]) {
            let (x, y, t) = (later.x()[i], later.y()[i], later.target);
            let along = nav.path_length(x, y, &t).unwrap() as f64;
            let d = (along - f64::from(t.r)).max(0.0) / step;
            let line = (f64::from(x) - f64::from(t.x)).hypot(f64::from(y) - f64::from(t.y));
            straight_max = straight_max.max((line - f64::from(t.r)).max(0.0) / step);
            max = max.max(d);
            sum += d;
            free += 1;
        }
        assert!(free > 0, "swimmers still out after 10 more steps");
        let by_hand = 10.0 + max + f64::from(d.sum_weight) * sum / free as f64;
        assert_eq!(cut[0].cost, by_hand);
        // Round the bend's corner the vessel is longer than the straight line.
        assert!(max > straight_max, "{max} {straight_max}");
        // Bad settings and maps are errors.
        assert!(Planner::on_map(
            PlannerConfig {
                farthest_base: true,
                ..d
            },
            env.params,
            &map
        )
        .unwrap_err()
        .contains("--farthest-base"));
        let mut bad = map;
        bad.bounds[0] = f32::NAN;
        assert!(Planner::on_map(d, env.params, &bad)
            .unwrap_err()
            .contains("bad map"));
    }

    #[test]
    fn lower_bound_is_zero_when_all_are_in() {
        let t = sim::Target {
            x: 1.0,
            y: 0.0,
            r: 0.9,
        };
        let mut s = State::new(&[0.0], &[0.0], &[0.0], t).unwrap();
        assert_eq!(lower_bound(&s, &Params::default()), 1);
        s.step(&Params::default(), 0.0).unwrap();
        assert_eq!(lower_bound(&s, &Params::default()), 0);
    }
}
