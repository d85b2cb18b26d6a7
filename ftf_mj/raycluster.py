"""Ray for the backends that ask for it (``suite --backend ray``, a sweep's ``backend = "ray"``):
a cluster address reached within a bound, and a local instance whose processes end with the
process that started it, however it ends.

* ``check_address(address)``: an existing cluster (``host:port`` or ``ray://host:port``) must
  accept a TCP connection within ``CONNECT_TIMEOUT`` seconds, else a one-line ``ConfigError``
  before any work (Ray itself retries an unreachable address for minutes). ``auto`` and
  ``local`` are Ray's own and not checked here.
* ``start(address)`` initialises Ray unless this process already did; True when it started it
  (the caller then calls ``stop``). A local instance's processes (GCS, raylet, the dashboard
  and runtime-env agents, the workers) inherit a token in their environment; a small watchdog
  process, started first and holding the read end of a pipe only this process writes to,
  kills every process carrying the token once the pipe closes: after ``stop``, or when this
  process is killed outright (``kill -9``), where Ray's own fate sharing leaves its agents
  running for minutes. The watchdog needs ``/proc`` (Linux); elsewhere Ray's own clean-up
  applies.
"""

from __future__ import annotations

import os
import secrets
import signal
import socket
import subprocess
import sys
import threading
from pathlib import Path

from ftf_mj.errors import ConfigError

#: Seconds an existing cluster's address has to accept a connection.
CONNECT_TIMEOUT = 5.0
TOKEN_VARIABLE = "FTF_MJ_RAY_SESSION"

_WATCHDOG = r"""
import os, signal, sys, time
marker = ("%s=" + sys.argv[1]).encode()
sys.stdin.buffer.read()  # returns when the pipe closes: the process that started Ray ended
quiet, deadline = 0, time.monotonic() + 20
while quiet < 3 and time.monotonic() < deadline:  # again until nothing is left (a raylet
    found = 0                                      # may start a process while it dies)
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as fh:
                tagged = marker in fh.read().split(b"\0")
            if tagged:
                os.kill(int(entry), signal.SIGKILL)
                found += 1
        except OSError:
            pass
    quiet = 0 if found else quiet + 1
    time.sleep(0.2)
""" % TOKEN_VARIABLE

_session: dict = {}


def check_address(address: str | None, flag: str = "--address") -> None:
    """ConfigError unless ``address`` (None, ``auto``, ``local``, ``host:port`` or
    ``ray://host:port``) is Ray's own or accepts a connection within ``CONNECT_TIMEOUT`` s."""
    if address is None or address in ("auto", "local"):
        return
    if not isinstance(address, str) or not address.strip():
        raise ConfigError(f"{flag}: expected host:port or ray://host:port, got {address!r}")
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"{flag} {address}: expected host:port or ray://host:port")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else exc.strerror or str(exc)
        raise ConfigError(f"{flag} {address}: no Ray cluster answers there within "
                          f"{CONNECT_TIMEOUT:g} s ({reason})") from None


def start(address: str | None = None) -> bool:
    """Initialise Ray (see the module docstring); True when this call started it."""
    import ray  # optional: the ray extra (the backends check it is installed)

    if ray.is_initialized():
        return False
    check_address(address)
    local = address in (None, "local")
    if local and Path("/proc/self/environ").exists():
        token = _session["token"] = secrets.token_hex(8)
        _session["watchdog"] = subprocess.Popen(
            [sys.executable, "-c", _WATCHDOG, token], stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        os.environ[TOKEN_VARIABLE] = token  # inherited by the processes Ray starts now
    main_thread = threading.current_thread() is threading.main_thread()
    handler = signal.getsignal(signal.SIGTERM) if main_thread else None
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False)
    except Exception:
        stop()
        raise
    finally:
        os.environ.pop(TOKEN_VARIABLE, None)  # nothing else this process starts carries it
        if handler is not None:  # Ray's driver sets SIGTERM to sys.exit: keep the command
            signal.signal(signal.SIGTERM, handler)  # line's (ftf_mj.entry: as Ctrl-C)
    return True


def session_token() -> str | None:
    """The token the processes of the local Ray this process started carry (None: none)."""
    return _session.get("token")


def stop() -> None:
    """Shut down the Ray this process started, then let the watchdog end what is left."""
    import ray

    try:
        if ray.is_initialized():
            ray.shutdown()
    finally:
        _session.pop("token", None)
        watchdog = _session.pop("watchdog", None)
        if watchdog is not None:
            watchdog.stdin.close()
            watchdog.wait(timeout=30)


__all__ = ["CONNECT_TIMEOUT", "TOKEN_VARIABLE", "check_address", "session_token", "start",
           "stop"]
