"""Schema version 2: job leases, multi-job dependencies, episode values, non-finite metrics,
checkpoint paths relative to an artifact root.

- runs.owner_pid -> runs.lease_owner + runs.heartbeat_at: a job is claimed by one coordinator
  and is released only when its heartbeat is older than the lease timeout.
- run_deps: a job may depend on several jobs (role says what for, e.g. "weights").
- episodes.values: extra per-episode values an env kind or agent reports (JSON).
- metrics.value nullable: a NaN (no successful evaluation episode) is stored as NULL.
- checkpoints.path relative to meta.artifact_root. Version 1 always wrote
  `<db folder>/checkpoints/<key>.pt`, so the file name is the relative path.

Revision ID: 0002
Revises: 0001
"""

import os

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("runs") as b:
        b.add_column(sa.Column("lease_owner", sa.String(64), nullable=True))
        b.add_column(sa.Column("heartbeat_at", sa.DateTime(), nullable=True))
        b.drop_column("owner_pid")
    with op.batch_alter_table("metrics") as b:
        b.alter_column("value", existing_type=sa.Float(), nullable=True)
    with op.batch_alter_table("episodes") as b:
        b.add_column(sa.Column("values", sa.JSON(), nullable=True))
    op.create_table(
        "run_deps",
        sa.Column("run_key", sa.String(64), sa.ForeignKey("runs.key"), primary_key=True),
        sa.Column("dep_key", sa.String(64), sa.ForeignKey("runs.key"), primary_key=True),
        sa.Column("role", sa.String(32), nullable=False),
    )
    op.create_index("ix_run_deps_dep_key", "run_deps", ["dep_key"])
    bind = op.get_bind()
    bind.execute(
        sa.text(
            "INSERT INTO run_deps (run_key, dep_key, role) SELECT key, depends_on, "
            "'weights' FROM runs WHERE depends_on IS NOT NULL"
        )
    )
    for ck_id, path in bind.execute(sa.text("SELECT id, path FROM checkpoints")).all():
        bind.execute(
            sa.text("UPDATE checkpoints SET path = :p WHERE id = :i"),
            {"p": os.path.basename(path), "i": ck_id},
        )
    bind.execute(sa.text("INSERT INTO meta (key, value) VALUES ('artifact_root', 'checkpoints')"))
    bind.execute(sa.text("UPDATE meta SET value = '2' WHERE key = 'schema_version'"))


def downgrade() -> None:
    raise NotImplementedError("tram databases are migrated forward only")
