#!/usr/bin/env python3
"""Reference values for the chattering metric (`supervisor/src/chatter.rs`), computed with scipy.

Writes `butterworth_scipy.json` next to this file:

- the coefficients `b, a` of `scipy.signal.butter(4, 50, "highpass", fs=1/dt)` for several steps;
- for dt = 1 ms and dt = 0.5 ms, a few deterministic test signals (their formulas are in the JSON;
  the Rust test `supervisor/tests/chatter.rs` regenerates them), the RMS over every sample of
  `scipy.signal.lfilter(b, a, x)` (zero initial state) and the first output samples.

The Rust test reads only the JSON: it needs neither Python nor scipy. Regenerate with

    python3 supervisor/tests/data/butterworth_scipy.py

(needs `pip install scipy`; the file records the versions used).
"""

import datetime
import json
import pathlib
import platform
import sys

import numpy as np
import scipy
import scipy.signal

CUTOFF_HZ = 50.0
ORDER = 4
# Steps whose coefficients are checked (fs = 250 Hz .. 4 kHz).
DESIGN_DTS = [0.004, 0.002, 0.001, 0.0005, 0.00025]
# Steps whose filtered test signals are checked, with the number of samples of each signal.
SIGNAL_DTS = [(0.001, 2000), (0.0005, 4000)]
# Output samples stored per signal, for a sample-by-sample check.
HEAD = 32


def signals(dt, n):
    """The test signals: name -> (formula as the Rust test evaluates it, samples)."""
    k = np.arange(n, dtype=np.float64)
    t = k * dt
    nyquist = 0.5 / dt
    duration = n * dt
    f0, f1 = 1.0, 0.8 * nyquist
    two_pi = 2.0 * np.pi
    return {
        "step": ("2.5 for every sample (0 before the series)", np.full(n, 2.5)),
        "sines": (
            "sin(2 pi 30 t) + 0.5 sin(2 pi 200 t), t = k dt",
            np.sin(two_pi * 30.0 * t) + 0.5 * np.sin(two_pi * 200.0 * t),
        ),
        "chirp": (
            "sin(2 pi (f0 t + (f1 - f0) t^2 / (2 T))), f0 = 1 Hz, f1 = 0.8 fs/2, T = n dt",
            np.sin(two_pi * (f0 * t + (f1 - f0) * t * t / (2.0 * duration))),
        ),
        "alternating": ("3 + (-1)^k (the Nyquist frequency on an offset)", 3.0 + (-1.0) ** k),
        "low_frequency": (
            "4 + sin(2 pi 2 t) (almost nothing above 50 Hz)",
            4.0 + np.sin(two_pi * 2.0 * t),
        ),
    }


def main():
    out = pathlib.Path(__file__).with_name("butterworth_scipy.json")
    designs = []
    for dt in DESIGN_DTS:
        b, a = scipy.signal.butter(ORDER, CUTOFF_HZ, "highpass", fs=1.0 / dt)
        designs.append({"dt_s": dt, "b": b.tolist(), "a": a.tolist()})
    cases = []
    for dt, n in SIGNAL_DTS:
        b, a = scipy.signal.butter(ORDER, CUTOFF_HZ, "highpass", fs=1.0 / dt)
        for name, (formula, x) in signals(dt, n).items():
            y = scipy.signal.lfilter(b, a, x)
            cases.append(
                {
                    "signal": name,
                    "formula": formula,
                    "dt_s": dt,
                    "samples": n,
                    "rms": float(np.sqrt(np.mean(y * y))),
                    "y_head": y[:HEAD].tolist(),
                    "y_last": float(y[-1]),
                }
            )
    doc = {
        "provenance": {
            "script": "supervisor/tests/data/butterworth_scipy.py",
            "command": "python3 supervisor/tests/data/butterworth_scipy.py",
            "design": f"scipy.signal.butter({ORDER}, {CUTOFF_HZ}, 'highpass', fs=1/dt)",
            "filter": "scipy.signal.lfilter(b, a, x) (zero initial state); rms = sqrt(mean(y**2))",
            "python": platform.python_version(),
            "scipy": scipy.__version__,
            "numpy": np.__version__,
            "platform": platform.platform(),
            "date_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        },
        "cutoff_hz": CUTOFF_HZ,
        "order": ORDER,
        "designs": designs,
        "cases": cases,
    }
    out.write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {out} ({len(designs)} designs, {len(cases)} cases)", file=sys.stderr)


if __name__ == "__main__":
    main()
