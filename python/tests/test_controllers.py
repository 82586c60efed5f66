"""Controllers: a run directory's policy against `trainer eval`, compiled-in policies,
the baseline, and bad arguments everywhere."""

import json
import math

import numpy as np
import pytest

import swarmnav
from conftest import run


def episode(env, controller, seed):
    env.reset(seed=seed)
    while True:
        _, _, te, tr, info = env.step([controller.act(env)])
        if te or tr:
            return info["absorbed"], info["steps"]


def test_load_controller_matches_trainer_eval(trainer_bin, tmp_path):
    out = tmp_path / "run"
    run([trainer_bin, "train", "--preset", "env-0", "--swimmers", "4", "--steps", "1024",
         "--num-steps", "256", "--seed", "3", "--out", out, "--no-progress"])
    run([trainer_bin, "eval", "--run", out, "--episodes", "4"])
    report = json.loads((out / "eval.json").read_text())
    policy = swarmnav.load_controller(out)
    assert policy.swimmers == 4 and policy.encoding == "full"
    base = swarmnav.Baseline()
    env = swarmnav.make("env-0", swimmers=4)
    for k in range(4):
        seed = 1_000_000 + 3 * 10_000 + k  # trainer eval's episode seed
        assert episode(env, policy, seed) == (report["policy"]["absorbed"][k], report["policy"]["steps"][k])
        assert episode(env, base, seed) == (report["baseline"]["absorbed"][k], report["baseline"]["steps"][k])
    # On an observation (full encoding) the policy answers as on the state.
    obs, _ = env.reset(seed=5)
    assert policy.act(obs) == policy.act(env.state()) == policy.act(env)


def fnv1a(thetas):
    """controller::ActionDigest: FNV-1a 64 over the little-endian bits of each theta_m."""
    h = 0xCBF29CE484222325
    for byte in np.asarray(thetas, dtype="<f4").tobytes():
        h = ((h ^ byte) * 0x100000001B3) % 2**64
    return h


def test_compiled_policy_replays_its_reference_rollout():
    # controller/src/policies/env_2_omc_n25_rpo_ego_s1.rs records: reset seed 1010000,
    # target half-width 100, 285 steps, 25 absorbed, digest 0x4342265cf43ecf50.
    assert "env_2_omc_n25_rpo_ego_s1" in swarmnav.compiled_policies()
    p = swarmnav.compiled_policy("env_2_omc_n25_rpo_ego_s1")
    assert p.swimmers == 25 and p.encoding == "ego"
    # The controller answers field angles: step an environment that does not turn them.
    env = swarmnav.make("env-2-omc", swimmers=25, d_s=100.0)
    env.reset(seed=1010000)
    thetas = []
    while True:
        theta = p.act(env)
        thetas.append(theta)
        _, _, te, tr, info = env.step([theta])
        assert info["theta_m"] == np.float32(theta)
        if te or tr:
            break
    assert (len(thetas), info["absorbed"]) == (285, 25)
    assert fnv1a(thetas) == 0x4342265CF43ECF50
    with pytest.raises(ValueError, match="25 swimmers, got 4"):
        p.act(swarmnav.make("env-2", swimmers=4).reset(seed=0) and swarmnav.make("env-2", swimmers=4).state())


def test_bad_controller_arguments(tmp_path):
    with pytest.raises(FileNotFoundError, match="checkpoint.bin"):
        swarmnav.load_controller(tmp_path / "nowhere")
    (tmp_path / "checkpoint.bin").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="checkpoint.bin"):
        swarmnav.load_controller(tmp_path)
    with pytest.raises(TypeError, match="path"):
        swarmnav.load_controller(3)
    with pytest.raises(ValueError, match='no compiled-in policy "nope"; there are env_2'):
        swarmnav.compiled_policy("nope")
    p = swarmnav.compiled_policy("env_2_omc_n16_rpo_s1")
    with pytest.raises(ValueError, match="length 52, got 3"):
        p.act(np.zeros(3))
    with pytest.raises(ValueError, match="1-D"):
        p.act(np.zeros((2, 52)))
    with pytest.raises(TypeError, match="observation array, a state dict"):
        p.act("obs")
    with pytest.raises(ValueError, match="lacks phi"):
        p.act({"x": [0.0], "y": [0.0], "absorbed": [False], "target": (1, 1, 1)})
    with pytest.raises(ValueError, match="same length"):
        p.act({"x": [0.0] * 16, "y": [0.0] * 15, "phi": [0.0] * 16, "absorbed": [False] * 16,
               "target": (1, 1, 1)})
    b = swarmnav.Baseline()
    with pytest.raises(ValueError, match="swarm state, not on an observation"):
        b.act(np.zeros(15))
    with pytest.raises(ValueError, match="NonFiniteInput"):
        b.act({"x": [math.nan], "y": [0.0], "phi": [0.0], "absorbed": [False], "target": (5, 0, 1)})
    with pytest.raises(ValueError, match="hyd_coeff"):
        swarmnav.Baseline(hyd_coeff=math.inf)
