"""The run a controller joins: the supervisor's environment, or the command line."""

import os
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from puma_rt import env as E  # noqa: E402
from puma_rt.controller import apply_rt  # noqa: E402

UID = os.geteuid()


class FromEnvironment(unittest.TestCase):
    def test_supervisor_environment(self):
        env = {
            "PUMA_RUN_ID": "12-ab",
            "PUMA_SCENARIO": "/x/s.toml",
            "PUMA_IPC_ROOT": "/tmp/r",
            "PUMA_IPC_PREFIX": "puma_7_",
            "PUMA_SERVICE_PREFIX": "puma/12-ab",
            "PUMA_NODE_NAME": "puma-controller/12-ab",
            "PUMA_PARENT_PID": "99",
            "PUMA_CONNECT_TIMEOUT_MS": "500",
            "PUMA_WATCHDOG_MS": "30000",
            "PUMA_CORE": "1",
            "PUMA_FIFO_PRIORITY": "78",
            "PUMA_MLOCKALL": "1",
        }
        c = E.from_environment(["--gain", "3", "--run-id", "ignored"], env)
        self.assertEqual(c.run_id, "12-ab")
        self.assertEqual(c.scenario_path, "/x/s.toml")
        self.assertEqual(c.ipc_root, "/tmp/r/")
        self.assertEqual(c.ipc_prefix, "puma_7_")
        self.assertEqual(c.service("tick"), "puma/12-ab/tick")
        self.assertEqual(c.service("plant/wake"), "puma/12-ab/plant/wake")
        self.assertEqual(c.node_name, "puma-controller/12-ab")
        self.assertEqual((c.parent_pid, c.connect_timeout_ms, c.watchdog_ms), (99, 500, 30000))
        self.assertEqual((c.core, c.fifo_priority, c.mlockall), (1, 78, True))
        # with the environment, argv is all the user's
        self.assertEqual(c.rest, ["--gain", "3", "--run-id", "ignored"])

    def test_environment_defaults(self):
        c = E.from_environment([], {"PUMA_RUN_ID": "5", "PUMA_SCENARIO": "s.toml", "PUMA_IPC_ROOT": "/tmp/q/"})
        self.assertEqual(c.ipc_prefix, f"puma_{UID}_")
        self.assertEqual(c.service_prefix, "puma/5")
        self.assertEqual(c.node_name, "puma-controller/5")
        self.assertEqual((c.parent_pid, c.connect_timeout_ms, c.watchdog_ms), (None, 10000, 1000))
        self.assertEqual((c.core, c.fifo_priority, c.mlockall), (None, None, False))
        self.assertFalse(E.from_environment([], {"PUMA_RUN_ID": "5", "PUMA_SCENARIO": "s", "PUMA_MLOCKALL": "0"}).mlockall)
        with self.assertRaises(E.ConfigError):
            E.from_environment([], {"PUMA_RUN_ID": "5"})
        with self.assertRaises(E.ConfigError):
            E.from_environment([], {"PUMA_RUN_ID": "5", "PUMA_SCENARIO": "s", "PUMA_CORE": "one"})

    def test_command_line(self):
        with tempfile.TemporaryDirectory(dir="/tmp") as d:
            env = {"PUMA_IPC_ROOT": os.path.join(d, "r")}
            argv = [
                "--run-id", "77-f", "--scenario", "/s.toml", "--watchdog-ms", "30000",
                "--connect-timeout-ms", "300000", "--handoff", "event", "--core", "0",
                "--mlockall", "--run", "3", "--gain=2", "pos",
            ]
            c = E.from_environment(argv, env)
            self.assertEqual(c.run_id, "77-f")
            self.assertEqual(c.scenario_path, "/s.toml")
            self.assertEqual(c.ipc_root, os.path.join(d, "r") + "/")
            self.assertTrue(os.path.isdir(c.ipc_root))
            self.assertEqual(os.stat(c.ipc_root).st_mode & 0o777, 0o700)
            self.assertEqual(c.ipc_prefix, f"puma_{UID}_")
            self.assertEqual(c.service("voltage"), "puma/77-f/voltage")
            self.assertEqual(c.node_name, "puma-controller/77-f")
            self.assertEqual((c.watchdog_ms, c.connect_timeout_ms, c.core, c.mlockall), (30000, 300000, 0, True))
            self.assertIsNone(c.parent_pid)
            # the user's arguments are left alone, and --run is not taken for --run-id
            self.assertEqual(c.rest, ["--run", "3", "--gain=2", "pos"])

    def test_command_line_needs_run_id_and_scenario(self):
        with self.assertRaises(E.ConfigError):
            E.from_environment(["--run-id", "1"], {})
        with self.assertRaises(E.ConfigError):
            E.from_environment([], {})


class Root(unittest.TestCase):
    def test_candidates_in_order(self):
        self.assertEqual(E.root_candidate({"PUMA_IPC_ROOT": "/x/y"}, 5), "/x/y")
        self.assertEqual(E.root_candidate({"PUMA_IPC_ROOT": ""}, 5), "/tmp/puma-rt-5")
        self.assertEqual(E.root_candidate({"TMPDIR": "/var/t"}, 5), "/var/t/puma-rt-5")
        self.assertEqual(E.root_candidate({"XDG_RUNTIME_DIR": "/nonexistent-xdg"}, 5), "/tmp/puma-rt-5")
        self.assertEqual(E.root_candidate({"XDG_RUNTIME_DIR": "relative"}, 5), "/tmp/puma-rt-5")
        with tempfile.TemporaryDirectory(dir="/tmp") as d:
            self.assertEqual(E.root_candidate({"XDG_RUNTIME_DIR": d}, UID), os.path.join(d, "puma-rt"))
            # not the user's
            self.assertEqual(E.root_candidate({"XDG_RUNTIME_DIR": d}, UID + 1), f"/tmp/puma-rt-{UID + 1}")

    def test_prepare_refuses_what_is_not_the_users(self):
        with tempfile.TemporaryDirectory(dir="/tmp") as d:
            with self.assertRaises(E.ConfigError):
                E.prepare_root(d, UID + 1)
            link = os.path.join(d, "l")
            os.symlink(d, link)
            with self.assertRaisesRegex(E.ConfigError, "symbolic link"):
                E.prepare_root(link)
            f = os.path.join(d, "f")
            open(f, "w").close()
            with self.assertRaisesRegex(E.ConfigError, "not a directory"):
                E.prepare_root(f)
        with self.assertRaises(E.ConfigError):
            E.prepare_root("relative/dir")
        with self.assertRaisesRegex(E.ConfigError, "bytes long"):
            E.prepare_root("/tmp/" + "x" * 60)


class RtKnobs(unittest.TestCase):
    def test_nothing_asked_nothing_reported(self):
        c = E.RunConfig("1", "s", "/tmp/r/", "p_", "puma/1", "puma-controller/1")
        self.assertEqual(apply_rt(c), 0)

    def test_pinning_bits(self):
        before = os.sched_getaffinity(0)
        try:
            core = min(before)
            c = E.RunConfig("1", "s", "/tmp/r/", "p_", "puma/1", "puma-controller/1", core=core)
            self.assertEqual(apply_rt(c), (1 << 1) | (1 << 9))
            self.assertEqual(os.sched_getaffinity(0), {core})
            c.core = 100000
            self.assertEqual(apply_rt(c), 1 << 1)  # asked, refused (a warning on stderr)
        finally:
            os.sched_setaffinity(0, before)


if __name__ == "__main__":
    unittest.main()
