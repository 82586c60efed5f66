"""The vector environment against single environments, step for step."""

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import swarmnav


def single_envs_with_next_step_autoreset(preset, n_envs, swimmers, seed, actions, **options):
    """What gymnasium's SyncVectorEnv (next-step autoreset) does, by hand, over single envs."""
    envs = [swarmnav.make(preset, swimmers=swimmers, **options) for _ in range(n_envs)]
    obs = [e.reset(seed=seed + i)[0] for i, e in enumerate(envs)]
    done = [False] * n_envs
    out = [np.stack(obs)]
    for a in actions:
        row_obs, row_r, row_te, row_tr = [], [], [], []
        for i, e in enumerate(envs):
            if done[i]:
                o, _ = e.reset()
                r, te, tr = 0.0, False, False
            else:
                o, r, te, tr, _ = e.step(a[i])
            done[i] = te or tr
            row_obs.append(o), row_r.append(r), row_te.append(te), row_tr.append(tr)
        out.append((np.stack(row_obs), np.array(row_r), np.array(row_te), np.array(row_tr)))
    return out


@pytest.mark.parametrize("preset,swimmers,options", [
    ("env-2", 4, {"max_steps": 25}),
    ("env-0", 9, {"max_distance": 15.0}),
    ("env-3", 4, {"max_steps": 30, "d_s": 100.0}),  # no curriculum change: single envs count their own episodes
])
def test_vector_env_equals_single_envs(preset, swimmers, options):
    n = 3
    actions = np.random.default_rng(5).normal(0, 2.5, (120, n, 1)).astype(np.float32)
    want = single_envs_with_next_step_autoreset(preset, n, swimmers, 40, actions, **options)
    vec = swarmnav.make_vec(preset, n, swimmers=swimmers, **options)
    assert isinstance(vec, VectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = vec.reset(seed=40)
    assert obs.shape == (n, vec.single_observation_space.shape[0]) and obs.dtype == np.float32
    assert obs.tobytes() == want[0].tobytes()
    ends = 0
    for k, a in enumerate(actions):
        obs, r, te, tr, info = vec.step(a)
        w_obs, w_r, w_te, w_tr = want[k + 1]
        assert obs.tobytes() == w_obs.tobytes(), f"observations differ at step {k + 1}"
        assert r.tolist() == w_r.tolist() and te.tolist() == w_te.tolist() and tr.tolist() == w_tr.tolist()
        assert vec.observation_space.contains(obs)
        ends += int(te.sum() + tr.sum())
    assert ends >= n, "the test must cross autoresets"


def test_vector_env_curriculum_counts_every_env():
    vec = swarmnav.make_vec("env-2-omc", 2, swimmers=4, max_steps=5, t_d=1.0)
    vec.reset(seed=0)
    for _ in range(12):
        vec.step(np.zeros((2, 1), np.float32))
    # Every 6 steps each env finishes one 5-step episode (and the 6th is its reset).
    assert vec._raw.episodes_finished == 4


def test_vector_env_bad_input():
    vec = swarmnav.make_vec("env-0", 2)
    with pytest.raises(RuntimeError, match="reset"):
        vec.step(np.zeros((2, 1)))
    vec.reset(seed=[1, 2])
    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 1)))
    with pytest.raises(ValueError, match="finite"):
        vec.step(np.array([[0.0], [np.nan]]))
    with pytest.raises(ValueError, match="2 environments"):
        vec.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="num_envs"):
        swarmnav.make_vec("env-0", 0)
    with pytest.raises(ValueError, match="num_envs must be between 1 and 4096"):
        swarmnav.make_vec("env-0", 2**64)
    with pytest.raises(TypeError, match="num_envs"):
        swarmnav.make_vec("env-0", 2.5)
