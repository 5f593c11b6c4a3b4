"""Service settings, read from the environment (GAINTUNE_*) by pydantic-settings."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from gaintune.sim.urdf import MAX_URDF_BYTES
from gaintune.tuner.study import SHIPPED_STUDIES

if TYPE_CHECKING:
    from gaintune.tuner.executor_config import ExecutorConfig

DEFAULT_MAX_JOB_STEPS = 10_000_000_000  # the shipped studies cost at most a few 1e8


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="GAINTUNE_", extra="ignore")

    data_dir: Path = Field(default=Path("data"), description="where the SQLite file lives")
    db_url: str | None = Field(default=None, description="SQLAlchemy URL; default SQLite")
    api_token: str | None = Field(default=None, description="Bearer token for mutations")
    protect_reads: bool = Field(default=False, description="require the token for reads too")
    studies_dir: Path = Field(default=SHIPPED_STUDIES, description="studies named by jobs")
    max_job_steps: int = Field(
        default=DEFAULT_MAX_JOB_STEPS,
        gt=0,
        description="physics steps a job may cost (`tuner.budget`: (particles x iterations "
        "+ 1) x scenarios x duration x control rate x substeps, plus validation and margins)",
    )
    max_robots: int = Field(default=100, ge=1, description="uploaded robots per client")

    @field_validator("max_job_steps", mode="before")
    @classmethod
    def _steps_in_e_notation(cls, value: object) -> object:
        """`GAINTUNE_MAX_JOB_STEPS=1e10`, as the docs write it: a whole number in e notation."""
        if isinstance(value, str):
            try:
                number = float(value)
            except ValueError:
                return value  # pydantic names the field and the bad value
            if number.is_integer():
                return int(number)
        return value

    max_body_bytes: int = Field(default=256 * 1024, gt=0)
    max_urdf_bytes: int = Field(
        default=MAX_URDF_BYTES, gt=0, le=MAX_URDF_BYTES, description="a POST /robots body"
    )
    lease_seconds: float = Field(default=30.0, gt=0)
    heartbeat_seconds: float = Field(default=5.0, gt=0)
    poll_seconds: float = Field(default=0.5, gt=0)
    max_attempts: int = Field(default=3, ge=1, description="claims before a job fails")
    worker_nice: int = Field(default=10, ge=0, le=19)
    rate_limit_per_minute: int = Field(
        default=600, ge=1, description="requests per client (token, else address) per minute"
    )
    max_queued_jobs: int = Field(
        default=100, ge=1, description="queued or running jobs per client at once"
    )
    dask_scheduler: str | None = Field(
        default=None,
        description="run each job's closed loops on this Dask scheduler (tcp://host:8786)",
    )
    dask_retries: int = Field(default=3, ge=0, description="reconnections per iteration")
    dask_backoff_seconds: float = Field(default=1.0, ge=0, description="first retry's wait")
    dask_timeout_seconds: float = Field(default=10.0, gt=0, description="to connect")
    shutdown_seconds: float = Field(
        default=5.0,
        gt=0,
        description="SIGTERM to exit of serve: open requests finish and workers give their "
        "jobs back meanwhile; a worker still busy then is killed",
    )
    orphan_seconds: float = Field(
        default=20.0,
        gt=0,
        description="a worker whose gaintune serve is gone (even SIGKILLed) gives its job back "
        "and exits; one still running this long after writes its threads' stacks to its log "
        "and exits (its job is taken over when its lease runs out)",
    )
    max_job_seconds: float = Field(
        default=6 * 3600.0,
        gt=0,
        description="wall-clock cap of one attempt; then failed, best so far kept",
    )

    @property
    def robots_dir(self) -> Path:
        """Where uploaded URDFs are materialised for the runs that use them."""
        return self.data_dir / "robots"

    @property
    def database_url(self) -> str:
        if self.db_url:
            return self.db_url
        return f"sqlite:///{(self.data_dir / 'gaintune.sqlite').resolve()}"

    def dask_executor(self, scheduler: str, chunk_steps: int) -> ExecutorConfig:
        """A Dask executor on `scheduler` with these retry settings (the service's
        GAINTUNE_DASK_SCHEDULER, or the command line's `--dask`)."""
        from gaintune.tuner.executor_config import ExecutorConfig

        return ExecutorConfig(
            "dask",
            scheduler,
            chunk_steps,
            retries=self.dask_retries,
            backoff_s=self.dask_backoff_seconds,
            connect_timeout_s=self.dask_timeout_seconds,
        )
