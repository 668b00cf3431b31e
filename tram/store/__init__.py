"""The results database: runs, episodes, metrics and checkpoints (SQLAlchemy 2, Alembic)."""

from tram.store.db import (  # noqa: F401
    DEFAULT_LEASE_TIMEOUT_S,
    SCHEMA_VERSION,
    LeaseLost,
    Store,
    default_url,
    open_store,
)
