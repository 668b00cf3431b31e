"""Schema version 3: a lease carries its own expiry.

- runs.lease_expires_at: the owner sets it at every claim and heartbeat to now + its own lease
  timeout. Whether a lease is stale is then a fact of the lease, not of whichever process looks
  at it: a sweep started with a short --lease-timeout no longer takes over the live jobs of a
  sweep with a longer one. Running rows of version 2 get their heartbeat + 120 s (the old
  default), so an upgrade mid-sweep keeps them leased as they were.

Revision ID: 0003
Revises: 0002
"""

from datetime import timedelta

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

#: The lease timeout every coordinator of version 2 used by default.
_OLD_DEFAULT = timedelta(seconds=120)


def upgrade() -> None:
    with op.batch_alter_table("runs") as b:
        b.add_column(sa.Column("lease_expires_at", sa.DateTime(), nullable=True))
    bind = op.get_bind()
    running = sa.text(
        "SELECT key, heartbeat_at FROM runs WHERE status = 'running' AND heartbeat_at IS NOT NULL"
    ).columns(key=sa.String(), heartbeat_at=sa.DateTime())
    expire = sa.text("UPDATE runs SET lease_expires_at = :t WHERE key = :k").bindparams(
        sa.bindparam("t", type_=sa.DateTime())
    )
    # few rows (only running jobs): date arithmetic in Python is portable across backends
    for key, beat in bind.execute(running).all():
        bind.execute(expire, {"t": beat + _OLD_DEFAULT, "k": key})
    bind.execute(sa.text("UPDATE meta SET value = '3' WHERE key = 'schema_version'"))


def downgrade() -> None:
    raise NotImplementedError("tram databases are migrated forward only")
