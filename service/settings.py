"""The service's configuration: one pydantic-settings class, read from ``SIGMAQ_*`` variables.

Nothing else in SigmaQ reads ``os.environ``; the CLI's ``serve`` flags override these values by
passing them as keyword arguments (init arguments win over the environment in pydantic-settings).
"""

from __future__ import annotations

import functools
import ipaddress
import tempfile
from pathlib import Path
from typing import Annotated, Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from service.artifact_store import ArtifactStore

__all__ = ["Settings", "is_loopback"]

_MIB = 1024 * 1024


def is_loopback(host: str) -> bool:
    """Whether ``host`` names only the local machine (``localhost``, 127.0.0.0/8 or ``::1``)."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Configuration of the SigmaQ service (environment variables ``SIGMAQ_<NAME>``).

    ``SIGMAQ_API_KEYS`` is a comma-separated list. Construction fails fast: limits must be
    positive, the data directory must be writable (it is created if missing), and without API
    keys the service may bind to a loopback address only.
    """

    model_config = SettingsConfigDict(env_prefix="SIGMAQ_", extra="forbid", frozen=True)

    data_dir: Path = Field(
        default=Path("data"),
        description="Directory for the SQLite database and the artifacts (created if missing).",
    )
    artifacts_url: str | None = Field(
        default=None,
        min_length=1,
        description=(
            "Where the artifacts (uploads, tables, models, reports) live: unset for the data "
            "directory; a local path, file:///shared/path, or an fsspec URL such as "
            "s3://bucket/prefix (the 's3' extra) for several nodes sharing one store."
        ),
    )
    database_url: SecretStr | None = Field(
        default=None,
        description=(
            "The metadata database: unset for the SQLite file in the data directory (one "
            "server), or postgresql://user:password@host/db for several API nodes sharing "
            "one database and one data directory."
        ),
    )
    node_id: str | None = Field(
        default=None,
        min_length=1,
        max_length=64,
        description=(
            "This API node's name in job leases; unset for a random one per start. A node "
            "restarting under the same name fails its earlier unfinished jobs at once."
        ),
    )
    lease_seconds: float = Field(
        default=10.0,
        gt=0,
        description=(
            "How long a job's lease lasts unless its node renews it (PostgreSQL only). A "
            "dead node's jobs are failed by another node at most lease + heartbeat seconds "
            "after its last heartbeat."
        ),
    )
    heartbeat_seconds: float = Field(
        default=2.0,
        gt=0,
        description="Seconds between a node's lease renewals and its checks for expired leases.",
    )
    host: str = Field(default="127.0.0.1", description="Address to bind.")
    port: int = Field(
        default=8000, ge=0, le=65535, description="TCP port to bind (0: any free port)."
    )
    max_upload_bytes: int = Field(
        default=1024 * _MIB,
        gt=0,
        description="Largest log file accepted by POST /v1/datasets, in bytes.",
    )
    max_record_bytes: int = Field(
        default=64 * _MIB,
        gt=0,
        description=(
            "Largest MCAP record or decompressed chunk an upload may hold, in bytes; a log "
            "spec's record_size_limit may only lower it."
        ),
    )
    ingest_memory_bytes: int = Field(
        default=1024 * _MIB,
        gt=0,
        description=(
            "Address space an ingest job may add to its worker process while it parses an "
            "upload, in bytes (RLIMIT_AS); beyond it the upload fails with a 422."
        ),
    )
    ingest_seconds: float = Field(
        default=600.0,
        gt=0,
        description="Wall-clock limit of parsing one upload, in seconds (a 422 beyond it).",
    )
    max_cells: int = Field(
        default=1_000_000, gt=0, description="Largest grid (number of cells) a model may have."
    )
    workers: int = Field(default=2, gt=0, description="Jobs that run at the same time.")
    access_log: bool = Field(
        default=False,
        description=(
            "Log one line per request. Off by default: it costs a noticeable share of an act "
            "request's CPU time, and /metrics already counts requests and latencies."
        ),
    )
    executor: Literal["process", "thread", "dask"] = Field(
        default="process",
        description=(
            "Where jobs run: 'process' (a process pool; the default), 'thread' (in the "
            "server process; for tests and tiny deployments) or 'dask' (on the Dask cluster "
            "of SIGMAQ_DASK_SCHEDULER; needs the 'dask' extra)."
        ),
    )
    dask_scheduler: str | None = Field(
        default=None,
        description=(
            "Address of the Dask scheduler (tcp://host:8786) when SIGMAQ_EXECUTOR=dask; its "
            "workers must see the data directory at the same path."
        ),
    )
    inline_bytes: int = Field(
        default=8 * _MIB,
        ge=0,
        description=(
            "Uploads up to this size are parsed within the request; larger ones as a job."
        ),
    )
    inline_rows: int = Field(
        default=200_000,
        ge=0,
        description="Models of datasets up to this many rows are fitted within the request.",
    )
    chunk_rows: int = Field(
        default=100_000, gt=0, description="Rows per chunk when reading and fitting logs."
    )
    api_keys: Annotated[list[SecretStr], NoDecode] = Field(
        default_factory=list,
        description="Accepted API keys; empty means no authentication (loopback only).",
    )
    keep_failed_uploads: bool = Field(
        default=False,
        description=(
            "Keep the uploaded log of a dataset whose parse failed or was cancelled, for "
            "diagnosis; by default it is deleted with the failure."
        ),
    )
    allowed_hosts: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description=(
            "Host names (without port) a service without API keys answers besides localhost, "
            "127.0.0.0/8 and [::1]; comma-separated. Others get 403 (DNS-rebinding defence)."
        ),
    )
    partition_roots: Annotated[list[Path], NoDecode] = Field(
        default_factory=list,
        description=(
            "Folders on shared storage whose log files POST /v1/partitioned-datasets may name by "
            "a glob (a partitioned dataset); comma-separated. Empty: registration is off."
        ),
    )
    allowed_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list,
        description=(
            "Origins (scheme://host[:port]) besides the service's own whose POST, PUT, PATCH "
            "and DELETE requests are accepted; comma-separated. Others get 403."
        ),
    )

    @field_validator(
        "api_keys", "allowed_hosts", "allowed_origins", "partition_roots", mode="before"
    )
    @classmethod
    def _split_keys(cls, value: object) -> object:
        if isinstance(value, str):
            return [key.strip() for key in value.split(",") if key.strip()]
        return value

    @field_validator("data_dir")
    @classmethod
    def _writable(cls, value: Path) -> Path:
        path = value.expanduser().resolve()
        try:
            path.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=path):
                pass
        except OSError as err:
            msg = f"data directory {str(path)!r} must be a writable directory: {err.strerror}"
            raise ValueError(msg) from None
        return path

    @model_validator(mode="after")
    def _artifacts_reachable(self) -> Settings:
        # Fail at start, not at the first upload: an unknown protocol or a missing extra.
        try:
            self.artifacts  # noqa: B018
        except (ImportError, ValueError) as err:
            msg = f"SIGMAQ_ARTIFACTS_URL {self.artifacts_url!r} cannot be opened: {err}"
            raise ValueError(msg) from None
        return self

    @model_validator(mode="after")
    def _heartbeat_within_lease(self) -> Settings:
        # Two missed heartbeats must not yet expire a lease: a busy node is not a dead one.
        if self.heartbeat_seconds * 2 >= self.lease_seconds:
            msg = (
                f"heartbeat_seconds ({self.heartbeat_seconds!r}) must be less than half of "
                f"lease_seconds ({self.lease_seconds!r})"
            )
            raise ValueError(msg)
        return self

    @model_validator(mode="after")
    def _keys_or_loopback(self) -> Settings:
        if not self.api_keys and not is_loopback(self.host):
            msg = (
                f"refusing to bind to {self.host!r} without API keys: set SIGMAQ_API_KEYS "
                "(comma-separated) or bind to 127.0.0.1"
            )
            raise ValueError(msg)
        return self

    @model_validator(mode="after")
    def _dask_needs_scheduler(self) -> Settings:
        if self.executor == "dask" and not self.dask_scheduler:
            msg = "SIGMAQ_EXECUTOR=dask needs the scheduler's address in SIGMAQ_DASK_SCHEDULER"
            raise ValueError(msg)
        return self

    @functools.cached_property
    def artifacts(self) -> ArtifactStore:
        """The artifact store: ``artifacts_url``, or the data directory when it is unset."""
        return ArtifactStore(self.artifacts_url, self.data_dir)

    @property
    def db_path(self) -> Path:
        """Path of the SQLite metadata database (used when no database URL is set)."""
        return self.data_dir / "sigmaq.sqlite3"

    @property
    def database(self) -> Path | str:
        """What the store opens: the database URL if one is set, else the SQLite file."""
        if self.database_url is None:
            return self.db_path
        return self.database_url.get_secret_value()

    @property
    def single_node(self) -> bool:
        """Whether the database is SQLite, which only one server may use at a time."""
        url = self.database
        return isinstance(url, Path) or url.startswith("sqlite")
