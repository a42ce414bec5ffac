"""The quickstart example runs as the README says, and the project's licence and citation
metadata are there and name the paper."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def test_quickstart_runs_the_env_the_greedy_policy_and_one_trained_agent():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "quickstart.py")], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 3, proc.stdout
    greedy = re.fullmatch(r"greedy reference, one episode: SDC = (\d+\.\d) Gbit", lines[1])
    rla = re.match(r"RLA after 3 training episodes: SDC = (\d+\.\d) Gbit \(mean of 2 evaluation episodes", lines[2])
    assert greedy and rla, proc.stdout
    assert float(greedy.group(1)) > 0.0 and float(rla.group(1)) >= 0.0


def test_licence_is_mit_for_the_uavdc_authors():
    text = (ROOT / "LICENSE").read_text(encoding="utf-8")
    assert text.startswith("MIT License") and "the uavdc authors" in text


def test_citation_cites_this_software_and_the_paper():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text(encoding="utf-8"))
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert cff["cff-version"] == "1.2.0" and cff["type"] == "software"
    assert cff["version"] == project["version"] and cff["license"] == "MIT"
    assert cff["authors"] == [{"name": "the uavdc authors"}]
    paper = cff["references"][0]
    assert paper["type"] == "article"
    assert paper["title"] == "UAV-Enabled Data Collection for IoT Networks via Rainbow Learning"
    assert [a["family-names"] for a in paper["authors"]] == ["Jiao", "Zhang", "Liu", "Wu", "Ren", "Shen",
                                                             "Yang", "Guan"]
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "examples/quickstart.py" in readme and "LICENSE" in readme and "CITATION.cff" in readme
