//! `swarmnav._swarmnav`: the Rust half of the Python package.
//!
//! Why a thin layer: every fact lives in a crate already. The environment is
//! `sim::SwarmEnv`, its configuration comes from the trainer's
//! `env_config(preset, swimmers, &EnvOptions)` (so a Python environment is exactly a
//! run's environment), the action rule is the trainer's (clip to `[-pi, pi]`, then
//! `sim::obs::field_angle`), and controllers are the controller crate's. This file
//! only converts values and errors; `swarmnav/__init__.py` adds Gymnasium's classes.
//!
//! Nothing here panics on a caller's input: every argument is checked and turned into
//! a `ValueError` (or `FileNotFoundError`, `RuntimeError` for a step out of turn) that
//! names the problem. Observations cross as little-endian `f32` bytes, so no float is
//! rounded on the way.

use core::f32::consts::PI;
use std::path::PathBuf;

use controller::{Baseline, OwnedPolicy, Status};
use pyo3::exceptions::{PyFileNotFoundError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use serde_json::{Map, Value};
use sim::obs::SwarmView;
use sim::{Curriculum, EnvConfig, Preset, SwarmEnv};
use trainer::env::options::{env_config, EnvOptions, OptionError};

fn value_error(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// The preset of `name`, or an error that lists the names.
fn preset(name: &str) -> PyResult<Preset> {
    Preset::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
        value_error(format!(
            "unknown preset {name:?}; the presets are {}",
            names.join(", ")
        ))
    })
}

/// The option names `EnvOptions` knows, at any depth of its serde form, with the
/// object path that holds each.
fn option_paths(defaults: &Map<String, Value>) -> Vec<(String, Vec<String>)> {
    let mut out = Vec::new();
    for (k, v) in defaults {
        match v {
            Value::Object(inner) => {
                for (name, mut path) in option_paths(inner) {
                    path.insert(0, k.clone());
                    out.push((name, path));
                }
            }
            _ => out.push((k.clone(), Vec::new())),
        }
    }
    out
}

/// `EnvOptions` from a flat JSON object of options (`{"speed": 20, "encoding": "ego"}`).
///
/// Each key is looked up in the serde form of `EnvOptions::default()`, at the top or
/// inside its nested groups (physics, target, and whatever groups land later), so every
/// option the trainer has is accepted without a list here. Dashes count as underscores.
/// Unknown keys are an error naming all of them.
pub fn env_options(json: &str) -> PyResult<EnvOptions> {
    let given: Map<String, Value> = serde_json::from_str(json)
        .map_err(|e| value_error(format!("options must be a JSON object: {e}")))?;
    let Value::Object(mut merged) = serde_json::to_value(EnvOptions::default())
        .map_err(|e| PyRuntimeError::new_err(format!("cannot describe the options: {e}")))?
    else {
        return Err(PyRuntimeError::new_err("the options are not a JSON object"));
    };
    let paths = option_paths(&merged);
    let mut unknown = Vec::new();
    for (key, value) in given {
        let name = key.replace('-', "_");
        let Some((_, path)) = paths.iter().find(|(n, _)| *n == name) else {
            unknown.push(key);
            continue;
        };
        let mut slot = &mut merged;
        for group in path {
            slot = match slot.get_mut(group) {
                Some(Value::Object(m)) => m,
                _ => {
                    return Err(PyRuntimeError::new_err(format!(
                        "option group {group} lost"
                    )))
                }
            };
        }
        slot.insert(name, value);
    }
    if !unknown.is_empty() {
        unknown.sort();
        let mut known: Vec<String> = paths.into_iter().map(|(n, _)| n).collect();
        known.sort();
        return Err(value_error(format!(
            "unknown option{} {}; the options are {}",
            if unknown.len() == 1 { "" } else { "s" },
            unknown.join(", "),
            known.join(", ")
        )));
    }
    serde_json::from_value(Value::Object(merged))
        .map_err(|e| value_error(format!("bad option value: {e}")))
}

/// Refuses the options that act on the trainer's side of the environment, not on the
/// simulator: the raw environment of `make` would take them and change nothing.
/// Reward shaping and the step cost change what the learner is paid; the swarm-size
/// range and the tracking dropouts belong to the any-size trainer's padded
/// observation, and the observation statistics to the trainer's normaliser. Their
/// defaults are accepted.
fn learner_side(o: &EnvOptions) -> PyResult<()> {
    let defaults = EnvOptions::default();
    let reward = "is the trainer's reward for its learner; make() is the raw environment \
                  (reward = swimmers absorbed): add it with a gymnasium RewardWrapper";
    let anysize = "belongs to the any-size trainer (trainer train --net anysize); \
                   make() has one swarm size and tracks every swimmer";
    let refused = [
        ("shaping", o.shaping != defaults.shaping, reward),
        ("step_cost", o.step_cost != defaults.step_cost, reward),
        (
            "obs_norm",
            o.obs_norm != defaults.obs_norm,
            "is the trainer's observation normaliser; make() gives raw observations: \
             normalise them with a gymnasium NormalizeObservation wrapper",
        ),
        ("swimmers_range", o.swimmers_range.is_some(), anysize),
        ("dropout", o.dropout != defaults.dropout, anysize),
        (
            "dropout_return",
            o.dropout_return != defaults.dropout_return,
            anysize,
        ),
    ];
    match refused.iter().find(|(_, given, _)| *given) {
        Some((name, _, why)) => Err(value_error(format!("option {name} {why}"))),
        None => Ok(()),
    }
}

/// The environment of `preset`, `swimmers` and the options, checked as the trainer checks.
fn config(
    preset_name: &str,
    swimmers: i64,
    options_json: &str,
) -> PyResult<(EnvConfig, Option<Curriculum>)> {
    let p = preset(preset_name)?;
    if swimmers < 1 || swimmers > sim::MAX_SWIMMERS as i64 {
        return Err(value_error(format!(
            "swimmers must be between 1 and {}, got {swimmers}",
            sim::MAX_SWIMMERS
        )));
    }
    let options = env_options(options_json)?;
    let checked = env_config(p, swimmers as usize, &options).map_err(|e| match e {
        OptionError::Invalid { option, why } => value_error(format!(
            "option {} {why}",
            option.trim_start_matches("--").replace('-', "_")
        )),
        other => value_error(other.to_string()),
    })?;
    learner_side(&options)?;
    Ok(checked)
}

fn f32_bytes<'py>(py: Python<'py>, values: &[f32]) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    PyBytes::new(py, &bytes)
}

/// One environment: `sim::SwarmEnv` with the trainer's action rule and curriculum.
struct Single {
    env: SwarmEnv,
    curriculum: Option<Curriculum>,
    obs: Vec<f32>,
}

/// What one step did.
struct Outcome {
    reward: u32,
    terminated: bool,
    truncated: bool,
    theta_m: f32,
}

impl Single {
    fn new(config: EnvConfig, curriculum: Option<Curriculum>) -> PyResult<Single> {
        let env =
            SwarmEnv::new(config).map_err(|e| value_error(format!("bad environment: {e}")))?;
        Ok(Single {
            env,
            curriculum,
            obs: vec![0.0; config.obs_len()],
        })
    }

    /// Resets; the curriculum's half-width follows `episodes_finished`.
    fn reset(&mut self, seed: Option<u64>, episodes_finished: u64) -> PyResult<()> {
        if let Some(c) = &self.curriculum {
            self.env
                .set_target_half_width(c.half_width(episodes_finished))
                .map_err(|e| value_error(format!("curriculum: {e}")))?;
        }
        self.env
            .reset(seed)
            .map_err(|e| value_error(format!("cannot reset: {e}")))?;
        self.observe()
    }

    fn observe(&mut self) -> PyResult<()> {
        self.env
            .observe(&mut self.obs)
            .map_err(|e| PyRuntimeError::new_err(format!("cannot encode the observation: {e}")))?;
        Ok(())
    }

    /// The trainer's rule: clip to `[-pi, pi]`, turn into a field angle, step.
    fn step(&mut self, action: f32) -> PyResult<Outcome> {
        if action.is_nan() {
            return Err(value_error("the action is NaN"));
        }
        let a = action.clamp(-PI, PI);
        // The encoding's frame, with the map for `ego-path`.
        let theta_m = self.env.field_angle(&self.env.camera_view(), a);
        let r = self.env.step_state(theta_m).map_err(|e| match e {
            sim::SimError::EpisodeOver => PyRuntimeError::new_err(
                "the episode is over (or never started): call reset() first",
            ),
            other => value_error(format!("cannot step: {other}")),
        })?;
        self.observe()?;
        Ok(Outcome {
            reward: r.reward,
            terminated: r.terminated,
            truncated: r.truncated,
            theta_m,
        })
    }

    fn absorbed(&self) -> u32 {
        self.env.state().absorbed().iter().filter(|&&a| a).count() as u32
    }
}

/// A view as a Python dict: `x`, `y`, `phi`, `absorbed` lists and `target` `(x, y, r)`.
fn view_dict<'py>(py: Python<'py>, v: &SwarmView<'_>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("x", v.x.to_vec())?;
    d.set_item("y", v.y.to_vec())?;
    d.set_item("phi", v.phi.to_vec())?;
    d.set_item("absorbed", v.absorbed.to_vec())?;
    d.set_item("target", (v.target.x, v.target.y, v.target.r))?;
    Ok(d)
}

/// One raw environment (no normalisation), as `swarmnav.SwarmEnv` drives it.
#[pyclass(module = "swarmnav._swarmnav")]
struct RawEnv {
    inner: Single,
    episodes_finished: u64,
    running: bool,
}

#[pymethods]
impl RawEnv {
    #[new]
    fn new(preset: &str, swimmers: i64, options_json: &str) -> PyResult<Self> {
        let (cfg, curriculum) = config(preset, swimmers, options_json)?;
        Ok(RawEnv {
            inner: Single::new(cfg, curriculum)?,
            episodes_finished: 0,
            running: false,
        })
    }

    /// Length of an observation.
    #[getter]
    fn obs_len(&self) -> usize {
        self.inner.obs.len()
    }

    /// The environment's configuration (sim::EnvConfig) as JSON.
    fn config_json(&self) -> PyResult<String> {
        serde_json::to_string(self.inner.env.config())
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Resets (seed None continues the environment's stream); the observation's bytes.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<Bound<'py, PyBytes>> {
        self.inner.reset(seed, self.episodes_finished)?;
        self.running = true;
        Ok(f32_bytes(py, &self.inner.obs))
    }

    /// Steps: (observation bytes, reward, terminated, truncated, theta_m).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: f32,
    ) -> PyResult<(Bound<'py, PyBytes>, u32, bool, bool, f32)> {
        let o = self.inner.step(action)?;
        if o.terminated || o.truncated {
            self.running = false;
            self.episodes_finished += 1;
        }
        Ok((
            f32_bytes(py, &self.inner.obs),
            o.reward,
            o.terminated,
            o.truncated,
            o.theta_m,
        ))
    }

    /// Swimmers absorbed so far in this episode.
    fn absorbed(&self) -> u32 {
        self.inner.absorbed()
    }

    /// Steps done in this episode.
    fn steps(&self) -> u32 {
        self.inner.env.state().steps
    }

    /// Episodes finished so far (the curriculum's `e`).
    #[getter]
    fn episodes_finished(&self) -> u64 {
        self.episodes_finished
    }

    /// The true state as a dict (x, y, phi, absorbed, target, steps).
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.env.state();
        let d = view_dict(py, &s.view())?;
        d.set_item("steps", s.steps)?;
        Ok(d)
    }

    /// What the camera shows (the true state unless a camera effect is on).
    fn camera<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        view_dict(py, &self.inner.env.camera_view())
    }
}

/// `num_envs` raw environments stepped in one call, with Gymnasium 1.x's next-step
/// autoreset: an environment whose previous step ended is reset (its action ignored)
/// and reports reward 0 and no end.
#[pyclass(module = "swarmnav._swarmnav")]
struct RawVecEnv {
    envs: Vec<Single>,
    pending_reset: Vec<bool>,
    episodes_finished: u64,
    started: bool,
}

#[pymethods]
impl RawVecEnv {
    #[new]
    fn new(preset: &str, swimmers: i64, num_envs: i64, options_json: &str) -> PyResult<Self> {
        if !(1..=4096).contains(&num_envs) {
            return Err(value_error(format!(
                "num_envs must be between 1 and 4096, got {num_envs}"
            )));
        }
        let (cfg, curriculum) = config(preset, swimmers, options_json)?;
        let envs = (0..num_envs)
            .map(|_| Single::new(cfg, curriculum))
            .collect::<PyResult<Vec<_>>>()?;
        Ok(RawVecEnv {
            pending_reset: vec![false; envs.len()],
            envs,
            episodes_finished: 0,
            started: false,
        })
    }

    #[getter]
    fn obs_len(&self) -> usize {
        self.envs[0].obs.len()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Resets every environment, environment `i` with `seeds[i]`; the observations'
    /// bytes (`num_envs x obs_len`, row per environment).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: Vec<Option<u64>>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        if seeds.len() != self.envs.len() {
            return Err(value_error(format!(
                "{} seeds for {} environments",
                seeds.len(),
                self.envs.len()
            )));
        }
        for (env, seed) in self.envs.iter_mut().zip(seeds) {
            env.reset(seed, self.episodes_finished)?;
        }
        self.pending_reset.iter_mut().for_each(|p| *p = false);
        self.started = true;
        Ok(self.obs_bytes(py))
    }

    /// Steps every environment: (observation bytes, rewards, terminated, truncated,
    /// absorbed so far, steps so far, theta_m applied; NaN for an autoreset).
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: Vec<f32>,
    ) -> PyResult<(
        Bound<'py, PyBytes>,
        Vec<u32>,
        Vec<bool>,
        Vec<bool>,
        Vec<u32>,
        Vec<u32>,
        Vec<f32>,
    )> {
        if !self.started {
            return Err(PyRuntimeError::new_err("call reset() before step()"));
        }
        let n = self.envs.len();
        if actions.len() != n {
            return Err(value_error(format!(
                "{} actions for {n} environments",
                actions.len()
            )));
        }
        if let Some(i) = actions.iter().position(|a| a.is_nan()) {
            return Err(value_error(format!("the action of environment {i} is NaN")));
        }
        let (mut rewards, mut terminated, mut truncated) =
            (vec![0; n], vec![false; n], vec![false; n]);
        let mut theta = vec![f32::NAN; n];
        for i in 0..n {
            if self.pending_reset[i] {
                self.envs[i].reset(None, self.episodes_finished)?;
                self.pending_reset[i] = false;
                continue;
            }
            let o = self.envs[i].step(actions[i])?;
            rewards[i] = o.reward;
            terminated[i] = o.terminated;
            truncated[i] = o.truncated;
            theta[i] = o.theta_m;
            if o.terminated || o.truncated {
                self.pending_reset[i] = true;
                self.episodes_finished += 1;
            }
        }
        let absorbed = self.envs.iter().map(Single::absorbed).collect();
        let steps = self.envs.iter().map(|e| e.env.state().steps).collect();
        Ok((
            self.obs_bytes(py),
            rewards,
            terminated,
            truncated,
            absorbed,
            steps,
            theta,
        ))
    }

    /// Episodes finished so far across all environments (the curriculum's `e`).
    #[getter]
    fn episodes_finished(&self) -> u64 {
        self.episodes_finished
    }

    /// The true state of environment `i`.
    fn state<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyDict>> {
        let e = self
            .envs
            .get(i)
            .ok_or_else(|| value_error(format!("environment {i} of {}", self.envs.len())))?;
        let s = e.env.state();
        let d = view_dict(py, &s.view())?;
        d.set_item("steps", s.steps)?;
        Ok(d)
    }
}

impl RawVecEnv {
    fn obs_bytes<'py>(&self, py: Python<'py>) -> Bound<'py, PyBytes> {
        let all: Vec<f32> = self
            .envs
            .iter()
            .flat_map(|e| e.obs.iter().copied())
            .collect();
        f32_bytes(py, &all)
    }
}

/// What a controller is made of.
enum Kind {
    Owned(OwnedPolicy),
    Stored(&'static controller::policies::ExportedPolicy),
    Baseline(Baseline),
}

/// A controller: a trained policy (from a run directory or compiled in) or the
/// classical baseline.
#[pyclass(module = "swarmnav._swarmnav")]
struct RawController {
    kind: Kind,
    name: String,
}

fn status_error(status: Status) -> PyErr {
    value_error(format!("the controller refused the input: {status:?}"))
}

impl RawController {
    fn act_on(&self, view: &SwarmView<'_>) -> PyResult<f32> {
        let a = match &self.kind {
            Kind::Owned(p) => p
                .as_ref()
                .map_err(|e| value_error(format!("bad policy: {e}")))?
                .act_view(view),
            Kind::Stored(p) => p.policy.act_view(view),
            Kind::Baseline(b) => b.act_view(view),
        };
        match a.status {
            Status::Ok => Ok(a.theta_m),
            s => Err(status_error(s)),
        }
    }
}

#[pymethods]
impl RawController {
    /// A policy from a run directory's checkpoint.bin.
    #[staticmethod]
    fn from_run(run_dir: PathBuf) -> PyResult<Self> {
        let file = run_dir.join(trainer::rundir::CHECKPOINT_FILE);
        if !file.is_file() {
            return Err(PyFileNotFoundError::new_err(format!(
                "no {} in {} (is it a run directory?)",
                trainer::rundir::CHECKPOINT_FILE,
                run_dir.display()
            )));
        }
        let ck = trainer::rundir::checkpoint::Checkpoint::load(&run_dir).map_err(|e| {
            let mut msg = e.to_string();
            let mut src = std::error::Error::source(&e);
            while let Some(s) = src {
                msg.push_str(&format!(": {s}"));
                src = s.source();
            }
            value_error(msg)
        })?;
        let owned = trainer::algo::policy::owned_policy(&ck.trainer)
            .map_err(|e| value_error(format!("the run's policy does not fit a controller: {e}")))?;
        owned
            .as_ref()
            .map_err(|e| value_error(format!("the run's policy is not a valid controller: {e}")))?;
        Ok(RawController {
            kind: Kind::Owned(owned),
            name: ck.config.name.clone(),
        })
    }

    /// A policy compiled into the controller crate, by name.
    #[staticmethod]
    fn compiled(name: &str) -> PyResult<Self> {
        let p = controller::policies::find(name).ok_or_else(|| {
            let names: Vec<&str> = controller::policies::ALL
                .iter()
                .map(|p| p.meta.name)
                .collect();
            value_error(format!(
                "no compiled-in policy {name:?}; there are {}",
                names.join(", ")
            ))
        })?;
        Ok(RawController {
            kind: Kind::Stored(p),
            name: name.to_string(),
        })
    }

    /// The classical baseline for the physics of `options_json` (hyd_coeff, rho_cap).
    #[staticmethod]
    fn baseline(hyd_coeff: f32, rho_cap: f32) -> PyResult<Self> {
        let params = sim::Params {
            hyd_coeff,
            rho_cap,
            ..sim::Params::default()
        };
        params
            .validate()
            .map_err(|e| value_error(format!("bad baseline parameters: {e}")))?;
        Ok(RawController {
            kind: Kind::Baseline(Baseline::from_params(&params)),
            name: "baseline".into(),
        })
    }

    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// Swarm size the policy was trained for (None for the baseline).
    #[getter]
    fn swimmers(&self) -> Option<usize> {
        match &self.kind {
            Kind::Owned(p) => Some(p.swimmers),
            Kind::Stored(p) => Some(p.meta.swimmers),
            Kind::Baseline(_) => None,
        }
    }

    /// The policy's observation encoding (None for the baseline).
    #[getter]
    fn encoding(&self) -> Option<&'static str> {
        match &self.kind {
            Kind::Owned(p) => Some(p.encoding.name()),
            Kind::Stored(p) => Some(p.meta.encoding.name()),
            Kind::Baseline(_) => None,
        }
    }

    /// Length of the observation the policy reads (None for the baseline).
    #[getter]
    fn obs_len(&self) -> Option<usize> {
        match &self.kind {
            Kind::Owned(p) => Some(p.encoding.len(p.swimmers)),
            Kind::Stored(p) => Some(p.policy.obs_len()),
            Kind::Baseline(_) => None,
        }
    }

    /// theta_m for a swarm state: equal-length x, y, phi, absorbed and the target.
    fn act_state(
        &self,
        x: Vec<f32>,
        y: Vec<f32>,
        phi: Vec<f32>,
        absorbed: Vec<bool>,
        target: (f32, f32, f32),
    ) -> PyResult<f32> {
        let n = x.len();
        if y.len() != n || phi.len() != n || absorbed.len() != n {
            return Err(value_error(format!(
                "x, y, phi and absorbed must have the same length, got {n}, {}, {} and {}",
                y.len(),
                phi.len(),
                absorbed.len()
            )));
        }
        if let Some(want) = self.swimmers() {
            if n != want {
                return Err(value_error(format!(
                    "the policy was trained for {want} swimmers, got {n}"
                )));
            }
        }
        let target = sim::Target {
            x: target.0,
            y: target.1,
            r: target.2,
        };
        self.act_on(&SwarmView {
            x: &x,
            y: &y,
            phi: &phi,
            absorbed: &absorbed,
            target,
        })
    }

    /// theta_m for an encoded observation (the policy's encoding; in the turned frame
    /// for `ego`, where the environment adds the bearing as it steps).
    fn act_obs(&self, obs: Vec<f32>) -> PyResult<f32> {
        let want = self.obs_len().ok_or_else(|| {
            value_error("the baseline acts on a swarm state, not on an observation")
        })?;
        if obs.len() != want {
            return Err(value_error(format!(
                "the policy reads observations of length {want}, got {}",
                obs.len()
            )));
        }
        let a = match &self.kind {
            Kind::Owned(p) => p
                .as_ref()
                .map_err(|e| value_error(format!("bad policy: {e}")))?
                .act_obs(&obs),
            Kind::Stored(p) => match p.policy {
                controller::policies::StoredPolicy::F32(q) => q.act_obs(&obs),
                controller::policies::StoredPolicy::Bf16(q) => q.act_obs(&obs),
            },
            Kind::Baseline(_) => unreachable_baseline()?,
        };
        match a.status {
            Status::Ok => Ok(a.theta_m),
            s => Err(status_error(s)),
        }
    }
}

fn unreachable_baseline() -> PyResult<controller::Action> {
    Err(value_error(
        "the baseline acts on a swarm state, not on an observation",
    ))
}

/// Every preset's name.
#[pyfunction]
fn presets() -> Vec<&'static str> {
    Preset::ALL.iter().map(|p| p.name()).collect()
}

/// Every compiled-in policy's name.
#[pyfunction]
fn compiled_policies() -> Vec<&'static str> {
    controller::policies::ALL
        .iter()
        .map(|p| p.meta.name)
        .collect()
}

/// The options `make` accepts, with their defaults (JSON of EnvOptions::default()).
#[pyfunction]
fn default_options_json() -> PyResult<String> {
    serde_json::to_string(&EnvOptions::default())
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The Python module.
#[pymodule]
fn _swarmnav(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<RawEnv>()?;
    m.add_class::<RawVecEnv>()?;
    m.add_class::<RawController>()?;
    m.add_function(wrap_pyfunction!(presets, m)?)?;
    m.add_function(wrap_pyfunction!(compiled_policies, m)?)?;
    m.add_function(wrap_pyfunction!(default_options_json, m)?)?;
    m.add("MAX_SWIMMERS", sim::MAX_SWIMMERS)?;
    Ok(())
}
