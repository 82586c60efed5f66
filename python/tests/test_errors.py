"""Bad arguments raise Python exceptions that name the problem."""

import math

import numpy as np
import pytest

import swarmnav


@pytest.mark.parametrize("kwargs,exc,match", [
    ({"preset": "env-9"}, ValueError, "unknown preset \"env-9\"; the presets are env-0"),
    ({"preset": 0}, TypeError, "preset must be a str"),
    ({"swimmers": 0}, ValueError, "swimmers must be between 1 and 64, got 0"),
    ({"swimmers": 65}, ValueError, "swimmers must be between 1 and 64, got 65"),
    ({"swimmers": 2**70}, ValueError, "swimmers must be between 1 and 64"),
    ({"swimmers": "4"}, TypeError, "swimmers must be an int"),
    ({"swimmers": True}, TypeError, "swimmers must be an int"),
    ({"sped": 1.0, "colour": 2}, ValueError, "unknown options colour, sped; the options are"),
    ({"speed": "fast"}, ValueError, "invalid type: string \"fast\", expected f32"),
    ({"speed": math.nan}, ValueError, "plain numbers"),
    ({"speed": -1.0}, ValueError, "speed"),
    ({"encoding": "pixels"}, ValueError, "unknown variant `pixels`"),
    ({"shaping": -0.5}, ValueError, "shaping must be non-negative"),
    ({"shaping": 0.1}, ValueError, "option shaping is the trainer's reward for its learner"),
    ({"step_cost": 0.01}, ValueError, "option step_cost is the trainer's reward"),
    ({"obs_norm": "frozen"}, ValueError, "option obs_norm is the trainer's observation normaliser"),
    ({"swimmers_range": [4, 25]}, ValueError, "option swimmers_range belongs to the any-size trainer"),
    ({"dropout": 0.02}, ValueError, "option dropout belongs to the any-size trainer"),
    ({"dropout_return": 0.5}, ValueError, "option dropout_return belongs"),
    ({"half_width": 50.0, "preset": "env-0"}, ValueError, "half_width applies to random-target presets"),
    ({"target_x": 1.0, "preset": "env-2"}, ValueError, "target_x applies to fixed-target presets"),
    ({"d_s": 10.0, "preset": "env-2"}, ValueError, "d_s applies to the curriculum preset"),
    ({"r_min": 10.0, "r_max": 5.0, "preset": "env-2"}, ValueError, "r_max"),
    ({"max_steps": -3}, ValueError, "invalid value"),
    ({"render_mode": "human"}, ValueError, "render_mode"),
])
def test_make_rejects(kwargs, exc, match):
    kwargs = dict(kwargs)
    preset = kwargs.pop("preset", "env-0")
    with pytest.raises(exc, match=match):
        swarmnav.make(preset, **kwargs)


def test_options_by_name_reach_the_simulator():
    env = swarmnav.make("env-0", swimmers=4, speed=20.0, target_r=4.0, **{"max-steps": 7})
    cfg = env.config()
    assert cfg["params"]["speed"] == 20.0 and cfg["params"]["max_steps"] == 7
    assert cfg["target"]["Fixed"]["r"] == 4.0
    assert set(swarmnav.options()) >= {"encoding", "shaping", "physics", "target"}


def test_step_errors():
    env = swarmnav.make("env-0", swimmers=4, max_steps=2)
    with pytest.raises(RuntimeError, match="reset"):
        env.step([0.0])
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step([math.nan])
    with pytest.raises(ValueError, match="finite"):
        env.step([math.inf])
    with pytest.raises(ValueError, match=r"shape \(1,\)"):
        env.step([0.0, 1.0])
    with pytest.raises(ValueError, match="takes no options"):
        env.reset(options={"speed": 3})
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    with pytest.raises(TypeError, match="seed"):
        env.reset(seed=1.5)
    env.reset(seed=0)
    env.step([0.0])
    _, _, te, tr, _ = env.step(np.float32(0.0))
    assert tr and not te
    with pytest.raises(RuntimeError, match="episode is over"):
        env.step([0.0])


def test_fixed_target_over_a_swimmer_is_an_error_at_reset():
    env = swarmnav.make("env-0", swimmers=4, target_x=3.0, target_y=3.0, target_r=1.0)
    with pytest.raises(ValueError, match="target"):
        env.reset(seed=0)
