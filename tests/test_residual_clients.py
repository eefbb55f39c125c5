"""The residual ids in every client: both checkers, ``make_vec`` in each mode (their vector entry
point is Gymnasium's SyncVectorEnv, the same episodes as ``"sync"``), and an unknown keyword named
with the residual id, a close match and the valid keys (the residual's own first)."""

from __future__ import annotations

import inspect
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import agents
from agents.residual import RESIDUAL_KEYWORDS, ResidualStationEnv

IDS = (agents.RESIDUAL_ENV_ID, agents.TRACK_RESIDUAL_ENV_ID, agents.INTERVENTION_RESIDUAL_ENV_ID)


def test_the_residual_keywords_are_the_residual_envs_own() -> None:
    own = set(inspect.signature(ResidualStationEnv.__init__).parameters) - {"self", "render_mode", "task"}
    assert set(RESIDUAL_KEYWORDS) == own


@pytest.mark.parametrize("env_id", IDS)
def test_an_unknown_keyword_of_a_residual_id_is_named_with_its_id(env_id: str) -> None:
    single = "valid: ['render_mode', 'expert'"
    vector = "valid: ['num_envs', 'max_episode_steps', 'render_mode', 'expert'"  # the entry point's own first
    for make, valid in (
        (gym.make, single),
        (lambda i, **kw: gym.make_vec(i, num_envs=2, vectorization_mode="vector_entry_point", **kw), vector),
    ):
        with pytest.raises(ValueError) as e:
            make(env_id, expret="pid")
        assert str(e.value).startswith(f"unknown keyword 'expret' of {env_id}; did you mean 'expert'? {valid}")


@pytest.mark.parametrize("env_id", IDS)
def test_a_residual_id_passes_both_checkers(env_id: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no checker warning either
        check_env(gym.make(env_id, action_mode="wrench").unwrapped, skip_render_check=True)
        sb3_check_env(gym.make(env_id, action_mode="wrench"), warn=True)


@pytest.mark.parametrize("env_id", IDS)
def test_a_residual_ids_vector_entry_point_gives_the_sync_episodes(env_id: str) -> None:
    native = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", action_mode="wrench")
    sync = gym.make_vec(env_id, num_envs=2, vectorization_mode="sync", action_mode="wrench")
    assert isinstance(native, gym.vector.SyncVectorEnv)
    a, _ = native.reset(seed=4)
    b, _ = sync.reset(seed=4)
    rng = np.random.default_rng(0)
    for _ in range(30):
        np.testing.assert_array_equal(a, b)
        action = rng.uniform(-1, 1, native.action_space.shape).astype(np.float32)
        (a, ra, ta, ua, _), (b, rb, tb, ub, _) = native.step(action), sync.step(action)
        np.testing.assert_array_equal(ra, rb)
        assert (ta == tb).all() and (ua == ub).all()
    with pytest.raises(ValueError, match=r"num_envs must be an integer in \[1, 10000\], got 0"):
        gym.make_vec(env_id, num_envs=0, vectorization_mode="vector_entry_point")
