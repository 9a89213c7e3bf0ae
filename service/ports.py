"""Refuse to start on a port that is in use, with a message that says what to do.

uvicorn reports a taken port as ``[Errno 98] error while attempting to bind`` and exits 3.
:func:`check_port_free` binds the address the way uvicorn will (``SO_REUSEADDR``, so a port in
``TIME_WAIT`` still counts as free), after the data directory's lock and before the app opens
the store, and names the two ways to pick another port. The check leaves a race (another
process may take the port before uvicorn binds it); then uvicorn's own exit 3 still applies.
"""

from __future__ import annotations

import errno
import socket

__all__ = ["PortInUse", "check_port_free"]


class PortInUse(Exception):
    """Another process listens on the address the server is to bind."""


def check_port_free(host: str, port: int) -> None:
    """Raise :class:`PortInUse` when ``host:port`` cannot be bound because it is taken.

    Args:
        host: The address to bind (a name, an IPv4 or an IPv6 address).
        port: The TCP port; 0 (any free port) is always free.

    Raises:
        PortInUse: The address is in use. Other bind failures (an address this machine does
            not have, a privileged port) are left to uvicorn, which reports them itself.
    """
    if port == 0:
        return
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except socket.gaierror:
        return
    family, kind, proto, _, address = infos[0]
    with socket.socket(family, kind, proto) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind(address)
        except OSError as error:
            if error.errno != errno.EADDRINUSE:
                return
            msg = f"port {port} is in use; pass --port N or set SIGMAQ_PORT"
            raise PortInUse(msg) from None
