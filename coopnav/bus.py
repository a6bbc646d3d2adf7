"""The one place Zenoh sessions are opened (client mode, explicit endpoints, no multicast)."""

from __future__ import annotations

import ctypes
import json
import os
import socket
import threading
import time
from contextlib import contextmanager

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ENCODING_PREFIX = "application/protobuf;"
ZENOH_SET_ENV = "COOPNAV_ZENOH_SET"  # extra zenoh settings for every session (zenoh_overrides)
# The router's zenoh thread pools ($ZENOH_RUNTIME, RON, read once, when the process's first session opens; set by
# the user, it wins). zenoh's defaults give it two receive threads taking turns at its links' receive tasks, and
# the sockets it accepted polled by the acceptor pool ("acc"), which so woke for every sample and woke a receive
# thread in turn. Here one receive thread polls them and runs the tasks: the router's wake-ups per simulated
# second 333 -> ~170, and its CPU 5.7 -> 5.0 s per 300 s with the first half of it (README, Benchmarks). It runs no
# Python callbacks, and transmission keeps its own thread, so a forward that waits for a full queue never waits
# on itself. The clients keep zenoh's defaults: theirs run our callbacks (the same hand-over there took 38 % of
# all wake-ups away and gave +3 % mean over six pairs, within the noise).
ROUTER_THREADS = "(rx: (worker_threads: 1), acc: (handover: rx), app: (handover: rx))"
RUNTIME_ENV = "ZENOH_RUNTIME"


def router_endpoint() -> str:
    """Router endpoint: $COOPNAV_ROUTER or the default loopback router."""
    return os.environ.get("COOPNAV_ROUTER", DEFAULT_ENDPOINT)


def make_config(mode: str = "client", connect: list[str] | None = None, listen: list[str] | None = None) -> zenoh.Config:
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("scouting/gossip/enabled", "false" if mode == "client" else "true")
    # A frozen peer is declared gone after ~1 s instead of the 10 s default.
    conf.insert_json5("transport/link/tx/lease", "1000")
    for path, value in zenoh_overrides(os.environ.get(ZENOH_SET_ENV, "")):
        try:
            conf.insert_json5(path, value)
        except Exception as e:  # zenoh's error names neither the variable nor the item
            raise ValueError(f"{ZENOH_SET_ENV}: {path}={value}: {e}") from e
    return conf


def zenoh_overrides(text: str) -> list[tuple[str, str]]:
    """"PATH=JSON5;PATH=JSON5" (e.g. transport/unicast/lowlatency=true) -> [(path, value)]: zenoh
    settings for experiments (tools/bench/ab_bench.py --b-env), applied to every session."""
    out = []
    for item in filter(None, (i.strip() for i in text.split(";"))):
        path, sep, value = item.partition("=")
        if not sep or not path or not value:
            raise ValueError(f"{ZENOH_SET_ENV}: {item!r} is not PATH=JSON5 (e.g. transport/link/tx/lease=2000)")
        out.append((path.strip(), value.strip()))
    return out


def free_port() -> int:
    """A TCP port on 127.0.0.1 free now (for a router of its own: a test, a replay, a bench run)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# zenoh's own warnings (lost links, lease expiries, reconnects), except the connection attempts of a client
# that started before its router listens (open_session retries those)
_ZENOH_LOG_FILTER = "warn,zenoh::net::runtime::orchestrator=error"


def init_zenoh_log() -> None:
    """zenoh's Rust log to stderr ($RUST_LOG overrides the filter), without colour codes: a service's
    stderr is its log file, which then says when its session lost the router or a route (otherwise
    no trace is left). Services and the router call it before opening their session; `coopnav up`
    does not (its terminal shows the run)."""
    os.environ.setdefault("NO_COLOR", "1")
    zenoh.init_log_from_env_or(_ZENOH_LOG_FILTER)


@contextmanager
def open_session(endpoint: str | None = None, mode: str = "client", listen: list[str] | None = None):
    """`with open_session() as session:` -- always closed, so the process never hangs at exit."""
    if mode == "router":
        conf = make_config("router", connect=[endpoint] if endpoint else None, listen=listen)
    else:
        conf = make_config("client", connect=[endpoint or router_endpoint()])
    with _runtime_env(ROUTER_THREADS if mode == "router" else None):
        session = _open_with_retry(conf, retry=mode == "client")
    try:
        yield session
    finally:
        session.close()


@contextmanager
def _runtime_env(runtime: str | None):
    """$ZENOH_RUNTIME = runtime (unless set) while a session opens, and as before after: it only matters
    then, and the processes this one starts choose their own."""
    if runtime is None or RUNTIME_ENV in os.environ:
        yield
        return
    os.environ[RUNTIME_ENV] = runtime
    try:
        yield
    finally:
        os.environ.pop(RUNTIME_ENV, None)


def _open_with_retry(conf: zenoh.Config, retry: bool, timeout_s: float | None = None) -> zenoh.Session:
    """A client may start before its router listens (launch order, restarts): retry a while."""
    timeout_s = float(os.environ.get("COOPNAV_CONNECT_TIMEOUT", "10")) if timeout_s is None else timeout_s
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return zenoh.open(conf)
        except zenoh.ZError:
            if not retry or time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def direct(fn) -> zenoh.handlers.Callback:
    """A subscription callback run on zenoh's receive thread. zenoh-python's default gives
    each subscription a Python thread of its own; their wake-ups contend for the GIL with
    the process's main loop (the simulator ran ~10 % slower with two of them) and samples of
    different keys would be handled in GIL order, not wire order. Keep fn short."""

    def call(sample):
        if threading.get_ident() not in _PINNED:
            _pin_thread_state()
        fn(sample)

    return zenoh.handlers.Callback(call, indirect=False)


_PINNED: set[int] = set()  # zenoh threads that keep their Python thread state


def _pin_thread_state() -> None:
    """Keep this (zenoh-owned) thread's Python thread state for good.

    zenoh calls back from its own threads through pyo3, which takes the GIL with
    PyGILState_Ensure; on a thread Python does not know, that creates a thread state and the
    matching release destroys it again, every sample (~10 us of a callback's ~17, measured).
    One extra Ensure, never released, keeps the count above zero, so later callbacks only
    swap the state in. Called with the GIL held; one thread state per zenoh thread stays
    allocated (sessions are closed before the interpreter exits, so none is used after)."""
    _PINNED.add(threading.get_ident())
    ctypes.pythonapi.PyGILState_Ensure()


def encoding_for(type_name: str) -> zenoh.Encoding:
    return zenoh.Encoding(ENCODING_PREFIX + type_name)


def type_from_encoding(encoding) -> str:
    text = str(encoding)
    return text[len(ENCODING_PREFIX) :] if text.startswith(ENCODING_PREFIX) else ""
