"""Shared test set-up: tests/ goes on PYTHONPATH, so sweep subprocesses and their worker
processes (loky, Dask) can import the stand-in runners of ``sweep_runners.py``; new SQLite
tracking stores made in this process copy MLflow's schema instead of migrating each time.

The slow tier is marked one way, by the ``slow`` marker (``pyproject.toml`` deselects it by
default; ``python -m pytest -m slow`` runs it): ``@pytest.mark.slow`` on a test, or
``pytestmark = pytest.mark.slow`` on a file of slow tests only, which is then named
``test_*_slow.py``. A file name and a file mark that disagree fail the collection
(:func:`pytest_collection_modifyitems`), so the name never decides a tier on its own."""

import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(TESTS), os.environ.get("PYTHONPATH", "")) if p)

SLOW_SUFFIX = "_slow.py"


def _marks_slow(module) -> bool:
    marks = getattr(module, "pytestmark", [])
    return any(mark.name == "slow" for mark in (marks if isinstance(marks, list) else [marks]))


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Refuse, before ``-m``/``-k`` deselect anything, a test file whose name says slow
    (``*_slow.py``) without ``pytestmark = pytest.mark.slow``, or the other way round."""
    modules = {item.module for item in items if isinstance(item, pytest.Function)}
    wrong = sorted(f"{Path(m.__file__).name}: named {'*' + SLOW_SUFFIX if named else 'without ' + SLOW_SUFFIX}, "
                   f"{'with' if marked else 'without'} pytestmark = pytest.mark.slow"
                   for m in modules
                   if (named := Path(m.__file__).name.endswith(SLOW_SUFFIX)) != (marked := _marks_slow(m)))
    if wrong:
        raise pytest.UsageError("the slow tier is the slow marker; a file of slow tests only is "
                                f"test_*{SLOW_SUFFIX} with pytestmark = pytest.mark.slow: " + "; ".join(wrong))


@pytest.fixture(autouse=True, scope="session")
def _new_sqlite_stores_from_a_schema_template(tmp_path_factory):
    """A new SQLite tracking store gets MLflow's schema copied (SQLite backup API) from one
    made once per session by MLflow's own migrations, instead of running them again: ~1.7 s
    per new store, and the default tier creates dozens. Only MLflow's table creation is
    replaced; the project's store creation around it (private file, hard link, experiment) runs
    as it is, and sweeps run in subprocesses still migrate. ``UAVDC_TEST_MIGRATE_STORES=1``
    turns this off."""
    import sqlite3

    import mlflow.store.db.utils as db_utils

    real = getattr(db_utils, "_initialize_tables", None)
    if real is None or os.environ.get("UAVDC_TEST_MIGRATE_STORES"):
        yield
        return
    import sqlalchemy

    template = tmp_path_factory.mktemp("mlflow-schema") / "empty.db"
    engine = sqlalchemy.create_engine(f"sqlite:///{template}")
    real(engine)
    engine.dispose()

    def from_template(engine):
        if engine.dialect.name != "sqlite" or not engine.url.database or engine.url.database == ":memory:":
            return real(engine)
        raw, source = engine.raw_connection(), sqlite3.connect(template)
        try:
            source.backup(raw.driver_connection)
        finally:
            source.close()
            raw.close()

    db_utils._initialize_tables = from_template
    yield
    db_utils._initialize_tables = real
