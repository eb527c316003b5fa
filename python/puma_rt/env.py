"""Where a run is and how to join it: the environment the supervisor sets for
``--controller-cmd``, or ``--run-id ID --scenario FILE`` on the command line for a controller
started by hand (``puma-supervisor run --attach controller``), with the root, prefix and names
derived the way the Rust side derives them (``ipc_root.rs``, ``topology.rs``).
"""

from __future__ import annotations

import argparse
import os
import stat
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

#: The project's iceoryx2 file-name prefix (the uid and ``_`` follow).
PREFIX = "puma_"
#: The service namespace: services are ``puma/<run id>/<name>``.
NAMESPACE = "puma"
#: The role name of the controller process (its node is ``puma-controller/<run id>``).
ROLE = "puma-controller"
#: Longest root path accepted (iceoryx2 puts Unix sockets under it).
MAX_ROOT_LEN = 44

DEFAULT_CONNECT_TIMEOUT_MS = 10_000
DEFAULT_WATCHDOG_MS = 1000


class ConfigError(RuntimeError):
    """The environment or command line does not describe a usable run."""


@dataclass
class RunConfig:
    """Everything a controller needs to join run ``run_id``."""

    run_id: str
    scenario_path: str
    ipc_root: str
    ipc_prefix: str
    service_prefix: str
    node_name: str
    parent_pid: Optional[int] = None
    connect_timeout_ms: int = DEFAULT_CONNECT_TIMEOUT_MS
    watchdog_ms: int = DEFAULT_WATCHDOG_MS
    core: Optional[int] = None
    fifo_priority: Optional[int] = None
    mlockall: bool = False
    #: What of argv the package did not take (the user's own arguments).
    rest: list = field(default_factory=list)

    def service(self, suffix: str) -> str:
        """The full name of service ``suffix`` (``tick``, ``plant/wake``, ...)."""
        return f"{self.service_prefix}/{suffix}"


def root_candidate(env: Mapping[str, str] = os.environ, uid: Optional[int] = None) -> str:
    """The user's iceoryx2 root before it is checked: ``$PUMA_IPC_ROOT``, else
    ``$XDG_RUNTIME_DIR/puma-rt`` if that is an absolute directory of the user's, else
    ``puma-rt-<uid>`` in ``$TMPDIR`` (or ``/tmp``)."""
    uid = os.geteuid() if uid is None else uid
    explicit = env.get("PUMA_IPC_ROOT")
    if explicit:
        return explicit
    xdg = env.get("XDG_RUNTIME_DIR")
    if xdg and os.path.isabs(xdg):
        try:
            st = os.stat(xdg)
            if stat.S_ISDIR(st.st_mode) and st.st_uid == uid:
                return os.path.join(xdg, "puma-rt")
        except OSError:
            pass
    tmp = env.get("TMPDIR", "/tmp")
    return os.path.join(tmp, f"puma-rt-{uid}")


def prepare_root(path: str, uid: Optional[int] = None) -> str:
    """Check (and create, mode 0700, if missing) the root as ``ipc_root::prepare`` does; the
    returned path ends with ``/``."""
    uid = os.geteuid() if uid is None else uid
    fix = "or set PUMA_IPC_ROOT to a short absolute path of a directory of yours"
    if not os.path.isabs(path):
        raise ConfigError(f"iceoryx2 root {path}: is not an absolute path; {fix}")
    text = path if path.endswith("/") else path + "/"
    if len(text) > MAX_ROOT_LEN:
        raise ConfigError(
            f"iceoryx2 root {path}: is {len(text)} bytes long; at most {MAX_ROOT_LEN} fit; {fix}"
        )
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    except OSError as e:
        raise ConfigError(f"iceoryx2 root {path}: cannot be created: {e}; {fix}") from None
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise ConfigError(f"iceoryx2 root {path}: is a symbolic link; {fix}")
    if not stat.S_ISDIR(st.st_mode):
        raise ConfigError(f"iceoryx2 root {path}: exists and is not a directory; {fix}")
    if st.st_uid != uid:
        raise ConfigError(
            f"iceoryx2 root {path}: belongs to uid {st.st_uid}, not to you (uid {uid}); {fix}"
        )
    return text


def _int(env: Mapping[str, str], key: str, default: Optional[int]) -> Optional[int]:
    v = env.get(key)
    if v is None or v == "":
        return default
    try:
        return int(v)
    except ValueError:
        raise ConfigError(f"{key}={v!r} is not an integer") from None


def _parser() -> argparse.ArgumentParser:
    # No abbreviations (the user's own --run must not become --run-id), no -h of ours.
    p = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    p.add_argument("--run-id")
    p.add_argument("--scenario")
    p.add_argument("--parent-pid", type=int)
    p.add_argument("--connect-timeout-ms", type=int, default=DEFAULT_CONNECT_TIMEOUT_MS)
    p.add_argument("--watchdog-ms", type=int, default=DEFAULT_WATCHDOG_MS)
    p.add_argument("--core", type=int)
    p.add_argument("--fifo-priority", type=int)
    p.add_argument("--mlockall", action="store_true")
    # Printed by the supervisor for the Rust controller; meaningless here, so taken and dropped
    # (this controller always waits on its wake-up event, which works with either hand-off).
    p.add_argument("--handoff")
    return p


def from_environment(
    argv: Optional[Sequence[str]] = None, env: Mapping[str, str] = os.environ
) -> RunConfig:
    """The run to join: from the ``PUMA_*`` variables when ``PUMA_RUN_ID`` is set, else from
    ``--run-id ID --scenario FILE`` (and the other options of ``puma-controller``) in ``argv``
    (default ``sys.argv[1:]``); what is not ours is left in ``RunConfig.rest``."""
    import sys

    argv = list(sys.argv[1:] if argv is None else argv)
    run_id = env.get("PUMA_RUN_ID")
    if run_id:
        scenario = env.get("PUMA_SCENARIO")
        if not scenario:
            raise ConfigError("PUMA_RUN_ID is set but PUMA_SCENARIO is not")
        root = env.get("PUMA_IPC_ROOT") or root_candidate(env)
        if not root.endswith("/"):
            root += "/"
        mlock = env.get("PUMA_MLOCKALL", "")
        return RunConfig(
            run_id=run_id,
            scenario_path=scenario,
            ipc_root=root,
            ipc_prefix=env.get("PUMA_IPC_PREFIX") or f"{PREFIX}{os.geteuid()}_",
            service_prefix=env.get("PUMA_SERVICE_PREFIX") or f"{NAMESPACE}/{run_id}",
            node_name=env.get("PUMA_NODE_NAME") or f"{ROLE}/{run_id}",
            parent_pid=_int(env, "PUMA_PARENT_PID", None),
            connect_timeout_ms=_int(env, "PUMA_CONNECT_TIMEOUT_MS", DEFAULT_CONNECT_TIMEOUT_MS),
            watchdog_ms=_int(env, "PUMA_WATCHDOG_MS", DEFAULT_WATCHDOG_MS),
            core=_int(env, "PUMA_CORE", None),
            fifo_priority=_int(env, "PUMA_FIFO_PRIORITY", None),
            mlockall=mlock not in ("", "0", "false", "no", "off"),
            rest=argv,
        )
    args, rest = _parser().parse_known_args(argv)
    if not args.run_id or not args.scenario:
        raise ConfigError(
            "not started by puma-supervisor (PUMA_RUN_ID is not set): pass --run-id ID "
            "--scenario FILE, as `puma-supervisor run --attach controller` prints them"
        )
    return RunConfig(
        run_id=args.run_id,
        scenario_path=args.scenario,
        ipc_root=prepare_root(root_candidate(env)),
        ipc_prefix=f"{PREFIX}{os.geteuid()}_",
        service_prefix=f"{NAMESPACE}/{args.run_id}",
        node_name=f"{ROLE}/{args.run_id}",
        parent_pid=args.parent_pid,
        connect_timeout_ms=args.connect_timeout_ms,
        watchdog_ms=args.watchdog_ms,
        core=args.core,
        fifo_priority=args.fifo_priority,
        mlockall=args.mlockall,
        rest=rest,
    )
