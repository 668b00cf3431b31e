"""Alembic environment: tram runs migrations on a connection it opened itself (tram.store.schema)."""

from alembic import context

from tram.store.models import Base

connection = context.config.attributes["connection"]
# SQLite alters tables by copy-and-move ("batch" mode); other dialects alter in place.
context.configure(
    connection=connection,
    target_metadata=Base.metadata,
    render_as_batch=connection.dialect.name == "sqlite",
)
with context.begin_transaction():
    context.run_migrations()
