"""Opening the cell's endpoints with errors that name the config key (before any motion)."""

from __future__ import annotations

import socket


class HardwareConfigError(ValueError):
    """Bad hardware configuration: unknown host, port in use, missing device. Names the key."""


def resolve_host(key: str, host: str) -> str:
    """``host`` -> IPv4 address; :class:`HardwareConfigError` naming ``backend.<key>``."""
    try:
        return socket.gethostbyname(host)
    except (socket.gaierror, UnicodeError, OSError) as exc:
        raise HardwareConfigError(f"backend.{key}: unknown host {host!r} ({exc})") from None


def bind_udp(key: str, host: str, port: int) -> socket.socket:
    """A non-blocking UDP socket bound to ``host:port`` (``backend.<key>.bind_host`` / ``.port``)."""
    ip = resolve_host(f"{key}.bind_host", host)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind((ip, port))
    except OSError as exc:
        sock.close()
        raise HardwareConfigError(
            f"backend.{key}.port: cannot listen on {host}:{port} ({exc.strerror or exc}); "
            "is another program (or a second harness) using it?"
        ) from None
    sock.setblocking(False)
    return sock


def connect_tcp(key: str, host: str, port: int, timeout_s: float) -> socket.socket:
    """A connected TCP socket to ``backend.<key>.host:port``; errors name the key."""
    ip = resolve_host(f"{key}.host", host)
    try:
        sock = socket.create_connection((ip, port), timeout=timeout_s)
    except OSError as exc:
        raise HardwareConfigError(
            f"backend.{key}.port: cannot connect to {host}:{port} ({exc.strerror or exc})"
        ) from None
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    return sock
