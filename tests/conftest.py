"""Shared test set-up: tests/ goes on PYTHONPATH, so sweep subprocesses and their worker
processes (loky, Dask) can import the stand-in runners of ``sweep_runners.py``; new SQLite
tracking stores made in this process copy MLflow's schema instead of migrating each time."""

import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
if str(TESTS) not in sys.path:
    sys.path.insert(0, str(TESTS))
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(TESTS), os.environ.get("PYTHONPATH", "")) if p)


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
