"""The images under test, built once per session by ``docker/build.sh`` (the supported path).

The builds use the debootstrapped bases ``sigmaq-base:local`` and, for the cluster's
PostgreSQL, ``sigmaq-postgres-base:local``, made on first use and kept between runs
(``docker rmi`` them to make the next run cold again). The images and whatever untagged
images their builds left behind are removed at the end of the session.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.docker._engine import dangling_images, require_engine, run

REPO_ROOT = Path(__file__).resolve().parents[2]
BASE_IMAGE = "sigmaq-base:local"
POSTGRES_BASE_IMAGE = "sigmaq-postgres-base:local"
# A cold build (debootstrap, every wheel from the index, the image) took about 5 minutes on
# 2 shared cores; the bound is generous.
BUILD_TIMEOUT_S = 1200.0


def _base_missing_and_unbuildable(base: str) -> str | None:
    if run(["docker", "image", "inspect", base], check=False).returncode == 0:
        return None
    if shutil.which("debootstrap") is None:
        return f"{base} is missing and debootstrap is not installed to make it"
    if os.geteuid() != 0:
        return f"{base} is missing and debootstrap needs root to make it"
    return None


@pytest.fixture(scope="session")
def image() -> Iterator[str]:
    """The tag of a freshly built SigmaQ image."""
    yield from _built(BASE_IMAGE, "sigmaq-test")


@pytest.fixture(scope="session")
def postgres_image() -> Iterator[str]:
    """The tag of a freshly built PostgreSQL image (docker/postgres, Debian's package)."""
    yield from _built(POSTGRES_BASE_IMAGE, "sigmaq-postgres-test", "--postgres")


def _built(base: str, name: str, *options: str) -> Iterator[str]:
    require_engine()
    reason = _base_missing_and_unbuildable(base)
    if reason is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"{reason}; CI=true requires the Docker tests to run")
        pytest.skip(reason)
    tag = f"{name}:{uuid.uuid4().hex[:12]}"
    before = dangling_images()
    try:
        result = subprocess.run(
            [str(REPO_ROOT / "docker" / "build.sh"), *options, tag],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=BUILD_TIMEOUT_S,
            # The debootstrapped base is the path under test, whatever the caller's BASE_IMAGE.
            env={k: v for k, v in os.environ.items() if k != "BASE_IMAGE"},
            check=False,
        )
        assert result.returncode == 0, f"docker/build.sh failed:\n{result.stderr[-5000:]}"
        yield tag
    finally:
        run(["docker", "rmi", "--force", tag], check=False)
        left = sorted(dangling_images() - before)
        if left:
            run(["docker", "rmi", "--force", *left], check=False)
