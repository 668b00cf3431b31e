import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import shutil  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402
from pg_server import pg_server, pg_url, store_url  # noqa: E402, F401  (a PostgreSQL server)
from ray_cluster import ray_address, ray_cluster  # noqa: E402, F401  (a local Ray cluster)

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def experiments_file(tmp_path: Path) -> Path:
    """A copy of the repository's experiments.toml in a scratch folder."""
    dst = tmp_path / "experiments.toml"
    shutil.copy(ROOT / "experiments.toml", dst)
    return dst


@pytest.fixture
def db_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'results' / 'tram.db'}"


def sql_rows(url: str, sql: str) -> list:
    """Rows of a raw SQL query against a database URL (a fresh engine, disposed after)."""
    from sqlalchemy import create_engine, text

    eng = create_engine(url)
    with eng.connect() as c:
        rows = c.execute(text(sql)).all()
    eng.dispose()
    return rows


@pytest.fixture
def sql():
    return sql_rows
