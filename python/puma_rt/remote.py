"""A Python controller on another host: ``run(["--remote", ENDPOINT])`` (or ``--remote
ENDPOINT`` on the command line) connects over Zenoh to ``puma-supervisor run --controller
external --controller-remote ENDPOINT`` on the plant's host, as ``puma-controller --remote``
does (``controller/src/remote.rs``), and answers every state with a voltage over the link. No
iceoryx2 and no shared memory on this host: it needs the ``zenoh`` module (``pip install
eclipse-zenoh==1.10.0``, the ``remote`` extra of this package).

The link's frames (``link/src/wire.rs``, ``link/src/hello.rs``): a 16-byte header (kind, 3
zero bytes, payload length u32, the sender's session id u64, little-endian) and the payload:
a sample's own bytes (``Tick``, ``State``, ``ControllerFault`` down, ``Voltage`` up), or the
join (session, build id, law name) and the hello (session, build id, watchdog ms, scenario
fingerprint, then run id, law, hand-off and scenario TOML as length-prefixed UTF-8).

The law runs in Zenoh's receive callback: a state is answered on the thread it arrives on,
with no hand-over to another thread on the tick path.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import random
import struct
import sys
import threading
import time
import tomllib
from dataclasses import dataclass
from typing import Optional, Sequence

from .messages import TICK_SHUTDOWN, ControllerFault, State, Tick, Voltage
from .scenario import get

#: What the process calls itself in its messages (the Rust remote controller's name).
WHO = "puma-controller"
#: The key expressions of the link (``puma_link::DOWN`` / ``UP``).
DOWN = "puma-rt/link/down"
UP = "puma-rt/link/up"
#: The law name a controller of the user's own joins with (the bridge's ``EXTERNAL``).
EXTERNAL = "external"

HEADER = struct.Struct("<B3xIQ")
HEADER_LEN = HEADER.size
KIND_JOIN, KIND_HELLO, KIND_TICK, KIND_STATE = 1, 2, 3, 4
KIND_FAULT, KIND_VOLTAGE, KIND_STOP, KIND_REFUSED = 5, 6, 7, 8

DEFAULT_CONNECT_TIMEOUT_MS = 10_000


class LinkError(RuntimeError):
    """The link could not be opened, the run refused this controller, or the link was lost."""


@dataclass
class Hello:
    """The run this controller joins (``puma_link::Hello``)."""

    session: int
    build_id: int
    watchdog_ms: int
    fingerprint: int
    run_id: str
    controller: str
    handoff: str
    scenario: str


def fingerprint(text: str) -> int:
    """FNV-1a, 64 bits, of the UTF-8 text (``puma_link::hello::fingerprint``)."""
    h = 0xCBF29CE484222325
    for b in text.encode():
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def frame(kind: int, session: int, payload: bytes = b"") -> bytes:
    """A frame: the header and ``payload``."""
    return HEADER.pack(kind, len(payload), session) + payload


def parse(data: bytes):
    """``(kind, session, payload)`` of a frame; ``None`` if it is not one."""
    if len(data) < HEADER_LEN:
        return None
    kind, n, session = HEADER.unpack_from(data)
    payload = data[HEADER_LEN:]
    if n != len(payload):
        return None
    return kind, session, payload


def encode_join(session: int, controller: str = EXTERNAL, build_id: int = 0) -> bytes:
    """The join's payload: a controller of the user's own has no build id of the project (0)."""
    name = controller.encode()
    return struct.pack("<QQI", session, build_id, len(name)) + name


def decode_hello(payload: bytes) -> Hello:
    """Read a hello; ``ValueError`` when it is cut short, not UTF-8 or not its fingerprint."""
    try:
        session, build_id, watchdog_ms, fp = struct.unpack_from("<QQQQ", payload)
        at = 32
        texts = []
        for _ in range(4):
            (n,) = struct.unpack_from("<I", payload, at)
            at += 4
            if at + n > len(payload):
                raise struct.error("text beyond the end")
            texts.append(payload[at : at + n].decode())
            at += n
    except struct.error:
        raise ValueError("hello: truncated") from None
    except UnicodeDecodeError:
        raise ValueError("hello: a text field is not UTF-8") from None
    h = Hello(session, build_id, watchdog_ms, fp, *texts)
    if fingerprint(h.scenario) != fp:
        raise ValueError(f"hello: the scenario text does not match its fingerprint {fp:016x}")
    return h


def session_id() -> int:
    """A random non-zero session id (one per process)."""
    return random.SystemRandom().getrandbits(64) or 1


@dataclass
class RemoteConfig:
    """``--remote ENDPOINT`` and what goes with it."""

    endpoint: str
    connect_timeout_ms: int = DEFAULT_CONNECT_TIMEOUT_MS
    core: Optional[int] = None
    fifo_priority: Optional[int] = None
    mlockall: bool = False
    rest: list = None


def remote_argv(argv: Optional[Sequence[str]]) -> Optional[RemoteConfig]:
    """The remote options of ``argv`` (default ``sys.argv[1:]``), ``None`` without
    ``--remote``; the arguments not ours are left in ``rest``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if not any(a == "--remote" or a.startswith("--remote=") for a in argv):
        return None
    p = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    p.add_argument("--remote", required=True)
    p.add_argument("--connect-timeout-ms", type=int, default=DEFAULT_CONNECT_TIMEOUT_MS)
    p.add_argument("--core", type=int)
    p.add_argument("--fifo-priority", type=int)
    p.add_argument("--mlockall", action="store_true")
    args, rest = p.parse_known_args(argv)
    return RemoteConfig(
        endpoint=args.remote,
        connect_timeout_ms=args.connect_timeout_ms,
        core=args.core,
        fifo_priority=args.fifo_priority,
        mlockall=args.mlockall,
        rest=rest,
    )


def check_endpoint(ep: str) -> str:
    """``tcp/HOST:PORT`` (the locators the stack's link speaks); ``LinkError`` otherwise."""
    proto, _, addr = ep.partition("/")
    host, _, port = addr.rpartition(":")
    if proto != "tcp" or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise LinkError(
            f"--remote {ep!r}: not a Zenoh TCP locator; accepted: tcp/HOST:PORT, e.g. "
            "tcp/10.0.0.1:7447 (the address the supervisor listens on)"
        )
    return ep


def _config(zenoh, endpoint: str, timeout_ms: int):
    c = zenoh.Config()
    c.insert_json5("mode", '"client"')
    c.insert_json5("connect/endpoints", f'["{endpoint}"]')
    c.insert_json5("connect/timeout_ms", str(timeout_ms))
    c.insert_json5("connect/exit_on_failure", "true")
    c.insert_json5(
        "connect/retry", "{period_init_ms: 50, period_max_ms: 200, period_increase_factor: 2}"
    )
    c.insert_json5("scouting/multicast/enabled", "false")
    c.insert_json5("scouting/gossip/enabled", "false")
    return c


def run_config(cfg: RemoteConfig, run_id: str = "", watchdog_ms: int = 1000):
    """The :class:`~puma_rt.env.RunConfig` a law sees on a remote run: the run id, the knobs
    and the user's arguments; no scenario file and no iceoryx2 names (there are none here)."""
    from .env import RunConfig

    return RunConfig(
        run_id=run_id,
        scenario_path="",
        ipc_root="",
        ipc_prefix="",
        service_prefix="",
        node_name="",
        connect_timeout_ms=cfg.connect_timeout_ms,
        watchdog_ms=watchdog_ms,
        core=cfg.core,
        fifo_priority=cfg.fifo_priority,
        mlockall=cfg.mlockall,
        rest=list(cfg.rest or []),
    )


def _rt_all_threads(cfg: RemoteConfig, apply_rt) -> int:
    """The knobs on every thread of the process (Zenoh's included: the law runs on one of
    them), as ``rt::raise_all_threads`` does; the ``rt_granted`` bits."""
    bits = apply_rt(run_config(cfg))
    granted_fifo = bool(bits & (1 << 8))
    granted_core = bool(bits & (1 << 9))
    refused = 0
    for tid in (int(t) for t in os.listdir("/proc/self/task")):
        try:
            if cfg.core is not None and granted_core:
                os.sched_setaffinity(tid, {cfg.core})
            if cfg.fifo_priority is not None and granted_fifo:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(cfg.fifo_priority))
        except OSError:
            refused += 1
    if refused:
        sys.stderr.write(f"warning: {WHO}: {refused} thread(s) kept their scheduling\n")
    return bits


class RemoteRunner:
    """Joins the run at the other end of the link and answers its states until it ends."""

    def __init__(self, law, cfg: RemoteConfig):
        self.law = law
        self.cfg = cfg
        self.session = session_id()
        self.done = threading.Event()
        self.status = 0
        self.error: Optional[BaseException] = None
        self.hello: Optional[Hello] = None
        self.refused: Optional[str] = None
        self.joined = threading.Event()
        self.last_ns = 0
        self.tick: Optional[Tick] = None
        self.state: Optional[State] = None
        self.state_rx_ns = 0
        self.last_fault_seq = 0
        self.faults_applied = 0
        self.responder = None
        self.lock = threading.Lock()

    # The receive path (Zenoh's callback thread).
    def _on_sample(self, sample) -> None:
        try:
            with self.lock:
                self._on_frame(sample.payload.to_bytes())
        except BaseException as e:  # the law's exception ends the run, on the main thread
            self.error = e
            self.done.set()

    def _on_frame(self, data: bytes) -> None:
        f = parse(data)
        if f is None:
            return
        kind, _, payload = f
        self.last_ns = time.monotonic_ns()
        if self.hello is None:
            for_us = len(payload) >= 8 and struct.unpack_from("<Q", payload)[0] == self.session
            if kind == KIND_REFUSED and for_us:
                self.refused = payload[8:].decode(errors="replace")
                self.joined.set()
            elif kind == KIND_HELLO and for_us:
                try:
                    self.hello = decode_hello(payload)
                except ValueError as e:
                    self.refused = f"{e}"
                self.joined.set()
            return
        # Joined: ticks and faults are kept from the first frame on (the bridge sends each
        # once); states are answered once the law is set up.
        if kind == KIND_STOP:
            self.done.set()
        elif kind == KIND_TICK and len(payload) == ctypes.sizeof(Tick):
            t = Tick.from_buffer_copy(payload)
            if t.mode == TICK_SHUTDOWN:
                self.done.set()
            elif self.tick is None or t.seq >= self.tick.seq:
                self.tick = t
        elif kind == KIND_FAULT and len(payload) == ctypes.sizeof(ControllerFault):
            # Counted (the start-up waits for the count), never applied: the supervisor
            # refuses controller faults with an external controller.
            c = ControllerFault.from_buffer_copy(payload)
            if c.seq > self.last_fault_seq:
                self.last_fault_seq = c.seq
                self.faults_applied += 1
        elif kind == KIND_STATE and len(payload) == ctypes.sizeof(State):
            state = State.from_buffer_copy(payload)
            if self.state is None or state.seq >= self.state.seq:
                self.state, self.state_rx_ns = state, self.last_ns
                self._answer()

    def _answer(self) -> None:
        """Answer the newest state, if the law is set up and its tick is there."""
        tick, state = self.tick, self.state
        if tick is None or state is None or self.responder is None:
            return
        if self.responder.respond(tick, state, self.state_rx_ns, self.faults_applied):
            self.publisher.put(self.voltage_header + bytes(self.responder.out))

    def run(self) -> int:
        from .controller import _Responder, apply_rt

        cfg = self.cfg
        endpoint = check_endpoint(cfg.endpoint)
        try:
            import zenoh
        except ImportError:
            raise LinkError(
                f"{WHO}: --remote needs the zenoh module: python3 -m pip install "
                "eclipse-zenoh==1.10.0 (or ./python[remote])"
            ) from None
        try:
            session = zenoh.open(_config(zenoh, endpoint, cfg.connect_timeout_ms))
        except Exception as e:
            raise LinkError(
                f"{WHO}: link {endpoint}: connecting (nothing answered within the connect "
                f"timeout?): {e}"
            ) from None
        try:
            self.publisher = session.declare_publisher(
                UP,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.REAL_TIME,
                express=True,
            )
            self.voltage_header = HEADER.pack(KIND_VOLTAGE, ctypes.sizeof(Voltage), self.session)
            self.subscriber = session.declare_subscriber(DOWN, self._on_sample)
            hello = self._join(endpoint)
            law = self.law
            law.scenario = tomllib.loads(hello.scenario)
            law.argv = list(cfg.rest or [])
            law.config = run_config(cfg, hello.run_id, hello.watchdog_ms)
            law.setup(law.scenario)
            sys.stderr.write(f"{WHO}: joined run {hello.run_id} over {endpoint} (external)\n")
            if cfg.fifo_priority is None and get(law.scenario, "realtime.sched_fifo", False):
                # As `puma-controller --remote`: the scenario's controller priority when its
                # realtime section asks for SCHED_FIFO (the core only with --core: this host's
                # cores are its own).
                cfg.fifo_priority = int(get(law.scenario, "realtime.priority_controller", 80))
            rt_bits = _rt_all_threads(cfg, apply_rt)
            self.last_ns = time.monotonic_ns()
            # From here on the receive callback answers states; one that came during the
            # set-up is answered now (the bridge sends each state once).
            with self.lock:
                self.responder = _Responder(law, rt_bits)
                self._answer()
            watchdog_ns = max(hello.watchdog_ms, 1000) * 1_000_000
            while not self.done.wait(0.05):
                if time.monotonic_ns() - self.last_ns > watchdog_ns:
                    raise LinkError(
                        f"{WHO}: link {endpoint} lost: nothing from the supervisor for "
                        f"{watchdog_ns // 1_000_000} ms"
                    )
            if self.error is not None:
                raise self.error
            return 0
        finally:
            try:
                session.close()
            except Exception:
                pass

    def _join(self, endpoint: str) -> Hello:
        join = frame(KIND_JOIN, self.session, encode_join(self.session))
        deadline = time.monotonic() + self.cfg.connect_timeout_ms / 1000.0
        while time.monotonic() < deadline:
            self.publisher.put(join)
            if self.joined.wait(0.1):
                break
        if self.refused is not None:
            raise LinkError(f"{WHO}: link {endpoint}: refused by the supervisor: {self.refused}")
        if self.hello is None:
            raise LinkError(
                f"{WHO}: link {endpoint}: connected, but no hello from the supervisor within "
                f"{self.cfg.connect_timeout_ms} ms (is `puma-supervisor run --controller external "
                f"--controller-remote {endpoint}` running?)"
            )
        return self.hello
