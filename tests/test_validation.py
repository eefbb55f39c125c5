"""Validation by pydantic: frozen configurations, the error adapter's messages, lax parsing of --gain."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import baselines
from ubvms_gym.sim import TaskConfig
from ubvms_gym.sim import disturbances as D

ROOT = Path(__file__).resolve().parents[1]


def test_task_config_compares_equal_and_hashes() -> None:
    a, b = TaskConfig.build(), TaskConfig.build()
    assert a == b and hash(a) == hash(b)
    assert a != TaskConfig.build(substeps=6)
    assert TaskConfig.build(scenario="paper_s1") == TaskConfig.build(scenario="paper_s1")
    assert len({a, b, TaskConfig.build(action_mode="wrench")}) == 2
    # The kernel's view: (2, 3) pose bounds, rows initial and target pose.
    np.testing.assert_array_equal(np.asarray(a.pose_low), [[-0.7, -0.7, -0.5], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(np.asarray(a.pose_high), [[0.7, 0.7, 0.5], [0.0, 0.0, 0.0]])
    assert a.reward_weights["effort"] == 0.01


def test_validated_specs_fill_defaults_and_read_like_dicts() -> None:
    (spec,) = TaskConfig.build(
        disturbances=[{"channel": "matched", "type": "step", "axis": "uv", "magnitude": [1, 2], "direction": 0.5}]
    ).disturbances
    assert spec["start"] == 0.0 and spec["duration"] == math.inf and spec["magnitude"] == (1.0, 2.0)
    assert "direction" in spec and spec["direction"] == 0.5
    codes, low, high = D.compile_specs([spec])
    assert codes.tolist() == [[1, 3, 1]]
    assert low[0, :4].tolist() == [1.0, 0.0, math.inf, 0.5] and high[0, 0] == 2.0


def test_the_disturbance_models_are_the_fields_table() -> None:
    assert D.FIELDS["step"] == {"magnitude": None, "start": 0.0, "duration": math.inf}
    assert D.FIELDS["gauss_markov"] == {"mean": 0.0, "sigma": None, "tau": None}
    assert list(D.FIELDS) == list(D.TYPES)


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"substeps": True}, "substeps must be an integer in [1, 10000], got True"),
        ({"control_period": "0.05"}, "control_period must be in [1e-06, 1] s, got '0.05'"),
        ({"reward_weights": {"pos": -1}}, "reward weight 'pos' must be a number in [0, 1e+06], got -1"),
        ({"plant": {"d1": math.nan}}, "plant parameter 'd1' must be finite, got nan"),
        ({"duration": 0.01}, "duration must be at least one control period (0.05 s), got 0.01"),
        (
            {
                "disturbances": [
                    {"channel": "kinematic", "type": "gauss_markov", "axis": "x", "sigma": 1, "tau": [-1, 1]}
                ]
            },
            "disturbances[0].tau must be > 0 (s), got [-1.0, 1.0]",
        ),
        (
            {"initial_pose": [0, 0, [0.5, True]]},
            "initial_pose[2] (psi)[1] must be a number, got True",
        ),
    ],
)
def test_error_messages_name_the_key_with_its_index_and_the_reason(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError) as info:
        TaskConfig.build(**kwargs)
    assert str(info.value) == message


def test_gains_parse_strings_only_when_asked_and_reproduce_reports_bad_gains() -> None:
    g = baselines.SMCGains.from_kwargs("dobc_antsmc", strict=False, k="7", p="7", q="5")
    assert (g.k, g.p, g.q) == (7.0, 7, 5) and isinstance(g.p, int)
    with pytest.raises(ValueError, match="gain 'k' must be a number, got '7'"):
        baselines.SMCGains.from_kwargs("dobc_antsmc", k="7")
    assert baselines.SMCGains() == baselines.SMCGains() and hash(baselines.PIDGains()) == hash(baselines.PIDGains())
    res = subprocess.run(
        [sys.executable, "-m", "baselines.reproduce", "--out", "/nonexistent", "--gain", "p=5.5", "--quiet"],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert res.returncode == 2 and "gain 'p' must be a positive integer, got '5.5'" in res.stderr
