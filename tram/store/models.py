"""ORM models of the results database.

Runs are keyed by the sha256 of their canonical resolved config, so a re-run of a sweep finds
what is already done. A run belongs to any number of sweeps (a link table), because two
experiments that share a job share its result. The schema is changed only by a migration
(tram/store/migrations/versions): edit a model here and add a revision there.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, DateTime, Float, ForeignKey, Index, Integer, String, Text
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship


class Base(DeclarativeBase):
    pass


class Meta(Base):
    """Key/value facts about the database itself (schema version, artifact root)."""

    __tablename__ = "meta"
    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[str] = mapped_column(Text)


class Sweep(Base):
    __tablename__ = "sweeps"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    name: Mapped[str] = mapped_column(String(128), index=True)
    profile: Mapped[str] = mapped_column(String(64))
    experiments_sha256: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime)
    code_version: Mapped[str] = mapped_column(String(64))


class SweepRun(Base):
    __tablename__ = "sweep_runs"
    sweep_id: Mapped[int] = mapped_column(ForeignKey("sweeps.id"), primary_key=True)
    run_key: Mapped[str] = mapped_column(ForeignKey("runs.key"), primary_key=True)


class Run(Base):
    __tablename__ = "runs"
    key: Mapped[str] = mapped_column(String(64), primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))  # "train" | "eval"
    status: Mapped[str] = mapped_column(String(16), index=True)  # pending|running|done|failed
    experiment: Mapped[str] = mapped_column(String(128), index=True)
    agent: Mapped[str] = mapped_column(String(128), index=True)
    agent_kind: Mapped[str] = mapped_column(String(64))
    scenario: Mapped[str] = mapped_column(String(128), index=True)
    seed: Mapped[int] = mapped_column(Integer)
    thresholds: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    config: Mapped[dict[str, Any]] = mapped_column(JSON)
    #: The run whose checkpoint this one evaluates (role "weights" in run_deps); all of a
    #: run's dependencies are in run_deps.
    depends_on: Mapped[str | None] = mapped_column(String(64), nullable=True)
    code_version: Mapped[str | None] = mapped_column(String(64), nullable=True)
    code_dirty: Mapped[bool | None] = mapped_column(nullable=True)
    packages: Mapped[dict[str, str] | None] = mapped_column(JSON, nullable=True)
    host: Mapped[str | None] = mapped_column(String(256), nullable=True)
    #: The coordinator holding the job's lease, refreshed by heartbeats; a lease past its
    #: expiry (set by its owner: heartbeat + the owner's lease timeout) may be released by any
    #: coordinator.
    lease_owner: Mapped[str | None] = mapped_column(String(64), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    lease_expires_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    started_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    ended_at: Mapped[datetime | None] = mapped_column(DateTime, nullable=True)
    wall_time_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    summary: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)

    episodes: Mapped[list[Episode]] = relationship(
        back_populates="run", cascade="all, delete-orphan"
    )


class RunDependency(Base):
    """Job `run_key` needs job `dep_key` done first; `role` says what for ("weights", ...)."""

    __tablename__ = "run_deps"
    run_key: Mapped[str] = mapped_column(ForeignKey("runs.key"), primary_key=True)
    dep_key: Mapped[str] = mapped_column(ForeignKey("runs.key"), primary_key=True, index=True)
    role: Mapped[str] = mapped_column(String(32))


class Episode(Base):
    __tablename__ = "episodes"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_key: Mapped[str] = mapped_column(ForeignKey("runs.key"))
    index: Mapped[int] = mapped_column(Integer)
    seed: Mapped[int] = mapped_column(Integer)  # the run's episode seed; episode = (seed, index)
    outcome: Mapped[str] = mapped_column(String(16))
    episode_return: Mapped[float] = mapped_column(Float)
    steps: Mapped[int] = mapped_column(Integer)
    time_s: Mapped[float] = mapped_column(Float)
    success_time_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    #: Extra per-episode values declared by the env kind or reported by the agent
    #: (e.g. {"fallback_used": 1.0}); None when there are none.
    values: Mapped[dict[str, float] | None] = mapped_column(JSON, nullable=True)
    run: Mapped[Run] = relationship(back_populates="episodes")
    __table_args__ = (Index("ix_episodes_run_index", "run_key", "index", unique=True),)


class Metric(Base):
    __tablename__ = "metrics"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_key: Mapped[str] = mapped_column(ForeignKey("runs.key"), index=True)
    step: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(64))
    value: Mapped[float | None] = mapped_column(Float, nullable=True)  # NULL = NaN


class Checkpoint(Base):
    __tablename__ = "checkpoints"
    id: Mapped[int] = mapped_column(Integer, primary_key=True)
    run_key: Mapped[str] = mapped_column(ForeignKey("runs.key"), index=True)
    path: Mapped[str] = mapped_column(Text)  # relative to the artifact root (meta)
    sha256: Mapped[str] = mapped_column(String(64))
    bytes: Mapped[int] = mapped_column(Integer)
    created_at: Mapped[datetime] = mapped_column(DateTime)
