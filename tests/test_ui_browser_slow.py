"""The URL the main job prints opens the MLflow UI on the training runs view, in a real browser.

A smoke sweep prints the ``mlflow ui`` command and the URL; the test starts that server (on a
free port) and loads the URL in headless Chromium, then reads the rendered page: the runs
table ("Model training" view) with the sweep's runs, not MLflow 3.18's GenAI page ("Send your
first trace"). Skipped where no Chromium is installed (Debian: ``apt-get install chromium``).
"""

from __future__ import annotations

import os
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
BROWSER_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1400,900",
                 "--virtual-time-budget=20000"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_for(url: str, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            with urllib.request.urlopen(url, timeout=5) as response:
                if response.status == 200:
                    return
        except OSError:
            pass
        if time.monotonic() > deadline:
            raise TimeoutError(f"{url} did not answer within {timeout:.0f} s")
        time.sleep(1.0)


@pytest.mark.skipif(BROWSER is None, reason="no Chromium to load the MLflow UI in")
@pytest.mark.timeout(900)
def test_the_printed_url_opens_the_training_runs_view(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MLFLOW_DISABLE_TELEMETRY": "true"}
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    sweep = subprocess.run([sys.executable, "-m", "sweeps.run", "fig_antenna", "--preset", "smoke",
                            "--algorithms", "greedy", "--seeds", "1", "--workers", "1", "--no-progress",
                            "--tracking-uri", uri, "--results-dir", str(tmp_path / "results")],
                           cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert sweep.returncode == 0, sweep.stderr
    lines = sweep.stdout.splitlines()
    command = shlex.split(lines[-2].removeprefix("runs:"))
    url = lines[-1].strip().removeprefix("then open ")
    assert command[:3] == ["mlflow", "ui", "--backend-store-uri"] and command[3] == uri
    assert (tmp_path / "results" / "fig_antenna.png").is_file()

    port = _free_port()
    command[command.index("--port") + 1] = str(port)
    url = url.replace("http://127.0.0.1:5000/", f"http://127.0.0.1:{port}/")
    mlflow = Path(sys.executable).with_name("mlflow")
    server = subprocess.Popen([str(mlflow), *command[1:], "--host", "127.0.0.1"], cwd=tmp_path, env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        _wait_for(f"http://127.0.0.1:{port}/", timeout=240)
        page = subprocess.run([BROWSER, *BROWSER_FLAGS, f"--user-data-dir={tmp_path / 'profile'}",
                               "--dump-dom", url], capture_output=True, text=True, timeout=180).stdout
        subprocess.run([BROWSER, *BROWSER_FLAGS, f"--user-data-dir={tmp_path / 'profile2'}",
                        f"--screenshot={tmp_path / 'runs_view.png'}", url], capture_output=True, timeout=180)
    finally:  # the server and its workers: the process group it leads
        os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
    assert "Send your first trace" not in page, f"the GenAI page; screenshot: {tmp_path / 'runs_view.png'}"
    assert "matching runs" in page and "smoke/greedy-s0-M10" in page, \
        f"no runs table; screenshot: {tmp_path / 'runs_view.png'}"
