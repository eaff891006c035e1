"""Connect to a Dask scheduler, or say in one line why not, within a bounded time.

``distributed.Client`` waits without a time limit for the handshake of whatever listens at
the address: a silent TCP server keeps it waiting for minutes, and an HTTP server's reply is
read as a message length of exabytes (a ``MemoryError``). A Dask scheduler writes its
handshake as soon as it accepts a connection, so for ``tcp://`` addresses the benchmark
first opens a plain socket, with a timeout, and checks that the first eight bytes are a
plausible Dask frame length before handing the address to the client.
"""

from __future__ import annotations

import socket
import struct
from typing import Any

__all__ = ["CONNECT_TIMEOUT", "connect_client", "probe_scheduler"]

#: Seconds to wait for a scheduler to accept a connection and answer.
CONNECT_TIMEOUT = 10.0
_MAX_HANDSHAKE = 1 << 20  # a Dask handshake is a few hundred bytes


def _parse(address: Any) -> tuple[str, str, int | None]:
    from distributed.comm.addressing import parse_address, parse_host_port

    if not isinstance(address, str) or not address.strip():
        raise ValueError(f"scheduler must be an address such as tcp://host:8786, got {address!r}")
    text = address.strip()
    try:
        scheme, loc = parse_address(text)
        if scheme != "tcp":
            return text, scheme, None
        host, port = parse_host_port(loc)
    except (ValueError, TypeError) as exc:
        raise ValueError(
            f"scheduler {text!r} is not an address such as tcp://host:8786 ({exc})"
        ) from None
    return text, host, int(port)


def _recv(sock: socket.socket, n: int) -> bytes:
    data = b""
    while len(data) < n:
        part = sock.recv(n - len(data))
        if not part:
            break
        data += part
    return data


def probe_scheduler(address: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Check that a Dask scheduler answers at a ``tcp://`` address within ``timeout`` s.

    Other protocols (``tls://``, ``ucx://`` ...) are left to ``distributed``.

    Raises
    ------
    ValueError
        If the address is malformed.
    ConnectionError
        If nothing accepts the connection, nothing answers in time, or what answers is not a
        Dask scheduler.
    """
    text, host, port = _parse(address)
    if port is None:
        return
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except TimeoutError:
        raise ConnectionError(f"scheduler {text!r}: no connection within {timeout:g} s") from None
    except OSError as exc:
        raise ConnectionError(
            f"scheduler {text!r}: cannot connect ({exc.strerror or exc})"
        ) from None
    with sock:
        sock.settimeout(timeout)
        try:
            head = _recv(sock, 8)
        except TimeoutError:
            raise ConnectionError(
                f"scheduler {text!r}: something listens there but sent nothing within "
                f"{timeout:g} s; a Dask scheduler answers at once: is it one?"
            ) from None
        except OSError as exc:
            raise ConnectionError(f"scheduler {text!r}: connection failed ({exc})") from None
    if len(head) < 8:
        raise ConnectionError(
            f"scheduler {text!r}: the connection was closed without a Dask handshake"
        )
    (size,) = struct.unpack("Q", head)
    if not 0 < size <= _MAX_HANDSHAKE:
        raise ConnectionError(
            f"scheduler {text!r} answered, but not as a Dask scheduler (it sent {head!r})"
        )


def connect_client(address: str, timeout: float = CONNECT_TIMEOUT) -> Any:
    """A ``distributed.Client`` for ``address``, or a one-line ``ConnectionError``."""
    import dask
    from distributed import Client

    probe_scheduler(address, timeout)
    with dask.config.set({"distributed.comm.timeouts.connect": f"{timeout}s"}):
        try:
            return Client(address.strip(), timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            msg = " ".join(str(exc).split())
            raise ConnectionError(f"scheduler {address!r}: {msg}") from None
