"""Result files that must not move between machines: the quantiser, and the leaderboard's and the
head-room's writers giving byte-identical files for episodes that differ in their last bits."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
from baselines import reproduce  # noqa: E402
from baselines.oracle import OracleSettings  # noqa: E402
from ubvms_bench import headroom, leaderboard  # noqa: E402
from ubvms_gym.eval.rounding import DIGITS, quantise, quantise_all  # noqa: E402

#: Relative perturbation standing in for another CPU (measured: returns up to 1e-11, any value up to 2e-8).
OTHER_CPU = 1e-10
#: The perturbation's draw (without the quantiser it moves the residual agent's P(improvement) to 0.44).
OTHER_DRAW = 0


@pytest.mark.parametrize(
    ("x", "want"),
    [
        (-4.48123456, -4.48123),
        (-2.0 / 3.0, -0.666667),
        (1234567.0, 1234570.0),
        (0.000123456789, 0.000123457),
        (-987654.4, -987654.0),
        (123456.5, 123456.0),  # an exact binary tie: to even
        (123457.5, 123458.0),
        (9.999996, 10.0),  # rounds up into the next decade
        (1e-300, 1e-300),
        (-1.5e-310, -1.5e-310),  # subnormal
        (5e-324, 5e-324),  # the smallest subnormal
        (1.7976931348623157e308, 1.79769e308),  # the largest float
        (-0.00987654321, -0.00987654),
        (7.0, 7.0),
        (1.0, 1.0),
    ],
)
def test_quantise_keeps_six_significant_digits(x: float, want: float) -> None:
    assert DIGITS == 6
    assert quantise(x) == want
    assert quantise(want) == want  # idempotent


def test_quantise_zero_inf_nan_other_digits_and_a_bad_digit_count() -> None:
    assert math.copysign(1.0, quantise(-0.0)) == 1.0 and quantise(0.0) == 0.0
    assert quantise(math.inf) == math.inf and quantise(-math.inf) == -math.inf
    assert math.isnan(quantise(math.nan))
    assert quantise(np.float32(0.1)) == 0.1  # float32 0.1 is 0.100000001490116...
    assert quantise(0.79850001, 3) == 0.799 and quantise(0.79849999, 3) == 0.798
    assert quantise(-12.345678, 1) == -10.0 and quantise(-12.345678, 8) == -12.345678
    with pytest.raises(ValueError, match="digits must be >= 1, got 0"):
        quantise(1.0, 0)


def test_a_value_within_1e_9_of_a_rounding_boundary_can_still_round_apart() -> None:
    """The residual risk ``ubvms_gym.eval.rounding`` documents: 0.1234565 is a boundary of the 6-digit
    grid (between 0.123456 and 0.123457); 1e-9 relative either side of it rounds apart, 1e-9 either
    side of a value half a step away does not."""
    assert quantise(0.1234565 * (1 + 1e-9)) == 0.123457 and quantise(0.1234565 * (1 - 1e-9)) == 0.123456
    assert quantise(0.123456 * (1 + 1e-9)) == quantise(0.123456 * (1 - 1e-9)) == 0.123456
    assert quantise(-0.1234565 * (1 + 1e-9)) == -0.123457  # negative: symmetric


def test_quantise_is_within_half_a_step_and_idempotent_on_random_values() -> None:
    x = np.random.default_rng(0).standard_normal(2000) * 10.0 ** np.random.default_rng(1).integers(-8, 8, 2000)
    q = np.array([quantise(v) for v in x])
    step = 10.0 ** (np.floor(np.log10(np.abs(x))) - 5)  # the 6th significant digit's unit
    assert np.all(np.abs(q - x) <= 0.5 * step * (1 + 1e-9))
    assert all(quantise(v) == v for v in q)


def test_quantise_all_rounds_every_float_in_a_nested_structure_and_nothing_else() -> None:
    data = {"a": [1.23456789, 2, True, None, "x", (np.float64(0.1234567), -math.inf)], "b": {"c": math.nan}}
    got = quantise_all(data)
    assert got["a"] == [1.23457, 2, True, None, "x", (0.123457, -math.inf)]
    assert type(got["a"][1]) is int and got["a"][2] is True and type(got["a"][5][0]) is float
    assert math.isnan(got["b"]["c"])


def test_score_quantises_each_episode_as_it_records_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """``leaderboard.score``'s rows, before ``write_results`` sees them: the metrics of each episode
    (``evaluate``'s, faked) rounded to ``DIGITS``; the keys as they are."""
    monkeypatch.setattr(leaderboard, "_episodes", lambda entrant, scen, seeds: [SimpleNamespace(seed=k) for k in seeds])
    raw = {"return": lambda k: -1.23456789 - k, "iae": lambda k: np.float64(2.0 / 3.0), "recovery": lambda k: math.inf}
    monkeypatch.setattr(leaderboard, "evaluate", lambda traj, metrics: {m: f(traj.seed) for m, f in raw.items()})
    rows, _ = leaderboard.score([leaderboard.Entrant("A", lambda env: None)], ["s1"], [0, 1], progress=False)
    assert rows == [
        {"entrant": "A", "scenario": "s1", "seed": 0, "return": -1.23457, "iae": 0.666667, "recovery": math.inf},
        {"entrant": "A", "scenario": "s1", "seed": 1, "return": -2.23457, "iae": 0.666667, "recovery": math.inf},
    ]
    assert type(rows[0]["iae"]) is float


def _floats(data: Any) -> list[float]:
    """Every float in parsed JSON ``data``."""
    if isinstance(data, float):
        return [data]
    if isinstance(data, dict):
        return [x for v in data.values() for x in _floats(v)]
    if isinstance(data, list):
        return [x for v in data for x in _floats(v)]
    return []


def test_the_reproduction_rounds_its_quantised_value_to_its_decimals() -> None:
    assert reproduce._r(0.123456789) == 0.1235 and reproduce._r(7.04999999, 3) == 7.05
    assert reproduce._r(-1.2345678, 2) == -1.23
    assert reproduce._r(math.inf) is None and reproduce._r(math.nan) is None and reproduce._r(None) is None


# ----------------------------------------------------------------------------------------------
# The writers: the same episodes from two CPUs give the same bytes

ENTRANTS = ("A", "B", "L__s0", "L__s1", "zero")
SCENARIOS = ("s1", "s2")
SEEDS = (0, 1, 2, 3)


def _value(rng: np.random.Generator, scale: float) -> float:
    """A random full-precision value at most 0.2 of a 6-digit step from its grid point, so a
    perturbation of ``OTHER_CPU`` cannot carry it over a rounding boundary (the quantiser's own
    residual risk, documented in ``ubvms_gym.eval.rounding``, is not what this tests)."""
    x = quantise(scale * rng.uniform(0.1, 1.0))
    return x * (1.0 + rng.uniform(-2e-8, 2e-8))


def _rows(seed: int = 0) -> list[dict[str, Any]]:
    """Per-episode rows of every ``METRICS`` column. ``A`` is the best classical entrant everywhere
    (``B`` costs 1.3 times as much); ``L__s0`` is a residual agent that matches its base controller
    ``A``: the same episodes, so each of its scores ties with the reference's."""
    rng = np.random.default_rng(seed)
    rows = []
    for e in ENTRANTS:
        for s in SCENARIOS:
            for k in SEEDS:
                row: dict[str, Any] = {"entrant": e, "scenario": s, "seed": k}
                for m in leaderboard.METRICS:
                    row[m] = _value(rng, -8.0 if m == "return" else 3.0)
                row["recovery"] = math.inf if k == 3 else row["recovery"]  # never recovered
                row["flapping_energy"] = 0.0
                row["failure"] = 1.0 if (e, k) == ("zero", 2) else 0.0
                rows.append(row)
    by_key = {(r["entrant"], r["scenario"], r["seed"]): r for r in rows}
    for r in rows:
        a = by_key[("A", r["scenario"], r["seed"])]
        if r["entrant"] == "L__s0":
            r.update({m: a[m] for m in leaderboard.METRICS})
        elif r["entrant"] == "B":
            r["return"] = quantise(1.3 * a["return"]) * (1.0 + 1e-8)
    return rows


def _perturbed(data: Any, rng: np.random.Generator) -> Any:
    """``data`` with each finite non-zero float moved by ``OTHER_CPU`` relative, up or down at random."""
    if isinstance(data, float) and math.isfinite(data) and data != 0.0:
        return data * (1.0 + OTHER_CPU * rng.choice((-1.0, 1.0)))
    if isinstance(data, dict):
        return {k: _perturbed(v, rng) for k, v in data.items()}
    if isinstance(data, list):
        return [_perturbed(v, rng) for v in data]
    return data


def _no_plots(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("plot_bars", "plot_relative_score", "plot_examples"):
        monkeypatch.setattr(leaderboard, name, lambda *args, **kwargs: None)


def _leaderboard_files(out: Path, rows: list[dict[str, Any]]) -> dict[str, bytes]:
    entrants = [leaderboard.Entrant(n, lambda env: None, source="baseline") for n in ("A", "B", "zero")]
    entrants += [leaderboard.Entrant(n, lambda env: None, source=f"agents/{n}.pt") for n in ("L__s0", "L__s1")]
    leaderboard.write_results(out, entrants, rows, {}, "custom", list(SCENARIOS), list(SEEDS))
    return {name: (out / name).read_bytes() for name in ("LEADERBOARD.md", "results.csv", "results.json")}


def test_leaderboard_files_are_byte_identical_for_episodes_perturbed_like_another_cpu(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _no_plots(monkeypatch)
    rows = _rows()
    other = _perturbed(rows, np.random.default_rng(OTHER_DRAW))
    assert other[0]["return"] != rows[0]["return"] and other[0]["return"] == pytest.approx(rows[0]["return"])
    here, there = _leaderboard_files(tmp_path / "here", rows), _leaderboard_files(tmp_path / "there", other)
    assert here == there
    md = here["LEADERBOARD.md"].decode()
    assert "Best classical (lowest mean cost): `A` on s1, s2." in md
    # the residual agent's exact ties with the reference count 1/2, L__s1 wins 4 of 8: (0.5 + 4 / 8) / 2
    assert "(2 seeds) | 0.50 |" in md
    lines = here["results.csv"].decode().splitlines()
    cells = [c for line in lines[1:] for c in line.split(",")[3:] if c not in ("", "inf")]
    assert len(cells) == 40 * 11 - 10 and all(quantise(float(c)) == float(c) for c in cells)  # 6 digits at most
    numbers = _floats(json.loads(here["results.json"]))
    assert len(numbers) > 500 and all(quantise(x) == x for x in numbers)  # no 17-digit value in the JSON
    first = lines[1].split(",")
    assert first[:3] == ["A", "s1", "0"] and first[3] == repr(quantise(rows[0]["return"])) and first[-1] == "1.0"


def test_without_the_quantiser_the_same_perturbation_changes_every_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The control of the test above: the perturbation is one the quantiser must absorb."""
    _no_plots(monkeypatch)
    monkeypatch.setattr(leaderboard, "quantise_all", lambda data, digits=DIGITS: data)
    rows = _rows()
    here = _leaderboard_files(tmp_path / "here", rows)
    there = _leaderboard_files(tmp_path / "there", _perturbed(rows, np.random.default_rng(OTHER_DRAW)))
    assert all(here[name] != there[name] for name in here)
    assert "(2 seeds) | 0.50 |" in here["LEADERBOARD.md"].decode()
    # L__s0's exact ties with the reference (1/2 each) become near ties that fall either way
    assert "(2 seeds) | 0.44 |" in there["LEADERBOARD.md"].decode()


def test_headroom_files_are_byte_identical_for_costs_perturbed_like_another_cpu(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The oracle's and the privileged controller's costs, as their runs return them (faked here),
    through ``episode_headroom``, ``privileged`` and ``write``."""
    rng = np.random.default_rng(2)
    jobs = [(s, k) for s in SCENARIOS for k in SEEDS]
    refs = {job: ("A", -_value(rng, -8.0)) for job in jobs}
    oracle = {job: quantise(refs[job][1] * rng.uniform(0.4, 0.9)) * (1.0 + 1e-8) for job in jobs}
    held = {job: quantise(refs[job][1] * rng.uniform(0.8, 1.1)) * (1.0 + 1e-8) for job in jobs}
    cpu = {"factor": lambda: 1.0}  # another CPU: each cost moved by up to OTHER_CPU

    def optimise(scenario: str, seed: int, starts: list, settings: OracleSettings) -> Any:
        cost = oracle[(scenario, seed)] * cpu["factor"]()
        return SimpleNamespace(cost=cost, start_costs=[refs[(scenario, seed)][1] * cpu["factor"]()],
                               evaluations=40, iterations=3, converged=False)  # fmt: skip

    def run_privileged(scenario: str, seeds: list[int], rate: bool = False) -> list[Any]:
        costs = [(refs if rate else held)[(scenario, k)] for k in seeds]
        costs = [c[1] if isinstance(c, tuple) else c for c in costs]
        return [SimpleNamespace(reward=np.array([-c * cpu["factor"]()])) for c in costs]

    monkeypatch.setattr(headroom, "optimise", optimise)
    monkeypatch.setattr(headroom, "controller_actions", lambda name, scenario, seed: None)
    monkeypatch.setattr(headroom, "run_privileged", run_privileged)
    monkeypatch.setattr(headroom, "plot", lambda path, rows, priv_rows=None: path.write_bytes(b""))
    settings = OracleSettings(block=4, maxiter=3)

    def files(out: Path) -> dict[str, bytes]:
        moved = {job: (name, cost * cpu["factor"]()) for job, (name, cost) in refs.items()}
        rows = [headroom.episode_headroom(s, k, *moved[(s, k)], [], settings) for s, k in jobs]
        headroom.write(out, rows, settings, "python headroom.py", headroom.privileged(jobs, moved, "c"))
        return {name: (out / name).read_bytes() for name in ("headroom.md", "headroom.json")}

    here = files(tmp_path / "here")
    cpu["factor"] = lambda: 1.0 + OTHER_CPU * rng.uniform(-1.0, 1.0)
    there = files(tmp_path / "there")
    assert here == there
    row = json.loads(here["headroom.json"])["episodes"][0]
    ref, cost = quantise(refs[jobs[0]][1]), quantise(oracle[jobs[0]])
    assert (row["reference_cost"], row["oracle_cost"], row["ceiling"]) == (ref, cost, quantise(ref / cost))
