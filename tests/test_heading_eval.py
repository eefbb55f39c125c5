"""ubvms_bench/tools/heading_eval.py: the train-suite check of a heading residual and of the weathervane rule."""

from __future__ import annotations

import numpy as np
import pytest

from ubvms_bench.tools import heading_eval


def test_to_axis_is_the_signed_angle_to_the_nearest_body_axis() -> None:
    a = np.array([0.0, 0.3, np.pi / 2 + 0.2, np.pi - 0.1, -np.pi / 2 - 0.4, 2 * np.pi + 0.25])
    np.testing.assert_allclose(heading_eval.to_axis(a), [0.0, 0.3, 0.2, -0.1, -0.4, 0.25], atol=1e-12)


def test_a_rule_of_gain_zero_is_its_expert_alone(capsys: pytest.CaptureFixture) -> None:
    # Offset 0 sends dobc_mpc's own action at its own target: every scenario's two columns agree.
    assert heading_eval.main(["--rule", "0", "--seeds", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = [r.split() for r in out if r.startswith("train_") and not r.startswith("train_saturation, 2nd half")]
    assert [r[0] for r in rows] == [
        "train_gm_current", "train_model_mismatch", "train_s1_3dof", "train_s2_3dof", "train_saturation",
        "train_waves_noise",
    ]  # fmt: skip
    for r in rows:
        assert r[1] == r[2] and float(r[4]) == 0.0, r
    assert "corr(offset, angle) undefined: the offset or the angle is constant" in "\n".join(
        out
    ) and "heading: position cost" in "\n".join(out)


def test_it_needs_exactly_one_of_a_run_and_a_rule(capsys: pytest.CaptureFixture) -> None:
    for argv in ([], ["runs/x", "--rule", "1"], ["--rule", "1", "--seeds", "0"]):
        with pytest.raises(SystemExit) as exc:
            heading_eval.main(argv)
        assert exc.value.code == 2
    assert "--seeds must be >= 1" in capsys.readouterr().err
