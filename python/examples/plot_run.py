"""The tracking error of a recorded run, joint by joint (and, for the butterfly, the
wrist-centre distance), drawn with matplotlib from its ``run.mcap``.

    python3 python/examples/plot_run.py runs/<id>/run.mcap --out errors.png
    python3 python/examples/plot_run.py runs/<id>/run.mcap            # a window on screen

The file is read in windows of simulated time (``--window``, 10 s by default), so a long
recording is drawn in flat memory: each window is reduced to at most ``--points`` points per
joint over the whole run (min and max of each bucket, so no peak is lost), and only those are
kept. Needs ``pip install "./python[recording,plot]"`` (mcap, NumPy, matplotlib).
"""

import argparse
import sys

import numpy as np

import puma_rt.recording as pr


def envelope(time, values, t0, width):
    """Per bucket of ``width`` s from ``t0``: (bucket index, min, max) of ``values`` (n, k)."""
    b = np.floor((time - t0) / width).astype(np.int64)
    keys, first = np.unique(b, return_index=True)
    lo = np.minimum.reduceat(values, first, axis=0)
    hi = np.maximum.reduceat(values, first, axis=0)
    return keys, lo, hi


def collect(rec, window_s, points):
    """The envelope of ``/tracking`` (e, mrad; distance_mm) over the run, window by window."""
    length = rec.duration_s
    if length is None:  # a truncated file has no statistics: size the buckets by the scenario
        length = (rec.ticks_scheduled or 0) * rec.dt_s
    width = max(length / max(points, 1), rec.dt_s)
    buckets = {}  # bucket -> [lo (7,), hi (7,)]
    sq, n = np.zeros(6), 0
    for w in rec.windows(seconds=window_s, topics=["/tracking"]):
        t = w["/tracking"]
        if len(t) == 0:
            continue
        sq += (t.e**2).sum(axis=0)
        n += len(t)
        v = np.concatenate([t.e * 1e3, t.distance_mm[:, None]], axis=1)
        keys, lo, hi = envelope(t.time, v, 0.0, width)
        for k, a, b in zip(keys.tolist(), lo, hi):
            if k in buckets:
                buckets[k][0] = np.fmin(buckets[k][0], a)
                buckets[k][1] = np.fmax(buckets[k][1], b)
            else:
                buckets[k] = [a, b]
    keys = sorted(buckets)
    centre = (np.array(keys, dtype=float) + 0.5) * width
    lo = np.array([buckets[k][0] for k in keys]).reshape(len(keys), 7)
    hi = np.array([buckets[k][1] for k in keys]).reshape(len(keys), 7)
    return centre, lo, hi, np.sqrt(sq / max(n, 1))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mcap", help="the recording (run.mcap)")
    p.add_argument("--out", help="write the figure to this file (PNG) instead of showing it")
    p.add_argument("--window", type=float, default=10.0, help="seconds read at a time (10)")
    p.add_argument("--points", type=int, default=2000, help="buckets over the run (2000)")
    args = p.parse_args(argv)
    if args.out:
        import matplotlib

        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    try:
        rec = pr.open(args.mcap)
        t, lo, hi, rms = collect(rec, args.window, args.points)
    except (OSError, pr.RecordingError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    if len(t) == 0:
        print(f"error: {args.mcap}: no /tracking messages to draw", file=sys.stderr)
        return 1
    cartesian = bool(np.isfinite(hi[:, 6]).any())
    rows = 2 if cartesian else 1
    fig, axes = plt.subplots(rows, 1, figsize=(10, 3.6 * rows), sharex=True, squeeze=False)
    ax = axes[0][0]
    for j in range(6):
        label = f"joint {j + 1} (rms {rms[j] * 1e3:.4f} mrad)"
        line = ax.plot(t, hi[:, j], lw=0.8, label=label)[0]
        ax.fill_between(t, lo[:, j], hi[:, j], color=line.get_color(), alpha=0.35, lw=0)
    ax.set_ylabel("e = q_d - q (mrad)")
    ax.axhline(0.0, color="k", lw=0.5)
    ax.legend(fontsize=7, ncol=3, loc="upper right")
    ax.set_title(
        f"{rec.scenario} · {rec.controller.upper()} · {rec.mode}: tracking error"
        + ("" if rec.complete else " (truncated recording)")
    )
    if cartesian:
        bx = axes[1][0]
        bx.fill_between(t, lo[:, 6], hi[:, 6], color="C3", alpha=0.5, lw=0)
        bx.plot(t, hi[:, 6], color="C3", lw=0.8)
        bx.set_ylabel("wrist-centre error (mm)")
    axes[-1][0].set_xlabel("t (s)")
    fig.tight_layout()
    if args.out:
        fig.savefig(args.out, dpi=120)
        print(f"wrote {args.out}")
    else:
        plt.show()
    return 0


if __name__ == "__main__":
    sys.exit(main())
