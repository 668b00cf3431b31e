"""The results database: runs, episodes, metrics and checkpoints (SQLAlchemy 2)."""

from tram.store.db import SCHEMA_VERSION, Store, default_url, open_store  # noqa: F401
