"""The figures of ``puma-supervisor review``, recomputed in Python with the same arithmetic.

Every figure of ``review.json`` (the ``summary.json`` keys: tracking, control, chattering; the
timing of ``/timing``; the recording's gaps) is computed here from the ticks and rows of a
recording, fed one at a time in tick order, in memory that does not grow with the run. The
floating-point operations are the Rust code's, in the same order, so the numbers come out bit
for bit equal. Each piece names the Rust code it follows:

- :class:`Tracking` and :class:`Control`: ``analysis/src/online/summary.rs``
  (``OnlineTracking``, ``OnlineControl``);
- :func:`butterworth_highpass`, :class:`ChatterFilter`, :class:`ChatterMeter`:
  ``analysis/src/chatter.rs`` (``control.hf_rms_v``);
- :class:`Histogram`: the ``hdrhistogram`` crate (1 ns .. 100 s, 3 significant digits) as
  ``shared/record/src/stats.rs`` uses it;
- :class:`TimingTally`, :func:`row_timing`: ``shared/record/src/timing.rs``;
- :class:`Ranges` and :class:`Coverage`: ``recording/src/mcap_read/ranges.rs`` and
  ``coverage.rs``;
- :class:`Summary`: ``analysis/src/review.rs`` and ``supervisor/src/commands/review.rs`` (the
  shape of ``review.json``).

Only the standard library is used here; :mod:`puma_rt.recording` feeds it from the file.
"""

from __future__ import annotations

import bisect
import math
import re
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

N_JOINTS = 6

#: Cut-off of the chattering measure, Hz (``HF_CUTOFF_HZ``).
HF_CUTOFF_HZ = 50.0
#: Order of its Butterworth high-pass.
ORDER = 4


def round_half_away(x: float) -> float:
    """Rust's ``f64::round``: to the nearest integer, halves away from zero (Python's
    ``round`` rounds halves to even)."""
    if not math.isfinite(x):
        return x
    f = math.floor(x)
    # x - floor(x) is exact for every double.
    if x >= 0.0:
        return f + 1.0 if x - f >= 0.5 else f
    c = math.ceil(x)
    return c - 1.0 if c - x >= 0.5 else c


def rust_max(a: float, b: float) -> float:
    """Rust's ``f64::max``: the larger one, ignoring a NaN."""
    if a != a:
        return b
    if b != b:
        return a
    return a if a >= b else b


# ---------------------------------------------------------------------------------------------
# Tracking and control (analysis/src/online/summary.rs)
# ---------------------------------------------------------------------------------------------

#: What ``Iterator::sum::<f64>()`` starts from in current Rust (``-0.0``): the energy and total
#: variation sums start from it, so an empty sum is ``-0.0`` as in ``review``.
EMPTY_SUM = -0.0


class Tracking:
    """``OnlineTracking``: RMS and max of ``e = q_d - q`` per joint and, for a Cartesian
    reference, of the wrist-centre distance (mm)."""

    def __init__(self, cartesian: bool):
        self.cartesian = cartesian
        self.ticks = 0
        self.sq = [0.0] * N_JOINTS
        self.max = [0.0] * N_JOINTS
        self.cart_sq = 0.0
        self.cart_max = 0.0
        self.cart_n = 0

    def push(self, q_d: Sequence[float], q: Sequence[float], distance_mm: Optional[float]):
        """The next tick: its reference and measured positions, and the wrist-centre distance
        (``None`` when the tick has no Cartesian reference)."""
        sq, mx = self.sq, self.max
        for i in range(N_JOINTS):
            e = q_d[i] - q[i]
            sq[i] += e * e
            mx[i] = rust_max(mx[i], abs(e))
        if distance_mm is not None:
            self.cart_sq += distance_mm * distance_mm
            self.cart_max = rust_max(self.cart_max, distance_mm)
            self.cart_n += 1
        self.ticks += 1

    def figures(self) -> dict:
        """``tracking`` of ``summary.json``."""
        n = float(max(self.ticks, 1))
        cartesian = self.cartesian and self.cart_n > 0
        return {
            "rms_rad": [math.sqrt(s / n) for s in self.sq],
            "max_rad": list(self.max),
            "cartesian_rms_mm": math.sqrt(self.cart_sq / float(self.cart_n)) if cartesian else None,
            "cartesian_max_mm": self.cart_max if cartesian else None,
        }


class Control:
    """``OnlineControl``: the control effort on the applied voltage. The voltage held over step
    ``j`` is the one state ``j + 1`` reports, so the first tick only starts the series (and the
    chattering meter)."""

    def __init__(self, dt_s: float):
        self.dt_s = dt_s
        self.ticks = 0
        self.prev: Optional[List[float]] = None
        self.peak = [0.0] * N_JOINTS
        self.saturated = [0] * N_JOINTS
        self.energy = [EMPTY_SUM] * N_JOINTS
        self.variation = [EMPTY_SUM] * N_JOINTS
        self.chatter = ChatterMeter(dt_s)

    def push(self, seq: int, v_applied: Sequence[float], saturated: Sequence[bool]):
        """The next tick: its number, the applied voltage and saturation its state reports."""
        if self.ticks > 0:
            dt = self.dt_s
            prev = self.prev
            for i in range(N_JOINTS):
                v = v_applied[i]
                self.peak[i] = rust_max(self.peak[i], abs(v))
                if saturated[i]:
                    self.saturated[i] += 1
                self.energy[i] += v * v * dt
                if prev is not None:
                    self.variation[i] += abs(v - prev[i])
            self.prev = list(v_applied)
        self.chatter.on_sample(seq, v_applied)
        self.ticks += 1

    def figures(self) -> dict:
        """``control`` of ``summary.json``."""
        dt = self.dt_s
        duration = rust_max(float(self.ticks) * dt, dt)
        steps = float(max(self.ticks - 1, 1))
        return {
            "peak_abs_v": list(self.peak),
            "saturated_fraction": [float(n) / steps for n in self.saturated],
            "energy_v2s": list(self.energy),
            "total_variation_v_per_s": [s / duration for s in self.variation],
            "hf_rms_v": self.chatter.rms(),
        }


# ---------------------------------------------------------------------------------------------
# The chattering measure (analysis/src/chatter.rs)
# ---------------------------------------------------------------------------------------------

# Complex numbers as (re, im) pairs, with the Rust code's formulas (not Python's complex type,
# whose division is not Smith's method).


def _c_add(a, b):
    return (a[0] + b[0], a[1] + b[1])


def _c_sub(a, b):
    return (a[0] - b[0], a[1] - b[1])


def _c_mul(a, b):
    return (a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0])


def _c_div(a, b):
    """Smith's method, as numpy divides complex numbers."""
    if abs(b[0]) >= abs(b[1]):
        rat = b[1] / b[0]
        scl = 1.0 / (b[0] + b[1] * rat)
        return ((a[0] + a[1] * rat) * scl, (a[1] - a[0] * rat) * scl)
    rat = b[0] / b[1]
    scl = 1.0 / (b[1] + b[0] * rat)
    return ((a[0] * rat + a[1]) * scl, (a[1] * rat - a[0]) * scl)


def _poly(roots):
    """numpy's ``poly``: the polynomial with these roots, convolving with ``[1, -r]`` root by
    root, each complex dot product summing its four real products separately."""
    c = [(0.0, 0.0)] * (ORDER + 1)
    c[0] = (1.0, 0.0)
    for n, r in enumerate(roots):
        v = [(1.0, 0.0), _c_sub((0.0, 0.0), r)]
        old = list(c)
        for j in range(n + 2):
            rr = ii = ri = ir = 0.0
            for i in range(n + 1):
                d = j - i
                if 0 <= d < len(v):
                    a, b = old[i], v[d]
                    rr += a[0] * b[0]
                    ii += a[1] * b[1]
                    ri += a[0] * b[1]
                    ir += a[1] * b[0]
            c[j] = (rr - ii, ri + ir)
    return c


def butterworth_highpass(cutoff_hz: float, dt_s: float):
    """``(b, a)`` of ``scipy.signal.butter(4, cutoff_hz, "highpass", fs=1/dt_s)``, bit for bit;
    ``None`` unless ``0 < cutoff_hz < 1 / (2 dt_s)``."""
    fs = 1.0 / dt_s
    wn = 2.0 * cutoff_hz / fs
    if not (wn > 0.0 and wn < 1.0):
        return None
    fs_design = 2.0
    warped = 2.0 * fs_design * math.tan(math.pi * wn / fs_design)
    poles = []
    for i in range(ORDER):
        m = float(2 * i) - (float(ORDER) - 1.0)
        theta = math.pi * m / float(2 * ORDER)
        poles.append((-math.cos(theta), -math.sin(theta)))
    prod_neg_p = (1.0, 0.0)
    for p in poles:
        prod_neg_p = _c_mul(prod_neg_p, _c_sub((0.0, 0.0), p))
    k_hp = _c_div((1.0, 0.0), prod_neg_p)[0]
    p_hp = [_c_div((warped, 0.0), p) for p in poles]
    fs2 = (2.0 * fs_design, 0.0)
    p_z = [_c_div(_c_add(fs2, p), _c_sub(fs2, p)) for p in p_hp]
    prod_fs2_z = fs2[0] ** ORDER
    prod_fs2_p = (1.0, 0.0)
    for p in p_hp:
        prod_fs2_p = _c_mul(prod_fs2_p, _c_sub(fs2, p))
    k_z = k_hp * _c_div((prod_fs2_z, 0.0), prod_fs2_p)[0]
    b = [k_z * c[0] for c in _poly([(1.0, 0.0)] * ORDER)]
    a = [c[0] for c in _poly(p_z)]
    return b, a


class ChatterFilter:
    """The high-pass of ``control.hf_rms_v`` on the six joints (direct form II transposed, zero
    initial state, as ``scipy.signal.lfilter``), with the Neumaier-compensated sum of the
    squared output per joint."""

    def __init__(self, dt_s: float, cutoff_hz: float = HF_CUTOFF_HZ):
        design = butterworth_highpass(cutoff_hz, dt_s)
        if design is None:
            # Nothing above the cut-off can be represented: the filter outputs 0.
            design = ([0.0] * (ORDER + 1), [1.0] + [0.0] * ORDER)
        self.b, self.a = design
        self.z = [[0.0] * ORDER for _ in range(N_JOINTS)]
        self.sum_sq = [0.0] * N_JOINTS
        self.comp = [0.0] * N_JOINTS
        self.samples = 0

    def push_held(self, v: Sequence[float], count: int = 1):
        """Filter the sample ``v`` (six voltages), ``count`` times in a row (a held voltage)."""
        b0, b1, b2, b3, b4 = self.b
        _, a1, a2, a3, a4 = self.a
        for i in range(N_JOINTS):
            x = v[i]
            z0, z1, z2, z3 = self.z[i]
            s, comp = self.sum_sq[i], self.comp[i]
            for _ in range(count):
                y = b0 * x + z0
                z0 = b1 * x + z1 - a1 * y
                z1 = b2 * x + z2 - a2 * y
                z2 = b3 * x + z3 - a3 * y
                z3 = b4 * x - a4 * y
                sq = y * y
                t = s + sq
                if s >= sq:
                    comp += (s - t) + sq
                else:
                    comp += (sq - t) + s
                s = t
            self.z[i] = [z0, z1, z2, z3]
            self.sum_sq[i], self.comp[i] = s, comp
        self.samples += count

    def rms(self) -> List[float]:
        """RMS of the filtered samples so far per joint, V."""
        n = float(max(self.samples, 1))
        out = []
        for i in range(N_JOINTS):
            s = self.sum_sq[i] + self.comp[i]
            out.append(math.sqrt((s if s > 0.0 else 0.0) / n))
        return out


class ChatterMeter:
    """:class:`ChatterFilter` fed by samples numbered by tick: a sample ``d > 1`` ticks after
    the previous one is pushed ``d`` times (the voltage held over the skipped ticks); a repeated
    or older tick is ignored."""

    def __init__(self, dt_s: float):
        self.filter = ChatterFilter(dt_s)
        self.last_seq: Optional[int] = None

    def on_sample(self, seq: int, v_applied: Sequence[float]):
        if self.last_seq is None:
            count = 1
        elif seq > self.last_seq:
            count = seq - self.last_seq
        else:
            return
        self.filter.push_held(v_applied, count)
        self.last_seq = seq

    def rms(self) -> List[float]:
        return self.filter.rms()


# ---------------------------------------------------------------------------------------------
# Latency histograms (the hdrhistogram crate, as shared/record/src/stats.rs sets it up)
# ---------------------------------------------------------------------------------------------


class Histogram:
    """An HdrHistogram of ns values from 1 ns to 100 s with 3 significant digits (the
    ``LatencyHistogram`` of the Rust code), kept sparse: its percentiles are the crate's."""

    #: ``HIST_MAX_NS``: larger values saturate.
    HIGH = 100_000_000_000
    _SUB_HALF_MAGNITUDE = 10  # sub_bucket_count 2048 (2 * 10^3 rounded up to a power of 2)
    _SUB_HALF = 1 << _SUB_HALF_MAGNITUDE
    _SUB_MASK = 2 * _SUB_HALF - 1
    _LZ_BASE = 64 - 11  # leading_zero_count_base: 64 - unit magnitude (0) - 11

    def __init__(self):
        self.counts: Dict[int, int] = {}
        self.total = 0
        self.max_value = 0
        # The counts array covers every index below this (buckets to cover HIGH, plus one).
        buckets, smallest_untrackable = 1, 2 * self._SUB_HALF
        while smallest_untrackable <= self.HIGH:
            smallest_untrackable <<= 1
            buckets += 1
        self._len = (buckets + 1) * self._SUB_HALF

    def _bucket(self, value: int) -> int:
        return self._LZ_BASE - (64 - (value | self._SUB_MASK).bit_length())

    def _index(self, value: int) -> int:
        b = self._bucket(value)
        sub = value >> b
        return ((b + 1) << self._SUB_HALF_MAGNITUDE) + (sub - self._SUB_HALF)

    def _value_for(self, index: int) -> int:
        b = (index >> self._SUB_HALF_MAGNITUDE) - 1
        sub = (index & (self._SUB_HALF - 1)) + self._SUB_HALF
        if b < 0:
            sub -= self._SUB_HALF
            b = 0
        return sub << b

    def _highest_equivalent(self, value: int) -> int:
        b = self._bucket(value)
        lowest = (value >> b) << b
        return lowest + (1 << b) - 1

    def record_ns(self, ns: int):
        """Record a value in ns (``LatencyHistogram::record_ns``: at least 1, saturating)."""
        value = max(ns, 1)
        index = self._index(value)
        if index >= self._len:
            value = self.HIGH
            index = self._index(value)
        self.counts[index] = self.counts.get(index, 0) + 1
        self.max_value = max(self.max_value, value)
        self.total += 1

    def value_at_quantile(self, quantile: float) -> int:
        quantile = min(quantile, 1.0)
        target = max(math.ceil(quantile * float(self.total)), 1)
        running = 0
        for index in sorted(self.counts):
            running += self.counts[index]
            if running >= target:
                return self._highest_equivalent(self._value_for(index))
        return 0

    def percentiles(self) -> dict:
        """``Percentiles`` (µs): p50, p90, p99, p99.9, max and the count; zeros when empty."""
        if self.total == 0:
            return {"p50": 0.0, "p90": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "count": 0}
        us = lambda v: v / 1000.0  # noqa: E731
        return {
            "p50": us(self.value_at_quantile(0.5)),
            "p90": us(self.value_at_quantile(0.9)),
            "p99": us(self.value_at_quantile(0.99)),
            "p999": us(self.value_at_quantile(0.999)),
            "max": us(self._highest_equivalent(self.max_value)),
            "count": self.total,
        }


# ---------------------------------------------------------------------------------------------
# Timing (shared/record/src/timing.rs)
# ---------------------------------------------------------------------------------------------

#: The five hops of the loop, by their key in ``hops_us``.
HOPS = ("release_to_plant", "plant_step", "state_to_controller", "controller_step", "voltage_to_plant")


def _ns(us: Optional[float]) -> Optional[int]:
    """µs of a row back to the ns they were written from (``(us * 1000).round().max(0)``)."""
    if us is None:
        return None
    x = round_half_away(us * 1000.0)
    if not x > 0.0:  # negative, zero or NaN
        return 0
    return min(int(x), 2**64 - 1)


def row_timing(row: dict) -> dict:
    """``TimingRow::timing``: the verdict a ``/timing`` row was written from (an older row gives
    what it has: no hops, nothing lost, every tick counted and answered)."""
    hops = row.get("hops_us") or {}

    def flag(key, default):
        v = row.get(key)
        return default if v is None else bool(v)

    return {
        "wake_latency_ns": _ns(row.get("wake_latency_us")),
        "release_error_ns": _ns(row.get("release_error_us")),
        "state_latency_ns": _ns(row.get("state_latency_us")),
        "state_lost": flag("state_lost", False),
        "loop_latency_ns": _ns(row.get("loop_latency_us")),
        "voltage_lost": flag("voltage_lost", False),
        "hops_ns": [_ns(hops.get(h)) for h in HOPS],
        "plant_compute_ns": _ns(row.get("plant_compute_us")),
        "controller_compute_ns": _ns(row.get("controller_compute_us")),
        "counted": flag("counted", True),
        "clocked": flag("clocked", False),
        "miss": bool(row["miss"]),
        "skipped_before": int(row["skipped_ticks"]),
    }


class TimingTally:
    """``TimingTally``: the timing figures of every tick's verdict."""

    def __init__(self):
        self.state = Histogram()
        self.loop_latency = Histogram()
        self.hops = [Histogram() for _ in HOPS]
        self.hops_lost = [0] * len(HOPS)
        self.plant_compute = Histogram()
        self.controller_compute = Histogram()
        self.wake = Histogram()
        self.release_error = Histogram()
        self.ticks = 0
        self.misses = 0
        self.states_lost = 0
        self.voltages_lost = 0
        self.skipped = 0

    def push(self, t: dict):
        """One verdict (:func:`row_timing`)."""
        for h, v in (
            (self.state, t["state_latency_ns"]),
            (self.loop_latency, t["loop_latency_ns"]),
        ):
            if v is not None:
                h.record_ns(v)
        for i, v in enumerate(t["hops_ns"]):
            if v is not None:
                self.hops[i].record_ns(v)
            self.hops_lost[i] += int(t["clocked"] and v is None)
        for h, v in (
            (self.plant_compute, t["plant_compute_ns"]),
            (self.controller_compute, t["controller_compute_ns"]),
            (self.wake, t["wake_latency_ns"]),
            (self.release_error, t["release_error_ns"]),
        ):
            if v is not None:
                h.record_ns(v)
        self.ticks += int(t["counted"])
        self.misses += int(t["miss"])
        self.states_lost += int(t["state_lost"])
        self.voltages_lost += int(t["voltage_lost"])
        self.skipped += t["skipped_before"]


# ---------------------------------------------------------------------------------------------
# Coverage (recording/src/mcap_read/ranges.rs, coverage.rs)
# ---------------------------------------------------------------------------------------------


class Ranges:
    """Disjoint, sorted half-open tick ranges ``[first, end)``."""

    def __init__(self, parts: Iterable[Tuple[int, int]] = ()):
        self.starts: List[int] = []
        self.ends: List[int] = []
        for a, b in parts:
            self.add(a, b)

    def __bool__(self):
        return bool(self.starts)

    def pairs(self) -> List[Tuple[int, int]]:
        return list(zip(self.starts, self.ends))

    def add(self, first: int, end: int):
        """Add ``[first, end)``, merged with the ranges it overlaps or touches."""
        if end <= first:
            return
        a, b = first, end
        # Every range starting at or before b whose end reaches a.
        hi = bisect.bisect_right(self.starts, b)
        lo = hi
        while lo > 0 and self.ends[lo - 1] >= a:
            lo -= 1
        if lo < hi:
            a = min(a, self.starts[lo])
            b = max(b, max(self.ends[lo:hi]))
        self.starts[lo:hi] = [a]
        self.ends[lo:hi] = [b]

    def contains(self, t: int) -> bool:
        i = bisect.bisect_right(self.starts, t)
        return i > 0 and t < self.ends[i - 1]

    def count_in(self, first: int, end: int) -> int:
        """Ticks of ``[first, end)`` in these ranges."""
        n = 0
        i = bisect.bisect_left(self.starts, end)
        while i > 0 and self.ends[i - 1] > first:
            s, e = self.starts[i - 1], self.ends[i - 1]
            n += max(min(e, end) - max(s, first), 0)
            i -= 1
        return n

    def outside(self, first: int, end: int) -> List[Tuple[int, int]]:
        """The parts of ``[first, end)`` outside these ranges."""
        out = []
        at = first
        i = bisect.bisect_right(self.starts, first)
        frm = self.starts[i - 1] if i > 0 else first
        j = bisect.bisect_left(self.starts, frm)
        stop = max(end, frm)
        while j < len(self.starts) and self.starts[j] < stop:
            s, e = self.starts[j], self.ends[j]
            j += 1
            if e <= at:
                continue
            if s > at:
                out.append((at, s))
            at = max(at, e)
        if at < end:
            out.append((at, end))
        return out

    def inside(self, first: int, end: int) -> List[Tuple[int, int]]:
        """The parts of ``[first, end)`` in these ranges."""
        out = []
        at = first
        for a, b in self.outside(first, end) + [(end, end)]:
            if a > at:
                out.append((at, a))
            at = b
        return out

    def total(self) -> int:
        return sum(e - s for s, e in zip(self.starts, self.ends))

    def spans(self, dt_s: float) -> List[dict]:
        """``TickSpan``s ``{first_tick, ticks, t_s}``."""
        step_ns = round_half_away(dt_s * 1e9)
        return [
            {"first_tick": s, "ticks": e - s, "t_s": (float(s) * step_ns) / 1e9}
            for s, e in zip(self.starts, self.ends)
        ]


#: The writer's and a re-simulation's ``/log`` lines the coverage reads.
SKIP_LINE = "release more than a period late: "
MISS_LINE = "deadline miss: voltage "
NOT_ANSWERED_LINE = "not answered, as in the recorded run: "
INCOMPLETE_LINE = "recording incomplete"

_U64 = re.compile(r"\+?[0-9]+\Z")


def _u64(word: str) -> Optional[int]:
    """Rust's ``str::parse::<u64>``."""
    if not _U64.match(word):
        return None
    v = int(word)
    return v if v < 2**64 else None


def _skip_line(text: str):
    if not text.startswith(SKIP_LINE):
        return None
    words = text[len(SKIP_LINE):].split()
    if not words:
        return None
    count, first = _u64(words[0]), _u64(words[-1])
    return None if count is None or first is None else (first, count)


def _miss_line(text: str):
    if not text.startswith(MISS_LINE):
        return None
    words = text[len(MISS_LINE):].split()
    return _u64(words[0]) if words else None


def _not_answered_line(text: str):
    if not text.startswith(NOT_ANSWERED_LINE):
        return None
    count, sep, rest = text[len(NOT_ANSWERED_LINE):].partition(" tick(s) from tick ")
    if not sep:
        return None
    first, n = _u64(rest.strip()), _u64(count)
    return None if first is None or n is None else (first, n)


def _incomplete_line(text: str):
    if not text.startswith(INCOMPLETE_LINE):
        return None
    rest = text[len(INCOMPLETE_LINE):]
    at = rest.find("between ticks ")
    if at < 0:
        return None
    words = rest[at + len("between ticks "):].split()
    if len(words) < 3:
        return None
    first, last = _u64(words[0]), _u64(words[2])
    return None if first is None or last is None else (first, last)


_SAT = 2**64 - 1


class Coverage:
    """What a recording covers of its run's ticks (``coverage.rs``), fed as the file is read:
    the complete ticks (only the holes between them are kept), the ``/timing`` rows (only the
    ones that say something of the ticks before them, and the misses) and the ``/log`` lines."""

    def __init__(self):
        self.skips = Ranges()
        self.dropped = Ranges()
        self.logged_misses = set()
        self.unanswered = Ranges()
        self.holes: List[Tuple[int, int]] = []
        self._at = 0
        self.last_recorded: Optional[int] = None
        # (tick, skipped, gap, unanswered) of the rows that account for ticks before them.
        self._accounting: List[Tuple[int, int, int, int]] = []
        # (tick, miss_undecided) of the rows that missed.
        self._missed: List[Tuple[int, Optional[bool]]] = []

    def on_tick(self, k: int):
        """A complete tick (ascending)."""
        if k > self._at:
            self.holes.append((self._at, k))
        self._at = k + 1
        self.last_recorded = k

    def on_log(self, text: str):
        """A ``/log`` line."""
        na = _not_answered_line(text)
        if na:
            self.unanswered.add(na[0], min(na[0] + na[1], _SAT))
        sk = _skip_line(text)
        if sk:
            self.skips.add(sk[0], min(sk[0] + sk[1], _SAT))
        m = _miss_line(text)
        if m is not None:
            self.logged_misses.add(m)
        inc = _incomplete_line(text)
        if inc:
            self.dropped.add(inc[0], min(inc[1] + 1, _SAT))

    def on_row(self, k: int, row: dict):
        """The ``/timing`` row of tick ``k`` (ascending; one per tick)."""
        if row.get("answered") is False:
            self.unanswered.add(k, k + 1)
        gap, unans = row.get("recording_gap_ticks"), row.get("unanswered_ticks")
        if gap is not None and unans is not None and row["skipped_ticks"] + gap + unans > 0:
            self._accounting.append((k, row["skipped_ticks"], gap, unans))
        if row["miss"]:
            self._missed.append((k, row.get("miss_undecided")))

    def finish(self, last: Optional[int], lossy: bool, dt_s: float) -> dict:
        """The coverage: ``skipped``, ``unanswered``, ``gaps`` (lists of spans) and
        ``deadline_misses``. ``last``: the run's last tick if known; ``lossy``: records were
        dropped but no line says of which ticks."""
        if lossy and not self.dropped:
            self.dropped.add(0, _SAT)
        # Said::add_rows, in tick order, after every /log line.
        for k, skipped, gap, unans in self._accounting:
            frm = max(k - (skipped + gap + unans), 0)
            shown = self.skips.count_in(frm, k)
            if shown < skipped:
                self.skips.add(k - (skipped - shown), k)
            if unans > 0 and gap == 0:
                self.unanswered.add(frm, k)
        # Said::add_logged_misses.
        for k in sorted(self.logged_misses):
            if not self.dropped.contains(k):
                self.unanswered.add(k, k + 1)
        if self.last_recorded is None:
            return {
                "skipped": self.skips.spans(dt_s),
                "unanswered": [],
                "gaps": [],
                "deadline_misses": len(self.logged_misses),
            }
        end = max(last or 0, self.last_recorded) + 1
        missing = []
        for a, b in self.holes + ([(self._at, end)] if end > self._at else []):
            missing.extend(self.skips.outside(a, b))
        gap_parts, unanswered_parts = [], []
        for a, b in missing:
            gap_parts.extend(self.unanswered.outside(a, b))
            unanswered_parts.extend(self.unanswered.inside(a, b))
        gaps, unanswered = Ranges(gap_parts), Ranges(unanswered_parts)
        misses = set(self.logged_misses)
        for k, undecided in self._missed:
            if undecided is not None:
                decided = not undecided
            else:
                # An older recording: trust its miss only if the next released tick is no gap.
                nxt = k + 1
                while self.skips.contains(nxt):
                    nxt += 1
                decided = not gaps.contains(nxt)
            if decided:
                misses.add(k)
        return {
            "skipped": self.skips.spans(dt_s),
            "unanswered": unanswered.spans(dt_s),
            "gaps": gaps.spans(dt_s),
            "deadline_misses": len(misses),
        }


# ---------------------------------------------------------------------------------------------
# The whole review (analysis/src/review.rs, supervisor/src/commands/review.rs)
# ---------------------------------------------------------------------------------------------

#: The controller names a recording may carry (older recordings' unknown names were ANSMC).
CONTROLLERS = ("ansmc", "smc", "pd", "external")

#: The ``run`` metadata keys without which a file is not a run's recording.
REQUIRED_METADATA = ("scenario", "controller", "mode", "dt_s", "seed", "cartesian")


class NotARun(ValueError):
    """The file is not a puma-rt recording (no ``run`` metadata, or one that lacks a key)."""


class Summary:
    """Everything ``review`` computes, fed in one pass: :meth:`tick` for every complete tick
    (ascending), :meth:`timing_row` for every ``/timing`` row (ascending, one per tick),
    :meth:`log_line` for every ``/log`` line; then :meth:`result` is ``review.json``."""

    def __init__(self, run: Dict[str, str]):
        missing = [k for k in REQUIRED_METADATA if k not in run]
        if missing:
            raise NotARun(f"the `run` metadata has no `{missing[0]}`")
        try:
            self.dt_s = float(run["dt_s"])
        except ValueError:
            raise NotARun("bad dt_s in the `run` metadata") from None
        self.run = run
        self.dt_ns = int(round_half_away(self.dt_s * 1e9))
        name = run["controller"]
        self.controller = name if name in CONTROLLERS else "ansmc"
        self.seed = _u64(run["seed"]) or 0
        self.cartesian = run["cartesian"] == "true"
        self.tracking = Tracking(self.cartesian)
        self.control = Control(self.dt_s)
        self.timing = TimingTally()
        self.coverage = Coverage()
        self.rows = 0
        self.undecided = 0
        self.ticks = 0
        self.last_seq: Optional[int] = None
        #: The ``/log`` lines that say the recording is incomplete (the run's own warning).
        self.incomplete_lines: List[str] = []
        #: The coverage :meth:`result` found (``skipped``, ``unanswered``, ``gaps``).
        self.coverage_found: Optional[dict] = None

    def tick(self, seq: int, q_d, q, v_applied, saturated, distance_mm: Optional[float]):
        """A complete tick of the record (all five per-tick topics present)."""
        if self.last_seq is not None and seq <= self.last_seq:
            raise ValueError(f"tick {seq} after tick {self.last_seq}: not in tick order")
        self.last_seq = seq
        self.tracking.push(q_d, q, distance_mm)
        self.control.push(seq, v_applied, saturated)
        self.coverage.on_tick(seq)
        self.ticks += 1

    def timing_row(self, seq: int, row: dict):
        """The ``/timing`` row of tick ``seq``."""
        self.timing.push(row_timing(row))
        self.coverage.on_row(seq, row)
        self.rows += 1
        self.undecided += int(row.get("miss_undecided") is True)

    def log_line(self, text: str):
        self.coverage.on_log(text)
        if text.startswith(INCOMPLETE_LINE):
            self.incomplete_lines.append(text)

    def result(
        self,
        *,
        path: str,
        complete: bool,
        completed: bool,
        log_dropped: int,
    ) -> dict:
        """``review.json``. ``complete``: the file has its summary section; ``completed``: its
        ``run_result`` says the run completed; ``log_dropped``: the writer's dropped records."""
        last = None
        n = _u64(self.run.get("ticks_scheduled", ""))
        if n and complete and completed:
            last = n - 1
        cov = self.coverage.finish(last, log_dropped > 0, self.dt_s)
        self.coverage_found = cov
        timing = None
        if self.rows:
            t = self.timing
            timing = {
                "wake_latency_us": t.wake.percentiles(),
                "release_error_us": t.release_error.percentiles(),
                "state_latency_us": t.state.percentiles(),
                "loop_latency_us": t.loop_latency.percentiles(),
                "hops_us": {h: t.hops[i].percentiles() for i, h in enumerate(HOPS)},
                "hops_lost": {h: t.hops_lost[i] for i, h in enumerate(HOPS)},
                "plant_compute_us": t.plant_compute.percentiles(),
                "controller_compute_us": t.controller_compute.percentiles(),
                "deadline_misses": cov["deadline_misses"],
                "skipped_ticks": sum(s["ticks"] for s in cov["skipped"]),
                "unanswered_ticks": sum(s["ticks"] for s in cov["unanswered"]),
                "undecided_ticks": self.undecided,
                "voltages_lost": t.voltages_lost,
                "states_lost": t.states_lost,
            }
        return {
            "scenario": self.run["scenario"],
            "controller": self.controller,
            "mode": self.run["mode"],
            "ticks": self.ticks,
            "dt_s": self.dt_s,
            "duration_s": float(self.ticks) * self.dt_s,
            "seed": self.seed,
            "tracking": self.tracking.figures(),
            "control": self.control.figures(),
            "mcap": path,
            "truncated": not complete,
            "timing": timing,
            "recording_gaps": cov["gaps"],
        }


# ---------------------------------------------------------------------------------------------
# What `review` prints (RunSummary::table in analysis/src/metrics.rs; review::printed)
# ---------------------------------------------------------------------------------------------

#: How tables name the controllers (``ControllerKind::label``).
LABELS = {"ansmc": "ANSMC", "smc": "SMC", "pd": "PD", "external": "external"}


def rust_display(x: float) -> str:
    """Rust's ``{}`` of an ``f64``: the shortest digits that read back, never an exponent, no
    ``.0`` on an integer."""
    if x != x:
        return "NaN"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    r = repr(x)
    if "e" in r or "E" in r:
        from decimal import Decimal

        r = format(Decimal(r), "f")
    if r.endswith(".0"):
        r = r[:-2]
    return r


def rust_fixed(x: float, prec: int) -> str:
    """Rust's ``{:.prec}`` of an ``f64`` (correctly rounded, as Python's; NaN spelled as Rust)."""
    if x != x:
        return "NaN"
    return f"{x:.{prec}f}"


def table(s: dict) -> str:
    """``RunSummary::table``: the tracking and control table ``run`` and ``review`` print."""
    label = LABELS.get(s["controller"], s["controller"].upper())
    out = [
        f"{s['scenario']} · {label} · {s['mode']} · {s['ticks']} ticks of "
        f"{rust_display(s['dt_s'] * 1e3)} ms ({rust_fixed(s['duration_s'], 3)} s)",
        " " * 24 + "".join(f"{'joint ' + str(j):>11}" for j in range(1, N_JOINTS + 1)),
    ]

    def row(name, v, scale, prec):
        out.append(f"{name:<24}" + "".join(f"{rust_fixed(x * scale, prec):>11}" for x in v))

    t, c = s["tracking"], s["control"]
    row("rms error (mrad)", t["rms_rad"], 1e3, 4)
    row("max error (mrad)", t["max_rad"], 1e3, 4)
    row("peak |V| (V)", c["peak_abs_v"], 1.0, 2)
    row("saturated (%)", c["saturated_fraction"], 100.0, 2)
    row("energy (V^2 s)", c["energy_v2s"], 1.0, 1)
    row("total variation (V/s)", c["total_variation_v_per_s"], 1.0, 1)
    row("rms above 50 Hz (V)", c["hf_rms_v"], 1.0, 4)
    if t["cartesian_rms_mm"] is not None and t["cartesian_max_mm"] is not None:
        out.append(
            f"wrist-centre error: rms {rust_fixed(t['cartesian_rms_mm'], 4)} mm, "
            f"max {rust_fixed(t['cartesian_max_mm'], 4)} mm"
        )
    return "".join(line + "\n" for line in out)


def _total(spans: List[dict]) -> int:
    return sum(x["ticks"] for x in spans)


def no_clock(mode: str) -> Optional[str]:
    """``review::no_clock``: why a run had no clock to measure latencies by (``None``: a
    realtime run), from its ``mode``."""
    if mode == "realtime":
        return None
    return {
        "lockstep": "lock-step",
        "lock-step": "lock-step",
        "inprocess": "in-process",
        "in-process": "in-process",
        "resim": "re-simulated in lock-step",
        "resim-free": "re-simulated in lock-step",
    }.get(mode, "not a realtime run")


def printed(
    s: dict,
    unanswered: List[dict],
    incomplete_lines: List[str],
    run_counts: Optional[Tuple[int, int]],
) -> str:
    """``review::printed``: what ``review`` prints after the table (the timing, the gaps and
    the notes). ``unanswered``: the coverage's never-answered spans; ``run_counts``: the run's
    own (deadline misses, skipped ticks) from its ``run_result``, if it has them."""
    out = []
    t = s["timing"]
    why = no_clock(s["mode"])
    if t is not None and why is not None:
        out.append(
            f"timing from /timing: loop latency: no clock ({why}), no latency figures; "
            f"{t['deadline_misses']} deadline misses, {t['skipped_ticks']} skipped ticks; "
            f"{t['voltages_lost']} voltages and {t['states_lost']} states never came"
        )
    elif t is None and why is not None:
        out.append(
            f"timing: loop latency: no clock ({why}), no latency figures; the recording has no "
            "/timing rows"
        )
    elif t is not None:
        p = lambda x: f"p50 {rust_fixed(x['p50'], 1)} us, p99 {rust_fixed(x['p99'], 1)} us"  # noqa: E731
        h = t["hops_us"]
        out.append(
            f"timing from /timing: loop latency {p(t['loop_latency_us'])}; state latency "
            f"{p(t['state_latency_us'])}; {t['deadline_misses']} deadline misses, "
            f"{t['skipped_ticks']} skipped ticks; {t['voltages_lost']} voltages and "
            f"{t['states_lost']} states never came"
        )
        out.append(
            "loop hop by hop, p50 us: "
            + ", ".join(
                f"{name} {rust_fixed(h[key]['p50'], 1)}"
                for name, key in (
                    ("release -> plant", "release_to_plant"),
                    ("plant step", "plant_step"),
                    ("state -> controller", "state_to_controller"),
                    ("controller step", "controller_step"),
                    ("voltage -> plant", "voltage_to_plant"),
                )
            )
        )
    out.extend(incomplete_lines)
    gaps = s["recording_gaps"]
    for g in gaps:
        out.append(
            f"recording gap: {g['ticks']} tick{'' if g['ticks'] == 1 else 's'} from tick "
            f"{g['first_tick']} (t = {rust_fixed(g['t_s'], 3)} s)"
        )
    n = _total(unanswered)
    if n > 0:
        out.append(
            f"{n} released tick(s) the plant never answered (no state, so not in the recording; "
            "not a gap of it)"
        )
    if gaps:
        undecided = ""
        if t is not None and t["undecided_ticks"] > 0:
            undecided = (
                f"; the deadline of {t['undecided_ticks']} tick(s) right before them is undecided"
            )
        out.append(
            f"the recording lacks {_total(gaps)} tick(s) in {len(gaps)} gap(s) (their records "
            "never reached the file): not counted as deadline misses or skipped ticks" + undecided
        )
    if run_counts is not None and t is not None:
        if tuple(run_counts) != (t["deadline_misses"], t["skipped_ticks"]):
            out.append(
                f"note: the run itself counted {run_counts[0]} deadline misses and "
                f"{run_counts[1]} skipped ticks (its run_result); the recording shows "
                f"{t['deadline_misses']} and {t['skipped_ticks']}"
                + ("; the others fall in its gaps" if gaps else "")
            )
    if s["truncated"]:
        out.append(
            f"note: the recording is truncated (a killed run); the review covers its "
            f"{s['ticks']} complete ticks"
        )
    return "".join(line + "\n" for line in out)
