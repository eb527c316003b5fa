"""The PD example: its arithmetic, its gains, the scenario helpers."""

import importlib.util
import os
import random
import re
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)

from puma_rt import pd_defaults, scenario as sc  # noqa: E402
from puma_rt.controller import Reference, StateView  # noqa: E402


def load_example(name):
    spec = importlib.util.spec_from_file_location(name, os.path.join(ROOT, "examples", name + ".py"))
    mod = importlib.util.module_from_spec(spec)
    sys.path.insert(0, os.path.join(ROOT, "examples"))
    try:
        spec.loader.exec_module(mod)
    finally:
        sys.path.pop(0)
    return mod


def views(q, qd, q_d, qd_d, seq=7):
    return (
        StateView(seq, list(q), list(qd), 0, None),
        Reference(seq, seq * 1e-3, list(q_d), list(qd_d), [0.0] * 6, None, None),
    )


class PdLaw(unittest.TestCase):
    def test_defaults(self):
        for g in (pd_defaults.KP, pd_defaults.KD):
            self.assertEqual(len(g), 6)
            self.assertTrue(all(isinstance(x, float) and x >= 0.0 for x in g))
        self.assertEqual(pd_defaults.pd_gains({}), (pd_defaults.KP, pd_defaults.KD))

    def test_defaults_are_the_rust_ones(self):
        path = os.path.join(ROOT, "..", "shared", "scenario", "src", "controller.rs")
        if not os.path.exists(path):
            self.skipTest("not in the puma-rt workspace")
        with open(path) as f:
            text = f.read()
        for fn, py in (("pd_kp", pd_defaults.KP), ("pd_kd", pd_defaults.KD)):
            body = re.search(r"fn %s\(\) -> JointGains \{\s*JointGains(?:::uniform)?\(([^)]*)\)" % fn, text)
            self.assertIsNotNone(body, fn)
            vals = [float(x) for x in body.group(1).strip("[] ").split(",") if x.strip()]
            self.assertEqual(vals if len(vals) == 6 else vals * 6, py, fn)

    def test_gains_from_the_scenario(self):
        kp, kd = pd_defaults.pd_gains({"controller": {"pd": {"kp": [1, 2, 3, 4, 5, 6.5]}}})
        self.assertEqual(kp, [1.0, 2.0, 3.0, 4.0, 5.0, 6.5])
        self.assertEqual(kd, pd_defaults.KD)
        kp, kd = pd_defaults.pd_gains({"controller": {"pd": {"kd": 2}}})
        self.assertEqual(kd, [2.0] * 6)
        for bad in ([1, 2, 3], [-1, 0, 0, 0, 0, 0], [float("nan")] * 6, "x", [True] * 6):
            with self.assertRaises(ValueError, msg=repr(bad)):
                pd_defaults.pd_gains({"controller": {"pd": {"kp": bad}}})
        # the defaults are not handed out for the caller to change
        kp, _ = pd_defaults.pd_gains({})
        first = pd_defaults.KP[0]
        kp[0] = -5.0
        self.assertEqual(pd_defaults.KP[0], first)

    def test_bit_for_bit_kp_e_plus_kd_ed(self):
        pd = load_example("pd").PD()
        pd.setup({"controller": {"pd": {"kp": [300, 250.5, 1e3, 7, 0.1, 3], "kd": [15, 0.3, 2, 9, 1e-3, 0]}}})
        rng = random.Random(1)
        for _ in range(1000):
            q, qd, q_d, qd_d = ([rng.uniform(-3, 3) for _ in range(6)] for _ in range(4))
            v = pd.on_state(*views(q, qd, q_d, qd_d))
            self.assertEqual(len(v), 6)
            for i in range(6):
                e = q_d[i] - q[i]
                ed = qd_d[i] - qd[i]
                want = pd.kp[i] * e + pd.kd[i] * ed
                self.assertEqual(v[i].hex(), want.hex())

    def test_example_values(self):
        pd = load_example("pd").PD()
        pd.setup({})
        kp, kd = pd_defaults.KP, pd_defaults.KD
        v = pd.on_state(*views([0.1, -0.2, 0.3, 0, 0.5, -0.6], [1, 0, -1, 0.25, 0, 2], [0, 0, 0.5, 0.1, 0.5, 0], [0] * 6))
        self.assertAlmostEqual(v[0], kp[0] * -0.1 + kd[0] * -1.0)
        self.assertAlmostEqual(v[3], kp[3] * 0.1 + kd[3] * -0.25)
        self.assertAlmostEqual(v[5], kp[5] * 0.6 + kd[5] * -2.0)

    def test_numpy_example_agrees(self):
        try:
            import numpy  # noqa: F401
        except ImportError:
            self.skipTest("NumPy not installed")
        pd, npd = load_example("pd").PD(), load_example("numpy_pd").NumpyPD()
        pd.setup({})
        npd.setup({})
        rng = random.Random(2)
        for _ in range(100):
            args = [[rng.uniform(-3, 3) for _ in range(6)] for _ in range(4)]
            a = pd.on_state(*views(*args))
            b = [float(x) for x in npd.on_state(*views(*args))]
            self.assertEqual([x.hex() for x in a], [x.hex() for x in b])

    def test_raises_example(self):
        r = load_example("raises").Raises()
        r.setup({})
        r.on_state(*views([0] * 6, [0] * 6, [0] * 6, [0] * 6, seq=499))
        with self.assertRaisesRegex(RuntimeError, "law diverged at tick 500"):
            r.on_state(*views([0] * 6, [0] * 6, [0] * 6, [0] * 6, seq=500))


class ScenarioHelpers(unittest.TestCase):
    def test_get_and_joint_vector(self):
        s = {"dt_s": 0.002, "controller": {"pd": {"kp": 5}}}
        self.assertEqual(sc.get(s, "controller.pd.kp"), 5)
        self.assertIsNone(sc.get(s, "controller.smc.k"))
        self.assertEqual(sc.get(s, "dt_s.x", "d"), "d")
        self.assertEqual(sc.joint_vector(s, "controller.pd.kp"), [5.0] * 6)
        with self.assertRaises(ValueError):
            sc.joint_vector(s, "controller.pd.kd")
        self.assertEqual(sc.dt_s(s), 0.002)
        self.assertEqual(sc.dt_s({}), 0.001)

    def test_load_the_workspace_scenarios(self):
        d = os.path.join(ROOT, "..", "scenarios")
        if not os.path.isdir(d):
            self.skipTest("not in the puma-rt workspace")
        for f in os.listdir(d):
            if f.endswith(".toml"):
                s = sc.load_scenario(os.path.join(d, f))
                self.assertIn("reference", s)
                pd_defaults.pd_gains(s)


if __name__ == "__main__":
    unittest.main()
