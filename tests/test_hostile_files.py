"""The red team's hostile inputs (cases numbered as in its report): hostile files, names and frames, each named.

Cases 6, 7, 8 (the renderer's dashed ring), 19, 27, 37 (``agents.convert``, ``agents.cards ship``,
``docs/make_figures.py``), 38, 39 and 40. Each test here fails on d9211a5 (the branch point of this
fix): a message of megabytes, a duplicate key kept, a raw ``RecursionError`` or traceback, a file
written outside its folder, a garbage video, a figure saved in a format read from a temporary
file's random suffix or a dashed ring of a million lines. Bar those that pin behaviour kept (safe
names, shipped files, YAML within the bounds, a real payload's ring).
"""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import agents
import ubvms_gym
from agents import cards, checkpoint, convert, sweep, training
from ubvms_gym.io import MAX_EXPANDED_NODES, MAX_NESTING, MAX_YAML_BYTES, read_json, read_yaml, safe_name
from ubvms_gym.sim import disturbances as D
from ubvms_gym.sim import scenarios
from ubvms_gym.viz.video import save_video

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"
STATION = "UBVMS-Station-v0"
HP_ENTRY = "UBVMS-Station-v0:\n  n_timesteps: 600\n  policy: MlpPolicy\n"


def _anchors(item: str, levels: int = 6) -> str:
    """A 'billion laughs': 9 ** levels strings from a few hundred bytes, by nested aliases.

    ``item`` is ``"l{k}: "`` (the anchors as mapping keys) or ``"- "`` (as list items).
    """
    lines = [f"{item.format(k=0)}&l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    lines += [f"{item.format(k=k)}&l{k} [{', '.join([f'*l{k - 1}'] * 9)}]" for k in range(1, levels)]
    return "\n".join(lines) + "\n"


def _resume(path: Path) -> object:
    """``train.py --resume``'s reading of the run folder's ``config.yaml`` (``path``)."""
    return training._resumed(training.Args(resume=path.parent))


#: Each YAML reader of the project: (a document using the alias bomb ``*l5``, a document with a
#: duplicate key, (its line, the first one's line, its column), the reader of a path).
READERS = {
    "disturbances": (
        _anchors("- ") + "- {channel: kinematic, type: constant, axis: x, magnitude: *l5}\n",
        "- channel: kinematic\n  type: constant\n  axis: x\n  magnitude: 0.1\n  magnitude: 100\n", (5, 4, 3),
        D.load_yaml,
    ),
    "scenario": (
        _anchors("l{k}: ") + "description: *l5\nsuite: train\n",
        "description: x\nsuite: train\nsuite: test\n", (3, 2, 1),
        lambda p: gym.make(STATION, scenario=p.stem),
    ),
    "hyperparameters": (
        _anchors("l{k}: ") + f"{STATION}:\n  n_timesteps: *l5\n",
        f"{STATION}:\n  n_timesteps: 600\n  n_timesteps: 700\n", (3, 2, 3),
        lambda p: training.load_hyperparams(p, STATION),
    ),
    "search space": (
        _anchors("l{k}: ") + "learning_rate: {type: float, low: *l5, high: 0.001}\n",
        "learning_rate: {type: float, low: 0.0001, high: 0.001}\nlearning_rate: {type: float, low: 0.1, high: 0.2}\n",
        (2, 1, 1),
        lambda p: sweep.load_space(p, "ppo", STATION),
    ),
    "resumed config.yaml": (
        _anchors("l{k}: ") + "args: *l5\n", "args: {algo: ppo}\nargs: {algo: sac}\n", (2, 1, 1), _resume,
    ),
}  # fmt: skip


@pytest.fixture
def scenario_dir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    """Scenarios loaded by name from ``tmp_path`` instead of the package's folder."""
    monkeypatch.setattr(scenarios, "SCENARIO_DIR", tmp_path)
    scenarios._load_cached.cache_clear()
    yield tmp_path
    scenarios._load_cached.cache_clear()


# ------------------------------------------------------------------------------------------------
# 7 and 27: one safe YAML loader for every reader


@pytest.mark.parametrize("reader", list(READERS))
def test_7_a_yaml_alias_bomb_is_refused_in_a_short_message_by_every_reader(scenario_dir: Path, reader: str) -> None:
    # d9211a5: the message repeated the expanded value: megabytes from a few hundred bytes.
    path = scenario_dir / "config.yaml"  # the name --resume reads; a scenario name too
    path.write_text(READERS[reader][0])
    with pytest.raises(ValueError) as err:
        READERS[reader][3](path)
    msg = str(err.value)
    assert re.match(rf"{re.escape(str(path))}: not valid YAML: aliases expand it to \d+ nodes, more than {MAX_EXPANDED_NODES} \(line 1, column 1\)$", msg), msg[:500]  # fmt: skip
    assert len(msg) < 300


@pytest.mark.parametrize("reader", list(READERS))
def test_27_a_duplicate_yaml_key_is_refused_by_every_reader_naming_the_key_and_both_lines(
    scenario_dir: Path, reader: str
) -> None:
    # d9211a5: the last value silently won (magnitude 0.1 then 100 gave 100).
    _, text, (line, first, column), read = READERS[reader]
    path = scenario_dir / "config.yaml"
    path.write_text(text)
    key = text.splitlines()[line - 1].strip().split(":")[0]
    with pytest.raises(ValueError, match=rf"^{path}: not valid YAML: duplicate key '{key}' \(first on line {first}\) \(line {line}, column {column}\)$"):  # fmt: skip
        read(path)


def test_7_anchors_aliases_and_merge_keys_within_the_bounds_read_as_pyyaml_reads_them(tmp_path: Path) -> None:
    import yaml

    path = tmp_path / "a.yaml"
    text = "base: &b {x: 1, y: [1, 2]}\nsame: *b\nmerged:\n  <<: *b\n  x: 2\nlaughs:\n  " + _anchors("- ", 5).replace(
        "\n", "\n  "
    )
    path.write_text(text)
    assert read_yaml(path) == yaml.safe_load(text)
    assert read_yaml(path)["merged"] == {"x": 2, "y": [1, 2]}  # a merged key the mapping sets is no duplicate


def test_7_an_undefined_alias_or_aliases_nesting_beyond_the_bound_are_named(tmp_path: Path) -> None:
    path = tmp_path / "a.yaml"
    path.write_text("a: *nowhere\n")
    with pytest.raises(ValueError, match=rf"^{path}: not valid YAML: found undefined alias 'nowhere' \(line 1, column 4\)$"):  # fmt: skip
        read_yaml(path)
    # Each list is 40 deep, within the bound; through the alias the second is 80 deep.
    path.write_text("a: &a " + "[" * 40 + "]" * 40 + "\nb: " + "[" * 40 + "*a" + "]" * 40 + "\n")
    with pytest.raises(ValueError, match=rf"^{path}: not valid YAML: aliases nest it more than {MAX_NESTING} levels deep \(line"):  # fmt: skip
        read_yaml(path)


def test_7_yaml_nesting_is_bounded_at_max_nesting_levels_and_the_bound_is_named(tmp_path: Path) -> None:
    # d9211a5: 65 levels read; libyaml's own composer (registration's loader) crashed the process
    # at 100,000 (a segmentation fault), PyYAML's raised RecursionError.
    path = tmp_path / "deep.yaml"
    path.write_text("[" * MAX_NESTING + "]" * MAX_NESTING)
    assert read_yaml(path) is not None
    path.write_text("[" * (MAX_NESTING + 1) + "]" * (MAX_NESTING + 1))
    with pytest.raises(ValueError, match=rf"nested too deeply to parse \(more than {MAX_NESTING} levels\) \(line 1, column 65\)"):  # fmt: skip
        read_yaml(path)


def test_7_a_yaml_file_larger_than_the_bound_is_refused_unread(tmp_path: Path) -> None:
    # d9211a5: any size was parsed.
    path = tmp_path / "big.yaml"
    path.write_text("a: [" + "0, " * (MAX_YAML_BYTES // 3) + "0]\n")
    with pytest.raises(ValueError, match=rf"^{path}: larger than {MAX_YAML_BYTES} bytes, the bound of a YAML file$"):
        read_yaml(path)


def test_7_a_long_value_in_a_validation_message_is_cut_and_many_errors_are_counted(tmp_path: Path) -> None:
    # d9211a5: the message held the whole 100,000-item list (300 kB), and one error per bad item.
    path = tmp_path / "d.yaml"
    path.write_text("- {channel: kinematic, type: constant, axis: x, magnitude: [" + "0, " * 100_000 + "0]}\n")
    with pytest.raises(
        ValueError, match=r"magnitude must be a number or a \[low, high\] pair, got \[0, 0, 0, 0, 0, 0, 0, 0, \.\.\.\]$"
    ):
        D.load_yaml(path)
    path.write_text(
        "".join(f"- {{channel: kinematic, type: constant, axis: x, magnitude: 'no{k}'}}\n" for k in range(500))
    )
    with pytest.raises(ValueError) as err:
        D.load_yaml(path)
    assert str(err.value).endswith("; and 480 more errors (the first 20 shown)") and len(str(err.value)) < 2100


def test_7_a_missing_file_or_a_folder_is_named() -> None:
    for path, reason in [(ROOT / "no-such.yaml", "No such file or directory"), (ROOT / "agents", "Is a directory")]:
        with pytest.raises(ValueError, match=rf"^{path}: cannot read: {reason}$"):
            read_yaml(path)


def test_7_the_shipped_yaml_files_read_as_pyyaml_reads_them() -> None:
    import yaml

    files = sorted(ROOT.glob("ubvms_gym/sim/scenarios/*.yaml")) + sorted(ROOT.glob("agents/hyperparams/**/*.yml"))
    assert len(files) > 40
    for path in files:
        assert read_yaml(path) == yaml.safe_load(path.read_text()), path


# ------------------------------------------------------------------------------------------------
# 19: bounded JSON: cards, checkpoints' progress.json, the leaderboard's cards


def _deep_json(levels: int) -> str:
    return '{"algo": ' + "[" * levels + "]" * levels + "}"


def test_19_a_card_nested_100000_levels_deep_is_named_by_load_policy(tmp_path: Path) -> None:
    # d9211a5: a raw RecursionError.
    shutil.copyfile(PRETRAINED / "ppo__s0.pt", tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(_deep_json(100_000))
    with pytest.raises(ValueError, match=rf"m\.json: not valid JSON: nested too deeply \(more than {MAX_NESTING} levels\)$"):  # fmt: skip
        agents.load_policy(tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(_deep_json(MAX_NESTING))  # within the recursion limit: bounded all the same
    with pytest.raises(ValueError, match=r"nested too deeply"):
        agents.load_policy(tmp_path / "m.pt")


def test_19_a_card_nested_deep_is_named_by_the_leaderboard_before_scoring(tmp_path: Path) -> None:
    # d9211a5: leaderboard.py --models DIR died with a RecursionError traceback.
    import subprocess
    import sys

    shutil.copyfile(PRETRAINED / "ppo__s0.pt", tmp_path / "m.pt")
    (tmp_path / "m.json").write_text(_deep_json(100_000))
    res = subprocess.run(
        [sys.executable, "leaderboard.py", "--models", str(tmp_path), "--out", str(tmp_path / "out"), "--seeds", "1"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 2, res.stderr[-2000:]
    assert "m.json: not valid JSON: nested too deeply" in res.stderr and "Traceback" not in res.stderr


def test_19_a_progress_json_nested_deep_is_named_by_resume(tmp_path: Path) -> None:
    # d9211a5: read_checkpoint (train.py --resume) raised a raw RecursionError.
    folder = tmp_path / "checkpoints.d" / "step-1"
    folder.mkdir(parents=True)
    (folder / "progress.json").write_text('{"num_timesteps": ' + "[" * 100_000 + "]" * 100_000 + "}")
    (tmp_path / checkpoint.LINK).symlink_to(folder)
    with pytest.raises(
        ValueError, match=r"no readable progress\.json \(.*progress\.json: not valid JSON: nested too deeply"
    ):
        checkpoint.read_checkpoint(tmp_path, ())


def test_19_read_json_bounds_the_file_size_and_names_the_document(tmp_path: Path) -> None:
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"a": [0] * 1000}))
    assert read_json(path, "a card", limit=10_000) == {"a": [0] * 1000}
    with pytest.raises(ValueError, match=rf"^{path}: larger than 1000 bytes, the bound of a card$"):
        read_json(path, "a card", limit=1000)


# ------------------------------------------------------------------------------------------------
# 6 and 38: names that become paths


@pytest.mark.parametrize("name", ["../escaped", "..", "/tmp/abs", "a/b", ".hidden", "a..b", "", "x" * 101])
def test_6_a_sweep_study_name_that_would_leave_out_exits_2_naming_it(name: str, capsys: pytest.CaptureFixture) -> None:
    # d9211a5: --study ../escaped wrote X/../escaped/...; an absolute name wrote there.
    with pytest.raises(SystemExit) as exit_:
        sweep.parse_args(["--study", name])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "error: --study " in err and ": not a safe name; use 1 to 100 letters" in err


def test_6_safe_names_pass_unchanged() -> None:
    for name in ("ppo_res", "ppo__s0", "demo-1.2", "A" * 100):
        assert safe_name(name, "--study") == name


def _run_folder(tmp_path: Path) -> Path:
    run = tmp_path / "runs" / "r"
    run.mkdir(parents=True)
    for suffix in (".pt", ".json", ".zip"):
        shutil.copyfile(PRETRAINED / f"ppo__s0{suffix}", run / f"model{suffix}")
    return run


@pytest.mark.parametrize("name", ["../../escaped_card", "/tmp/abs_card", "sub/card"])
def test_38_cards_ship_refuses_a_name_that_leaves_pretrained_and_writes_nothing(tmp_path: Path, name: str) -> None:
    # d9211a5: ship RUN ../../../escaped_card wrote outside agents/pretrained.
    run, dest = _run_folder(tmp_path), tmp_path / "a" / "pretrained"
    with pytest.raises(ValueError, match=rf"^NAME '{name}': not a safe name"):
        cards.ship(run, name, best=False, dest=dest)
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file() and run not in p.parents) == []


def test_38_cards_ship_with_a_safe_name_ships_the_three_files(tmp_path: Path) -> None:
    run, dest = _run_folder(tmp_path), tmp_path / "pretrained"
    assert cards.ship(run, "mine__s0", best=False, dest=dest) == dest / "mine__s0.pt"
    assert sorted(p.name for p in dest.iterdir()) == ["mine__s0.json", "mine__s0.pt", "mine__s0.zip"]


# ------------------------------------------------------------------------------------------------
# 37: agents.convert and agents.cards ship name their bad input


def test_37_cards_ship_on_a_folder_with_no_model_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    # d9211a5: a ValueError traceback.
    with pytest.raises(SystemExit) as exit_:
        cards.main(["ship", str(tmp_path), "x"])
    assert exit_.value.code == 2
    assert f"error: {tmp_path}: no model.zip with its card model.json and weights model.pt" in capsys.readouterr().err


def test_37_convert_on_a_missing_or_a_wrong_file_exits_2_naming_it(tmp_path: Path, capsys) -> None:
    # d9211a5: FileNotFoundError, and for a text file under a zip's name SB3's own traceback.
    with pytest.raises(SystemExit) as exit_:
        convert.main([str(tmp_path / "gone.zip")])
    assert exit_.value.code == 2
    assert f"error: {tmp_path / 'gone.zip'}: no such SB3 zip" in capsys.readouterr().err
    shutil.copyfile(PRETRAINED / "ppo__s0.json", tmp_path / "m.json")
    (tmp_path / "m.zip").write_text("not a zip")
    with pytest.raises(SystemExit) as exit_:
        convert.main([str(tmp_path / "m.zip")])
    assert exit_.value.code == 2
    assert f"error: {tmp_path / 'm.zip'}: not a readable SB3 ppo zip: " in capsys.readouterr().err
    (tmp_path / "n.zip").write_bytes((PRETRAINED / "ppo__s0.zip").read_bytes())  # no card beside it
    with pytest.raises(SystemExit):
        convert.main([str(tmp_path / "n.zip")])
    assert f"{tmp_path / 'n.json'}: cannot read: No such file or directory" in capsys.readouterr().err


def _make_figures():
    import importlib

    module = importlib.import_module("ubvms_bench.tools.make_figures")
    return module


@pytest.mark.parametrize(
    "flags,message",
    [
        (["--policy", "bogus"], "--policy 'bogus': unknown; valid: ['pd', 'dobc_antsmc',"),
        (["--seed", "-1"], "--seed must be an integer >= 0, got -1"),
        (["--scenario", "nope"], "--scenario 'nope': unknown; valid: ['paper_s1', 'paper_s2',"),  # station ones
    ],
    ids=["policy", "seed", "scenario"],
)
def test_37_make_figures_exits_2_naming_a_bad_policy_seed_or_scenario_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture, flags: list[str], message: str
) -> None:
    # d9211a5: tracebacks from inside the result set (baselines.make, reset, scenarios.load).
    with pytest.raises(SystemExit) as exit_:
        _make_figures().main([*flags, "--out", str(tmp_path / "fig")])
    assert exit_.value.code == 2
    assert f"error: {message}" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_7_the_project_writes_yaml_that_its_reader_reads_back_with_a_shared_value(tmp_path: Path) -> None:
    # PyYAML's safe_dump writes a dict used twice as an anchor and an alias: train.py's config.yaml
    # and a sweep's hyperparameter file write it where it is used, for the reader of the file.
    from ubvms_gym.io import dump_yaml

    shared = {"action_mode": "wrench"}
    data = {"entry": {"env_kwargs": shared}, "card": {"env_kwargs": shared}}
    path = tmp_path / "config.yaml"
    path.write_text(dump_yaml(data))
    assert "&" not in path.read_text() and read_yaml(path) == data


# ------------------------------------------------------------------------------------------------
# 39 and 40: save_video and plot_trajectory


FRAME = np.zeros((8, 10, 3), dtype=np.uint8)


@pytest.mark.parametrize("fps", [0, -5, math.nan, math.inf, True, "30"])
def test_39_save_video_refuses_an_fps_that_is_not_a_finite_number_above_0(tmp_path: Path, fps: object) -> None:
    # d9211a5: fps=0 gave ZeroDivisionError for a GIF and a silent 16 fps MP4; -5 was accepted.
    with pytest.raises(ValueError, match=r"^save_video: fps must be a finite number > 0, got "):
        save_video([FRAME, FRAME], tmp_path / "v.gif", fps)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "frames,pattern",
    [
        ([FRAME.astype(np.float64)], r"frame 0 has dtype float64, not uint8"),
        ([FRAME, np.full((8, 10, 3), np.nan)], r"frame 1 has dtype float64, not uint8"),
        ([FRAME, FRAME.astype(bool)], r"frame 1 has dtype bool, not uint8"),
        ([FRAME, np.zeros((8, 12, 3), np.uint8)], r"frame 1 is 12x8, frame 0 10x8; all frames must be one size"),
        ([np.zeros((8, 10, 2), np.uint8)], r"frame 0 has shape \(8, 10, 2\)"),
        ([np.zeros((8,), np.uint8)], r"frame 0 has shape \(8,\)"),
        ([np.zeros((0, 10, 3), np.uint8)], r"frame 0 has shape \(0, 10, 3\)"),
    ],
    ids=["float", "nan", "bool", "mixed-sizes", "two-channels", "1-d", "empty"],
)
def test_39_save_video_refuses_float_nan_misshapen_and_mixed_size_frames_writing_nothing(
    tmp_path: Path, frames: list, pattern: str
) -> None:
    # d9211a5: float and NaN frames came out black, mixed sizes were accepted.
    with pytest.raises(ValueError, match=r"^save_video: " + pattern):
        save_video(frames, tmp_path / "v.gif", 10)
    assert list(tmp_path.iterdir()) == []


def test_39_save_video_writes_grayscale_frames_as_gray_rgb(tmp_path: Path) -> None:
    # d9211a5: (H, W) frames gave a garbage GIF.
    gray = [np.full((8, 10), v, dtype=np.uint8) for v in (0, 128, 255)]
    path = save_video(gray, tmp_path / "g.gif", 10)
    with Image.open(path) as im:
        seen = []
        for k in range(im.n_frames):
            im.seek(k)
            seen.append(im.convert("RGB").getpixel((3, 3)))
    assert im.size == (10, 8) and seen == [(0, 0, 0), (128, 128, 128), (255, 255, 255)]


def test_40_plot_trajectory_to_a_name_without_suffix_writes_a_png_and_an_unknown_suffix_is_named(
    tmp_path: Path,
) -> None:
    # d9211a5: "Format 't2h4ya5m' is not supported": the temporary file's random suffix was read.
    from ubvms_gym.eval.rollout import record_trajectory
    from ubvms_gym.viz.plotting import plot_trajectory

    env = gym.make(ubvms_gym.ENV_ID, action_mode="wrench")
    traj = record_trajectory(env, None, seed=1, max_steps=5)
    env.close()
    plot_trajectory(traj, tmp_path / "noext")
    with Image.open(tmp_path / "noext") as im:
        assert im.format == "PNG"
    plot_trajectory(traj, tmp_path / "t.pdf")
    assert (tmp_path / "t.pdf").read_bytes()[:5] == b"%PDF-"
    with pytest.raises(
        ValueError, match=r"t\.xyz: unknown image format 'xyz'; known: \[.*'png'.*\], or no suffix for PNG"
    ):
        plot_trajectory(traj, tmp_path / "t.xyz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["noext", "t.pdf"]


# ------------------------------------------------------------------------------------------------
# 8: the renderer's dashed ring has a bounded cost


class _Lines:
    """A stand-in for PIL's ``ImageDraw`` that keeps the lines drawn."""

    def __init__(self) -> None:
        self.lines: list[list[tuple[float, float]]] = []

    def line(self, xy: list[tuple[float, float]], **_: object) -> None:
        self.lines.append(xy)


def _ring(radius: float, n: int = 16) -> list[tuple[float, float]]:
    return [(radius * math.cos(2 * math.pi * k / n), radius * math.sin(2 * math.pi * k / n)) for k in range(n)]


def test_8_a_dashed_ring_of_any_size_is_drawn_with_at_most_max_dashes_dashes() -> None:
    # d9211a5: one line per 6 px of ring: a 1e6 m payload (1e8 px) took 90 s a frame, 1e4 m 2.4 s.
    from ubvms_gym.viz import canvas as C  # the dashed line's home
    from ubvms_gym.viz import render as R

    draw = _Lines()
    C._dashed(draw, _ring(1e6), (0, 0, 0), 1, 3.0, 3.0)
    # A dash may be split at each of the 16 corners.
    assert C.MAX_DASHES <= len(draw.lines) <= C.MAX_DASHES + 16
    assert R.MAX_DASHES == C.MAX_DASHES  # its public path


def test_8_a_ring_of_a_real_payload_is_dashed_as_before(monkeypatch: pytest.MonkeyPatch) -> None:
    from ubvms_gym.viz import canvas as C

    draw = _Lines()
    C._dashed(draw, _ring(40.0), (0, 0, 0), 1, 3.0, 3.0)
    monkeypatch.setattr(C, "MAX_DASHES", 10**9)  # where ``_dashed`` reads it
    unbounded = _Lines()
    C._dashed(unbounded, _ring(40.0), (0, 0, 0), 1, 3.0, 3.0)
    assert draw.lines == unbounded.lines and len(draw.lines) > 20
