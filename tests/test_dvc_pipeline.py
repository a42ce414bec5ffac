"""The DVC pipeline end to end: clone the repository, switch to the smoke preset, `dvc repro`,
and check that every figure and REPORT.md exist and `dvc status` is clean afterwards.

Slow (it trains every smoke sweep) and it tests what is committed: the clone is of HEAD, so
uncommitted work is not in it.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from reports.build import FIGURES

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, env: dict, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_dvc_repro_smoke_in_a_clone(tmp_path):
    if shutil.which("git") is None:
        pytest.skip("git is not installed")
    for needed in ("dvc.yaml", "params.yaml", ".dvc/config", "sweeps/run.py", "reports/build.py"):
        tracked = subprocess.run(["git", "-C", str(ROOT), "ls-files", "--error-unmatch", needed],
                                 capture_output=True)
        assert tracked.returncode == 0, f"{needed} is not committed: the clone would lack it"

    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "--quiet", str(ROOT), str(clone)], check=True)
    params = clone / "params.yaml"
    text, n = re.subn(r"(?m)^preset:.*$", "preset: smoke", params.read_text())
    assert n == 1, "params.yaml has no top-level `preset:` line"
    # the inner-loop comparison (SCA in RLA's training loop) on smoke too, 2 seeds
    text, n = re.subn(r"(?m)^inner_loop:\n  preset:.*\n  seeds:.*$",
                      "inner_loop:\n  preset: smoke\n  seeds: 2", text)
    assert n == 1, "params.yaml has no `inner_loop:` block with preset and seeds"
    # ALO retrained for the beam diagnostic: smoke budget, one seed
    text, n = re.subn(r"(?m)^alo_beams:\n  preset:.*\n  seeds:.*$",
                      "alo_beams:\n  preset: smoke\n  seeds: 1", text)
    assert n == 1, "params.yaml has no `alo_beams:` block with preset and seeds"
    params.write_text(text)

    env = {k: v for k, v in os.environ.items() if not k.startswith("MLFLOW_")}
    env.update(PATH=os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")]),
               PYTHONPATH=str(clone), DVC_NO_ANALYTICS="1")

    repro = _run([sys.executable, "-m", "dvc", "repro"], clone, env, timeout=3300)
    assert repro.returncode == 0, (f"dvc repro failed:\n{repro.stdout[-6000:]}\n"
                                   f"{repro.stderr[-6000:]}")

    # the paper's figures, the comparison figures (RLA+ in its own section) and the CSV tables
    for name in (*FIGURES, "cmp_rla", "cmp_alo", "cmp_rla_plus"):
        png = clone / "reports" / "figures" / f"{name}.png"
        assert png.is_file() and png.stat().st_size > 0, f"{name}.png missing"
    for name in ("claims_comparisons", "objective_points", "variants_points", "fig_antenna"):
        assert (clone / "reports" / "tables" / f"{name}.csv").is_file(), f"tables/{name}.csv missing"
    report = (clone / "reports" / "REPORT.md").read_text()
    assert "## Paper claims" in report and "smoke" in report
    assert "Missing inputs" not in report, "a sweep did not export one of its tables"
    assert "Smaller than their preset" not in report, "a smoke table is smaller than the smoke preset"

    status = _run([sys.executable, "-m", "dvc", "status", "--json"], clone, env, timeout=300)
    assert status.returncode == 0, status.stderr
    assert json.loads(status.stdout or "{}") == {}, f"dvc status not clean:\n{status.stdout}"

    # the stages used the clone's own MLflow database (resolved from the clone's code)
    assert (clone / "mlflow.db").is_file()
