"""The MLflow layer: where runs are recorded, how a job becomes a run, and what counts as done.

Only the parent process of a sweep talks to MLflow; workers return outcome dicts
(:func:`sweeps.worker.execute`). The parent creates the database and the experiment before
any fan-out, then logs each outcome in full as it returns, through :class:`mlflow.MlflowClient`
with explicit run ids:

1. ``create_run`` (status RUNNING) with all tags, 2. params, metrics (``log_batch`` in chunks
   within MLflow's batch limits), artifacts, 3. ``set_terminated(FINISHED)`` last.

A run is FINISHED only once everything is in it, so a SIGKILL at any moment leaves at most one
half-logged RUNNING run per in-flight outcome. Resume reads only FINISHED runs (by the
``run_key`` tag): a half-logged run is ignored and its job repeated, and a FINISHED one is never
touched except to add figure/preset membership tags. A RUNNING run left by a dead sweep on this
host is marked KILLED on the next start. A job that raised is logged the same way and ends
FAILED, with its error in the ``error`` tag and the traceback as ``traceback.txt``.
"""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
import uuid
from functools import lru_cache
from pathlib import Path
from typing import Any, Iterable

from .jobs import SCHEMA_VERSION

__all__ = ["DEFAULT_EXPERIMENT", "TrackingError", "Tracker", "project_root",
           "default_tracking_uri", "is_server_uri", "sweep_context", "result_metrics",
           "flatten_params"]

DEFAULT_EXPERIMENT = "uavdc"
SERVER_SCHEMES = ("http", "https", "databricks")

# MLflow's batch limits (mlflow.utils.validation): 100 params or tags, 1000 metrics per call.
_PARAMS_PER_BATCH = 100
_METRICS_PER_BATCH = 1000
_TAG_MAX = 8000


class TrackingError(RuntimeError):
    """The tracking store cannot be used (unreachable server, deleted experiment, ...)."""


@lru_cache(maxsize=1)
def project_root() -> Path:
    """The directory holding ``pyproject.toml`` above this package, whatever the cwd."""
    here = Path(__file__).resolve().parent
    for candidate in (here, *here.parents):
        if (candidate / "pyproject.toml").is_file():
            return candidate
    return here.parent


def default_tracking_uri() -> str:
    return f"sqlite:///{project_root() / 'mlflow.db'}"


def is_server_uri(uri: str) -> bool:
    """True for a tracking server (http, https, databricks); False for local stores
    (``sqlite:``, ``file:``, a bare path), which live on the submitting machine."""
    return uri.split(":", 1)[0].lower() in SERVER_SCHEMES and ":" in uri


def _sqlite_path(uri: str) -> Path | None:
    if not uri.startswith("sqlite:///"):
        return None
    return Path(uri[len("sqlite:///"):])


def configure_http(timeout: float) -> None:
    """Bound MLflow's HTTP retries (its default retries a dead server for minutes). Explicit
    settings in the environment win."""
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", "1")
    os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", str(max(30, math.ceil(timeout))))


def probe_server(uri: str, timeout: float) -> None:
    """Fail within ``timeout`` seconds unless something answers HTTP at ``uri``."""
    if not uri.lower().startswith(("http://", "https://")):
        return
    url = uri.rstrip("/") + "/health"
    try:
        with urllib.request.urlopen(url, timeout=timeout):
            return
    except urllib.error.HTTPError:
        return  # it answers; MLflow's own calls report auth or routing problems
    except (urllib.error.URLError, OSError) as exc:
        reason = getattr(exc, "reason", exc)
        raise TrackingError(
            f"--tracking-uri={uri}: tracking server unreachable within {timeout:g} s ({reason}). "
            f"Start one (mlflow server --host HOST --port PORT --backend-store-uri ...) or pass "
            f"another --tracking-uri.") from None


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(project_root()), *args], capture_output=True,
                             text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def sweep_context(backend: str) -> dict[str, str]:
    """Tags shared by every run of one sweep invocation."""
    from importlib import metadata

    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no")
    tags = {
        "git_commit": commit or "unknown",
        "git_dirty": "unknown" if status is None else str(bool(status)).lower(),
        "sweeps.sweep_id": uuid.uuid4().hex,
        "sweeps.backend": backend,
        "sweeps.parent_host": socket.gethostname(),
        "sweeps.parent_pid": str(os.getpid()),
        "sweeps.command": " ".join(sys.argv)[:_TAG_MAX],
        "mlflow.source.name": "sweeps.run",
    }
    if commit:
        tags["mlflow.source.git.commit"] = commit
    for package in ("mlflow", "joblib", "distributed"):
        try:
            tags[f"version.{package}"] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    return tags


def flatten_params(job: Any) -> dict[str, str]:
    """The whole configuration as MLflow params: ``scenario.<field>``, ``agent.<field>``."""
    params = {"algorithm": job.algorithm, "seed": str(job.seed)}
    for section, values in (("scenario", job.scenario.to_dict()), ("agent", job.agent.to_dict())):
        for name, value in values.items():
            params[f"{section}.{name}"] = json.dumps(value) if isinstance(value, list) else str(value)
    return params


def result_metrics(result: dict, compute_seconds: float) -> list[tuple[str, float, int]]:
    """``(key, value, step)`` for one result dict of ``uavdc.training.run``: the training history
    as ``train/<series>`` with step = episode (1-based), the evaluation means ``sdc``,
    ``energy_efficiency``, ``jain`` (step 0), ``eval/sdc`` per evaluation episode, timings."""
    out: list[tuple[str, float, int]] = []
    for series, values in (result.get("history") or {}).items():
        out += [(f"train/{series}", float(v), episode)
                for episode, v in enumerate(values, start=1) if v is not None]
    ev = result["eval"]
    for name in ("sdc", "energy_efficiency", "jain"):
        out.append((name, float(ev[name]), 0))
    out += [("eval/sdc", float(v), episode)
            for episode, v in enumerate(ev.get("sdc_per_episode") or [], start=1)]
    for name, value in (result.get("timing") or {}).items():
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            out.append((name, float(value), 0))
    out.append(("compute_seconds", float(compute_seconds), 0))
    return out


def _create_sqlite_store(db: Path, experiment: str, artifact_location: str) -> None:
    """Create a fresh SQLite store, its schema and the experiment atomically: in a private file
    beside ``db``, hard-linked into place only when complete. MLflow's schema migration is
    many statements; a sweep killed in the middle of it on ``db`` itself would leave a database
    that no later start can open ("table ... already exists"), and two sweeps creating the same
    file at once collide the same way. Here the loser of a race uses the winner's file."""
    from mlflow import MlflowClient

    db.parent.mkdir(parents=True, exist_ok=True)
    prefix = f".{db.name}.init-"
    for stale in db.parent.glob(prefix + "*"):  # left by a sweep killed while creating
        pid = stale.name[len(prefix):]
        if pid.isdigit() and not _pid_alive(int(pid)):
            stale.unlink(missing_ok=True)
    tmp = db.with_name(f"{prefix}{os.getpid()}")
    tmp.unlink(missing_ok=True)
    tmp_uri = f"sqlite:///{tmp}"
    try:
        MlflowClient(tracking_uri=tmp_uri).create_experiment(experiment, artifact_location=artifact_location)
        try:  # close the private file's connection pool (MLflow caches one engine per URI)
            from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore
            engine = SqlAlchemyStore._engine_map.pop(tmp_uri, None)
            if engine is not None:
                engine.dispose()
        except (ImportError, AttributeError):
            pass
        try:
            os.link(tmp, db)
        except FileExistsError:
            pass  # another sweep created it first
        except OSError:  # a filesystem without hard links
            if not db.exists():
                os.replace(tmp, db)
    finally:
        tmp.unlink(missing_ok=True)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):
        return True
    return True


class Tracker:
    """One experiment in one tracking store, used from the sweep's parent process only."""

    def __init__(self, uri: str, experiment: str = DEFAULT_EXPERIMENT, *, timeout: float = 5.0):
        os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")  # no usage pings from sweeps
        from mlflow import MlflowClient
        from mlflow.exceptions import MlflowException

        if not experiment:
            raise TrackingError("--experiment='': give a non-empty experiment name")
        self.uri = uri
        if is_server_uri(uri):
            configure_http(timeout)
            probe_server(uri, timeout)
        artifact_location = None
        db = _sqlite_path(uri)
        if db is not None:
            artifact_location = (db.parent.resolve() / "mlartifacts").as_uri()
            if not db.exists():
                _create_sqlite_store(db, experiment, artifact_location)
        self.client = MlflowClient(tracking_uri=uri)
        try:
            exp = self.client.get_experiment_by_name(experiment)
            if exp is None:
                try:
                    self.client.create_experiment(experiment, artifact_location=artifact_location)
                except MlflowException:
                    pass  # created concurrently by another sweep: read it back below
                exp = self.client.get_experiment_by_name(experiment)
        except MlflowException as exc:
            raise TrackingError(f"--tracking-uri={uri}: {exc.message}") from None
        if exp is None:
            raise TrackingError(f"--experiment={experiment!r}: could not be created in {uri}")
        if exp.lifecycle_stage != "active":
            raise TrackingError(f"--experiment={experiment!r} is deleted in {uri}; restore it "
                                f"(mlflow experiments restore) or choose another name")
        self.experiment = experiment
        self.experiment_id = exp.experiment_id

    # -- reading -----------------------------------------------------------------------------
    def search(self, filter_string: str) -> list:
        """All active runs of the experiment matching ``filter_string`` (all pages)."""
        runs, token = [], None
        while True:
            page = self.client.search_runs([self.experiment_id], filter_string,
                                           max_results=1000, page_token=token)
            runs += list(page)
            token = page.token
            if not token:
                return runs

    def finished_runs(self) -> dict[str, list]:
        """run_key -> FINISHED runs with that key."""
        out: dict[str, list] = {}
        for run in self.search("attributes.status = 'FINISHED'"):
            key = run.data.tags.get("run_key")
            if key:
                out.setdefault(key, []).append(run)
        return out

    # -- maintenance -------------------------------------------------------------------------
    def add_membership(self, run: Any, job: Any) -> None:
        """Tag a finished run with the figures and preset of ``job`` it lacks, so a job first
        run for one figure is exported with every figure that shares it."""
        tags = run.data.tags
        figures = [f for f in job.figures if tags.get(f"figure.{f}") != "true"]
        for figure in figures:
            self.client.set_tag(run.info.run_id, f"figure.{figure}", "true")
        if figures:
            merged = sorted(set(filter(None, tags.get("figures", "").split(","))) | set(figures))
            self.client.set_tag(run.info.run_id, "figures", ",".join(merged))
        if tags.get(f"preset.{job.preset}") != "true":
            self.client.set_tag(run.info.run_id, f"preset.{job.preset}", "true")

    def reap_orphans(self, run_keys: Iterable[str]) -> int:
        """Mark KILLED the RUNNING runs of ``run_keys`` whose sweep process, on this host, is
        gone (a sweep killed while logging). Runs of live or remote sweeps are left alone."""
        keys, host, n = set(run_keys), socket.gethostname(), 0
        for run in self.search("attributes.status = 'RUNNING'"):
            tags = run.data.tags
            pid = tags.get("sweeps.parent_pid", "")
            if (tags.get("run_key") in keys and tags.get("sweeps.parent_host") == host
                    and pid.isdigit() and not _pid_alive(int(pid))):
                self.client.set_tag(run.info.run_id, "sweeps.orphaned", "true")
                self.client.set_terminated(run.info.run_id, "KILLED")
                n += 1
        return n

    # -- writing -----------------------------------------------------------------------------
    def _log_batches(self, run_id: str, params: list, metrics: list) -> None:
        """As few ``log_batch`` calls as MLflow's limits allow (one for a small run)."""
        while params or metrics:
            p, params = params[:_PARAMS_PER_BATCH], params[_PARAMS_PER_BATCH:]
            m, metrics = metrics[:_METRICS_PER_BATCH - len(p)], metrics[_METRICS_PER_BATCH - len(p):]
            self.client.log_batch(run_id, metrics=m, params=p)

    def _log_json(self, run_id: str, files: dict[str, Any]) -> None:
        """Several JSON artifacts in one upload."""
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            for name, data in files.items():
                Path(tmp, name).write_text(json.dumps(data))
            self.client.log_artifacts(run_id, tmp)

    def job_tags(self, job: Any, outcome: dict, context: dict[str, str]) -> dict[str, str]:
        tags = dict(context)
        tags.update({
            "run_key": job.run_key, "algorithm": job.algorithm, "seed": str(job.seed),
            "preset": job.preset, f"preset.{job.preset}": "true", "figures": ",".join(job.figures),
            "schema_version": str(SCHEMA_VERSION),
            "worker_host": str(outcome.get("host", "")), "worker_pid": str(outcome.get("pid", "")),
        })
        tags.update({f"figure.{f}": "true" for f in job.figures})
        tags.update({f"version.{k}": v for k, v in (outcome.get("versions") or {}).items()})
        return tags

    def log_outcome(self, job: Any, outcome: dict, context: dict[str, str]) -> tuple[str, str, str | None]:
        """Record one outcome as a run; returns ``(run_id, status, error)``. A result that cannot
        be logged (malformed, store error) ends FAILED with that error."""
        from mlflow.entities import Metric, Param

        start_ms = int(outcome["start_time"] * 1000)
        run = self.client.create_run(self.experiment_id, start_time=start_ms, run_name=job.name,
                                     tags=self.job_tags(job, outcome, context))
        run_id = run.info.run_id
        error, tb = outcome.get("error"), outcome.get("traceback")
        try:
            params = [Param(k, v) for k, v in flatten_params(job).items()]
            metrics: list = []
            if outcome["ok"]:
                result = outcome["result"]
                metrics = [Metric(k, v, start_ms, step)
                           for k, v, step in result_metrics(result, outcome["compute_seconds"])]
            self._log_batches(run_id, params, metrics)
            if outcome["ok"]:
                ev, sc = result["eval"], job.scenario
                self._log_json(run_id, {"run.json": result, "trajectory.json": {
                    "trajectory": ev.get("trajectory", []), "gn_positions": ev.get("gn_positions", []),
                    "altitude": sc.altitude, "coverage_radius": sc.coverage_radius, "area": sc.area}})
                self.client.set_terminated(run_id, "FINISHED", end_time=int(outcome["end_time"] * 1000))
                return run_id, "FINISHED", None
        except Exception as exc:  # noqa: BLE001 - record why, keep sweeping
            import traceback
            error, tb = f"could not log the result: {type(exc).__name__}: {exc}", traceback.format_exc()
        try:
            self.client.set_tag(run_id, "error", (error or "")[-_TAG_MAX:])
            if tb:
                self.client.log_text(run_id, tb, "traceback.txt")
            self.client.set_terminated(run_id, "FAILED", end_time=int(time.time() * 1000))
        except Exception:  # noqa: BLE001 - the store is down: the run stays RUNNING, resume repeats it
            pass
        return run_id, "FAILED", error
