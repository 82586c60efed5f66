"""swarmnav: Gymnasium environments and controllers for swarms of magnetic helical
micro-swimmers, with the Rust simulator (``sim::SwarmEnv``) inside.

``make(preset, swimmers=N, **options)`` is the raw environment, as Gymnasium's base
environments are: the observation is the encoding's raw vector and the reward is the
number of swimmers absorbed in the step. The trainer's *training* environment also
normalises observations and rewards (cleanRL's wrappers); add
``gymnasium.wrappers.NormalizeObservation`` / ``NormalizeReward`` to get the same.

The action is ``theta_m`` (rad) in a Box of shape (1,): clipped to ``[-pi, pi]`` as the
trainer does, then (for the ``ego`` encoding) turned by the swarm's bearing to the
target; ``info["theta_m"]`` is the field angle the simulator applied. The same seed and
actions give the same bits as ``trainer simulate`` and as the trainer's environments.

``options`` are the trainer's environment options by name (``encoding="ego"``,
``speed=20.0``, ``target_x=...``, ``d_s=...``): every option of ``trainer train``'s
environment, as ``swarmnav.options()`` lists them with their defaults.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _swarmnav

__all__ = [
    "Baseline",
    "Controller",
    "SwarmEnv",
    "SwarmVecEnv",
    "compiled_policy",
    "load_controller",
    "make",
    "make_vec",
    "options",
    "PRESETS",
    "MAX_SWIMMERS",
]

PRESETS: tuple = tuple(_swarmnav.presets())
MAX_SWIMMERS: int = _swarmnav.MAX_SWIMMERS


def options() -> dict:
    """Every environment option with its default (the trainer's ``EnvOptions``)."""
    return json.loads(_swarmnav.default_options_json())


def _check_preset(preset: Any) -> str:
    if not isinstance(preset, str):
        raise TypeError(f"preset must be a str such as 'env-0', got {type(preset).__name__}")
    return preset


def _check_count(name: str, value: Any, most: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if not 1 <= int(value) <= most:
        raise ValueError(f"{name} must be between 1 and {most}, got {value}")
    return int(value)


def _options_json(opts: dict) -> str:
    try:
        return json.dumps(opts, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise ValueError(f"options must be plain numbers, strings or booleans: {e}") from None


def _check_seed(seed: Any) -> Optional[int]:
    if seed is None:
        return None
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an int or None, got {type(seed).__name__}")
    if not 0 <= int(seed) < 2**64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return int(seed)


def _obs(raw: bytes) -> np.ndarray:
    return np.frombuffer(raw, dtype="<f4").astype(np.float32)


class SwarmEnv(gym.Env):
    """One swarm environment (``sim::SwarmEnv``); see the module's docs."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, preset: str = "env-0", swimmers: int = 4, render_mode=None, **options):
        self._raw = _swarmnav.RawEnv(
            _check_preset(preset), _check_count("swimmers", swimmers, MAX_SWIMMERS), _options_json(options)
        )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.preset = preset
        self.swimmers = int(swimmers)
        self.env_options = dict(options)
        n = self._raw.obs_len
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.action_space = gym.spaces.Box(
            np.float32(-math.pi), np.float32(math.pi), shape=(1,), dtype=np.float32
        )
        self._started = False

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Starts an episode. ``seed=None`` continues the environment's own stream
        (seeded 0 when it was never seeded); ``options`` is not used (must be None or empty)."""
        seed = _check_seed(seed)
        super().reset(seed=seed)
        if options:
            raise ValueError(
                f"reset() takes no options (got {sorted(options)}); pass options to make()"
            )
        obs = _obs(self._raw.reset(seed))
        self._started = True
        return obs, self._info(None)

    def step(self, action):
        a = np.asarray(action, dtype=np.float32).reshape(-1)
        if a.size != 1:
            raise ValueError(f"the action is one angle theta_m (shape (1,)), got shape {np.shape(action)}")
        if not np.isfinite(a[0]):
            raise ValueError(f"the action must be finite, got {a[0]}")
        raw, reward, terminated, truncated, theta_m = self._raw.step(float(a[0]))
        return _obs(raw), float(reward), terminated, truncated, self._info(theta_m)

    def _info(self, theta_m):
        info = {"absorbed": self._raw.absorbed(), "steps": self._raw.steps(), "swimmers": self.swimmers}
        if theta_m is not None:
            info["theta_m"] = theta_m
        return info

    def state(self) -> dict:
        """The true state: ``x``, ``y``, ``phi``, ``absorbed`` lists, ``target`` and ``steps``."""
        return self._raw.state()

    def camera(self) -> dict:
        """What the camera shows (what a controller should act on in env-3)."""
        return self._raw.camera()

    def config(self) -> dict:
        """The simulator's configuration (``sim::EnvConfig``)."""
        return json.loads(self._raw.config_json())

    def render(self):
        """An RGB array (H, W, 3) of the swimmers and the target, in rgb_array mode."""
        if self.render_mode != "rgb_array":
            return None
        s = self.state()
        size = 256
        img = np.full((size, size, 3), 255, dtype=np.uint8)
        tx, ty, tr = s["target"]
        xs, ys = np.asarray(s["x"]), np.asarray(s["y"])
        lo = min(xs.min(), tx - tr) - 10.0
        hi = max(xs.max(), tx + tr) + 10.0
        lo_y = min(ys.min(), ty - tr) - 10.0
        hi_y = max(ys.max(), ty + tr) + 10.0
        span = max(hi - lo, hi_y - lo_y)
        px = lambda v, o: np.clip(((v - o) / span * (size - 1)).astype(int), 0, size - 1)
        yy, xx = np.mgrid[0:size, 0:size]
        wx = lo + xx / (size - 1) * span
        wy = lo_y + (size - 1 - yy) / (size - 1) * span
        img[(wx - tx) ** 2 + (wy - ty) ** 2 <= tr**2] = (200, 230, 200)
        cols, rows = px(xs, lo), size - 1 - px(ys, lo_y)
        for c, r, a in zip(cols, rows, s["absorbed"]):
            img[max(r - 1, 0) : r + 2, max(c - 1, 0) : c + 2] = (0, 150, 0) if a else (30, 60, 200)
        return img


class SwarmVecEnv(VectorEnv):
    """``num_envs`` swarm environments stepped inside Rust in one call, with Gymnasium
    1.x's next-step autoreset: after a step that ends an episode, the next ``step``
    resets that environment (its action is ignored) and returns the reset observation
    with reward 0. ``reset(seed=s)`` seeds environment ``i`` with ``s + i``, as
    Gymnasium's vector environments (and the trainer) do; episodes finished across all
    environments drive the curriculum of ``env-2-omc``, as in the trainer."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, preset: str = "env-0", num_envs: int = 2, swimmers: int = 4, **options):
        self._raw = _swarmnav.RawVecEnv(
            _check_preset(preset),
            _check_count("swimmers", swimmers, MAX_SWIMMERS),
            _check_count("num_envs", num_envs, 4096),
            _options_json(options),
        )
        self.num_envs = int(num_envs)
        self.preset = preset
        self.swimmers = int(swimmers)
        n = self._raw.obs_len
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)
        self.single_action_space = gym.spaces.Box(
            np.float32(-math.pi), np.float32(math.pi), shape=(1,), dtype=np.float32
        )
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._obs_len = n

    def reset(self, *, seed=None, options: Optional[dict] = None):
        if options:
            raise ValueError(f"reset() takes no options (got {sorted(options)}); pass options to make_vec()")
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, (list, tuple)):
            if len(seed) != self.num_envs:
                raise ValueError(f"{len(seed)} seeds for {self.num_envs} environments")
            seeds = [_check_seed(s) for s in seed]
        else:
            s = _check_seed(seed)
            seeds = [(s + i) % 2**64 for i in range(self.num_envs)]
        if seeds[0] is not None:
            self._np_random, self._np_random_seed = gym.utils.seeding.np_random(seeds[0])
        raw = self._raw.reset(seeds)
        obs = _obs(raw).reshape(self.num_envs, self._obs_len)
        n = self.num_envs
        info = {"absorbed": np.zeros(n, dtype=np.int64), "_absorbed": np.ones(n, dtype=bool)}
        return obs, info

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float32)
        if a.size != self.num_envs:
            raise ValueError(
                f"actions must have shape ({self.num_envs}, 1), got shape {np.shape(actions)}"
            )
        a = a.reshape(-1)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"every action must be finite, got {a[~np.isfinite(a)]}")
        raw, rew, term, trunc, absorbed, steps, theta = self._raw.step([float(x) for x in a])
        obs = _obs(raw).reshape(self.num_envs, self._obs_len)
        n = self.num_envs
        every = np.ones(n, dtype=bool)
        info = {
            "absorbed": np.asarray(absorbed, dtype=np.int64),
            "_absorbed": every,
            "steps": np.asarray(steps, dtype=np.int64),
            "_steps": every,
            "theta_m": np.asarray(theta, dtype=np.float32),
            "_theta_m": every,
        }
        return (
            obs,
            np.asarray(rew, dtype=np.float64),
            np.asarray(term, dtype=bool),
            np.asarray(trunc, dtype=bool),
            info,
        )

    def state(self, i: int) -> dict:
        """The true state of environment ``i``."""
        return self._raw.state(i)


def make(preset: str, swimmers: int = 4, **options) -> SwarmEnv:
    """The raw environment of ``preset`` with ``swimmers`` swimmers and the trainer's
    environment ``options``; unknown options raise ValueError naming them."""
    return SwarmEnv(preset, swimmers, **options)


def make_vec(preset: str, num_envs: int, swimmers: int = 4, **options) -> SwarmVecEnv:
    """``num_envs`` environments stepped in one call (Gymnasium's VectorEnv)."""
    return SwarmVecEnv(preset, num_envs, swimmers, **options)


class Controller:
    """A controller: ``act(x)`` gives ``theta_m`` (rad) for an observation (a 1-D array
    in the policy's encoding), a state dict (``SwarmEnv.state()`` / ``camera()``), or a
    ``SwarmEnv`` (acts on what its camera shows, as the trainer's evaluation does).

    The answer is a field angle, what the firmware sends to the coils: step it through
    an environment whose encoding does not turn actions (any but ``ego``; an ``ego``
    policy reads its own encoding from the state). On an observation array, an ``ego``
    policy answers in the turned frame, which is what an ``ego`` environment expects."""

    def __init__(self, raw):
        self._raw = raw

    @property
    def name(self) -> str:
        return self._raw.name

    @property
    def swimmers(self) -> Optional[int]:
        return self._raw.swimmers

    @property
    def encoding(self) -> Optional[str]:
        return self._raw.encoding

    def act(self, x) -> float:
        if isinstance(x, gym.Env):
            env = x.unwrapped
            if not isinstance(env, SwarmEnv):
                raise TypeError(f"act() takes a swarmnav env, got {type(env).__name__}")
            x = env.camera()
        if isinstance(x, dict):
            missing = [k for k in ("x", "y", "phi", "absorbed", "target") if k not in x]
            if missing:
                raise ValueError(f"the state dict lacks {', '.join(missing)}")
            return self._raw.act_state(
                _floats(x["x"], "x"),
                _floats(x["y"], "y"),
                _floats(x["phi"], "phi"),
                [bool(b) for b in x["absorbed"]],
                tuple(_floats(x["target"], "target")),
            )
        if isinstance(x, (np.ndarray, list, tuple)):
            obs = np.asarray(x, dtype=np.float32)
            if obs.ndim != 1:
                raise ValueError(f"an observation is a 1-D array, got shape {obs.shape}")
            return self._raw.act_obs([float(v) for v in obs])
        raise TypeError(
            f"act() takes an observation array, a state dict or a SwarmEnv, got {type(x).__name__}"
        )

    def __repr__(self):
        return f"Controller({self.name!r}, swimmers={self.swimmers}, encoding={self.encoding!r})"


def _floats(values, what):
    try:
        a = np.asarray(values, dtype=np.float32).reshape(-1)
    except (TypeError, ValueError) as e:
        raise TypeError(f"{what} must be numbers: {e}") from None
    return [float(v) for v in a]


def Baseline(hyd_coeff: float = 2.0, rho_cap: float = 1.0) -> Controller:
    """The classical controller (controller::Baseline) for the given hydrodynamics; it
    acts on a state dict or a SwarmEnv, not on an observation."""
    return Controller(_swarmnav.RawController.baseline(float(hyd_coeff), float(rho_cap)))


def load_controller(run_dir) -> Controller:
    """The trained policy of a run directory (its checkpoint.bin, through the trainer's
    run-directory code): the same forward pass as the exported controller."""
    if not isinstance(run_dir, (str, os.PathLike)):
        raise TypeError(f"run_dir must be a path, got {type(run_dir).__name__}")
    return Controller(_swarmnav.RawController.from_run(os.fspath(run_dir)))


def compiled_policy(name: str) -> Controller:
    """A policy compiled into the controller crate (controller/src/policies/NAME.rs)."""
    if not isinstance(name, str):
        raise TypeError(f"name must be a str, got {type(name).__name__}")
    return Controller(_swarmnav.RawController.compiled(name))


compiled_policies = _swarmnav.compiled_policies
