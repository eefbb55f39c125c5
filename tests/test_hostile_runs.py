"""The red team's hostile inputs (cases numbered as in its report): hostile run folders and hyperparameters, each named.

Cases 3, 4, 23, 24, 25 and 26. Each test here fails on d9211a5 (the branch point of this fix): a
resumed run that trains on the test split, a checkpoint left stale by a kill, a raw ``KeyError``, ``AttributeError``,
``RuntimeError`` or ``FileNotFoundError`` traceback, a NaN checkpoint that loads, or a
hyperparameter out of range that trains. Bar those that pin behaviour kept: an undamaged run and
a config of an earlier train.py (without the newer arguments) resume.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
import yaml

from agents import training
from ubvms_bench import train

STATION = "UBVMS-Station-v0"
TINY = {"n_timesteps": 600, "n_envs": 1, "normalize": True, "env_kwargs": {"action_mode": "wrench"},
        "learning_starts": 100, "batch_size": 32, "buffer_size": 2000, "policy_kwargs": {"net_arch": [16, 16]}}  # fmt: skip


def _hp(folder: Path, **entry: Any) -> Path:
    path = folder / "sac.yml"
    path.write_text(yaml.safe_dump({STATION: {**TINY, **entry}}))
    return path


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny SAC run (normalised, so every checkpoint part is there), trained to its end."""
    where = tmp_path_factory.mktemp("run")
    return training.train(
        training.Args(
            algo="sac", hyperparams=_hp(where), out=where / "runs", eval_freq=0, checkpoint_freq=200, progress=False
        )
    )


@pytest.fixture
def run(finished: Path, tmp_path: Path) -> Path:
    """A copy of the finished run to damage (its ``checkpoints`` link is relative)."""
    return Path(shutil.copytree(finished, tmp_path / "run", symlinks=True))


def _resume_exits_2(run: Path, capsys: pytest.CaptureFixture) -> str:
    with pytest.raises(SystemExit) as exit_:
        train.main(["--resume", str(run), "--no-progress"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "Traceback" not in err, err[-2000:]
    return err


def _checkpoint(run: Path) -> Path:
    return (run / "checkpoints").resolve()


def _edit_policy(run: Path, edit: Any) -> None:
    path = _checkpoint(run) / "policy.pt"
    data = torch.load(path, map_location="cpu", weights_only=True)
    edit(data)
    torch.save(data, path)


def _edit_norm(run: Path, edit: Any) -> None:
    path = _checkpoint(run) / "vecnormalize.json"
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))


def _edit_buffer(run: Path, **arrays: Any) -> None:
    path = _checkpoint(run) / "replay_buffer.npz"
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    for key, edit in arrays.items():
        data[key] = edit(data[key])
    np.savez(path, **data)


def _nan_first(a: np.ndarray) -> np.ndarray:
    a = a.copy()
    a.flat[0] = np.nan
    return a


def test_the_finished_run_resumes_as_it_is(run: Path) -> None:
    # The checks below refuse damage only: the undamaged copy resumes (nothing left to train).
    assert train.main(["--resume", str(run), "--no-progress"]) == 0


# ------------------------------------------------------------------------------------------------
# 23 and 24: a damaged checkpoint


def test_23_a_policy_pt_without_parameters_is_named(run: Path, capsys: pytest.CaptureFixture) -> None:
    # d9211a5: KeyError: 'parameters'.
    _edit_policy(run, lambda d: d.pop("parameters"))
    err = _resume_exits_2(run, capsys)
    assert f"{_checkpoint(run)}/policy.pt: no 'parameters' (a mapping of the model's state dicts)" in err


def test_23_a_policy_pt_with_another_variable_is_named(run: Path, capsys: pytest.CaptureFixture) -> None:
    # d9211a5: AttributeError: 'SAC' object has no attribute 'evil' (or a write to any attribute).
    _edit_policy(run, lambda d: d.update(variables={"evil": torch.zeros(1)}))
    err = _resume_exits_2(run, capsys)
    assert "policy.pt: variables must be ['log_ent_coef'] (the model's), got ['evil']" in err


def test_23_a_vecnormalize_json_without_ret_rms_is_named(run: Path, capsys: pytest.CaptureFixture) -> None:
    # d9211a5: KeyError: 'ret_rms'.
    _edit_norm(run, lambda d: d.pop("ret_rms"))
    err = _resume_exits_2(run, capsys)
    assert "vecnormalize.json: missing required key 'ret_rms'" in err


def test_23_a_checkpoints_link_that_loops_is_named(run: Path, capsys: pytest.CaptureFixture) -> None:
    # d9211a5: RuntimeError: Symlink loop.
    (run / "checkpoints").unlink()
    (run / "checkpoints").symlink_to("checkpoints")
    err = _resume_exits_2(run, capsys)
    assert f"{run / 'checkpoints'}: a link to no checkpoint (" in err


def test_23_a_checkpoints_link_out_of_the_run_is_named(run: Path, capsys: pytest.CaptureFixture) -> None:
    elsewhere = run.parent / "elsewhere"
    shutil.copytree(_checkpoint(run), elsewhere)
    (run / "checkpoints").unlink()
    (run / "checkpoints").symlink_to(elsewhere)
    err = _resume_exits_2(run, capsys)
    assert f"{run / 'checkpoints'}: points to {elsewhere}, not to a folder of {run / 'checkpoints.d'}" in err


def test_23_a_replay_buffer_position_beyond_the_buffer_is_named(run: Path, capsys: pytest.CaptureFixture) -> None:
    # d9211a5: pos = 1e9 loaded; the next add raised IndexError.
    _edit_buffer(run, pos=lambda p: np.array(10**9))
    err = _resume_exits_2(run, capsys)
    assert (
        "replay_buffer.npz: pos must be an integer in [0, 333) (the buffer's rows, its size over the sub-envs), got array(1000000000)"
        in err
    )


def test_24_nan_parameters_in_a_checkpoint_are_named(run: Path, capsys: pytest.CaptureFixture) -> None:
    # d9211a5: loaded; the run died later in a tensor dump naming no checkpoint.
    _edit_policy(run, lambda d: d["parameters"]["policy"]["actor.mu.weight"].fill_(math.nan))
    err = _resume_exits_2(run, capsys)
    assert "policy.pt: non-finite values (NaN or inf) in parameters['policy']['actor.mu.weight']\n" in err


@pytest.mark.parametrize(
    "key,value,message",
    [("mean", math.nan, r"obs_rms.mean\[0\] must be finite, got nan"), ("var", -1.0, r"obs_rms.var\[0\] must be >= 0, got -1.0")],
    ids=["nan-mean", "negative-variance"],
)  # fmt: skip
def test_24_a_nan_mean_or_a_negative_variance_in_the_normaliser_is_named(
    run: Path, capsys: pytest.CaptureFixture, key: str, value: float, message: str
) -> None:
    # d9211a5: both loaded (a negative variance gives NaN observations at the first step).
    _edit_norm(run, lambda d: d["obs_rms"][key].__setitem__(0, value))
    err = _resume_exits_2(run, capsys)
    assert __import__("re").search(r"vecnormalize\.json: .*" + message, err), err[-2000:]


def test_24_nan_replay_rewards_are_named(run: Path, capsys: pytest.CaptureFixture) -> None:
    _edit_buffer(run, rewards=_nan_first)
    err = _resume_exits_2(run, capsys)
    assert "replay_buffer.npz: rewards holds 1 non-finite values" in err


# ------------------------------------------------------------------------------------------------
# 4: a run killed between publishing a checkpoint's folder and its link, or before the prune


def _folders(run: Path) -> list[str]:
    return sorted(p.name for p in (run / "checkpoints.d").iterdir())


def test_4_a_kill_after_the_folder_is_published_is_repaired_by_the_resume(run: Path) -> None:
    # d9211a5: the resume kept the killed run's folder at the last step (its weights not the
    # model's) and the link at the step before, so every later resume retrained the last segment.
    older, newest = _folders(run)
    assert newest == "000000000600"
    (run / "checkpoints").unlink()
    (run / "checkpoints").symlink_to(Path("checkpoints.d") / older)  # the link the kill left
    stale = run / "checkpoints.d" / newest / "killed-run"
    stale.write_text("the folder of the killed run")
    assert train.main(["--resume", str(run), "--no-progress"]) == 0
    assert _checkpoint(run).name == newest and not stale.exists() and len(_folders(run)) == 2
    saved = torch.load(_checkpoint(run) / "policy.pt", map_location="cpu", weights_only=True)["parameters"]["policy"]
    model = torch.load(run / "model.pt", map_location="cpu", weights_only=True)["policy"]
    assert all(torch.equal(saved[k], v) for k, v in model.items())  # the checkpoint is the final model


def test_4_a_kill_after_the_link_is_swapped_is_pruned_by_the_resume(run: Path) -> None:
    # d9211a5: a kill before the prune left three checkpoints for good.
    older, newest = _folders(run)
    shutil.copytree(run / "checkpoints.d" / older, run / "checkpoints.d" / "000000000006")
    assert train.main(["--resume", str(run), "--no-progress"]) == 0
    assert _checkpoint(run).name == newest and _folders(run) == [older, newest]


# ------------------------------------------------------------------------------------------------
# 3 and 23: a hand-edited config.yaml


def _config(tmp_path: Path, edit: Any) -> Path:
    """A run folder with the config.yaml a tiny SAC run writes, edited by ``edit``."""
    cfg = training.resolve(training.Args(algo="sac", hyperparams=_hp(tmp_path)))
    edit(cfg)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    return run


def test_3_resume_refuses_a_config_yaml_edited_to_train_on_the_test_split(tmp_path: Path) -> None:
    # d9211a5: --resume trained on the held-out test suite and the card recorded train_suite: test.
    run = _config(tmp_path, lambda c: c["args"].update(suite="test"))
    with pytest.raises(ValueError, match=r"config\.yaml: args has unknown suite 'test'; valid: \['train', 'train_wide', 'track_train', 'intervention_train'\]$"):  # fmt: skip
        training._resumed(training.Args(resume=run))


def test_3_resume_refuses_a_config_whose_env_id_or_expert_do_not_fit_its_arguments(tmp_path: Path) -> None:
    run = _config(tmp_path, lambda c: c.update(env_id="UBVMS-Track-v0"))
    with pytest.raises(ValueError, match=r"config\.yaml: env_id must be 'UBVMS-Station-v0' \(args\.suite 'train'\), got 'UBVMS-Track-v0'$"):  # fmt: skip
        training._resumed(training.Args(resume=run))
    shutil.rmtree(tmp_path / "run")
    run = _config(tmp_path, lambda c: c["args"].update(residual="nope"))
    with pytest.raises(ValueError, match=r"config\.yaml: args\.residual 'nope': unknown baseline"):
        training._resumed(training.Args(resume=run))


@pytest.mark.parametrize(
    "edit,message",
    [
        (lambda c: c.pop("args"), r"missing required key 'args'"),
        (
            lambda c: c["args"].update(algo="a2c"),
            r"args has unknown algo 'a2c'; valid: \['ppo', 'sac', 'tqc', 'recurrent_ppo'\]",
        ),
        (lambda c: c["args"].update(timesteps="abc"), r"args\.timesteps must be an integer >= 1, got 'abc'"),
        (lambda c: c.update(checkpoint_freq=0), r"checkpoint_freq must be an integer >= 1, got 0"),
    ],
    ids=["no-args", "a2c", "timesteps-abc", "checkpoint-freq-0"],
)
def test_23_a_config_yaml_without_args_or_with_a_bad_argument_is_named(tmp_path: Path, edit: Any, message: str) -> None:
    # d9211a5: KeyError: 'args', KeyError: 'a2c', TypeError comparing 'abc' and an int.
    run = _config(tmp_path, edit)
    with pytest.raises(ValueError, match=rf"^{run / 'config.yaml'}: {message}$"):
        training._resumed(training.Args(resume=run))


def test_3_a_config_of_an_earlier_train_py_without_newer_arguments_resumes_with_their_defaults(tmp_path: Path) -> None:
    run = _config(tmp_path, lambda c: [c["args"].pop(k) for k in ("suite", "threads", "progress")])
    _, _, args = training._resumed(training.Args(resume=run))
    assert (args.suite, args.algo, args.timesteps) == ("train", "sac", None)


def test_23_a_config_yaml_that_is_not_yaml_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "config.yaml").write_text("args: [unclosed\n")
    err = _resume_exits_2(tmp_path, capsys)
    assert f"train.py: error: {tmp_path / 'config.yaml'}: not valid YAML: " in err


# ------------------------------------------------------------------------------------------------
# 25 and 26: train.py's --hyperparams, --out and hyperparameter ranges


def test_25_a_missing_or_folder_hyperparams_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # d9211a5: FileNotFoundError and IsADirectoryError tracebacks.
    for path, reason in [(tmp_path / "gone.yml", "No such file or directory"), (tmp_path, "Is a directory")]:
        with pytest.raises(SystemExit) as exit_:
            train.main(["--hyperparams", str(path), "--out", str(tmp_path / "runs")])
        assert exit_.value.code == 2
        assert f"train.py: error: {path}: cannot read: {reason}" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_25_an_out_that_is_a_file_exits_2_before_the_model_is_built(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    # d9211a5: FileExistsError from mkdir, after the envs and the model were built.
    def built(*_: Any, **__: Any) -> None:
        raise AssertionError("the envs were built before --out was checked")

    monkeypatch.setattr(training, "make_vec_env", built)
    (tmp_path / "file").write_text("mine")
    for out, text in [(tmp_path / "file", "is a file, not a folder"), (tmp_path / "file" / "sub", f"{tmp_path / 'file'} is a file, not a folder")]:  # fmt: skip
        with pytest.raises(SystemExit) as exit_:
            train.main(["--hyperparams", str(_hp(tmp_path)), "--out", str(out)])
        assert exit_.value.code == 2
        assert f"train.py: error: --out {out}: {text}" in capsys.readouterr().err
    assert (tmp_path / "file").read_text() == "mine"


@pytest.mark.parametrize(
    "algo,key,value,bound",
    [
        ("ppo", "ent_coef", math.nan, "a number in [0, 1000]"),
        ("sac", "ent_coef", math.nan, "a number in [0, 1000], or 'auto' or 'auto_X' (X the initial value, in (0, 1000])"),
        ("ppo", "learning_rate", math.inf, "a number in (0, 1]"),
        ("ppo", "batch_size", 0, "a number in [1, 1000000]"),
        ("ppo", "gamma", 1.5, "a number in [0, 1]"),
        ("sac", "tau", -0.1, "a number in [0, 1]"),
        ("sac", "gradient_steps", 0, "a number in [1, 10000], or -1"),
        ("sac", "ent_coef", "auto_-1", "a number in [0, 1000], or 'auto' or 'auto_X' (X the initial value, in (0, 1000])"),
    ],
)  # fmt: skip
def test_26_a_hyperparameter_out_of_its_range_is_named_with_the_range(
    tmp_path: Path, algo: str, key: str, value: Any, bound: str
) -> None:
    # d9211a5: ent_coef .nan and learning_rate .inf passed, batch_size 0 gave SB3's AssertionError
    # and gamma 1.5 trained.
    with pytest.raises(ValueError) as err:
        training.sb3_kwargs(algo, {key: value}, tmp_path / "hp.yml")
    assert str(err.value) == f"{tmp_path / 'hp.yml'}: {algo} hyperparameter {key!r} must be {bound}, got {value!r}"


def test_26_values_in_range_and_sb3s_special_values_pass(tmp_path: Path) -> None:
    kw = {"ent_coef": "auto_0.1", "gradient_steps": -1, "gamma": 1.0, "tau": 0.0, "target_entropy": "auto"}
    assert training.sb3_kwargs("sac", kw, tmp_path / "hp.yml") == kw
    with pytest.raises(ValueError, match=r"'batch_size' must be >= 2 with normalize_advantage"):
        training.sb3_kwargs("ppo", {"batch_size": 1}, tmp_path / "hp.yml")
    assert training.sb3_kwargs("ppo", {"batch_size": 1, "normalize_advantage": False}, tmp_path / "hp.yml")


def test_26_a_hyperparameter_file_out_of_range_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_:
        train.main(["--hyperparams", str(_hp(tmp_path, gamma=1.5)), "--algo", "sac", "--out", str(tmp_path / "r")])
    assert exit_.value.code == 2
    assert "hyperparameter 'gamma' must be a number in [0, 1], got 1.5" in capsys.readouterr().err
    assert not (tmp_path / "r").exists() or not list((tmp_path / "r").iterdir())


def test_the_saved_arguments_model_has_every_field_of_args_with_its_default() -> None:
    # check_saved refuses an unknown key, and a missing one takes the default: a new Args field
    # must be added to the saved model too, with the same default.
    fields = training._saved_config_model().model_fields["args"].annotation.model_fields
    defaults = {f.name: f.default for f in dataclasses.fields(training.Args)}
    assert {k: f.default for k, f in fields.items()} == {
        k: str(v) if isinstance(v, Path) else v for k, v in defaults.items()
    }
