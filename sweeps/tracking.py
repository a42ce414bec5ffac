"""The MLflow layer: where runs are recorded, how a job becomes a run, and what counts as done.

Only the parent process of a sweep talks to MLflow; workers return outcome dicts
(:func:`sweeps.worker.execute`). The parent creates the database and the experiment before
any fan-out, takes the experiment's sweep lock (:mod:`sweeps.lock`: no other sweep writes its
runs meanwhile), and logs each job through :class:`mlflow.MlflowClient` with explicit run ids:

1. when the job starts, ``create_run`` (status RUNNING) with all tags, at the job's start time
   as the worker recorded it (:class:`Recorder`; a job whose start the sweep cannot see gets its
   run when its outcome returns, with the same start time), so RUNNING means running;
2. when the outcome returns: the worker's tags, params, metrics (one ``log_batch``, which
   MLflow splits within its batch limits), artifacts; 3. ``set_terminated`` last, at the job's end time, so a
   run's MLflow duration is its job's.

A run is FINISHED only once everything is in it, so a SIGKILL at any moment leaves RUNNING runs
only; the next sweep on the experiment, holding the lock, marks them KILLED and repeats their
jobs. Resume reads only FINISHED runs (by the ``run_key`` tag, every page of them), and a
FINISHED run is never touched except to add figure/preset membership tags and, with
``--accept-stale``, its fingerprint (:mod:`sweeps.fingerprint`). A job that raised is logged the
same way and ends FAILED, with its error in the ``error`` tag and the traceback as
``traceback.txt``.

Before MLflow touches a store, :func:`check_tracking_uri` refuses a URI without a known scheme
(a bare word would become a file store in the working directory) and :class:`Tracker` refuses
an existing SQLite file that is not an SQLite database or not an MLflow store: it is never
created over, reset or migrated.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import socket
import sys
import urllib.error
import urllib.parse
import urllib.request
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from uavdc.provenance import git_commit, git_dirty, package_versions, project_root

from .jobs import run_key

__all__ = ["DEFAULT_EXPERIMENT", "GBIT", "TrackingError", "Tracker", "Recorder", "project_root",
           "default_tracking_uri", "is_server_uri", "runs_view_url", "sweep_context", "newest",
           "result_metrics", "flatten_params", "recorded_run_key", "describe_error", "root_cause_line",
           "pid_alive"]

DEFAULT_EXPERIMENT = "uavdc"
SERVER_SCHEMES = ("http", "https", "databricks")
TRACKING_SCHEMES = ("sqlite", "file", *SERVER_SCHEMES, "postgresql", "mysql", "mssql")
"""what ``--tracking-uri`` may start with (a database scheme may name a driver:
``postgresql+psycopg2://``)"""
SQLITE_HEADER = b"SQLite format 3\x00"
SEARCH_PAGE = 50_000
"""runs per search page (MLflow's largest); :meth:`Tracker.search` reads every page. Page tokens
are offsets, which is exact here: the sweep lock keeps every other sweep from writing runs of
the experiment while one reads"""
EXPERIMENT_KIND = ("mlflow.experimentKind", "custom_model_development")
"""the experiment tag with which the UIs of earlier MLflow 3 releases open the experiment on its
runs table (the "Model training" view) instead of the GenAI view ("Send your first trace").
MLflow 3.18's UI ignores it: the page follows its ``workflowType`` (:data:`RUNS_VIEW_QUERY`)"""
RUNS_VIEW_QUERY = "workflowType=machine_learning"
"""the URL query that opens MLflow 3.18's UI on the "Model training" view: without it the page
takes the browser's last choice, GenAI on a first visit, whatever :data:`EXPERIMENT_KIND` says"""
GBIT = 1e9

_TAG_MAX = 8000


def newest(runs: Iterable[Any]) -> Any:
    """The run that ended last (the first of them on a tie)."""
    return max(runs, key=lambda r: r.info.end_time or 0)


def pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists on this host (one we may not signal counts as alive)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


class TrackingError(RuntimeError):
    """The tracking store cannot be used (unreachable server, deleted experiment, ...)."""


def default_tracking_uri() -> str:
    return f"sqlite:///{project_root() / 'mlflow.db'}"


def runs_view_url(ui_url: str, experiment_id: str) -> str:
    """The page of the MLflow UI at ``ui_url`` (``http://127.0.0.1:5000``) that shows the training
    runs of experiment ``experiment_id``: ``<ui_url>/#/experiments/<id>/runs?workflowType=
    machine_learning`` (checked in a browser on MLflow 3.18)."""
    return (f"{ui_url.rstrip('/')}/#/experiments/{urllib.parse.quote(str(experiment_id), safe='')}"
            f"/runs?{RUNS_VIEW_QUERY}")


def is_server_uri(uri: str) -> bool:
    """True for a tracking server (http, https, databricks); False for local stores
    (``sqlite:``, ``file:``, a bare path), which live on the submitting machine."""
    return uri.split(":", 1)[0].lower() in SERVER_SCHEMES and ":" in uri


def check_tracking_uri(uri: str) -> Path | None:
    """``TrackingError`` naming ``--tracking-uri`` unless it has a known scheme (and, for a
    server, a host). MLflow itself would take ``garbage`` for a directory to create. Returns the
    database file of an SQLite URI (``sqlite[+DRIVER]:///PATH``, a ``?query`` left off), None
    for any other store."""
    example = "e.g. sqlite:///PATH/mlflow.db or http://HOST:5000"
    scheme, sep, rest = uri.partition(":")
    if not sep or not scheme or not scheme.replace("+", "").replace("-", "").isalnum():
        raise TrackingError(f"--tracking-uri={uri}: not a tracking URI (no scheme); give one of "
                            f"{', '.join(s + ':' for s in TRACKING_SCHEMES)} ({example})")
    base = scheme.lower().split("+", 1)[0]
    if base not in TRACKING_SCHEMES:
        raise TrackingError(f"--tracking-uri={uri}: unknown scheme {scheme!r}; valid: "
                            f"{', '.join(TRACKING_SCHEMES)} ({example})")
    if base == "file":
        raise TrackingError(f"--tracking-uri={uri}: MLflow's file store is not supported: MLflow "
                            f"3 keeps it in maintenance mode, and it has no atomic create to lock "
                            f"a sweep with (sweeps/lock.py); use sqlite:///PATH/mlflow.db "
                            f"(`mlflow migrate-filestore` converts an existing one)")
    if base in ("http", "https") and not urllib.parse.urlsplit(uri).netloc:
        raise TrackingError(f"--tracking-uri={uri}: no host; {example}")
    if base != "sqlite":
        return None
    if not rest.startswith("///"):
        raise TrackingError(f"--tracking-uri={uri}: an SQLite URI is sqlite:///RELATIVE/PATH or "
                            f"sqlite:////ABSOLUTE/PATH (three or four slashes)")
    return Path(rest[3:].split("?", 1)[0])


def check_sqlite_file(db: Path, uri: str) -> None:
    """Refuse an existing ``db`` that is not an SQLite database (header bytes, read before
    MLflow or sqlite3 open it) or that holds no MLflow store, leaving the file as it is."""
    where = f"--tracking-uri={uri}: {db}"
    if db.is_dir():
        raise TrackingError(f"{where} is a directory, not an SQLite database")
    try:
        with open(db, "rb") as handle:
            header = handle.read(len(SQLITE_HEADER))
    except OSError as exc:
        raise TrackingError(f"{where} cannot be read ({exc.strerror})") from None
    if header != SQLITE_HEADER:
        size = db.stat().st_size
        raise TrackingError(f"{where} is not an SQLite database ({size} bytes, "
                            f"{'empty' if not size else 'no SQLite header'}); it was left untouched. "
                            f"Restore it from a backup, or pass another --tracking-uri")
    import sqlite3
    from contextlib import closing

    try:
        with closing(sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True, timeout=30)) as con:
            tables = {row[0] for row in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    except sqlite3.Error as exc:
        raise TrackingError(f"{where} is not a readable SQLite database ({exc}); it was left "
                            f"untouched. Restore it from a backup, or pass another --tracking-uri") from None
    if not {"alembic_version", "experiments", "runs"} <= tables:
        raise TrackingError(f"{where} is an SQLite database but not an MLflow tracking store (no "
                            f"experiments/runs tables); it was left untouched. Pass another "
                            f"--tracking-uri")


def describe_error(exc: BaseException) -> str:
    """``Type: first line`` of ``exc``, and of its root cause (the end of its ``__cause__`` /
    ``__context__`` chain) where that is another exception."""
    def line(e: BaseException) -> str:
        text = str(e).strip().splitlines()
        return f"{type(e).__name__}: {text[0]}" if text else type(e).__name__

    root, seen = exc, {id(exc)}
    while True:
        nxt = root.__cause__ or (None if root.__suppress_context__ else root.__context__)
        if nxt is None or id(nxt) in seen:
            break
        seen.add(id(nxt))
        root = nxt
    return line(exc) if root is exc else f"{line(exc)} (root cause: {line(root)})"


def root_cause_line(traceback_text: str | None) -> str | None:
    """The root cause's ``Type: message`` line of a formatted traceback (Python prints a chain
    root first: the first exception line after the first ``Traceback`` header), or None."""
    lines = (traceback_text or "").splitlines()
    header = "Traceback (most recent call last):"
    if header not in lines:
        return None
    return next((text.strip() for text in lines[lines.index(header) + 1:]
                 if text and not text.startswith((" ", "\t"))), None)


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


def sweep_context(backend: str) -> dict[str, str]:
    """Tags shared by every run of one sweep invocation."""
    commit, dirty = git_commit(), git_dirty()
    tags = {
        "git_commit": commit or "unknown",
        "git_dirty": "unknown" if dirty is None else str(dirty).lower(),
        "sweeps.sweep_id": uuid.uuid4().hex,
        "sweeps.backend": backend,
        "sweeps.parent_host": socket.gethostname(),
        "sweeps.parent_pid": str(os.getpid()),
        "sweeps.command": " ".join(sys.argv)[:_TAG_MAX],
        "mlflow.source.name": "sweeps.run",
    }
    if commit:
        tags["mlflow.source.git.commit"] = commit
    tags.update({f"version.{package}": version for package, version
                 in package_versions(("mlflow", "joblib", "distributed"), python=False).items()})
    return tags


def flatten_params(job: Any) -> dict[str, str]:
    """The whole configuration as MLflow params: ``scenario.<field>``, ``agent.<field>``."""
    params = {"algorithm": job.algorithm, "seed": str(job.seed)}
    for section, values in (("scenario", job.scenario.to_dict()), ("agent", job.agent.to_dict())):
        for name, value in values.items():
            params[f"{section}.{name}"] = json.dumps(value) if isinstance(value, list) else str(value)
    return params


def recorded_run_key(run: Any) -> str | None:
    """The key today's rule (:func:`sweeps.jobs.run_key`) gives the configuration ``run``
    recorded as its params (:func:`flatten_params`, each value read back to its ``to_dict``
    form): its ``run_key`` tag when the run was keyed as today's jobs are. None when the params
    are not a configuration of today's code: a field it no longer has, or one missing that has
    no neutral value (``uavdc.config.NEUTRAL_VALUES``) to stand for it."""
    from uavdc.config import NEUTRAL_VALUES, AgentConfig, Scenario
    from uavdc.overrides import parse_value

    params = run.data.params
    record: dict[str, dict[str, Any]] = {}
    for section, cls in (("scenario", Scenario), ("agent", AgentConfig)):
        types = {f.name: str(f.type) for f in dataclasses.fields(cls)}
        given = {name.partition(".")[2]: text for name, text in params.items()
                 if name.startswith(section + ".")}
        if set(given) - set(types) or set(types) - set(given) - set(NEUTRAL_VALUES[section]):
            return None
        values = record[section] = {}
        for name, text in given.items():
            if types[name] == "bool":  # str(True) -> "True"
                text = {"True": "true", "False": "false"}.get(text, text)
            values[name] = text if types[name] == "str" else parse_value(text)
    try:
        seed = int(params.get("seed", ""))
    except ValueError:
        return None
    return run_key(params.get("algorithm", ""), record["scenario"], record["agent"], seed)


EVAL_EXTRA_METRICS = ("reward", "discounted_return", "coverage_return", "served", "beam_hit_best",
                      "beam_hit_geometric", "beam_chance", "beam_transmissions")
"""evaluation means logged beside the headline (step 0), under their own names
(``discounted_return``: the objective a learner maximises, gamma and reward scale as trained)"""


def result_metrics(result: dict, compute_seconds: float) -> list[tuple[str, float, int]]:
    """``(key, value, step)`` for one result dict of ``uavdc.training.run``:

    - the headline, the evaluation means (step 0): ``eval_mean/sdc_Gbit``,
      ``eval_mean/energy_efficiency_Gbit_per_J``, ``eval_mean/jain`` in the figures' units for
      the MLflow UI, and ``sdc`` [bit], ``energy_efficiency`` [bit/J], ``jain`` as the export
      reads them;
    - ``eval_episode/sdc_Gbit``: the SDC of each evaluation episode, step = evaluation episode
      (the UI's column shows the last one only: the mean is ``eval_mean/sdc_Gbit``);
    - the training history ``train/<series>`` (step = training episode, 1-based; ``train/sdc``
      in bit), and the timings."""
    out: list[tuple[str, float, int]] = []
    for series, values in (result.get("history") or {}).items():
        out += [(f"train/{series}", float(v), episode)
                for episode, v in enumerate(values, start=1) if v is not None]
    ev = result["eval"]
    for name in ("sdc", "energy_efficiency", "jain"):
        out.append((name, float(ev[name]), 0))
    out += [("eval_mean/sdc_Gbit", float(ev["sdc"]) / GBIT, 0),
            ("eval_mean/energy_efficiency_Gbit_per_J", float(ev["energy_efficiency"]) / GBIT, 0),
            ("eval_mean/jain", float(ev["jain"]), 0)]
    # the return and its coverage part (eq. (13)), GNs served, and for codebook runs the beam
    # diagnostic; absent or None entries (older results, non-codebook runs) are left out
    for name in EVAL_EXTRA_METRICS:
        value = ev.get(name)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
            out.append((name, float(value), 0))
    out += [("eval_episode/sdc_Gbit", float(v) / GBIT, episode)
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
        if pid.isdigit() and not pid_alive(int(pid)):
            stale.unlink(missing_ok=True)
    tmp = db.with_name(f"{prefix}{os.getpid()}")
    tmp.unlink(missing_ok=True)
    tmp_uri = f"sqlite:///{tmp}"
    try:
        MlflowClient(tracking_uri=tmp_uri).create_experiment(experiment, artifact_location=artifact_location,
                                                             tags=dict([EXPERIMENT_KIND]))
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


class Tracker:
    """One experiment in one tracking store, used from the sweep's parent process only."""

    def __init__(self, uri: str, experiment: str = DEFAULT_EXPERIMENT, *, timeout: float = 5.0):
        os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")  # no usage pings from sweeps
        from mlflow import MlflowClient
        from mlflow.exceptions import MlflowException

        if not experiment:
            raise TrackingError("--experiment='': give a non-empty experiment name")
        self.uri = uri
        self.db = db = check_tracking_uri(uri)  # the SQLite file, or None
        if is_server_uri(uri):
            # bound MLflow's HTTP retries (its default retries a dead server for minutes);
            # explicit settings in the environment win
            os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "2")
            os.environ.setdefault("MLFLOW_HTTP_REQUEST_BACKOFF_FACTOR", "1")
            os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", str(max(30, math.ceil(timeout))))
            probe_server(uri, timeout)
        artifact_location = None
        if db is not None:
            artifact_location = (db.parent.resolve() / "mlartifacts").as_uri()
            if db.exists() or db.is_symlink():
                check_sqlite_file(db, uri)
            else:
                _create_sqlite_store(db, experiment, artifact_location)
        self.client = MlflowClient(tracking_uri=uri)
        try:
            exp = self.client.get_experiment_by_name(experiment)
            if exp is None:
                try:
                    self.client.create_experiment(experiment, artifact_location=artifact_location,
                                                  tags=dict([EXPERIMENT_KIND]))
                except MlflowException:
                    pass  # created concurrently by another sweep: read it back below
                exp = self.client.get_experiment_by_name(experiment)
            if exp is not None and exp.tags.get(EXPERIMENT_KIND[0]) is None:
                try:
                    self.client.set_experiment_tag(exp.experiment_id, *EXPERIMENT_KIND)
                except MlflowException:  # tagged concurrently by another sweep (a UNIQUE
                    # constraint on SQLite): fine if the tag is there now
                    exp = self.client.get_experiment_by_name(experiment)
                    if exp is None or exp.tags.get(EXPERIMENT_KIND[0]) is None:
                        raise
        except MlflowException as exc:
            raise TrackingError(f"--tracking-uri={uri}: {describe_error(exc)}") from None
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
                                           max_results=SEARCH_PAGE, page_token=token)
            runs += list(page)
            token = page.token
            if not token:
                return runs

    def finished_runs(self, tags: Mapping[str, str] | None = None, left_out: list | None = None) -> dict[str, list]:
        """run_key -> the FINISHED runs with that key (and ``tags``), of the runs whose key is
        today's key of the configuration they record (:func:`recorded_run_key`): a run keyed
        under another rule, or recording a field today's code lacks, stands for no job
        (appended to ``left_out`` if given)."""
        query = " and ".join(["attributes.status = 'FINISHED'",
                              *(f"tags.`{k}` = '{v}'" for k, v in (tags or {}).items())])
        out: dict[str, list] = {}
        for run in self.search(query):
            key = run.data.tags.get("run_key")
            if key and recorded_run_key(run) == key:
                out.setdefault(key, []).append(run)
            elif left_out is not None:
                left_out.append(run)
        return out

    @property
    def sqlite_path(self) -> Path | None:
        """The database file of an SQLite store, symlinks resolved (every spelling of one file
        is one store, hence one lock); None for other stores."""
        return None if self.db is None else self.db.resolve()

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

    def accept_fingerprint(self, run: Any, fingerprint: str) -> None:
        """``--accept-stale``: the run counts as made by the current code from now on; its old
        fingerprint (``none`` if it had none) stays on record."""
        from .fingerprint import ACCEPTED_FROM_TAG, FINGERPRINT_TAG, UNKNOWN

        old = run.data.tags.get(FINGERPRINT_TAG, UNKNOWN)
        self.client.set_tag(run.info.run_id, ACCEPTED_FROM_TAG, old)
        self.client.set_tag(run.info.run_id, FINGERPRINT_TAG, fingerprint)

    def kill(self, run_ids: Iterable[str], why: str) -> int:
        """Mark KILLED (tag ``sweeps.killed``: ``why``) runs that will never get their outcome:
        left RUNNING by a sweep that died, or in flight when this sweep was interrupted."""
        n = 0
        for run_id in run_ids:
            try:
                self.client.set_tag(run_id, "sweeps.killed", why)
                self.client.set_terminated(run_id, "KILLED")
                n += 1
            except Exception:  # noqa: BLE001 - store gone: the next sweep marks it
                pass
        return n

    # -- writing -----------------------------------------------------------------------------
    def _log_json(self, run_id: str, files: dict[str, Any]) -> None:
        """Several JSON artifacts in one upload."""
        import tempfile

        with tempfile.TemporaryDirectory() as tmp:
            for name, data in files.items():
                Path(tmp, name).write_text(json.dumps(data))
            self.client.log_artifacts(run_id, tmp)

    def create_run(self, job: Any, tags: dict[str, str], start_time: float) -> str:
        """Create the job's run, status RUNNING, started at ``start_time`` (epoch s), named
        preset first in the MLflow UI, so quick and smoke runs differ."""
        return self.client.create_run(self.experiment_id, start_time=int(start_time * 1000),
                                      run_name=f"{job.preset}/{job.name}", tags=tags).info.run_id

    def log_outcome(self, job: Any, outcome: dict, run_id: str) -> tuple[str, str, str | None]:
        """Record one outcome in the job's run ``run_id`` (:meth:`create_run`); returns
        ``(run_id, status, error)``. A result that cannot be logged (malformed, store error)
        ends FAILED with that error."""
        from mlflow.entities import Metric, Param, RunTag

        start_ms = int(outcome["start_time"] * 1000)
        error, tb = outcome.get("error"), outcome.get("traceback")
        try:
            params = [Param(k, v) for k, v in flatten_params(job).items()]
            metrics: list = []
            if outcome["ok"]:
                result = outcome["result"]
                metrics = [Metric(k, v, start_ms, step)
                           for k, v, step in result_metrics(result, outcome["compute_seconds"])]
            # the tags only the outcome knows: the worker that ran the job and its versions
            tags = {"worker_host": str(outcome.get("host", "")), "worker_pid": str(outcome.get("pid", "")),
                    **{f"version.{k}": v for k, v in (outcome.get("versions") or {}).items()}}
            self.client.log_batch(run_id, metrics=metrics, params=params,
                                  tags=[RunTag(k, v) for k, v in tags.items()])
            if outcome["ok"]:
                ev, sc = result["eval"], job.scenario
                self._log_json(run_id, {"run.json": result, "trajectory.json": {
                    "trajectory": ev.get("trajectory", []), "gn_positions": ev.get("gn_positions", []),
                    "altitude": sc.altitude, "coverage_radius": sc.coverage_radius, "area": sc.area}})
                self.client.set_terminated(run_id, "FINISHED", end_time=int(outcome["end_time"] * 1000))
                return run_id, "FINISHED", None
        except Exception as exc:  # noqa: BLE001 - record why, keep sweeping
            import traceback
            error, tb = f"could not log the result: {describe_error(exc)}", traceback.format_exc()
        try:
            self.client.set_tag(run_id, "error", (error or "")[-_TAG_MAX:])
            if tb:
                self.client.log_text(run_id, tb, "traceback.txt")
            self.client.set_terminated(run_id, "FAILED", end_time=int(outcome["end_time"] * 1000))
        except Exception:  # noqa: BLE001 - the store is down: the run stays RUNNING, resume repeats it
            pass
        return run_id, "FAILED", error


class Recorder:
    """Stage 5 of a sweep: each job's run in the tracking store. :meth:`started` creates it,
    RUNNING, at the job's start (the progress poller saw the job's file); :meth:`log` records
    the outcome into it, or into a run created then with the outcome's start time when the start
    was not seen. :meth:`close` marks KILLED the runs started and never logged (an interrupted
    sweep)."""

    def __init__(self, tracker: Tracker, context: dict[str, str], fingerprints: dict[str, str],
                 source_tree: str) -> None:
        self.tracker, self.context = tracker, context
        self.fingerprints, self.source_tree = fingerprints, source_tree
        self.runs: dict[str, str] = {}
        """run_key -> run id of the runs created and not yet logged"""

    def tags(self, job: Any) -> dict[str, str]:
        """The tags a run gets when it is created."""
        from .fingerprint import FINGERPRINT_TAG, SOURCE_TAG

        return {**self.context, "run_key": job.run_key, "algorithm": job.algorithm, "seed": str(job.seed),
                "preset": job.preset, f"preset.{job.preset}": "true", "figures": ",".join(job.figures),
                **{f"figure.{f}": "true" for f in job.figures},
                FINGERPRINT_TAG: self.fingerprints[job.algorithm], SOURCE_TAG: self.source_tree[:16]}

    def started(self, job: Any, start: float) -> None:
        if job.run_key not in self.runs:
            try:
                self.runs[job.run_key] = self.tracker.create_run(job, self.tags(job), start)
            except Exception:  # noqa: BLE001 - the store hiccuped: the run is created with the outcome
                pass

    def log(self, job: Any, outcome: dict) -> tuple[str | None, str, str | None]:
        """``(run_id, status, error)``; FAILED with the store's error if the store refused the
        run itself."""
        run_id = self.runs.pop(job.run_key, None)
        try:
            if run_id is None:
                run_id = self.tracker.create_run(job, self.tags(job), outcome["start_time"])
            return self.tracker.log_outcome(job, outcome, run_id)
        except Exception as exc:  # noqa: BLE001 - record why, keep sweeping
            return run_id, "FAILED", f"tracking store: {describe_error(exc)}"

    def close(self) -> None:
        self.tracker.kill(list(self.runs.values()), "the sweep was interrupted")
        self.runs.clear()
