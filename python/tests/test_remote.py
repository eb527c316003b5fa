"""puma_rt.remote's frames and options, without a network (the netns test in
supervisor/tests/remote.rs runs it against the Rust bridge)."""

import struct
import unittest

from puma_rt import remote as r
from puma_rt.messages import Voltage


def hello_payload(scenario="dt_s = 0.001\n", fp=None, session=7):
    texts = [b"run-1", b"external", b"event-semaphore", scenario.encode()]
    fp = r.fingerprint(scenario) if fp is None else fp
    out = struct.pack("<QQQQ", session, 0xABC, 1500, fp)
    for t in texts:
        out += struct.pack("<I", len(t)) + t
    return out


class Frames(unittest.TestCase):
    def test_the_header_is_16_bytes_and_round_trips(self):
        f = r.frame(r.KIND_STOP, 42)
        self.assertEqual(len(f), r.HEADER_LEN)
        self.assertEqual(r.HEADER_LEN, 16)
        self.assertEqual(r.parse(f), (r.KIND_STOP, 42, b""))
        v = r.frame(r.KIND_VOLTAGE, 9, bytes(Voltage()))
        kind, session, payload = r.parse(v)
        self.assertEqual((kind, session, len(payload)), (r.KIND_VOLTAGE, 9, len(bytes(Voltage()))))

    def test_a_short_or_mislabelled_frame_is_none(self):
        self.assertIsNone(r.parse(b"\x03" * 15))
        bad = bytearray(r.frame(r.KIND_TICK, 1, b"abcd"))
        bad[4] = 5  # says 5 payload bytes, carries 4
        self.assertIsNone(r.parse(bytes(bad)))

    def test_the_fingerprint_is_fnv1a_64(self):
        # FNV-1a of the empty text is its offset basis; of "a", the published test vector.
        self.assertEqual(r.fingerprint(""), 0xCBF29CE484222325)
        self.assertEqual(r.fingerprint("a"), 0xAF63DC4C8601EC8C)

    def test_hello_decodes_and_checks_its_fingerprint(self):
        h = r.decode_hello(hello_payload())
        self.assertEqual((h.session, h.build_id, h.watchdog_ms), (7, 0xABC, 1500))
        self.assertEqual((h.run_id, h.controller, h.handoff), ("run-1", "external", "event-semaphore"))
        self.assertEqual(h.scenario, "dt_s = 0.001\n")
        with self.assertRaisesRegex(ValueError, "fingerprint"):
            r.decode_hello(hello_payload(fp=1))
        with self.assertRaisesRegex(ValueError, "truncated"):
            r.decode_hello(hello_payload()[:-3])

    def test_join_carries_no_build_and_the_external_law(self):
        j = r.encode_join(5)
        session, build, n = struct.unpack_from("<QQI", j)
        self.assertEqual((session, build, j[20:].decode()), (5, 0, "external"))
        self.assertEqual(n, len("external"))


class Options(unittest.TestCase):
    def test_without_remote_it_is_none(self):
        self.assertIsNone(r.remote_argv(["--run-id", "x"]))

    def test_remote_options_and_the_rest(self):
        c = r.remote_argv(["--remote", "tcp/10.0.0.1:7447", "--core", "1", "--gain", "3"])
        self.assertEqual(c.endpoint, "tcp/10.0.0.1:7447")
        self.assertEqual(c.core, 1)
        self.assertEqual(c.rest, ["--gain", "3"])
        self.assertEqual(r.run_config(c, "r", 2000).watchdog_ms, 2000)

    def test_a_bad_endpoint_names_what_is_accepted(self):
        for bad in ["udp/1.2.3.4:7447", "tcp/1.2.3.4", "tcp/:80", "tcp/h:99999"]:
            with self.assertRaisesRegex(r.LinkError, "accepted: tcp/HOST:PORT"):
                r.check_endpoint(bad)
        self.assertEqual(r.check_endpoint("tcp/h:7447"), "tcp/h:7447")


if __name__ == "__main__":
    unittest.main()
