"""The single environment: Gymnasium's checker on every preset, determinism, and the
same bits as `trainer simulate`."""

import json
import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import swarmnav
from conftest import run

PI32 = np.float32(math.pi)


@pytest.mark.parametrize("preset", swarmnav.PRESETS)
def test_check_env_on_every_preset(preset):
    env = swarmnav.make(preset, swimmers=4, render_mode="rgb_array")
    with warnings.catch_warnings():
        # The checker's advice (a normalised action box, finite observation bounds)
        # does not fit an angle and raw positions.
        warnings.simplefilter("ignore", UserWarning)
        check_env(env)
    assert env.observation_space.shape == (env._raw.obs_len,)
    assert env.action_space.shape == (1,) and env.action_space.dtype == np.float32
    assert env.action_space.low[0] == -PI32 and env.action_space.high[0] == PI32
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8


def test_every_preset_every_size_has_the_encodings_length():
    lengths = {"full": lambda n: 3 * n + 3, "positions": lambda n: 2 * n + 3,
               "mean": lambda n: 6, "mean-free": lambda n: 6, "full-bearing": lambda n: 3 * n + 4,
               "relative": lambda n: 3 * n + 1, "ego": lambda n: 3 * n + 1,
               "ego-rays": lambda n: 3 * n + 1 + 8}
    for preset in swarmnav.PRESETS:
        for n in (1, 4, 9, 25):
            env = swarmnav.make(preset, swimmers=n)
            enc = env.config()["encoding"]
            obs, info = env.reset(seed=1)
            assert obs.shape == (lengths[enc](n),), (preset, n, enc)
            assert obs.dtype == np.float32 and env.observation_space.contains(obs)
            assert info == {"absorbed": 0, "steps": 0, "swimmers": n}


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs.tobytes()]
    for a in actions:
        obs, r, te, tr, info = env.step(np.array([a], dtype=np.float32))
        out.append((obs.tobytes(), r, te, tr, info["absorbed"]))
        if te or tr:
            break
    return out


def test_same_seed_same_bits_other_seed_other_bits():
    acts = np.random.default_rng(0).normal(0, 2, 300).astype(np.float32)
    a = rollout(swarmnav.make("env-2", swimmers=9), 7, acts)
    b = rollout(swarmnav.make("env-2", swimmers=9), 7, acts)
    c = rollout(swarmnav.make("env-2", swimmers=9), 8, acts)
    assert a == b
    assert a[0] != c[0]
    # reset(seed) twice on one env gives the same episode; reset() continues the stream.
    env = swarmnav.make("env-2", swimmers=9)
    first = env.reset(seed=7)[0]
    second = env.reset()[0]
    assert first.tobytes() == env.reset(seed=7)[0].tobytes() == a[0]
    assert second.tobytes() != first.tobytes()


def scenario_of(state, actions, params):
    return {
        "swimmers": [[x, y, p] for x, y, p in zip(state["x"], state["y"], state["phi"])],
        "target": list(state["target"]),
        "actions": [float(a) for a in actions],
        "params": params,
    }


def bits(v):
    return np.asarray(v, dtype=np.float32).view(np.uint32).tolist()


CASES = [
    ("env-0", 4, {}, {}),
    ("env-1a", 9, {"speed": 12.5, "hyd_coeff": 3.0}, {"speed": 12.5, "hyd_coeff": 3.0}),
    ("env-2", 16, {}, {}),
    ("env-2-om", 9, {"encoding": "ego"}, {}),
    ("env-2", 4, {"max_steps": 40, "rho_cap": 0.5}, {"max_steps": 40, "rho_cap": 0.5}),
    ("env-2-omc", 25, {"dt": 0.25}, {"dt": 0.25}),
]


@pytest.mark.parametrize("preset,n,options,params", CASES)
def test_bits_equal_trainer_simulate(trainer_bin, tmp_path, preset, n, options, params):
    env = swarmnav.make(preset, swimmers=n, **options)
    env.reset(seed=11)
    start = env.state()
    rng = np.random.default_rng(n)
    # Out-of-range angles too: the environment clips them as the trainer does.
    actions = rng.normal(0.0, 3.0, 600).astype(np.float32)
    steps, applied = [], []
    for a in actions:
        _, r, te, tr, info = env.step(np.array([a]))
        applied.append(info["theta_m"])
        if "encoding" not in options:
            assert bits(info["theta_m"]) == bits(np.clip(a, -PI32, PI32))
        steps.append((env.state(), r, te, tr))
        if te or tr:
            break
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(scenario_of(start, applied, params)))
    lines = [json.loads(l) for l in run([trainer_bin, "simulate", "--scenario", path]).splitlines()]
    assert len(lines) == len(steps)
    for k, (line, (state, r, te, tr)) in enumerate(zip(lines, steps)):
        assert line["step"] == k + 1 == state["steps"]
        pos = np.asarray(line["positions"])
        assert bits(pos[:, 0]) == bits(state["x"]), f"x differs at step {k + 1}"
        assert bits(pos[:, 1]) == bits(state["y"]), f"y differs at step {k + 1}"
        assert bits(line["orientations"]) == bits(state["phi"]), f"phi differs at step {k + 1}"
        assert line["absorbed"] == state["absorbed"]
        assert (line["reward"], line["terminated"], line["truncated"]) == (r, te, tr)


def test_ego_turns_the_action_by_the_bearing():
    env = swarmnav.make("env-2", swimmers=4, encoding="ego")
    env.reset(seed=3)
    s = env.camera()
    tx, ty, _ = s["target"]
    # sim::obs::frame_bearing: from the free swimmer nearest the target.
    fx, fy = min(zip(s["x"], s["y"]), key=lambda p: (p[0] - tx) ** 2 + (p[1] - ty) ** 2)
    bearing = math.atan2(ty - fy, tx - fx)
    _, _, _, _, info = env.step([0.0])
    assert abs(info["theta_m"] - bearing) < 1e-5


def test_raw_rewards_count_swimmers_and_normalisation_is_a_wrapper():
    env = swarmnav.make("env-0", swimmers=4)
    b = swarmnav.Baseline()
    env.reset(seed=1)
    total = 0.0
    while True:
        _, r, te, tr, info = env.step([b.act(env)])
        assert r == int(r) and r >= 0
        total += r
        if te or tr:
            break
    assert total == info["absorbed"] == 4
    wrapped = gym.wrappers.NormalizeObservation(swarmnav.make("env-0", swimmers=4))
    obs, _ = wrapped.reset(seed=1)
    assert obs.dtype == np.float32
