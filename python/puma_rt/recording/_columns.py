"""The messages of each topic as NumPy columns, named after the messages' JSON fields
(``recording/src/schemas.rs``, ``recording/schemas/``).

Every table has ``log_time`` and ``publish_time`` (int64 ns), ``time`` (the log time in s:
simulated time) and ``tick`` (``log_time // dt``). The other columns, per topic:

- ``/joint_states``: ``position`` (q, rad), ``velocity`` (qd, rad/s), ``effort`` (motor
  torque), each ``(n, 6)``;
- ``/joint_states/desired``: ``position`` (q_d), ``velocity`` (qd_d), ``acceleration``
  (qdd_d), each ``(n, 6)``;
- ``/control``: ``seq``, ``controller``, ``voltage_received``, ``v_cmd`` (NaN where the
  command was not finite), ``v_applied``, ``saturated``, ``sigma``, ``u_eq``, ``corrective``
  (``(n, 6)``), ``weight_norm``, ``tick_mode``, ``applied_voltage_seq`` (-1: none),
  ``state_flags``;
- ``/tracking``: ``seq``, ``e``, ``ed`` (``(n, 6)``), ``x_d``, ``x`` (``(n, 3)``, m) and
  ``distance_mm`` (NaN for a joint-space reference);
- ``/plant/disturbance``: ``seq``, ``d`` (``(n, 6)``);
- ``/timing``: ``seq``, the latencies in µs (``wake_latency_us``, ``release_error_us``,
  ``state_latency_us``, ``loop_latency_us``, ``plant_compute_us``,
  ``controller_compute_us``, and the hops ``hops_us.release_to_plant`` ... ``hops_us.
  voltage_to_plant``; NaN where a row has none), ``miss``, ``skipped_ticks``,
  ``recording_gap_ticks``, ``unanswered_ticks`` (-1 where absent), ``miss_undecided``,
  ``state_lost``, ``voltage_lost``, ``answered``, ``counted``, ``clocked``;
- ``/voltage``: ``seq``, ``controller``, ``withheld``, ``v``, ``sigma``, ``u_eq``,
  ``corrective`` (``(n, 6)``, NaN where not finite), ``weight_norm``, ``compute_us``;
- ``/log``: ``level``, ``message``, ``name``;
- any other topic (``/tf``): ``message``, the decoded JSON objects.
"""

from __future__ import annotations

import json
import math
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

NAN = math.nan
N = 6

_DECODER = json.JSONDecoder()


def decode_json(data: bytes):
    """A message's JSON (UTF-8, as the writer writes it): ``json.loads`` without its encoding
    detection."""
    return _DECODER.decode(data.decode("utf-8"))


def _num(x) -> float:
    return NAN if x is None else x


def _nums(xs, n: int) -> List[float]:
    if xs is None:
        return [NAN] * n
    return [NAN if v is None else v for v in xs]


def _int(x, absent: int = -1) -> int:
    return absent if x is None else int(x)


def _flag(x) -> bool:
    return bool(x) if x is not None else False


def _joints(key: str):
    return lambda d: [_num(j.get(key)) for j in d["joints"]]


# (column, dtype, width or None, getter)
Spec = List[Tuple[str, object, Optional[int], Callable[[dict], object]]]

_HOPS = ("release_to_plant", "plant_step", "state_to_controller", "controller_step", "voltage_to_plant")
_TIMING_FLOATS = (
    "wake_latency_us",
    "release_error_us",
    "state_latency_us",
    "loop_latency_us",
    "plant_compute_us",
    "controller_compute_us",
)
_TIMING_FLAGS = ("miss_undecided", "state_lost", "voltage_lost", "answered", "counted", "clocked")


def _hop(name: str):
    return lambda d: _num((d.get("hops_us") or {}).get(name))


SPECS: Dict[str, Spec] = {
    "/joint_states": [
        ("position", float, N, _joints("position")),
        ("velocity", float, N, _joints("velocity")),
        ("effort", float, N, _joints("effort")),
    ],
    "/joint_states/desired": [
        ("position", float, N, _joints("position")),
        ("velocity", float, N, _joints("velocity")),
        ("acceleration", float, N, _joints("acceleration")),
    ],
    "/control": [
        ("seq", np.int64, None, lambda d: d["seq"]),
        ("controller", object, None, lambda d: d["controller"]),
        ("voltage_received", bool, None, lambda d: d["voltage_received"]),
        ("v_cmd", float, N, lambda d: _nums(d["v_cmd"], N)),
        ("v_applied", float, N, lambda d: d["v_applied"]),
        ("saturated", bool, N, lambda d: d["saturated"]),
        ("sigma", float, N, lambda d: _nums(d["sigma"], N)),
        ("u_eq", float, N, lambda d: _nums(d["u_eq"], N)),
        ("corrective", float, N, lambda d: _nums(d["corrective"], N)),
        ("weight_norm", float, None, lambda d: _num(d["weight_norm"])),
        ("tick_mode", object, None, lambda d: d.get("tick_mode")),
        ("applied_voltage_seq", np.int64, None, lambda d: _int(d.get("applied_voltage_seq"))),
        ("state_flags", np.int64, None, lambda d: _int(d.get("state_flags"), 0)),
    ],
    "/tracking": [
        ("seq", np.int64, None, lambda d: d["seq"]),
        ("e", float, N, lambda d: d["e"]),
        ("ed", float, N, lambda d: d["ed"]),
        ("x_d", float, 3, lambda d: _nums(d.get("x_d"), 3)),
        ("x", float, 3, lambda d: _nums(d.get("x"), 3)),
        ("distance_mm", float, None, lambda d: _num(d.get("distance_mm"))),
    ],
    "/plant/disturbance": [
        ("seq", np.int64, None, lambda d: d["seq"]),
        ("d", float, N, lambda d: d["d"]),
    ],
    "/timing": (
        [("seq", np.int64, None, lambda d: d["seq"])]
        + [(k, float, None, (lambda k: lambda d: _num(d.get(k)))(k)) for k in _TIMING_FLOATS]
        + [("hops_us." + h, float, None, _hop(h)) for h in _HOPS]
        + [
            ("miss", bool, None, lambda d: d["miss"]),
            ("skipped_ticks", np.int64, None, lambda d: d["skipped_ticks"]),
            ("recording_gap_ticks", np.int64, None, lambda d: _int(d.get("recording_gap_ticks"))),
            ("unanswered_ticks", np.int64, None, lambda d: _int(d.get("unanswered_ticks"))),
        ]
        + [(k, bool, None, (lambda k: lambda d: _flag(d.get(k)))(k)) for k in _TIMING_FLAGS]
    ),
    "/voltage": [
        ("seq", np.int64, None, lambda d: d["seq"]),
        ("controller", object, None, lambda d: d["controller"]),
        ("withheld", bool, None, lambda d: d["withheld"]),
        ("v", float, N, lambda d: _nums(d["v"], N)),
        ("sigma", float, N, lambda d: _nums(d["sigma"], N)),
        ("u_eq", float, N, lambda d: _nums(d["u_eq"], N)),
        ("corrective", float, N, lambda d: _nums(d["corrective"], N)),
        ("weight_norm", float, None, lambda d: _num(d["weight_norm"])),
        ("compute_us", float, None, lambda d: _num(d["compute_us"])),
    ],
    "/log": [
        ("level", np.int64, None, lambda d: d["level"]),
        ("message", object, None, lambda d: d["message"]),
        ("name", object, None, lambda d: d.get("name", "")),
    ],
}

#: The columns of a topic this module has no spec for.
GENERIC: Spec = [("message", object, None, lambda d: d)]


class Table:
    """The messages of one topic (or of one window of it) as columns: ``table["e"]``,
    ``table.e``; ``len(table)`` is the number of messages, ``table.columns`` the names."""

    def __init__(self, topic: str, columns: Dict[str, np.ndarray]):
        self.topic = topic
        self._columns = columns

    @property
    def columns(self) -> List[str]:
        return list(self._columns)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._columns[name]

    def __contains__(self, name: str) -> bool:
        return name in self._columns

    def __getattr__(self, name: str) -> np.ndarray:
        try:
            return self.__dict__["_columns"][name]
        except KeyError:
            raise AttributeError(f"{self.__dict__.get('topic')!r} has no column {name!r}") from None

    def __len__(self) -> int:
        return len(self._columns["log_time"])

    def items(self):
        return self._columns.items()

    def __repr__(self) -> str:
        return f"Table({self.topic!r}, {len(self)} messages, columns {self.columns})"


class TableBuilder:
    """Collects one topic's messages, row by row, into a :class:`Table`."""

    def __init__(self, topic: str, dt_ns: int):
        self.topic = topic
        self.dt_ns = dt_ns
        self.spec = SPECS.get(topic, GENERIC)
        self.clear()

    def clear(self):
        self.log_time: List[int] = []
        self.publish_time: List[int] = []
        self.values: List[list] = [[] for _ in self.spec]

    def add(self, log_time: int, publish_time: int, data: bytes):
        d = decode_json(data)
        try:
            row = [get(d) for _, _, _, get in self.spec]
        except (KeyError, TypeError) as e:
            raise ValueError(
                f"a {self.topic} message at log time {log_time} ns does not have the expected "
                f"fields: {e!r}"
            ) from None
        self.log_time.append(log_time)
        self.publish_time.append(publish_time)
        for column, v in zip(self.values, row):
            column.append(v)

    def __len__(self) -> int:
        return len(self.log_time)

    def table(self, order_by_time: bool = True) -> Table:
        log_time = np.array(self.log_time, dtype=np.int64)
        cols: Dict[str, np.ndarray] = {
            "log_time": log_time,
            "publish_time": np.array(self.publish_time, dtype=np.int64),
            "time": log_time / 1e9,
            "tick": log_time // self.dt_ns if self.dt_ns > 0 else np.zeros_like(log_time),
        }
        for (name, dtype, width, _), values in zip(self.spec, self.values):
            if dtype is object:
                a = np.empty(len(values), dtype=object)
                a[:] = values
            else:
                a = np.array(values, dtype=dtype)
                if width is not None:
                    a = a.reshape(len(values), width)
            cols[name] = a
        if order_by_time and len(log_time) > 1 and np.any(np.diff(log_time) < 0):
            order = np.argsort(log_time, kind="stable")
            cols = {k: v[order] for k, v in cols.items()}
        return Table(self.topic, cols)
