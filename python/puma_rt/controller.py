"""A control law written in Python, run as the controller process of a puma-rt run.

Subclass :class:`Controller`, write ``on_state(self, state, reference)`` returning six
voltages, and call ``run()``: it joins the run the supervisor describes (the ``PUMA_*``
environment of ``--controller-cmd``, or ``--run-id``/``--scenario`` for a controller started by
hand against ``puma-supervisor run --attach controller``) and does what the built-in
``puma-controller`` process does around its law (``controller/src/process.rs``,
``shared/runtime/src/node.rs``): wait for the wake-up, drain fault commands, ticks and states,
answer state ``k`` with voltage ``k``, wake the plant (and, in lock-step, the supervisor).
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
import threading
import time
from typing import Optional, Sequence

from . import env as _env
from .messages import (
    CONTROLLER_EXTERNAL,
    N_JOINTS,
    TICK_FLAG_CARTESIAN,
    TICK_FLAG_LOCKSTEP,
    TICK_HELLO,
    TICK_RUN,
    TICK_SHUTDOWN,
    ControllerFault,
    State,
    Tick,
    Voltage,
)
from .scenario import load_scenario

#: What the process calls itself in its messages.
WHO = "puma-controller"

#: Buffer of the real-time subscribers (``topology::RT_BUFFER``).
RT_BUFFER = 8
#: Buffer of the fault-command subscriber (``topology::MAX_BUFFER``).
MAX_BUFFER = 1024
#: A lost wake-up costs at most this long (``node::LOST_WAKEUP_CHECK``), ms.
LOST_WAKEUP_CHECK_MS = 20
#: After this many failed waits in a row the process stops (``node::MAX_FAILED_WAITS``).
MAX_FAILED_WAITS = 1000
#: How often the watchdog looks, s.
WATCHDOG_PERIOD_S = 0.01

_ZEROS = (0.0,) * N_JOINTS
_now_ns = time.clock_gettime_ns
_MONO = time.CLOCK_MONOTONIC


def monotonic_ns() -> int:
    """CLOCK_MONOTONIC, ns (the clock of every timestamp of a run)."""
    return _now_ns(_MONO)


class StateView:
    """State ``seq`` as the law sees it: ``q`` and ``qd`` are fresh lists of six floats;
    ``raw`` is the whole :class:`~puma_rt.messages.State` sample (a copy, yours to keep)."""

    __slots__ = ("seq", "q", "qd", "t_received_ns", "raw")

    def __init__(self, seq, q, qd, t_received_ns, raw):
        self.seq = seq
        self.q = q
        self.qd = qd
        self.t_received_ns = t_received_ns
        self.raw = raw

    def __repr__(self):
        return f"StateView(seq={self.seq}, q={self.q}, qd={self.qd})"


class Reference:
    """The reference of tick ``seq`` at simulated time ``t`` (s): ``q``, ``qd``, ``qdd`` (six
    floats each) and ``x``, the desired wrist centre (three floats) for a Cartesian reference,
    else ``None``. ``raw`` is the :class:`~puma_rt.messages.Tick` (a copy)."""

    __slots__ = ("seq", "t", "q", "qd", "qdd", "x", "raw")

    def __init__(self, seq, t, q, qd, qdd, x, raw):
        self.seq = seq
        self.t = t
        self.q = q
        self.qd = qd
        self.qdd = qdd
        self.x = x
        self.raw = raw

    def __repr__(self):
        return f"Reference(seq={self.seq}, t={self.t}, q={self.q})"


class Command:
    """What ``on_state`` may return instead of the plain six voltages: the voltages and the
    law's internals, logged with them (each a sequence of six floats, zeros when ``None``)."""

    __slots__ = ("v", "sigma", "u_eq", "corrective", "weight_norm")

    def __init__(self, v, sigma=None, u_eq=None, corrective=None, weight_norm=0.0):
        self.v = v
        self.sigma = sigma
        self.u_eq = u_eq
        self.corrective = corrective
        self.weight_norm = weight_norm


class Controller:
    """Base class of a Python control law. Override :meth:`on_state` (and optionally
    :meth:`setup`), then call :meth:`run`.

    Attributes set by :meth:`run` before :meth:`setup`: ``config`` (the
    :class:`~puma_rt.env.RunConfig`), ``scenario`` (the parsed scenario TOML) and ``argv`` (the
    command-line arguments the package did not take)."""

    config: Optional[_env.RunConfig] = None
    scenario: Optional[dict] = None
    argv: list = []

    def setup(self, scenario: dict) -> None:
        """Called once, with the parsed scenario, before the controller joins the run."""

    def on_state(self, state: StateView, reference: Reference):
        """Voltage ``k`` from state ``k`` and reference ``k``: a sequence of six floats (V),
        or a :class:`Command`. Called once per tick, in increasing ``seq``, also for the
        start-up tick 0 (mode Hello); an exception ends the process (status 1)."""
        raise NotImplementedError("override Controller.on_state")

    def sent_stamp(self, seq: int, now_ns: int) -> int:
        """The send stamp (``t_sent_ns``, CLOCK_MONOTONIC ns) the voltage of tick ``seq`` carries:
        ``now_ns`` unless overridden. It is a reported figure only: whether the voltage was in
        time is decided by the stack on its own clocks, so a wrong stamp (a law that writes 0
        on its late ticks, say) changes no verdict."""
        return now_ns

    def run(self, argv: Optional[Sequence[str]] = None) -> int:
        """Join the run and control it until its shutdown tick; returns 0 then. Exits with
        status 3 when the supervisor is gone or stops ticking (the watchdog), with status 1
        and a message when the run cannot be joined; an exception of the law propagates.

        With ``--remote ENDPOINT`` in ``argv`` (default ``sys.argv[1:]``) the run is on
        another host: the controller connects over Zenoh to ``puma-supervisor run
        --controller external --controller-remote ENDPOINT`` there (:mod:`puma_rt.remote`;
        needs ``eclipse-zenoh``), and exits with status 1 and a message naming the link when
        it is refused, gets no hello within ``--connect-timeout-ms``, or the link goes
        silent for the run's watchdog time."""
        from . import remote as _remote

        remote = _remote.remote_argv(argv)
        if remote is not None:
            try:
                return _remote.RemoteRunner(self, remote).run()
            except _remote.LinkError as e:
                raise SystemExit(str(e)) from None
        try:
            cfg = _env.from_environment(argv)
        except _env.ConfigError as e:
            raise SystemExit(f"{WHO}: {e}") from None
        return _Runner(self, cfg).run()


# --------------------------------------------------------------------------------------------
# The process around the law.


def _hint(detail: str) -> str:
    """The likely cause of iceoryx2 error ``detail`` (``topology::hint``)."""
    if "ExceedsMax" in detail or "DoesNotSupportRequestedAmountOf" in detail:
        return (
            "the service admits only the processes of its run, and they are all there: "
            "another controller is already connected to this run"
        )
    if "InsufficientPermissions" in detail:
        return "a file of the run is not yours: check PUMA_IPC_ROOT and /dev/shm"
    if "Incompatible" in detail or "VersionMismatch" in detail or "InvalidTypeDefinition" in detail:
        return (
            "the service does not match what this package expects: a different iceoryx2 "
            "version (the package needs iceoryx2==0.10.0) or changed message types "
            "(compare `python3 -m puma_rt.layout` with shared/runtime/src/messages.rs)"
        )
    if "DoesNotExist" in detail:
        return (
            "nothing created it: the supervisor of this run id is not running (or has "
            "ended), or it runs with another iceoryx2 root; check the run id it printed"
        )
    return ""


class _OpenFailed(RuntimeError):
    pass


def _fail(what: str, e: BaseException) -> _OpenFailed:
    detail = str(e) or type(e).__name__
    h = _hint(f"{type(e).__name__} {detail}")
    return _OpenFailed(f"{WHO}: iceoryx2: {what}: {detail}" + (f" ({h})" if h else ""))


def _retry(timeout_ms: int, f):
    """Call ``f`` until it succeeds or ``timeout_ms`` passes (1 ms back-off doubling up to
    50 ms, ``topology::retry``); then raise its last error."""
    start = time.monotonic()
    wait = 0.001
    while True:
        try:
            return f()
        except Exception:
            if (time.monotonic() - start) * 1000.0 >= timeout_ms:
                raise
            time.sleep(wait)
            wait = min(wait * 2, 0.05)


def _warn(msg: str) -> None:
    sys.stderr.write(f"warning: {WHO}: {msg}\n")
    sys.stderr.flush()


def apply_rt(cfg: _env.RunConfig) -> int:
    """Apply the real-time knobs of ``cfg`` to the calling thread (core, then SCHED_FIFO, then
    mlockall, as the Rust processes do). A refused knob prints a ``warning:`` line. Returns the
    ``rt_granted`` bits (``RtGranted::to_bits``: bit i asked, bit 8+i granted; i = 0
    SCHED_FIFO, 1 affinity, 2 mlockall)."""
    bits = 0

    def mark(i: int, ok: bool) -> None:
        nonlocal bits
        bits |= 1 << i
        if ok:
            bits |= 1 << (8 + i)

    if cfg.core is not None:
        ok = True
        try:
            avail = ",".join(str(c) for c in sorted(os.sched_getaffinity(0)))
        except OSError:
            avail = "?"
        try:
            os.sched_setaffinity(0, {cfg.core})
        except (OSError, ValueError, OverflowError) as e:
            ok = False
            _warn(
                f"pinning to core {cfg.core} refused ({e}; cores available: {avail}); "
                "continuing unpinned"
            )
        mark(1, ok)
    if cfg.fifo_priority is not None:
        ok = True
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(cfg.fifo_priority))
        except (OSError, ValueError, OverflowError) as e:
            ok = False
            _warn(
                f"SCHED_FIFO priority {cfg.fifo_priority} refused ({e}); grant CAP_SYS_NICE "
                "or an rtprio limit (ulimit -r) to use it; continuing with SCHED_OTHER"
            )
        mark(0, ok)
    if cfg.mlockall:
        libc = ctypes.CDLL(None, use_errno=True)
        mcl_current, mcl_future = 1, 2
        ok = libc.mlockall(mcl_current | mcl_future) == 0
        if not ok:
            err = ctypes.get_errno()
            _warn(
                f"mlockall refused ({os.strerror(err)}); raise RLIMIT_MEMLOCK (ulimit -l) or "
                "grant CAP_IPC_LOCK; continuing with pageable memory"
            )
        mark(2, ok)
    return bits


class _Watchdog:
    """Exits the process (status 3) when ``parent`` is no longer its parent or, once fed,
    when no feed came for ``timeout_ms`` (``child::Watchdog``)."""

    def __init__(self, parent: Optional[int], timeout_ms: int):
        self.last_ns = 0  # 0: not armed yet
        self._parent = parent
        self._timeout_ns = int(timeout_ms) * 1_000_000
        t = threading.Thread(target=self._loop, name="watchdog", daemon=True)
        t.start()

    def _loop(self) -> None:
        parent = self._parent
        while True:
            time.sleep(WATCHDOG_PERIOD_S)
            if parent is not None and os.getppid() != parent:
                sys.stderr.write(f"{WHO}: the supervisor (pid {parent}) is gone; exiting\n")
                sys.stderr.flush()
                os._exit(3)
            last = self.last_ns
            if last:
                idle = monotonic_ns() - last
                if idle > self._timeout_ns:
                    sys.stderr.write(
                        f"{WHO}: no tick for {idle // 1_000_000} ms; the supervisor hangs; "
                        "exiting\n"
                    )
                    sys.stderr.flush()
                    os._exit(3)


class _Runner:
    def __init__(self, law: Controller, cfg: _env.RunConfig):
        self.law = law
        self.cfg = cfg

    def run(self) -> int:
        cfg = self.cfg
        if cfg.parent_pid is not None and cfg.parent_pid != os.getppid():
            # The supervisor died before we started (or this is not its child).
            sys.stderr.write(f"{WHO}: the supervisor (pid {cfg.parent_pid}) is gone; exiting\n")
            raise SystemExit(3)
        import iceoryx2 as iox

        iox.set_log_level_from_env_or(iox.LogLevel.Fatal)
        try:
            scenario = load_scenario(cfg.scenario_path)
        except (OSError, ValueError) as e:  # tomllib.TOMLDecodeError is a ValueError
            raise SystemExit(f"{WHO}: scenario {cfg.scenario_path}: {e}") from None
        law = self.law
        law.config = cfg
        law.scenario = scenario
        law.argv = list(cfg.rest)
        law.setup(scenario)
        # Born before the knobs: an ordinary thread, off the control core.
        self.watchdog = _Watchdog(cfg.parent_pid, cfg.watchdog_ms)
        try:
            ports = self._open(iox)
        except _OpenFailed as e:
            raise SystemExit(str(e)) from None
        self.rt_bits = apply_rt(cfg)
        return self._loop(iox, *ports)

    def _open(self, iox):
        cfg = self.cfg
        c = iox.config.default()
        g = c.global_cfg
        g.root_path = iox.Path.new(cfg.ipc_root)
        g.prefix = iox.FileName.new(cfg.ipc_prefix)
        # Dead nodes are the supervisor's to clean, never a side effect of ours.
        g.node.cleanup_dead_nodes_on_creation = False
        g.node.cleanup_dead_nodes_on_destruction = False
        g.service.cleanup_dead_nodes_on_open = False
        try:
            node = (
                iox.NodeBuilder.new()
                .name(iox.NodeName.new(cfg.node_name))
                .config(c)
                .signal_handling_mode(iox.SignalHandlingMode.Disabled)
                .create(iox.ServiceType.Ipc)
            )
        except Exception as e:
            raise _fail(
                f"creating node {cfg.node_name} (iceoryx2 root {cfg.ipc_root})", e
            ) from None
        self.node = node
        timeout = cfg.connect_timeout_ms

        def pubsub(suffix, payload, writers, readers, nodes):
            name = cfg.service(suffix)

            def open_():
                return (
                    node.service_builder(iox.ServiceName.new(name))
                    .publish_subscribe(payload)
                    .max_publishers(writers)
                    .max_subscribers(readers)
                    .max_nodes(nodes)
                    .history_size(1)
                    .subscriber_max_buffer_size(MAX_BUFFER)
                    .subscriber_max_borrowed_samples(2)
                    .enable_safe_overflow(True)
                    .open()
                )

            try:
                return _retry(timeout, open_)
            except Exception as e:
                raise _fail(f"opening service {name}", e) from None

        def event(suffix):
            name = cfg.service(suffix)

            def open_():
                return (
                    node.service_builder(iox.ServiceName.new(name))
                    .event()
                    .max_notifiers(2)
                    .max_listeners(1)
                    .max_nodes(3)
                    .event_id_max_value(1)
                    .open()
                )

            try:
                return _retry(timeout, open_)
            except Exception as e:
                raise _fail(f"opening service {name}", e) from None

        def port(what, f):
            try:
                return f()
            except Exception as e:
                raise _fail(what, e) from None

        tick_svc = pubsub("tick", Tick, 1, 2, 3)
        state_svc = pubsub("state", State, 1, 2, 3)
        fault_svc = pubsub("controller-fault", ControllerFault, 1, 1, 2)
        ticks = port(
            "creating a subscriber",
            lambda: tick_svc.subscriber_builder().buffer_size(RT_BUFFER).create(),
        )
        states = port(
            "creating a subscriber",
            lambda: state_svc.subscriber_builder().buffer_size(RT_BUFFER).create(),
        )
        faults = port(
            "creating a subscriber",
            lambda: fault_svc.subscriber_builder().buffer_size(MAX_BUFFER).create(),
        )
        voltage_svc = pubsub("voltage", Voltage, 1, 2, 3)
        publisher = port("creating a publisher", lambda: voltage_svc.publisher_builder().create())
        own = event("controller/wake")
        listener = port(
            "creating the wake-up listener", lambda: own.listener_builder().create()
        )
        plant = event("plant/wake")
        wake_plant = port(
            "creating a wake-up notifier", lambda: plant.notifier_builder().create()
        )
        sup = event("supervisor/wake")
        wake_supervisor = port(
            "creating a wake-up notifier", lambda: sup.notifier_builder().create()
        )
        # Keep the services alive as long as the ports.
        self._services = (tick_svc, state_svc, fault_svc, voltage_svc, own, plant, sup)
        return ticks, states, faults, publisher, listener, wake_plant, wake_supervisor

    def _loop(self, iox, ticks, states, faults, publisher, listener, wake_plant, wake_sup) -> int:
        # Everything the tick path touches is a local: this runs every millisecond.
        watchdog = self.watchdog
        memmove = ctypes.memmove
        now_ns = _now_ns
        mono = _MONO
        ReceiveError = iox.ReceiveError
        ListenerWaitError = iox.ListenerWaitError
        wait_timeout = iox.Duration.from_millis(LOST_WAKEUP_CHECK_MS)

        tick = None  # the newest tick (a copy of the sample)
        state = None  # the newest state (a copy), received at state_rx_ns
        state_rx_ns = 0
        last_fault_seq = 0
        faults_applied = 0
        failed_waits = 0
        tick_view = Tick.from_address
        tick_copy = Tick.from_buffer_copy
        state_view = State.from_address
        state_copy = State.from_buffer_copy
        fault_view = ControllerFault.from_address

        responder = _Responder(self.law, self.rt_bits)
        respond = responder.respond
        out_addr = ctypes.addressof(responder.out)
        out_size = ctypes.sizeof(responder.out)
        # The bindings' loan_uninit() and assume_init() wrap these with type checks of their
        # own (get_origin on every call); the payload type is fixed here, so the raw methods
        # are called when this iceoryx2 has them (saves ~0.5 us a tick).
        loan = getattr(publisher, "__loan_uninit", None) or publisher.loan_uninit
        assume_init = getattr(iox.SampleMutUninit, "__assume_init", None) or (
            iox.SampleMutUninit.assume_init
        )

        def has_samples(sub) -> bool:
            try:
                return sub.has_samples()
            except Exception:
                return False

        while True:
            # Woken by the plant (state k) or the supervisor (tick k); a lost wake-up costs
            # LOST_WAKEUP_CHECK_MS.
            try:
                woke = listener.timed_wait(wait_timeout)
            except ListenerWaitError as e:
                failed_waits += 1
                if failed_waits >= MAX_FAILED_WAITS:
                    raise RuntimeError(
                        f"{WHO}: waiting for the wake-up event failed {failed_waits} times "
                        f"in a row (last: {e!r}); stopping"
                    ) from None
                continue
            failed_waits = 0
            if not woke and not (has_samples(states) or has_samples(ticks)):
                continue

            # Fault commands: counted (the supervisor's start-up waits for the count), never
            # applied: the supervisor refuses controller faults with an external controller.
            while True:
                try:
                    s = faults.receive()
                except ReceiveError:
                    break
                if s is None:
                    break
                fseq = fault_view(s.payload_ptr).seq
                s.delete()
                if fseq > last_fault_seq:
                    last_fault_seq = fseq
                    faults_applied += 1
            # The newest tick.
            while True:
                try:
                    s = ticks.receive()
                except ReceiveError:
                    break
                if s is None:
                    break
                t = tick_copy(tick_view(s.payload_ptr))
                s.delete()
                if tick is None or t.seq >= tick.seq:
                    tick = t
            now = now_ns(mono)
            # The newest state, with when it came.
            while True:
                try:
                    s = states.receive()
                except ReceiveError:
                    break
                if s is None:
                    break
                st = state_copy(state_view(s.payload_ptr))
                s.delete()
                if state is None or st.seq >= state.seq:
                    state = st
                    state_rx_ns = now
            if tick is None:
                continue
            watchdog.last_ns = now
            mode = tick.mode
            if mode == TICK_SHUTDOWN:
                return 0
            if state is None or not respond(tick, state, state_rx_ns, faults_applied):
                continue
            # A failed send or wake-up (the plant died) is the supervisor's to handle.
            try:
                u = loan()
                memmove(u.payload_ptr, out_addr, out_size)
                assume_init(u).send()
            except Exception:
                pass
            try:
                wake_plant.notify()
            except Exception:
                pass
            if tick.flags & TICK_FLAG_LOCKSTEP:
                try:
                    wake_sup.notify()
                except Exception:
                    pass


class _Responder:
    """The law around one tick, the same on iceoryx2 and over a link: the voltage of tick
    ``k`` (in :attr:`out`) from state ``k`` and the reference of tick ``k``, the same command
    again for a repeated tick (start-up), nothing in a safe stop, for a stale or non-finite
    state, or for a tick older than the last one answered."""

    __slots__ = ("out", "handled", "extras", "on_state", "stamp")

    def __init__(self, law: Controller, rt_bits: int):
        self.out = Voltage()
        self.out.controller = CONTROLLER_EXTERNAL
        self.out.rt_granted = rt_bits
        self.handled = -1  # the newest tick whose law ran (-1: none)
        self.extras = False  # the last command carried sigma/u_eq/corrective
        self.on_state = law.on_state
        # The stamp hook costs a call only when a law overrides it.
        self.stamp = law.sent_stamp if type(law).sent_stamp is not Controller.sent_stamp else None

    def respond(self, tick: Tick, state: State, state_rx_ns: int, faults_applied: int) -> bool:
        """Fill :attr:`out` for ``tick``; whether there is a voltage to send."""
        mode = tick.mode
        if mode != TICK_RUN and mode != TICK_HELLO:
            # Safe stop (or an unknown mode): send nothing.
            return False
        out = self.out
        seq = tick.seq
        handled = self.handled
        if seq < handled:
            return False
        if seq != handled:
            if state.seq != seq:
                return False  # stale state
            q = state.q[:]
            qd = state.qd[:]
            isfinite = math.isfinite
            if not (all(map(isfinite, q)) and all(map(isfinite, qd))):
                return False
            flags = tick.flags
            sv = StateView(seq, q, qd, state_rx_ns, state)
            ref = Reference(
                seq,
                tick.sim_time_ns * 1e-9,
                tick.q_d[:],
                tick.qd_d[:],
                tick.qdd_d[:],
                tick.x_d[:] if flags & TICK_FLAG_CARTESIAN else None,
                tick,
            )
            t0 = _now_ns(_MONO)
            cmd = self.on_state(sv, ref)
            t1 = _now_ns(_MONO)
            out.seq = seq
            out.t_state_received_ns = state_rx_ns
            out.compute_ns = t1 - t0
            if type(cmd) is Command:
                _set6(out.v, cmd.v, "v")
                _set6(out.sigma, cmd.sigma, "sigma")
                _set6(out.u_eq, cmd.u_eq, "u_eq")
                _set6(out.corrective, cmd.corrective, "corrective")
                out.weight_norm = float(cmd.weight_norm or 0.0)
                self.extras = True
            else:
                try:
                    out.v[:] = cmd
                except (TypeError, ValueError):
                    _set6(out.v, cmd, "v")
                if self.extras:
                    out.sigma[:] = _ZEROS
                    out.u_eq[:] = _ZEROS
                    out.corrective[:] = _ZEROS
                    out.weight_norm = 0.0
                    self.extras = False
            self.handled = seq
        # A new command, or the same one again for a repeated tick (start-up).
        out.faults_applied = faults_applied
        now = _now_ns(_MONO)
        out.t_sent_ns = now if self.stamp is None else self.stamp(self.handled, now)
        return True


def _set6(dst, values, name: str) -> None:
    """Write six floats into ctypes array ``dst`` (zeros for ``None``), with a clear error."""
    if values is None:
        dst[:] = _ZEROS
        return
    try:
        vals = [float(x) for x in values]
    except TypeError:
        raise TypeError(
            f"on_state must return {N_JOINTS} voltages (or a puma_rt.Command); "
            f"{name} is {type(values).__name__}"
        ) from None
    if len(vals) != N_JOINTS:
        raise ValueError(f"on_state: {name} has {len(vals)} values, not {N_JOINTS}")
    dst[:] = vals
