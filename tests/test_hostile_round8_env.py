"""The eighth red-team round's env breaks: an unknown keyword and a start beyond the termination bound."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import pytest

import ubvms_gym  # noqa: F401  (registers the ids)
from ubvms_gym.sim import TaskConfig

STATION_KEYWORDS = [
    "action_mode", "thrust_model", "disturbances", "scenario", "plant", "plant_perturbation",
    "initial_pose", "target_pose", "duration", "reward_weights", "control_period", "substeps", "observe_phase",
]  # fmt: skip


def test_an_unknown_keyword_is_a_value_error_naming_it_a_close_match_and_the_valid_ones() -> None:
    """It was ``TypeError: TaskConfig.build() got an unexpected keyword argument 'bogus'``."""
    valid = ["render_mode", *STATION_KEYWORDS]
    with pytest.raises(ValueError) as e:
        gym.make("UBVMS-Station-v0", substep=3)
    assert str(e.value) == f"unknown keyword 'substep' of UBVMS-Station-v0; did you mean 'substeps'? valid: {valid}"
    with pytest.raises(ValueError) as e:
        gym.make("UBVMS-Station-v0", bogus=1)
    assert str(e.value) == f"unknown keyword 'bogus' of UBVMS-Station-v0; valid: {valid}"
    with pytest.raises(
        ValueError, match=re.escape("of UBVMS-Intervention-v0; did you mean 'num_envs'? valid: ['num_envs'")
    ):
        gym.make_vec("UBVMS-Intervention-v0", num_envs=2, vectorization_mode="vector_entry_point", num_env=3)
    # Another task's keyword keeps its own message, naming the task it belongs to.
    with pytest.raises(
        ValueError, match=r"^lookahead is a keyword of UBVMS-Track-v0 \(task 'track'\), not of UBVMS-Station-v0$"
    ):
        gym.make("UBVMS-Station-v0", lookahead=[3])


def test_each_task_lists_its_own_keywords() -> None:
    assert TaskConfig.keywords("station") == tuple(STATION_KEYWORDS)
    track = [k for k in STATION_KEYWORDS if k not in ("target_pose", "observe_phase")]
    track += ["reference", "lookahead", "observe_phase"]  # every task's keyword, after the task's own
    assert TaskConfig.keywords("track") == tuple(track)
    assert TaskConfig.keywords("intervention") == (*STATION_KEYWORDS[:-1], "manipulator", "observe_phase")


@pytest.mark.parametrize(
    ("env_id", "keywords", "far"),
    [
        ("UBVMS-Station-v0", {"target_pose": [100, 0, 0]}, math.hypot(100.7, 0.7)),  # default start +-0.7
        ("UBVMS-Station-v0", {"initial_pose": [[-4, 4], [-4, 4], 0]}, math.hypot(4, 4)),
        ("UBVMS-Track-v0", {"initial_pose": [6, 0, 0]}, 6.0),
    ],
)
def test_a_start_beyond_the_termination_bound_is_refused(env_id: str, keywords: dict, far: float) -> None:
    """It was accepted, and the episode ended at its first step (return -3099)."""
    with pytest.raises(
        ValueError, match=rf"a start {far:.4g} m from the target, at or beyond the 5 m at which an episode"
    ):
        gym.make(env_id, **keywords)


def test_a_start_within_the_bound_is_taken() -> None:
    config = gym.make("UBVMS-Station-v0", initial_pose=[[-3.5, 3.5], [-3.5, 3.5], 0]).unwrapped.config  # 4.95 m
    assert config.pose_low[0] == (-3.5, -3.5, 0.0)
