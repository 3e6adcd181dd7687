"""Service settings, read from ``WENOSPH_*`` environment variables (pydantic-settings).

The same settings serve the API, the workers and ``wenosph serve``; every one has a default, so
``wenosph serve`` needs none. The README's "The job service" section lists them.
"""

from __future__ import annotations

import os
from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """Every knob of the job service (environment variable ``WENOSPH_<NAME>``)."""

    model_config = SettingsConfigDict(env_prefix="WENOSPH_", extra="ignore", frozen=True)

    data_dir: Path = Field(
        Path("wenosph-data"), description="job database, results and temporary folders"
    )
    host: str = Field("127.0.0.1", description="bind address of `wenosph serve`")
    port: int = Field(8000, ge=1, le=65535, description="port of `wenosph serve`")
    workers: int = Field(1, ge=0, le=64, description="worker processes `wenosph serve` starts")
    warmup: bool = Field(
        True,
        description="a worker first runs a default case for a few steps (engine.problems."
        "WARMUP_CASE), so that its kernels are compiled (or loaded from Numba's cache) before a "
        "job waits on them; /health counts the workers still at it",
    )
    numba_threads: int = Field(
        0, ge=0, le=256, description="Numba threads per worker (0: cores / workers, at least 1)"
    )
    token: SecretStr | None = Field(
        None, description="if set, every route but /health requires `Authorization: Bearer`"
    )
    max_queued: int = Field(
        100,
        ge=1,
        description="jobs waiting (queued, and attached to an identical running or queued job); "
        "more gives 503",
    )
    submit_burst: int = Field(
        60,
        ge=1,
        description="submissions one client may make at once (every kind: queued, attached or "
        "answered from an earlier job); then WENOSPH_SUBMIT_PER_MINUTE, else 429",
    )
    submit_per_minute: float = Field(
        60.0, gt=0.0, description="sustained submissions per minute of one client"
    )
    allowed_hosts: str = Field(
        "127.0.0.1,localhost,::1",
        description="comma-separated host names the service answers to (the Host header); "
        "'*.example.org' matches subdomains, '*' any host",
    )
    base_url: str | None = Field(
        None,
        description="the service's public URL (scheme://host[:port]): links and Location are "
        "built from it, and cookies are Secure when it is https; unset: from the Host header, "
        "which must be one of WENOSPH_ALLOWED_HOSTS",
    )
    session_seconds: float = Field(
        28800.0, gt=0.0, description="lifetime of a web session (a login), in seconds"
    )
    login_attempts: int = Field(
        5, ge=1, description="wrong tokens a client may try before the login backs off"
    )
    login_backoff_seconds: float = Field(
        1.0, gt=0.0, description="first back-off after the free attempts; doubles each time"
    )
    login_backoff_max_seconds: float = Field(
        300.0, gt=0.0, description="longest back-off of the login"
    )
    max_particles: int = Field(
        1_000_000, ge=1, description="largest particle count of one run (study: of its largest)"
    )
    max_steps: int = Field(
        1_000_000, ge=0, description="most time steps of one job (study: summed over its runs)"
    )
    max_runs: int = Field(240, ge=1, description="most runs of one study")
    max_cost: float = Field(
        1e10,
        gt=0.0,
        description="most cost units of one job: particles x steps x the scheme's factor "
        "(engine.cost; 1e10 is about 2.5 h of the 2-core development machine)",
    )
    max_job_seconds: float = Field(
        43200.0,
        gt=0.0,
        description="wall-clock seconds a job may run (over its attempts, from its "
        "checkpoints); then it fails",
    )
    lease_seconds: float = Field(
        60.0, gt=0.0, description="a running job whose worker was silent this long is re-queued"
    )
    heartbeat_seconds: float = Field(5.0, gt=0.0, description="how often a worker renews a lease")
    checkpoint_seconds: float = Field(
        60.0,
        ge=0.0,
        description="how often a running job saves its state (HDF5) to resume from after a "
        "crash or restart; 0: never",
    )
    max_attempts: int = Field(3, ge=1, description="claims of a job before it fails")
    progress_seconds: float = Field(0.5, gt=0.0, description="least time between progress writes")
    poll_seconds: float = Field(0.5, gt=0.0, description="idle worker's pause between claims")
    reuse: bool = Field(True, description="answer an identical spec from an earlier job's files")
    executor: Literal["local", "dask"] = Field(
        "local", description="where a study's runs go: this worker, or a Dask cluster"
    )
    dask_scheduler: str | None = Field(
        None, description="Dask scheduler address (tcp://host:port); unset: a LocalCluster"
    )
    dask_numba_threads: int = Field(1, ge=1, le=256, description="Numba threads per Dask task")

    @field_validator("base_url")
    @classmethod
    def _origin_only(cls, v: str | None) -> str | None:
        if v is None:
            return None
        from urllib.parse import urlsplit

        u = urlsplit(v.strip())
        if u.scheme not in ("http", "https") or not u.hostname or u.path not in ("", "/"):
            raise ValueError("WENOSPH_BASE_URL must be http(s)://host[:port], without a path")
        if u.query or u.fragment or u.username:
            raise ValueError("WENOSPH_BASE_URL must be http(s)://host[:port], nothing more")
        return f"{u.scheme}://{u.netloc}"

    @field_validator("token", "dask_scheduler", "base_url", mode="before")
    @classmethod
    def _empty_is_unset(cls, v: object) -> object:
        # WENOSPH_TOKEN= (empty, as docker compose passes an unset variable) means no token
        return None if isinstance(v, str) and not v.strip() else v

    @model_validator(mode="after")
    def _check(self) -> Settings:
        if self.heartbeat_seconds >= self.lease_seconds:
            raise ValueError("WENOSPH_HEARTBEAT_SECONDS must be below WENOSPH_LEASE_SECONDS")
        return self

    def host_names(self) -> list[str]:
        """WENOSPH_ALLOWED_HOSTS as a list (and the host of WENOSPH_BASE_URL)."""
        names = [h.strip().lower() for h in self.allowed_hosts.split(",") if h.strip()]
        if self.base_url:
            from urllib.parse import urlsplit

            names.append((urlsplit(self.base_url).hostname or "").lower())
        return [n[1:-1] if n.startswith("[") and n.endswith("]") else n for n in names]

    @property
    def db_path(self) -> Path:
        return self.data_dir / "jobs.sqlite"

    @property
    def jobs_dir(self) -> Path:
        return self.data_dir / "jobs"

    @property
    def tmp_dir(self) -> Path:
        return self.data_dir / "tmp"

    @property
    def checkpoints_dir(self) -> Path:
        return self.data_dir / "checkpoints"

    def worker_threads(self) -> int:
        """Numba threads for one worker: the setting, else the cores shared among the workers."""
        if self.numba_threads:
            return self.numba_threads
        return max(1, (os.cpu_count() or 1) // max(1, self.workers))


@lru_cache
def get_settings() -> Settings:
    """The process's settings, read once from the environment."""
    return Settings()
