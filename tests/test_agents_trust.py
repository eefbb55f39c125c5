"""Model files that run no code, checkpoints as a unit, train.py's bad inputs named.

Each test here fails on a2c976b (the commit these faults were found on).
"""

from __future__ import annotations

import base64
import json
import os
import pickle
import shutil
import signal
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import yaml
from conftest import shipped_env_id, shipped_obs_kwargs, shipped_one_seed_each

import agents
from agents import training

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"
SHIPPED = shipped_one_seed_each(PRETRAINED)
TINY_KW = {
    "ppo": {"n_steps": 32, "batch_size": 64, "n_epochs": 1, "policy_kwargs": {"net_arch": [16, 16]}},
    "sac": {"learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "policy_kwargs": {"net_arch": [16, 16]}},
    "tqc": {
        "learning_starts": 100,
        "batch_size": 32,
        "buffer_size": 2000,
        "policy_kwargs": {"net_arch": [16, 16], "n_quantiles": 5},
    },
}
ENTRY = {"n_timesteps": 600, "n_envs": 1, "normalize": True, "env_kwargs": {"action_mode": "wrench"}}


class _Payload:
    """Unpickling this writes the marker file: a stand-in for any code a crafted model file runs."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (exec, (f"open({str(self.marker)!r}, 'w').write('ran')",))


def _pickle_warning() -> type[Warning]:
    from agents.policy import PickleWarning

    return PickleWarning


def _crafted_zip(path: Path, marker: Path) -> Path:
    """A real SB3 zip (the shipped PPO) whose ``data`` holds a pickle that writes ``marker``."""
    with zipfile.ZipFile(PRETRAINED / "ppo__s0.zip") as src, zipfile.ZipFile(path, "w") as dst:
        for item in src.namelist():
            blob = src.read(item)
            if item == "data":
                data = json.loads(blob)
                payload = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
                data["policy_class"] = {":type:": "<class 'abc.ABCMeta'>", ":serialized:": payload}
                blob = json.dumps(data).encode()
            dst.writestr(item, blob)
    shutil.copyfile(PRETRAINED / "ppo__s0.json", path.with_suffix(".json"))
    return path


def _crafted_pt(path: Path, marker: Path) -> Path:
    import torch

    torch.save({"format": "ubvms-policy-v1", "policy": _Payload(marker)}, path)
    return path


def _obs(n: int, env_id: str = "UBVMS-Station-v0", **kwargs: Any) -> np.ndarray:
    venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", action_mode="wrench", **kwargs)
    obs, _ = venv.reset(seed=5)
    return obs


# ------------------------------------------------------------------------------------------------
# Model files without pickle


def test_a_crafted_model_zip_runs_no_code_through_load_policy_and_the_opt_in_warns(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    model = _crafted_zip(tmp_path / "evil.zip", marker)
    with pytest.raises(ValueError, match=r"evil\.zip: a legacy SB3 zip, whose loading unpickles .*allow_pickle=True"):
        agents.load_policy(model)
    assert not marker.exists()
    with pytest.warns(_pickle_warning(), match="runs any code the file holds"), pytest.raises(Exception):  # noqa: B017
        agents.load_policy(model, allow_pickle=True)  # the user said they trust it: it runs
    assert marker.read_text() == "ran"


def test_a_crafted_weights_file_is_refused_unrun(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    _crafted_pt(tmp_path / "evil.pt", marker)
    shutil.copyfile(PRETRAINED / "ppo__s0.json", tmp_path / "evil.json")
    with pytest.raises(
        ValueError, match=r"evil\.pt: not a weights file this project writes \(loaded with weights_only=True\)"
    ):
        agents.load_policy(tmp_path / "evil.pt")
    assert not marker.exists()


@pytest.mark.slow
def test_the_leaderboard_refuses_a_crafted_zip_before_scoring_and_runs_no_code(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    models = tmp_path / "models"
    models.mkdir()
    _crafted_zip(models / "evil.zip", marker)
    cmd = [sys.executable, "leaderboard.py", "--models", str(models), "--seeds", "1", "--scenarios", "test_s1_3dof",
           "--out", str(tmp_path / "out"), "--no-progress"]  # fmt: skip
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 2, res.stderr[-2000:]
    assert "evil.zip: a legacy SB3 zip" in res.stderr and "--allow-pickle" in res.stderr
    assert not marker.exists() and not (tmp_path / "out").exists()


@pytest.mark.slow
def test_the_leaderboards_allow_pickle_loads_a_legacy_zip_with_a_warning(tmp_path: Path) -> None:
    models = tmp_path / "models"
    models.mkdir()
    for suffix in (".zip", ".json"):
        shutil.copyfile(PRETRAINED / f"ppo__s0{suffix}", models / f"old{suffix}")
    cmd = [sys.executable, "leaderboard.py", "--models", str(models), "--seeds", "1", "--scenarios", "test_s1_3dof",
           "--entrants", "old", "--out", str(tmp_path / "out"), "--no-progress", "--allow-pickle"]  # fmt: skip
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert "PickleWarning: " in res.stderr and "old.zip: loading a legacy SB3 zip unpickles it" in res.stderr
    assert json.loads((tmp_path / "out" / "results.json").read_text())["ranking"] == ["old"]


def _action_dim(name: str) -> int:
    """The action size of a shipped agent's interface (its card's action mode; the env's default flipper)."""
    mode = json.loads((PRETRAINED / f"{name}.json").read_text()).get("env_kwargs", {}).get("action_mode", "flipper")
    return {"flipper": 16, "wrench": 3}[mode]


@pytest.mark.slow
@pytest.mark.parametrize("name", SHIPPED)
def test_converted_agents_give_the_zips_actions_and_the_zip_needs_the_opt_in(tmp_path: Path, name: str) -> None:
    safe = agents.load_policy(PRETRAINED / f"{name}.pt")
    legacy = tmp_path / f"{name}.zip"
    shutil.copyfile(PRETRAINED / f"{name}.zip", legacy)
    shutil.copyfile(PRETRAINED / f"{name}.json", legacy.with_suffix(".json"))
    with pytest.raises(ValueError, match="legacy SB3 zip"):
        agents.load_policy(legacy)
    with pytest.warns(_pickle_warning()):
        old = agents.load_policy(legacy, allow_pickle=True)
    obs = _obs(8, shipped_env_id(PRETRAINED, name), **shipped_obs_kwargs(PRETRAINED, name))
    start = np.ones(8, dtype=bool)
    for _ in range(3):
        a, _ = safe.predict(obs, episode_start=start)
        b, _ = old.predict(obs, episode_start=start)
        np.testing.assert_array_equal(a, b)
        assert a.shape == (8, _action_dim(name)) and not np.allclose(a, 0.0)
        obs = obs + np.float32(0.05)
        start[:] = False


def _card(tmp_path: Path, name: str, change: Any) -> Path:
    for suffix in (".pt", ".zip"):
        shutil.copyfile(PRETRAINED / f"{name}{suffix}", tmp_path / f"m{suffix}")
    card = json.loads((PRETRAINED / f"{name}.json").read_text())
    (tmp_path / "m.json").write_text(change(card) if callable(change) else change)
    return tmp_path / "m.zip"  # the path callers pass; the safe m.pt beside it is what loads


def _lie(**kw: Any) -> Any:
    return lambda card: json.dumps({**card, **kw})


@pytest.mark.parametrize(
    "name,change,pattern",
    [
        ("ppo__s0", '{"algo": "ppo",', r"m\.json: not valid JSON \(line 1, column \d+\)"),
        ("ppo__s0", "[1, 2]", r"m\.json: a model card must be a mapping, got list"),
        ("ppo__s0", _lie(env_kwargs={"action_mode": "flipper"}), r"m\.json: env_kwargs\.action_mode 'flipper' means 16 actions, the weights give 3"),
        ("ppo__s0", _lie(algo="sac"), r"m\.json: algo is 'sac' but the weights are of a ppo policy"),
        ("sac__s0", _lie(expert="dobc_antsmc", residual_scale=0.3, env_id="UBVMS-StationResidual-v0"), r"m\.json: expert 'dobc_antsmc' means 21 observations, the weights take 15"),
        ("ppo__s0", lambda c: json.dumps({**c, "obs_norm": {**c["obs_norm"], "mean": [0.0] * 14}}), r"m\.json: obs_norm\.mean and obs_norm\.var must have 15 entries"),
        ("ppo__s0", _lie(policy_kwargs={"net_arch": [32]}), r"m\.json: policy_kwargs\.net_arch gives the pi layers \[32\], the weights have \[64, 64\]"),
        ("ppo__s0", _lie(policy_kwargs={"net_arch": "big"}), r"m\.json: policy_kwargs\.net_arch must be a list of layer widths"),
    ],
)  # fmt: skip
def test_a_malformed_list_shaped_or_lying_card_fails_at_load_naming_the_file_and_key(
    tmp_path: Path, name: str, change: Any, pattern: str
) -> None:
    with pytest.raises(ValueError, match=pattern):
        agents.load_policy(_card(tmp_path, name, change))


def test_a_non_utf8_card_is_named(tmp_path: Path) -> None:
    shutil.copyfile(PRETRAINED / "ppo__s0.zip", tmp_path / "m.zip")
    (tmp_path / "m.json").write_bytes(b'{"algo": "\xff"}')
    with pytest.raises(ValueError, match=r"m\.json: a model card must be UTF-8 JSON"):
        agents.load_policy(tmp_path / "m.zip")


# ------------------------------------------------------------------------------------------------
# train.py: bad inputs, run folders


def _yaml(tmp_path: Path, algo: str, **entry: Any) -> Path:
    path = tmp_path / f"{algo}.yml"
    tmp_path.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump({"UBVMS-Station-v0": {**ENTRY, **TINY_KW[algo], **entry}}))
    return path


def _train(tmp_path: Path, *args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "train.py", "--out", str(tmp_path / "runs"), "--no-progress", "--eval-freq", "0", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300, env={**os.environ, **(env or {})})


@pytest.mark.parametrize(
    "entry,pattern",
    [
        (
            {"policy": "NoSuchPolicy"},
            r"ppo\.yml: UBVMS-Station-v0: policy must be one of \['MlpPolicy', 'MlpLstmPolicy'\], got 'NoSuchPolicy'",
        ),
        ({"policy_kwargs": {"net_arch": "big"}}, r"ppo\.yml: policy_kwargs: net_arch must be a list of layer widths"),
        ({"policy_kwargs": {"n_critics": 3}}, r"ppo\.yml: policy_kwargs\.n_critics is a setting of sac and tqc"),
    ],
)
def test_bad_hyperparameters_exit_2_naming_file_and_key_and_leave_no_run_folder(
    tmp_path: Path, entry: dict[str, Any], pattern: str
) -> None:
    res = _train(tmp_path, "--algo", "ppo", "--hyperparams", str(_yaml(tmp_path, "ppo", **entry)))
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr[-2000:]
    assert __import__("re").search("train.py: error: .*" + pattern, res.stderr), res.stderr[-2000:]
    assert not (tmp_path / "runs").exists() or not list((tmp_path / "runs").iterdir())


def test_non_utf8_and_deeply_nested_yaml_are_named(tmp_path: Path) -> None:

    path = tmp_path / "hp.yml"
    path.write_bytes(b"UBVMS-Station-v0: {n_timesteps: \xff}\n")
    with pytest.raises(ValueError, match=r"hp\.yml: not UTF-8 text"):
        training.load_hyperparams(path, "UBVMS-Station-v0")
    path.write_text("UBVMS-Station-v0: " + "[" * 5000 + "]" * 5000)
    with pytest.raises(ValueError, match=r"hp\.yml: not valid YAML: nested too deeply"):
        training.load_hyperparams(path, "UBVMS-Station-v0")


def test_two_runs_in_the_same_second_get_two_run_folders(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ubvms_bench import train

    monkeypatch.setattr(train.time, "strftime", lambda fmt: "20261215-120000")
    args = train.Args(algo="ppo", out=tmp_path / "runs", hyperparams=_yaml(tmp_path, "ppo"))
    cfg = training.resolve(args)
    first, second = training._new_run_dir(args, cfg), training._new_run_dir(args, cfg)
    assert (first.name, second.name) == ("ppo__s0__20261215-120000", "ppo__s0__20261215-120000-2")
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [first.name, second.name]
    assert (second / "config.yaml").read_text() == (first / "config.yaml").read_text()


# ------------------------------------------------------------------------------------------------
# Checkpoints as a unit


def _run(tmp_path: Path) -> Path:
    (run,) = (p for p in (tmp_path / "runs").iterdir() if not p.name.startswith("."))
    return run


def _tiny_run(tmp_path: Path, algo: str, *extra: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return _train(tmp_path, "--algo", algo, "--hyperparams", str(_yaml(tmp_path, algo)), "--timesteps", "600",
                  "--checkpoint-freq", "150" if algo == "ppo" else "200", *extra, env=env)  # fmt: skip


@pytest.mark.slow
def test_resume_runs_no_code_from_a_crafted_run_folder(tmp_path: Path) -> None:
    assert _tiny_run(tmp_path, "sac").returncode == 0
    run = _run(tmp_path)
    ck = (run / "checkpoints").resolve()
    marker = tmp_path / "marker"
    _crafted_zip(ck / "last.zip", marker)  # never read by --resume
    res = subprocess.run([sys.executable, "train.py", "--resume", str(run), "--no-progress"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0 and not marker.exists(), res.stderr[-2000:]
    good = (ck / "policy.pt").read_bytes()
    _crafted_pt(ck / "policy.pt", marker)
    res = subprocess.run([sys.executable, "train.py", "--resume", str(run), "--no-progress"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr[-2000:]
    assert f"checkpoint {ck.name}/policy.pt: not readable without pickle" in res.stderr
    assert not marker.exists()
    (ck / "policy.pt").write_bytes(good)
    np.savez(ck / "replay_buffer.npz", num_timesteps=np.array([_Payload(marker)], dtype=object))
    res = subprocess.run([sys.executable, "train.py", "--resume", str(run), "--no-progress"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 2 and f"checkpoint {ck.name}/replay_buffer.npz: not readable without pickle" in res.stderr
    assert not marker.exists()


@pytest.mark.slow
def test_resume_refuses_a_mixed_checkpoint_naming_what_differs(tmp_path: Path) -> None:
    assert _tiny_run(tmp_path, "sac").returncode == 0
    run = _run(tmp_path)
    newest, older = sorted((run / "checkpoints.d").iterdir(), reverse=True)[:2]
    shutil.copyfile(older / "replay_buffer.npz", newest / "replay_buffer.npz")
    res = subprocess.run([sys.executable, "train.py", "--resume", str(run), "--no-progress"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 2, res.stderr[-2000:]
    assert f"checkpoint {newest.name}: a mixed set" in res.stderr
    assert f"'replay_buffer.npz (its own record)': {int(older.name)}" in res.stderr


def _parts(algo: str) -> set[str]:
    return {"policy.pt", "vecnormalize.json", "last.zip", "progress.json"} | (
        {"replay_buffer.npz"} if algo in ("sac", "tqc") else set()
    )


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """The model card of an uninterrupted tiny run of an algorithm (one run per algorithm and worker)."""
    cards: dict[str, dict[str, Any]] = {}

    def card(algo: str) -> dict[str, Any]:
        if algo not in cards:
            where = tmp_path_factory.mktemp(f"whole-{algo}")
            assert _tiny_run(where, algo).returncode == 0
            cards[algo] = json.loads((_run(where) / "model.json").read_text())
        return cards[algo]

    return card


def _kill_cases() -> list[tuple[str, str]]:
    from agents import checkpoint

    cases = [(a, b) for a in ("sac", "ppo") for b in checkpoint.BOUNDARIES if a == "sac" or b != "replay_buffer.npz"]
    return [*cases, ("tqc", "replay_buffer.npz")]  # TQC checkpoints as SAC does: one boundary of its own


@pytest.mark.slow
@pytest.mark.parametrize("algo,boundary", _kill_cases())
def test_sigkill_at_every_checkpoint_boundary_leaves_one_complete_checkpoint_and_resume_matches(
    tmp_path: Path, algo: str, boundary: str, uninterrupted: Any
) -> None:
    from agents import checkpoint

    res = _tiny_run(tmp_path, algo, env={checkpoint.KILL_ENV: f"{boundary}:2"})
    assert res.returncode == -signal.SIGKILL, res.stderr[-2000:]
    run = _run(tmp_path)
    folder, progress = checkpoint.read_checkpoint(run, tuple(_parts(algo) - {"policy.pt", "last.zip", "progress.json"}))
    assert {p.name for p in folder.iterdir()} == _parts(algo)
    assert progress.parts == dict.fromkeys(_parts(algo) - {"last.zip", "progress.json"}, progress.num_timesteps)
    assert not (run / "model.json").exists()
    res = subprocess.run([sys.executable, "train.py", "--resume", str(run), "--no-progress"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    assert f"at step {progress.num_timesteps} ({progress.updates} updates)" in res.stderr
    got, want = json.loads((run / "model.json").read_text()), uninterrupted(algo)
    assert (got["timesteps"], got["updates"]) == (want["timesteps"], want["updates"])
    assert got["wall_time_s"] >= round(progress.wall_time_s, 1)  # the segment before the kill counts
    assert not list(run.glob("checkpoints.d/.*"))  # no temporary folder left behind


@pytest.mark.slow
def test_ppo_checkpoints_fall_on_rollout_boundaries_with_every_collected_step_trained(tmp_path: Path) -> None:
    from agents import checkpoint

    assert _tiny_run(tmp_path, "ppo").returncode == 0
    run = _run(tmp_path)
    rollout = TINY_KW["ppo"]["n_steps"] * 6  # one sub-env per train scenario
    for folder in sorted((run / "checkpoints.d").iterdir()):
        progress = json.loads((folder / "progress.json").read_text())
        assert progress["num_timesteps"] % rollout == 0, folder.name
        assert progress["updates"] == progress["num_timesteps"] // rollout  # n_epochs 1: one update per rollout
    assert [p.name for p in sorted((run / "checkpoints.d").iterdir())] == ["000000000576", "000000000768"]
    assert checkpoint.read_checkpoint(run)[1].num_timesteps == 768


def test_resume_refuses_an_earlier_versions_pickle_checkpoint(tmp_path: Path) -> None:
    from agents import checkpoint

    (tmp_path / "checkpoints").mkdir()
    (tmp_path / "checkpoints" / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(tmp_path / "marker")))
    with pytest.raises(ValueError, match=r"checkpoints/ is a checkpoint of an earlier train\.py \(pickle files"):
        checkpoint.read_checkpoint(tmp_path)
    assert not (tmp_path / "marker").exists()
