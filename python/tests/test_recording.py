"""puma_rt.recording: the arithmetic of the figures (hdrhistogram, the high-pass, the tick
ranges, Rust's rounding), and small recordings written here with the mcap writer: open, topics,
windows, the summary, truncated and bad files, the command line. That the figures equal
``puma-supervisor review``'s on real runs, bit for bit, is checked by
``supervisor/tests/python_recording.rs``. Skipped without mcap and NumPy."""

import json
import math
import os
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

try:
    import numpy as np
    from mcap.writer import CompressionType, Writer

    import puma_rt.recording as pr
    from puma_rt.recording import figures as f

    HAVE = True
except ImportError as e:  # pragma: no cover - the package's optional extra
    HAVE = False
    WHY = str(e)

DT = 0.001
DT_NS = 1_000_000


def joints(values, key="position"):
    return {"joints": [{"name": f"joint{i + 1}", key: v, "velocity": 0.0, "effort": 0.0} for i, v in enumerate(values)]}


def write_run(path, ticks, timing=True, cartesian=False, chunk_size=4096, extra_log=()):
    """A small recording of ``ticks`` (a list of seq) with the writer's topics and fields:
    q_d = 0.01 k, q = 0.01 k - e_k (e_k = 1e-3 sin k), v_applied = sin k, saturated on joint 1
    every 10th tick; its ``/timing`` rows have a state latency of 10 + k µs."""
    f_out = open(path, "wb")
    w = Writer(f_out, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    w.start(profile="", library="test")
    schema = w.register_schema("s", "jsonschema", b"{}")
    ch = {
        t: w.register_channel(t, "json", schema)
        for t in ("/joint_states", "/joint_states/desired", "/control", "/tracking", "/plant/disturbance", "/timing", "/log")
    }
    w.add_metadata(
        "run",
        {
            "scenario": "test-case",
            "controller": "ansmc",
            "mode": "lockstep" if timing else "inprocess",
            "dt_s": "0.001",
            "seed": "7",
            "cartesian": "true" if cartesian else "false",
            "ticks_scheduled": str(max(ticks) + 1),
        },
    )
    for k in ticks:
        t = k * DT_NS
        e = 1e-3 * math.sin(k)
        q_d = [0.01 * k] * 6
        q = [0.01 * k - e] * 6
        v = [math.sin(k + i) for i in range(6)]
        put = lambda topic, d: w.add_message(ch[topic], log_time=t, publish_time=t, data=json.dumps(d).encode())  # noqa: E731
        put("/joint_states", joints(q))
        put("/joint_states/desired", {"joints": [{"name": "j", "position": x, "velocity": 0.0, "acceleration": 0.0} for x in q_d]})
        put(
            "/control",
            {
                "seq": k,
                "controller": "ansmc",
                "voltage_received": True,
                "v_cmd": v,
                "v_applied": v,
                "saturated": [k % 10 == 0] + [False] * 5,
                "sigma": [0.5] * 6,
                "u_eq": [0.0] * 6,
                "corrective": [0.0] * 6,
                "weight_norm": 1.0,
            },
        )
        track = {"seq": k, "e": [a - b for a, b in zip(q_d, q)], "ed": [0.0] * 6}
        if cartesian:
            track.update(x_d=[0.5, 0.0, 0.5], x=[0.5, 0.0, 0.5], distance_mm=abs(e) * 1e3)
        put("/tracking", track)
        put("/plant/disturbance", {"seq": k, "d": [0.0] * 6})
        if timing:
            put(
                "/timing",
                {
                    "seq": k,
                    "wake_latency_us": None,
                    "state_latency_us": 10.0 + k,
                    "loop_latency_us": None,
                    "plant_compute_us": 5.0,
                    "controller_compute_us": 2.0,
                    "miss": False,
                    "skipped_ticks": 0,
                    "recording_gap_ticks": 0,
                    "unanswered_ticks": 0,
                    "miss_undecided": False,
                    "counted": True,
                    "clocked": False,
                },
            )
    for k, text in extra_log:
        w.add_message(ch["/log"], log_time=k * DT_NS, publish_time=k * DT_NS, data=json.dumps({"level": 3, "message": text, "name": "supervisor"}).encode())
    w.add_metadata("run_result", {"outcome": json.dumps({"status": "completed"})})
    w.finish()
    f_out.close()


@unittest.skipUnless(HAVE, "mcap and NumPy are not installed (pip install './python[recording]')")
class Arithmetic(unittest.TestCase):
    def test_rust_rounding_and_max(self):
        self.assertEqual(f.round_half_away(2.5), 3.0)
        self.assertEqual(f.round_half_away(-2.5), -3.0)
        self.assertEqual(f.round_half_away(0.49999999999999994), 0.0)
        self.assertEqual(f.rust_max(float("nan"), 1.0), 1.0)
        self.assertEqual(f.rust_max(1.0, float("nan")), 1.0)

    def test_histogram_is_hdrhistogram_with_3_digits(self):
        h = f.Histogram()
        self.assertEqual(h.percentiles()["count"], 0)
        h.record_ns(1000)  # below 2048: exact
        self.assertEqual(h.percentiles()["p50"], 1.0)
        h = f.Histogram()
        h.record_ns(123456)  # in [65536, 131072): steps of 64, highest equivalent 123519
        p = h.percentiles()
        self.assertEqual((p["p50"], p["max"], p["count"]), (123.519, 123.519, 1))
        h = f.Histogram()
        for v in range(1, 1001):
            h.record_ns(v * 1000)
        p = h.percentiles()
        for k, want in (("p50", 500.0), ("p90", 900.0), ("p99", 990.0), ("p999", 999.0), ("max", 1000.0)):
            self.assertLessEqual(abs(p[k] - want), want * 1e-3, k)
        h.record_ns(0)  # recorded as 1 ns
        h.record_ns(2**64 - 1)  # saturates at 100 s
        self.assertGreaterEqual(h.percentiles()["max"], 1e8 * 0.999)

    def test_the_high_pass_is_scipys_bit_for_bit(self):
        # scipy.signal.butter(4, 50, "highpass", fs=1000)
        b = ["0x1.52f3bd6470487p-1", "-0x1.52f3bd6470487p+1", "0x1.fc6d9c16a86cap+1", "-0x1.52f3bd6470487p+1", "0x1.52f3bd6470487p-1"]
        a = ["0x1.0000000000000p+0", "-0x1.971f29f9e82b2p+1", "0x1.ee3b9dce370f6p+1", "-0x1.0e5b1b4f22edbp+1", "0x1.c0c893d3f7cc6p-2"]
        got_b, got_a = f.butterworth_highpass(50.0, 0.001)
        self.assertEqual([x.hex() for x in got_b], [float.fromhex(x).hex() for x in b])
        self.assertEqual([x.hex() for x in got_a], [float.fromhex(x).hex() for x in a])
        self.assertIsNone(f.butterworth_highpass(50.0, 0.01))

    def test_ranges(self):
        r = f.Ranges([(5, 8), (1, 3), (3, 4), (10, 12)])
        self.assertEqual(r.pairs(), [(1, 4), (5, 8), (10, 12)])
        self.assertEqual(r.count_in(2, 11), 2 + 3 + 1)
        self.assertEqual(r.outside(0, 13), [(0, 1), (4, 5), (8, 10), (12, 13)])
        self.assertEqual(r.inside(0, 13), [(1, 4), (5, 8), (10, 12)])
        self.assertTrue(r.contains(7) and not r.contains(8))

    def test_the_writers_lines_parse(self):
        self.assertEqual(f._skip_line("release more than a period late: 13 tick(s) skipped from tick 918"), (918, 13))
        self.assertEqual(
            f._miss_line("deadline miss: voltage 1684 did not reach the plant before the next release (1 in a row); the last voltage is held"),
            1684,
        )
        self.assertEqual(
            f._incomplete_line(
                "recording incomplete: 7801 record(s) dropped because the writer fell behind, between ticks 4076 and 6029 (t = 4.076 s to 6.029 s)"
            ),
            (4076, 6029),
        )
        self.assertEqual(f._not_answered_line("not answered, as in the recorded run: 8 tick(s) from tick 61"), (61, 8))
        self.assertIsNone(f._skip_line("run start: x"))


@unittest.skipUnless(HAVE, "mcap and NumPy are not installed (pip install './python[recording]')")
class Files(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.TemporaryDirectory()

    def tearDown(self):
        self.dir.cleanup()

    def path(self, name):
        return os.path.join(self.dir.name, name)

    def test_open_topic_windows_and_summary(self):
        p = self.path("run.mcap")
        ticks = list(range(2500))
        write_run(p, ticks, cartesian=True)
        rec = pr.open(p)
        self.assertTrue(rec.complete)
        self.assertEqual((rec.scenario, rec.controller, rec.mode, rec.seed), ("test-case", "ansmc", "lockstep", 7))
        self.assertEqual(rec.message_counts["/tracking"], 2500)
        tr = rec.topic("/tracking")
        e = np.array([1e-3 * math.sin(k) for k in ticks])
        self.assertEqual(tr.e.shape, (2500, 6))
        np.testing.assert_allclose(tr.e[:, 0], e, atol=1e-15)
        np.testing.assert_array_equal(tr.tick, np.arange(2500))
        np.testing.assert_allclose(tr.time, np.arange(2500) * 1e-3)
        part = rec.topic("/control", start=1.0, end=1.5)
        np.testing.assert_array_equal(part.seq, np.arange(1000, 1500))
        self.assertEqual(part.sigma.shape, (500, 6))
        # Windows: every message once, in order, one window at a time.
        seen, starts = [], []
        for w in rec.windows(seconds=0.4, topics=["/tracking", "/timing"]):
            starts.append(w.start)
            seen.extend(w["/tracking"].seq.tolist())
            self.assertTrue(np.all((w["/timing"].time >= w.start) & (w["/timing"].time < w.end + 1e-12)))
        self.assertEqual(seen, ticks)
        self.assertEqual(len(starts), 7)
        # The summary: the formulas of summary.json on these ticks.
        s = rec.summary()
        self.assertEqual(s["ticks"], 2500)
        self.assertAlmostEqual(s["duration_s"], 2.5)
        q_d = np.array([0.01 * k for k in ticks])
        err = q_d - (q_d - e)
        self.assertAlmostEqual(s["tracking"]["rms_rad"][0], math.sqrt(np.mean(err**2)), places=15)
        self.assertEqual(s["tracking"]["max_rad"][0], float(np.max(np.abs(err))))
        self.assertAlmostEqual(s["tracking"]["cartesian_max_mm"], float(np.max(np.abs(e))) * 1e3, places=12)
        v = np.sin(np.arange(1, 2500))  # the first tick only starts the series
        self.assertAlmostEqual(s["control"]["energy_v2s"][0], float(np.sum(v * v * DT)), places=10)
        self.assertAlmostEqual(s["control"]["saturated_fraction"][0], 249 / 2499, places=15)
        self.assertAlmostEqual(s["control"]["total_variation_v_per_s"][0], float(np.sum(np.abs(np.diff(v)))) / 2.5, places=9)
        self.assertEqual(s["timing"]["state_latency_us"]["count"], 2500)
        # The 1250th of 10..2509 µs is 1259 µs: 1 259 000 ns, in steps of 1024 ns there.
        self.assertEqual(s["timing"]["state_latency_us"]["p50"], 1259.519)
        self.assertEqual(s["recording_gaps"], [])
        self.assertFalse(s["truncated"])

    def test_gaps_and_skips(self):
        p = self.path("gaps.mcap")
        ticks = [k for k in range(300) if not (100 <= k < 110 or 200 <= k < 205)]
        write_run(p, ticks, extra_log=[(200, "release more than a period late: 5 tick(s) skipped from tick 200")])
        s = pr.open(p).summary()
        self.assertEqual(s["recording_gaps"], [{"first_tick": 100, "ticks": 10, "t_s": 0.1}])
        self.assertEqual(s["timing"]["skipped_ticks"], 5)
        self.assertEqual(s["ticks"], 285)

    def test_a_truncated_file_reads_to_its_last_chunk(self):
        p = self.path("run.mcap")
        write_run(p, list(range(2000)))
        with open(p, "rb") as fh:
            data = fh.read()
        cut = self.path("cut.mcap")
        with open(cut, "wb") as fh:
            fh.write(data[: len(data) // 2])
        rec = pr.open(cut)
        self.assertFalse(rec.complete)
        self.assertIn("/tracking", rec.topics)
        n = len(rec.topic("/tracking"))
        self.assertTrue(0 < n < 2000, n)
        s = rec.summary()
        self.assertTrue(s["truncated"])
        self.assertLessEqual(s["ticks"], n)

    def test_bad_files_are_named(self):
        with self.assertRaises(FileNotFoundError) as c:
            pr.open(self.path("missing.mcap"))
        self.assertIn("missing.mcap", str(c.exception))
        bad = self.path("bad.mcap")
        with open(bad, "wb") as fh:
            fh.write(b"not an mcap file at all")
        with self.assertRaises(pr.RecordingError) as c:
            pr.open(bad)
        self.assertIn("bad.mcap", str(c.exception))
        with self.assertRaises(ValueError):
            next(pr.open(self._small()).windows(seconds=0))

    def _small(self):
        p = self.path("small.mcap")
        write_run(p, list(range(50)))
        return p

    def test_the_command_line_names_the_file_without_a_traceback(self):
        env = dict(os.environ, PYTHONPATH=ROOT)
        for args in (["summary", self.path("missing.mcap")], ["info", __file__]):
            out = subprocess.run([sys.executable, "-m", "puma_rt.recording", *args], capture_output=True, text=True, env=env)
            self.assertEqual(out.returncode, 1, out.stderr)
            self.assertIn(os.path.basename(args[1]), out.stderr)
            self.assertNotIn("Traceback", out.stderr)
        out = subprocess.run([sys.executable, "-m", "puma_rt.recording", "summary", self._small()], capture_output=True, text=True, env=env)
        self.assertEqual(out.returncode, 0, out.stderr)
        self.assertEqual(json.loads(out.stdout)["ticks"], 50)


if __name__ == "__main__":
    unittest.main()
