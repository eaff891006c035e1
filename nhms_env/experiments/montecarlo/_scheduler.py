"""Connect to a Dask scheduler, or say in one line why not, within a bounded time.

``distributed.Client`` waits without limit for a silent server (and reads an HTTP reply as an
exabyte message length); a Dask scheduler writes its handshake at once, so a ``tcp://`` or
``tls://`` address is first probed with a plain (or TLS) socket (docs/safety.md).
"""

from __future__ import annotations

import socket
from typing import Any

__all__ = ["CONNECT_TIMEOUT", "connect_client"]

#: Seconds to wait for a scheduler to accept a connection and answer.
CONNECT_TIMEOUT = 10.0


def _silence(host: str, port: int, timeout: float, tls: Any = None) -> str | None:
    """Why no Dask scheduler answers at ``host:port`` within ``timeout`` s (through the
    ``ssl.SSLContext`` ``tls``, if given); None if one does."""
    head, why = b"", f"no connection within {timeout:g} s"
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            why = f"something listens there but sent nothing within {timeout:g} s; a Dask "
            why += "scheduler answers at once: is it one?"
            conn = tls.wrap_socket(sock, server_hostname=host) if tls else sock
            with conn, conn.makefile("rb") as f:
                head = f.read(8)
            why = f"it answered, but not as a Dask scheduler (it sent {head!r})"
    except TimeoutError:
        pass
    except OSError as exc:
        why = f"cannot connect ({exc.strerror or exc})"
    # a scheduler's first frame: the length of its handshake, a few hundred bytes
    return None if len(head) == 8 and 0 < int.from_bytes(head, "little") <= 1 << 20 else why


def connect_client(address: str, timeout: float = CONNECT_TIMEOUT) -> Any:
    """A ``distributed.Client`` for ``address`` (a ``tcp://`` or ``tls://`` one probed first);
    ValueError for a malformed address, else a one-line ConnectionError saying why not."""
    from distributed import Client
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.security import Security

    text = address.strip() if isinstance(address, str) else ""
    try:
        scheme, loc = parse_address(text)
        host, port = parse_host_port(loc) if scheme in ("tcp", "tls") else ("", 0)
    except (ValueError, TypeError) as exc:
        raise ValueError(
            f"scheduler must be an address such as tcp://host:8786, got {address!r} ({exc})"
        ) from None
    # the client's own TLS settings (dask's config); without them tls:// fails at once below
    tls = Security().get_connection_args("client")["ssl_context"] if scheme == "tls" else None
    if (scheme == "tcp" or tls) and (why := _silence(host, int(port), timeout, tls)):
        raise ConnectionError(f"scheduler {text!r}: {why}")
    try:  # the client gives its timeout to every connection it makes
        return Client(text, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, TypeError) as exc:  # TypeError: tls:// without TLS settings
        raise ConnectionError(f"scheduler {text!r}: {' '.join(str(exc).split())}") from None
