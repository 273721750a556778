"""The guards of a sweep against what is outside its file: its size, the scheduler's address, a cluster that
goes away, and the faults that stop a sweep with its finished points kept (docs/reliability.md)."""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import ipaddress
import math
import re
from typing import Any, Iterator

from ..inputs.rules import Problem, one_line

#: Points of a sweep, unless the caller raises it (``--max-points``): 10^5 points of a second each keep the two
#: cores of this machine busy for 14 hours, and the points are held in memory (7 KB each for steady.json).
MAX_POINTS = 10**5
#: Seconds to reach a scheduler (``--scheduler``) before the sweep gives up (exit status 1).
CONNECT_TIMEOUT = 30.0
#: URL schemes of a dask scheduler's address (dask's comm backends reachable from another host).
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


class SweepStopped(OSError):
    """The sweep stopped before its end for a reason outside it (a full disk, a lost scheduler): the finished
    points are on disk and a rerun resumes; ``str()`` is the one line to show (exit status 1)."""


def points_problem(sizes: list[int], max_points: int = MAX_POINTS) -> Problem | None:
    """The problem of a sweep whose axes of ``sizes`` values multiply to more than ``max_points``, or None."""
    total = math.prod(sizes)
    if total <= max_points:
        return None
    product = " x ".join(str(n) for n in sizes)
    return Problem(
        "axes",
        f"{total} points ({product}); expected at most {max_points} (a sweep's size: --max-points raises it)",
    )


_HOST_LABEL = re.compile(r"\A(?!-)[A-Za-z0-9-]{1,63}(?<!-)\Z")


def scheduler_problem(address: Any) -> str | None:
    """What is wrong with ``address`` as a dask scheduler's address (``[scheme://]host:port``), or None.

    Checked before any connection is tried: dask takes a malformed address apart in its own ways (a traceback,
    or a connection attempt to a host named after a fragment of it until its timeout).
    """
    expected = "expected [tcp://]host:port, e.g. tcp://10.0.0.5:8786"
    if not isinstance(address, str) or not address or len(address) > 300:
        return f"{one_line(repr(address))[:60]} is not a scheduler address; {expected}"
    scheme, sep, rest = address.partition("://")
    if not sep:
        scheme, rest = "tcp", address
    bad = f"{one_line(repr(address))} is not a scheduler address"
    if scheme not in SCHEDULER_SCHEMES:
        return f"{bad}: unknown scheme {one_line(repr(scheme))} (dask's are {', '.join(SCHEDULER_SCHEMES)}); {expected}"
    host, colon, port = rest.rpartition(":")
    if not colon:
        return f"{bad}: no port; {expected}"
    if not (port.isascii() and port.isdigit() and 1 <= int(port) <= 65535):
        return f"{bad}: the port {one_line(repr(port))} is not a whole number from 1 to 65535; {expected}"
    if host.startswith("[") and host.endswith("]"):  # an IPv6 address
        try:
            ipaddress.IPv6Address(host[1:-1])
        except ValueError:
            return f"{bad}: {one_line(repr(host))} is not an IPv6 address; {expected}"
        return None
    labels = host.rstrip(".").split(".")
    if not host or len(host) > 253 or not all(_HOST_LABEL.match(label) for label in labels):
        return f"{bad}: {one_line(repr(host))} is not a host name or IP address; {expected}"
    return None


def cluster_lost(client: Any, exc: BaseException) -> bool:
    """Whether a point's future failed because the cluster went away rather than because of the point: it was
    cancelled (dask cancels every future of a client that lost its scheduler), or the client is no longer
    connected."""
    return isinstance(exc, (asyncio.CancelledError, concurrent.futures.CancelledError)) or client.status != "running"


@contextlib.contextmanager
def quiet_dask_logs() -> Iterator[None]:
    """dask's own log records off in this process for the sweep's life: a lost scheduler makes its client log
    every reconnection attempt with a traceback, where the sweep says it in one line (and exit status 1)."""
    import logging

    import distributed  # noqa: F401 - its loggers exist once it is imported

    loggers = [logging.getLogger("distributed")] + [
        logging.getLogger(name) for name in list(logging.root.manager.loggerDict) if name.startswith("distributed.")
    ]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)
