"""Reading a puma-rt recording (``run.mcap``) from Python, on the official ``mcap`` reader.

    import puma_rt.recording as pr

    rec = pr.open("runs/<id>/run.mcap")
    rec.scenario, rec.controller, rec.mode, rec.seed, rec.build_id   # the run metadata
    t = rec.topic("/tracking")              # one topic, whole: NumPy columns
    t.time, t.e                             # (n,), (n, 6): e = q_d - q, rad
    for w in rec.windows(seconds=10):       # the file in 10 s windows, in flat memory
        w["/control"].sigma                 # (rows, 6)
    rec.summary()                           # review.json's figures, recomputed

- :func:`open` reads the metadata records and the channels only (from the summary section of
  a finished file; a killed run's file is scanned, decompressing only the chunk that has the channels).
- :meth:`Recording.topic` loads one topic (optionally a time range: chunks outside it are
  not decompressed); :meth:`Recording.windows` streams one or more topics by windows of
  simulated time, holding one window at a time. The columns of each topic are listed in
  :mod:`puma_rt.recording._columns` (they follow the messages' JSON field names).
- :meth:`Recording.summary` is what ``puma-supervisor review run.mcap`` writes to
  ``review.json`` (the ``summary.json`` figures: tracking, control, chattering; the timing of
  ``/timing``; the recording's gaps), computed in one streaming pass with the same arithmetic,
  so every number is bit for bit the same (:mod:`puma_rt.recording.figures`).

Needs ``mcap`` and ``numpy`` (``pip install "./python[recording]"``).
"""

from __future__ import annotations

import copy
import json
import math
import os
from typing import Dict, Iterable, Iterator, List, Optional

from . import figures
from ._columns import SPECS, Table, TableBuilder, decode_json
from ._file import HORIZON_NS, RecordingError, read_index, stream

__all__ = [
    "HORIZON_NS",
    "JOINT_NAMES",
    "PER_TICK_TOPICS",
    "Recording",
    "RecordingError",
    "Table",
    "Window",
    "figures",
    "open",
    "summary_json",
]

#: Joint names, as in the URDF and ``foxglove.JointStates``.
JOINT_NAMES = ("joint1", "joint2", "joint3", "joint4", "joint5", "joint6")
#: The topics with one message per tick: a tick is in the record when it has all five.
PER_TICK_TOPICS = ("/joint_states", "/joint_states/desired", "/control", "/tracking", "/plant/disturbance")


def open(path) -> "Recording":  # noqa: A001 - the module's entry point, as builtins.open
    """Open a recording: its metadata and channels are read, its messages when asked for."""
    return Recording(path)


def _seconds_to_ns(s: Optional[float]) -> Optional[int]:
    return None if s is None else int(figures.round_half_away(s * 1e9))


class Window:
    """One window of simulated time ``[start, end)`` (s): a :class:`Table` per topic asked
    for (``window["/control"]``), empty tables included."""

    def __init__(self, start: float, end: float, tables: Dict[str, Table]):
        self.start = start
        self.end = end
        self.tables = tables

    def __getitem__(self, topic: str) -> Table:
        return self.tables[topic]

    def __repr__(self) -> str:
        rows = ", ".join(f"{t}: {len(x)}" for t, x in self.tables.items())
        return f"Window({self.start:g} s to {self.end:g} s; {rows})"


class Recording:
    """A recording opened by :func:`open`.

    Attributes: ``path``; ``metadata`` (every metadata record by name: ``run``, and in a
    finished process run ``run_result`` and ``log``, each a dict of strings); ``run`` (the
    ``run`` record); ``complete`` (the file has its summary section; a killed run's does not,
    and is read up to its last complete message, as ``review`` reads it); ``topics``; ``message_counts`` (per topic,
    finished files only); ``dt_s``."""

    def __init__(self, path):
        self.path = os.fspath(path)
        index = read_index(self.path)
        self.complete = index.complete
        self.metadata: Dict[str, Dict[str, str]] = index.metadata
        self.message_counts = index.message_counts
        self._channels = dict(index.topics)
        self._topics = sorted(set(index.topics.values()))
        self._time_range_ns = index.time_range_ns
        if "run" not in self.metadata:
            raise RecordingError(
                f"{self.path}: no `run` metadata record: not a puma-rt recording"
            )
        self.run: Dict[str, str] = self.metadata["run"]
        try:
            self.dt_s = float(self.run["dt_s"])
        except (KeyError, ValueError):
            raise RecordingError(f"{self.path}: no valid dt_s in the `run` metadata") from None
        self.dt_ns = int(figures.round_half_away(self.dt_s * 1e9))
        self._summary = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def __repr__(self) -> str:
        return (
            f"Recording({self.path!r}: {self.scenario}, {self.controller}, {self.mode}, "
            f"{'complete' if self.complete else 'truncated'})"
        )

    # -- the run metadata --------------------------------------------------------------------

    @property
    def scenario(self) -> str:
        return self.run.get("scenario", "")

    @property
    def controller(self) -> str:
        return self.run.get("controller", "")

    @property
    def mode(self) -> str:
        """``inprocess``, ``lockstep`` or ``realtime``."""
        return self.run.get("mode", "")

    @property
    def seed(self) -> Optional[int]:
        s = self.run.get("seed")
        return int(s) if s is not None and s.isdigit() else None

    @property
    def build_id(self) -> Optional[str]:
        return self.run.get("build_id")

    @property
    def run_id(self) -> Optional[str]:
        return self.run.get("run_id")

    @property
    def cartesian(self) -> bool:
        """The reference is Cartesian (the butterfly): ``/tracking`` has the wrist centre."""
        return self.run.get("cartesian") == "true"

    @property
    def ticks_scheduled(self) -> Optional[int]:
        s = self.run.get("ticks_scheduled")
        return int(s) if s is not None and s.isdigit() else None

    @property
    def outcome(self) -> Optional[dict]:
        """How the run ended (the ``run_result`` record's ``outcome``), if the file has it."""
        text = self.metadata.get("run_result", {}).get("outcome")
        return json.loads(text) if text else None

    @property
    def topics(self) -> List[str]:
        """The topics of the file's channels."""
        return list(self._topics)

    @property
    def duration_s(self) -> Optional[float]:
        """Log time of the last message, s (finished files only)."""
        return None if self._time_range_ns is None else self._time_range_ns[1] / 1e9

    # -- messages ----------------------------------------------------------------------------

    def topic(self, name: str, start: Optional[float] = None, end: Optional[float] = None) -> Table:
        """Every message of topic ``name`` with simulated time in ``[start, end)`` (s; the whole
        file by default), as one :class:`Table`."""
        b = TableBuilder(name, self.dt_ns)
        for _, t, pt, data in stream(
            self.path, [name], _seconds_to_ns(start), _seconds_to_ns(end), self._channels
        ):
            self._add(b, t, pt, data)
        return b.table()

    def windows(
        self,
        seconds: float = 10.0,
        topics: Optional[Iterable[str]] = None,
        start: Optional[float] = None,
        end: Optional[float] = None,
    ) -> Iterator[Window]:
        """The file in consecutive windows of ``seconds`` of simulated time, from ``start`` (s,
        default 0) to ``end``: one :class:`Window` each, with a :class:`Table` per topic of
        ``topics`` (default: every topic but ``/tf``). Only the window being built is in memory.
        A message written more than :data:`HORIZON_NS` after its log time (a ``/log`` line
        about an earlier tick can be) lands in the window being read when it comes."""
        w_ns = _seconds_to_ns(seconds)
        if not w_ns or w_ns <= 0:
            raise ValueError(f"windows of {seconds!r} s: the length must be positive")
        names = list(topics) if topics is not None else [t for t in self._topics if t != "/tf"]
        start_ns, end_ns = _seconds_to_ns(start), _seconds_to_ns(end)
        origin = start_ns or 0
        builders = {t: TableBuilder(t, self.dt_ns) for t in names}
        current = None

        def window(i: int) -> Window:
            lo = origin + i * w_ns
            hi = lo + w_ns if end_ns is None else min(lo + w_ns, end_ns)
            tables = {t: b.table() for t, b in builders.items()}
            for b in builders.values():
                b.clear()
            return Window(lo / 1e9, hi / 1e9, tables)

        for topic, t, pt, data in stream(self.path, names, start_ns, end_ns, self._channels):
            i = (t - origin) // w_ns
            if current is None:
                current = i
            while i > current:
                yield window(current)
                current += 1
            self._add(builders[topic], t, pt, data)
        if current is not None:
            yield window(current)

    def _add(self, b: TableBuilder, t: int, pt: int, data: bytes):
        try:
            b.add(t, pt, data)
        except ValueError as e:  # bad JSON, or a message without the writer's fields
            raise RecordingError(f"{self.path}: {e}") from None

    # -- the figures of `review` -------------------------------------------------------------

    def summary(self) -> dict:
        """What ``puma-supervisor review`` writes to ``review.json``: the ``summary.json``
        figures (``tracking``, ``control``), ``timing`` (from ``/timing``; ``None`` without
        it, as in an in-process run) and ``recording_gaps``, recomputed from the file in one
        streaming pass, bit for bit as ``review`` computes them. Computed once per
        :class:`Recording` (a copy is returned)."""
        if self._summary is None:
            self._summary = self._review()
        return copy.deepcopy(self._summary[0])

    def review_text(self) -> str:
        """What ``puma-supervisor review`` prints before ``wrote ...``: the tracking and control
        table, the timing lines, the gaps and notes, character for character."""
        if self._summary is None:
            self._summary = self._review()
        s, unanswered, incomplete = self._summary
        return figures.table(s) + figures.printed(s, unanswered, incomplete, self.run_counts)

    @property
    def run_counts(self) -> Optional[tuple]:
        """The run's own (deadline misses, skipped ticks), from its ``run_result`` record."""
        text = self.metadata.get("run_result", {}).get("timing")
        try:
            t = json.loads(text) if text else None
            return (int(t["deadline_misses"]), int(t["skipped_ticks"])) if t else None
        except (ValueError, KeyError, TypeError):
            return None

    def _review(self):
        try:
            return self._review_pass()
        except RecordingError:
            raise
        except (ValueError, KeyError, TypeError, IndexError) as e:
            raise RecordingError(
                f"{self.path}: a message does not have the expected fields ({type(e).__name__}: "
                f"{e})"
            ) from None

    def _review_pass(self):
        try:
            s = figures.Summary(self.run)
        except figures.NotARun as e:
            raise RecordingError(f"{self.path}: {e}") from None
        dt_ns = s.dt_ns
        have_bit = {t: 1 << i for i, t in enumerate(PER_TICK_TOPICS)}
        all_bits = (1 << len(PER_TICK_TOPICS)) - 1
        tick = None  # [seq, have, q_d, q, v_applied, saturated, x_d present, distance_mm]
        row = None  # (seq, row) of the /timing row not yet counted
        n = figures.N_JOINTS

        def close_tick():
            if tick is not None and tick[1] == all_bits:
                if tick[6] and tick[7] is None:
                    raise RecordingError(
                        f"{self.path}: tick {tick[0]} has a Cartesian reference but no "
                        "distance_mm in /tracking"
                    )
                s.tick(tick[0], tick[2], tick[3], tick[4], tick[5], tick[7] if tick[6] else None)

        def positions(d, into):
            # As the Rust reader fills its six joints (the others stay as they were: zero).
            out = list(into)
            for i, j in enumerate(d["joints"][:n]):
                out[i] = j["position"]
            return out

        zeros = [0.0] * n
        decode = decode_json
        topics = PER_TICK_TOPICS + ("/timing", "/log")
        for topic, t, _, data in stream(self.path, topics, channels=self._channels):
            seq = t // dt_ns if dt_ns > 0 else 0
            bit = have_bit.get(topic)
            if bit is not None:
                if tick is None or seq != tick[0]:
                    if tick is not None and seq < tick[0]:
                        raise RecordingError(
                            f"{self.path}: a {topic} message of tick {seq} comes after tick "
                            f"{tick[0]} by more than {HORIZON_NS / 1e9:g} s: the file cannot "
                            "be streamed in tick order"
                        )
                    close_tick()
                    tick = [seq, 0, zeros, zeros, zeros, [False] * n, False, None]
                tick[1] |= bit
                if topic == "/plant/disturbance":
                    continue
                d = decode(data)
                if topic == "/joint_states":
                    tick[3] = positions(d, tick[3])
                elif topic == "/joint_states/desired":
                    tick[2] = positions(d, tick[2])
                elif topic == "/control":
                    tick[4] = d["v_applied"]
                    tick[5] = d["saturated"]
                else:  # /tracking
                    if d.get("x_d") is not None:
                        tick[6] = True
                        tick[7] = d.get("distance_mm")
            elif topic == "/timing":
                if row is not None and row[0] != seq:
                    s.timing_row(*row)
                row = (seq, decode(data))  # a second row of the same tick replaces it
            else:  # /log
                s.log_line(decode(data)["message"])
        close_tick()
        if row is not None:
            s.timing_row(*row)
        outcome = self.outcome or {}
        log_dropped = figures._u64(self.metadata.get("log", {}).get("log_dropped", "")) or 0
        result = s.result(
            path=self.path,
            complete=self.complete,
            completed=outcome.get("status") == "completed",
            log_dropped=log_dropped,
        )
        return result, s.coverage_found["unanswered"], s.incomplete_lines


def summary_json(summary: dict) -> str:
    """A summary as JSON the way ``review.json`` writes it (a non-finite number as ``null``)."""

    def finite(x):
        if isinstance(x, float) and not math.isfinite(x):
            return None
        if isinstance(x, dict):
            return {k: finite(v) for k, v in x.items()}
        if isinstance(x, list):
            return [finite(v) for v in x]
        return x

    return json.dumps(finite(summary), indent=2)
