"""The command lines: output paths checked before any work, one override syntax for
``python -m uavdc`` and ``python -m sweeps.run``, and the installed console scripts."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

import sweeps.run
import uavdc.__main__ as uavdc_cli
from uavdc import overrides
from uavdc.overrides import parse_overrides

BIN = Path(sys.executable).parent


def run(*args, module="uavdc"):
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True)


# -- --out and --checkpoint are checked before any work ----------------------------------------
@pytest.mark.parametrize("command", [["train", "--algorithm", "rla"], ["evaluate", "--episodes", "1"]])
@pytest.mark.parametrize("case", ["directory", "missing_parent", "parent_is_a_file", "unwritable"])
def test_bad_out_path_fails_at_once(command, case, tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    path = {"directory": tmp_path, "missing_parent": tmp_path / "nope" / "run.json",
            "parent_is_a_file": tmp_path / "file" / "run.json",
            "unwritable": Path("/proc/uavdc-run.json")}[case]
    assert uavdc_cli.main([*command, "--out", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.err.startswith(f"error: --out {path}: "), captured.err
    assert captured.out == ""  # nothing trained or evaluated first


def test_bad_checkpoint_path_fails_at_once(tmp_path, capsys):
    assert uavdc_cli.main(["train", "--algorithm", "rla", "--checkpoint", str(tmp_path)]) == 2
    captured = capsys.readouterr()
    assert f"--checkpoint {tmp_path}: is a directory" in captured.err and captured.out == ""


def test_check_output_path_accepts_new_and_existing_files(tmp_path):
    assert uavdc_cli.check_output_path(str(tmp_path / "new.json"), "--out") == tmp_path / "new.json"
    assert not (tmp_path / "new.json").exists()  # the probe leaves nothing behind
    (tmp_path / "old.json").write_text("keep")
    uavdc_cli.check_output_path(str(tmp_path / "old.json"), "--out")
    assert (tmp_path / "old.json").read_text() == "keep"
    assert uavdc_cli.check_output_path(None, "--out") is None


def test_evaluate_writes_out(tmp_path):
    out = tmp_path / "eval.json"
    res = run("evaluate", "--episodes", "1", "--set", "num_gns=4", "--out", str(out))
    assert res.returncode == 0, res.stderr
    assert json.loads(out.read_text())["scenario"]["num_gns"] == 4


# -- one override syntax --------------------------------------------------------------------
def test_parse_overrides_sections_and_values():
    got = parse_overrides(["num_gns=10", "p_max=1", "agent.observation=full", "agent.hidden=[128,128]",
                           "agent.random_warmup=false", "scenario.num_slots=20"])
    assert got == {"scenario.num_gns": 10, "scenario.p_max": 1.0, "agent.observation": "full",
                   "agent.hidden": (128, 128), "agent.random_warmup": False, "scenario.num_slots": 20}
    assert isinstance(got["scenario.p_max"], float)
    # section="agent" reads bare names as agent fields
    assert parse_overrides(["lr=1e-3"], option="--agent-set", section="agent") == {"agent.lr": 1e-3}


@pytest.mark.parametrize("item,expected", [
    ("nmu_gns=3", "did you mean num_gns"),
    ("agent.hiden=[8,8]", "did you mean agent.hidden"),
    ("episodes=3", "'episodes' is an agent field; write --set agent.episodes=3"),
    ("num_gns", "expected FIELD=VALUE"),
    ("robot.x=1", "unknown field 'robot.x'"),
])
def test_parse_overrides_errors(item, expected):
    with pytest.raises(ValueError, match="^--set ") as err:
        parse_overrides([item])
    assert expected in str(err.value)


def test_both_clis_share_one_parser():
    assert sweeps.run.parse_overrides is overrides.parse_overrides
    assert uavdc_cli.parse_overrides is overrides.parse_overrides


def test_uavdc_set_agent_field():
    res = run("evaluate", "--episodes", "1", "--set", "agent.observation=pixels")
    assert res.returncode == 2 and "observation='pixels'" in res.stderr
    res = run("evaluate", "--episodes", "1", "--set", "agent.observation=full")
    assert res.returncode == 0 and res.stderr == ""


def test_sweep_takes_the_same_syntax():
    res = run("fig_antenna", "--preset", "smoke", "--seeds", "1", "--algorithms", "rla", "--dry-run",
              "--set", "agent.observation=full", "--set", "agent.hidden=[8,8]", "--set", "num_slots=5",
              module="sweeps.run")
    assert res.returncode == 0, res.stderr
    jobs = [json.loads(line) for line in res.stdout.splitlines()]
    assert jobs and all(j["agent"]["observation"] == "full" and j["agent"]["hidden"] == [8, 8]
                        and j["scenario"]["num_slots"] == 5 for j in jobs)
    res = run("fig_antenna", "--preset", "smoke", "--dry-run", "--set", "episodes=3", module="sweeps.run")
    assert res.returncode == 2 and "write --set agent.episodes=3" in res.stderr


# -- console scripts --------------------------------------------------------------------------
def _script(name: str) -> str:
    path = BIN / name
    assert path.is_file(), f"{path} missing: run `pip install -e .` after changing pyproject.toml"
    return str(path)


@pytest.mark.slow  # default tier <= ~4 min on 2 cores; CI runs the slow tier
def test_console_scripts_run_and_return_exit_codes(tmp_path):
    res = subprocess.run([_script("uavdc"), "evaluate", "--episodes", "1", "--set", "num_gns=3"],
                         capture_output=True, text=True)
    assert res.returncode == 0 and "mean over 1 episodes" in res.stdout, res.stderr
    res = subprocess.run([_script("uavdc"), "train", "--algorithm", "ppo"], capture_output=True, text=True)
    assert res.returncode == 2 and "rla" in res.stderr
    res = subprocess.run([_script("uavdc-sweep"), "fig_antenna", "--preset", "smoke", "--seeds", "1",
                          "--dry-run"], capture_output=True, text=True)
    assert res.returncode == 0 and json.loads(res.stdout.splitlines()[0])["figures"] == ["fig_antenna"]
    res = subprocess.run([_script("uavdc-sweep"), "fig_nope", "--dry-run"], capture_output=True, text=True)
    assert res.returncode == 2 and "fig_nope" in res.stderr
    for name in ("uavdc-report", "uavdc-export"):
        res = subprocess.run([_script(name), "--help"], capture_output=True, text=True)
        assert res.returncode == 0 and "usage:" in res.stdout, (name, res.stderr)


def test_main_functions_return_exit_codes(tmp_path):
    assert uavdc_cli.main(["evaluate", "--out", str(tmp_path)]) == 2
    assert sweeps.run.main(["fig_antenna", "--preset", "smoke", "--dry-run", "--set", "nope=1"]) == 2
