"""A throwaway S3 endpoint for the tests: moto's S3 server in a thread of the test process.

Clients find it by the standard AWS variables (``AWS_ENDPOINT_URL`` and test credentials),
which :func:`s3_server` sets in this process and returns for child processes (a real
``sigmaq serve`` and its job workers), so the service needs no test-only setting.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator

__all__ = ["new_bucket", "s3_server"]


@contextlib.contextmanager
def s3_server() -> Iterator[dict[str, str]]:
    """Run an S3 server on a free loopback port; yield the environment that reaches it."""
    import s3fs
    from moto.server import ThreadedMotoServer

    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    env = {
        "AWS_ENDPOINT_URL": f"http://{host}:{port}",
        "AWS_ACCESS_KEY_ID": "testing",
        "AWS_SECRET_ACCESS_KEY": "testing",
        "AWS_DEFAULT_REGION": "us-east-1",
    }
    saved = {name: os.environ.get(name) for name in env}
    os.environ.update(env)
    # fsspec keeps one S3FileSystem per option set: drop any made for another endpoint.
    s3fs.S3FileSystem.clear_instance_cache()
    try:
        yield env
    finally:
        server.stop()
        s3fs.S3FileSystem.clear_instance_cache()
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def new_bucket() -> str:
    """Create an empty bucket on the current endpoint; return its name."""
    import fsspec

    name = f"sigmaq-{secrets.token_hex(6)}"
    fsspec.filesystem("s3").mkdir(name)
    return name
