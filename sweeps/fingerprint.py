"""Behavioural fingerprints: does the code still compute what a FINISHED run was computed with?

``run_key`` hashes a job's configuration, not the code that runs it, so resuming after a code
change would silently reuse runs the new code would not reproduce. A *fingerprint* closes that
gap by hashing behaviour instead of source: one small deterministic probe job per algorithm
(the smoke preset's default point, seed 0: a few training episodes and an evaluation, well
under a second each once the worker has imported torch) goes through the sweep's own runner
and workers, and its result (training history and evaluation, every float rounded to
:data:`SIGNIFICANT_DIGITS` significant digits so the last bits of BLAS noise do not count) is
hashed. A docstring, comment or pure refactor leaves the numbers, hence the fingerprint,
unchanged; a change to what the code computes for the probe changes it.

Every run is tagged ``fingerprint`` (its algorithm's value) and ``fingerprint.source_tree``.
At the start of a sweep (:func:`sweeps.resume.plan`), a FINISHED run whose tag differs from the current
fingerprint of its algorithm, or that has no tag (recorded before fingerprints existed), is
*stale*: the sweep stops with :class:`StaleRunsError` unless told to re-run
(``--rerun-stale``) or accept (``--accept-stale``: re-tag with the current fingerprint,
keeping the old value as ``fingerprint.accepted_from``).

Fingerprints are computed once per sweep process and cached on disk by the hash of the
source that can change them (:func:`source_tree_hash`: every ``.py`` file of ``uavdc/``, the
runner's module and ``sweeps/worker.py``, plus the numeric packages' versions), so a rerun with
unchanged code runs no probe at all. Cache directory: ``$UAVDC_FINGERPRINT_CACHE``, else
``$XDG_CACHE_HOME/uavdc/fingerprints`` (default ``~/.cache/uavdc/fingerprints``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from importlib.util import find_spec
from pathlib import Path
from typing import Any

from uavdc.provenance import NUMERIC_PACKAGES, package_versions

__all__ = ["FINGERPRINT_TAG", "SOURCE_TAG", "ACCEPTED_FROM_TAG", "StaleRunsError", "result_fingerprint",
           "source_tree_hash", "compute_fingerprints", "stale_message"]

FINGERPRINT_TAG = "fingerprint"
SOURCE_TAG = "fingerprint.source_tree"
ACCEPTED_FROM_TAG = "fingerprint.accepted_from"
UNKNOWN = "none"
"""what ``fingerprint.accepted_from`` records for a run tagged before fingerprints existed"""

PROBE_VERSION = 1
"""bumped when the probe (preset, seed, what is hashed) changes, so old cache entries and old
fingerprints stop matching"""
PROBE_PRESET = "smoke"
PROBE_SEED = 0
SIGNIFICANT_DIGITS = 6
"""rounding before hashing: the probes are bit-identical run to run on one machine; 6 digits
absorb the last-bit differences another BLAS build could give while any real change to a
reward, loss or SDC shows"""

class StaleRunsError(ValueError):
    """FINISHED runs of this sweep were made by code whose fingerprint differs from the
    current one (or is unknown); raised before any job starts."""


# -- the probe -------------------------------------------------------------------------------

def _rounded(value: Any) -> Any:
    """JSON data with every float rounded to :data:`SIGNIFICANT_DIGITS` significant digits
    (as text, so the hash sees no float formatting differences); NaN and inf kept by name."""
    if hasattr(value, "tolist"):  # numpy arrays and scalars
        value = value.tolist()
    if isinstance(value, float):
        if not math.isfinite(value):
            return repr(value)
        return f"{value:.{SIGNIFICANT_DIGITS}g}" if value != 0.0 else "0"
    if isinstance(value, Mapping):
        return {str(k): _rounded(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_rounded(v) for v in value]
    return value if value is None or isinstance(value, (bool, int, str)) else repr(value)


def result_fingerprint(result: Mapping[str, Any]) -> str:
    """16 hex digits of sha256 over the probe's training history and evaluation (timings and
    the configuration echo left out: they are not behaviour)."""
    behaviour = {"probe": PROBE_VERSION, "history": result.get("history"), "eval": result.get("eval")}
    text = json.dumps(_rounded(behaviour), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def outcome_fingerprint(outcome: Mapping[str, Any]) -> str:
    """The fingerprint of one probe outcome of :func:`sweeps.worker.execute`. A probe that
    raised is fingerprinted by its error type and message, so it is deterministic too."""
    if outcome.get("ok"):
        return result_fingerprint(outcome["result"])
    error = (outcome.get("error") or "").splitlines()[:1]
    return "error-" + hashlib.sha256("".join(error).encode()).hexdigest()[:10]


# -- the cache -------------------------------------------------------------------------------

def _module_file(module: str) -> Path | None:
    try:
        return Path(find_spec(module).origin)
    except (AttributeError, ImportError, TypeError, ValueError):  # not found, or no file
        return None


def source_tree_hash(runner: str, package_dirs: Sequence[Path] | None = None) -> str:
    """sha256 (hex) of what can change a probe's numbers: the ``.py`` files under
    ``package_dirs`` (default: the imported ``uavdc`` package), the runner's module file and
    ``sweeps/worker.py``, the runner spec, the probe version and the numeric packages' versions."""
    if package_dirs is None:
        package_dirs = [Path(_module_file("uavdc")).parent]
    files: dict[str, Path] = {}
    for root in package_dirs:
        for path in sorted(Path(root).rglob("*.py")):
            files[f"{Path(root).name}/{path.relative_to(root).as_posix()}"] = path
    for extra in (_module_file(runner.partition(":")[0]), Path(__file__).with_name("worker.py")):
        if extra is not None and extra.is_file():
            files.setdefault(f"extra/{extra.name}", extra)
    digest = hashlib.sha256()
    digest.update(json.dumps({"probe": PROBE_VERSION, "runner": runner,
                              "versions": package_versions(NUMERIC_PACKAGES)}, sort_keys=True).encode())
    for name in sorted(files):
        digest.update(name.encode() + b"\0" + files[name].read_bytes() + b"\0")
    return digest.hexdigest()


def _read_cache(path: Path) -> dict[str, str]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def _write_cache(path: Path, values: dict[str, str]) -> None:
    """Atomically (a concurrent sweep reads either the old or the new file); a read-only or
    missing cache directory only costs the next sweep a probe."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}")
        tmp.write_text(json.dumps(values, sort_keys=True))
        tmp.replace(path)
    except OSError:
        pass


_PROCESS_CACHE: dict[str, dict[str, str]] = {}
"""source tree hash -> {algorithm: fingerprint}, for this process"""


def compute_fingerprints(algorithms: Iterable[str], runner: str,
                         execute_jobs: Callable[[list], Iterator[tuple[Any, dict]]], *,
                         tree_hash: str | None = None) -> tuple[dict[str, str], str]:
    """``({algorithm: fingerprint}, source tree hash)``. Probes run only for algorithms missing
    from this process's memo and from the disk cache of this source tree; ``execute_jobs`` runs
    a list of probe jobs and yields ``(job, outcome)`` (the sweep passes its backend)."""
    tree = tree_hash or source_tree_hash(runner)
    wanted = list(dict.fromkeys(algorithms))
    cache = os.environ.get("UAVDC_FINGERPRINT_CACHE") or Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache", "uavdc", "fingerprints")
    path = Path(cache, f"{tree[:32]}.json")
    known = _PROCESS_CACHE.setdefault(tree, {})
    if any(a not in known for a in wanted):
        known.update({a: f for a, f in _read_cache(path).items() if a in wanted and a not in known})
        missing = [a for a in wanted if a not in known]
        if missing:  # one probe job per algorithm: the smoke preset's default point, seed 0
            from uavdc.config import get_preset

            from .jobs import Job

            preset = get_preset(PROBE_PRESET)
            probes = [Job(a, preset.scenario, preset.agent, PROBE_SEED, "fingerprint-probe", ("fingerprint",))
                      for a in missing]
            for job, outcome in execute_jobs(probes):
                known[job.algorithm] = outcome_fingerprint(outcome)
            _write_cache(path, {**_read_cache(path), **{a: known[a] for a in missing}})
    return {a: known[a] for a in wanted}, tree


# -- stale runs ------------------------------------------------------------------------------

def stale_message(stale_jobs: Sequence[Any], stale_runs: Mapping[str, list]) -> str:
    """The error for :class:`StaleRunsError` (``stale_runs``: run_key -> the FINISHED runs of a
    job, none with the current fingerprint): how many, which algorithms and figures, why, and
    the two ways out."""
    from .tracking import newest

    untagged = sum(FINGERPRINT_TAG not in newest(stale_runs[j.run_key]).data.tags for j in stale_jobs)
    algorithms = Counter(j.algorithm for j in stale_jobs)
    return (f"{len(stale_jobs)} job(s) have FINISHED runs made by code that behaves differently from "
            f"the current code on the fingerprint probe ({len(stale_jobs) - untagged} with another "
            f"fingerprint, {untagged} recorded before fingerprints existed): algorithms "
            f"{', '.join(f'{a} ({n})' for a, n in algorithms.items())}; figures "
            f"{', '.join(sorted({f for j in stale_jobs for f in j.figures}))}; preset "
            f"{', '.join(sorted({j.preset for j in stale_jobs}))}. Nothing was run. Add --rerun-stale "
            f"to run them again with the current code, or --accept-stale to keep the old runs "
            f"(they are re-tagged with the current fingerprint; right only if the change did not "
            f"alter their numbers, e.g. runs recorded before fingerprints by the same code).")
