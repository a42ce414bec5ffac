"""Where a number came from: the project's git commit and the versions of the packages it ran on.

One implementation for every consumer: the MLflow tags of a sweep (``sweeps.tracking``), the
report's provenance section (``reports.build``) and the benchmark record (``benchmarks``).
Nothing here raises when git or a package is absent: a missing answer is ``None`` or left out.
"""

from __future__ import annotations

import datetime as dt
import os
import platform
import subprocess
from collections.abc import Iterable
from functools import lru_cache
from importlib import metadata
from pathlib import Path

__all__ = ["NUMERIC_PACKAGES", "project_root", "git", "git_commit", "git_dirty", "package_versions",
           "format_versions", "build_date"]

NUMERIC_PACKAGES = ("numpy", "scipy", "torch", "gymnasium", "cvxpy", "clarabel")
"""the packages whose versions can change a run's numbers (recorded with runs, part of cache keys)"""


@lru_cache(maxsize=1)
def project_root() -> Path:
    """The directory holding ``pyproject.toml`` above this package, whatever the cwd."""
    here = Path(__file__).resolve().parent
    for candidate in (here, *here.parents):
        if (candidate / "pyproject.toml").is_file():
            return candidate
    return here.parent


def git(*args: str, root: Path | None = None, timeout: float = 10.0) -> str | None:
    """``git -C root args...``'s stripped stdout, or None when git is missing, fails or times
    out (``root``: the project root by default)."""
    try:
        out = subprocess.run(["git", "-C", str(root or project_root()), *args],
                             capture_output=True, text=True, timeout=timeout, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def git_commit(root: Path | None = None) -> str | None:
    """The 40-hex commit checked out at ``root``, or None outside a git repository."""
    return git("rev-parse", "HEAD", root=root) or None


def git_dirty(root: Path | None = None) -> bool | None:
    """Whether tracked files differ from the commit (untracked files do not count); None when
    git cannot say."""
    status = git("status", "--porcelain", "--untracked-files=no", root=root)
    return None if status is None else bool(status)


def package_versions(packages: Iterable[str], *, python: bool = True) -> dict[str, str]:
    """``{"python": "3.11.9", package: version, ...}`` from the installed distributions' metadata;
    packages that are not installed are left out."""
    versions = {"python": platform.python_version()} if python else {}
    for package in packages:
        try:
            versions[package] = metadata.version(package)
        except metadata.PackageNotFoundError:
            pass
    return versions


def format_versions(versions: dict[str, str]) -> str:
    """``"python 3.11.9, numpy 2.1.0"``: one line for a report."""
    return ", ".join(f"{name} {version}" for name, version in versions.items())


def build_date() -> str:
    """Now in UTC, ``YYYY-MM-DD HH:MM UTC``; ``SOURCE_DATE_EPOCH`` (integer seconds), if set,
    fixes it so a rebuild is byte-identical."""
    epoch = os.environ.get("SOURCE_DATE_EPOCH")
    now = (dt.datetime.fromtimestamp(int(epoch), dt.UTC) if epoch and epoch.isdigit()
           else dt.datetime.now(dt.UTC))
    return now.strftime("%Y-%m-%d %H:%M UTC")
