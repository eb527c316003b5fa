"""The ctypes mirrors have the Rust layout: no padding, the Rust field order, type names."""

import ctypes
import json
import os
import re
import subprocess
import sys
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from puma_rt import messages as m  # noqa: E402

RUST_MESSAGES = os.path.join(HERE, "..", "..", "shared", "messages", "src", "lib.rs")

# size and alignment of the Rust field types used by the four samples
RUST_TYPES = {"u64": (8, 8), "f64": (8, 8), "u32": (4, 4), "[f64; N_JOINTS]": (48, 8), "[f64; 3]": (24, 8)}


def rust_struct(text, name):
    """[(field, type)] of `pub struct name { ... }` in shared/messages/src/lib.rs."""
    body = re.search(r"pub struct %s \{(.*?)\n\}" % name, text, re.S).group(1)
    return re.findall(r"^\s*pub (\w+): ([^,]+),", body, re.M)


class Layout(unittest.TestCase):
    def test_sizes(self):
        self.assertEqual(ctypes.sizeof(m.Tick), 208)
        self.assertEqual(ctypes.sizeof(m.State), 352)
        self.assertEqual(ctypes.sizeof(m.Voltage), 264)
        self.assertEqual(ctypes.sizeof(m.ControllerFault), 48)
        for t in m.MESSAGE_TYPES:
            self.assertEqual(ctypes.alignment(t), 8, t.__name__)

    def test_no_padding(self):
        for t in m.MESSAGE_TYPES:
            self.assertEqual(m.padding_bytes(t), 0, t.__name__)
            end = 0
            for name, _ in t._fields_:
                f = getattr(t, name)
                self.assertEqual(f.offset, end, f"{t.__name__}.{name} follows a gap")
                end = f.offset + f.size

    def test_type_names(self):
        self.assertEqual(m.Tick.type_name(), "puma::Tick")
        self.assertEqual(m.State.type_name(), "puma::State")
        self.assertEqual(m.Voltage.type_name(), "puma::Voltage")
        self.assertEqual(m.ControllerFault.type_name(), "puma::ControllerFault")

    def test_iceoryx2_sees_the_type_names(self):
        try:
            import iceoryx2
        except ImportError:
            self.skipTest("iceoryx2 not installed")
        for t in m.MESSAGE_TYPES:
            self.assertEqual(iceoryx2.get_type_name(t), t.type_name())

    def test_layout_json(self):
        out = subprocess.run(
            [sys.executable, "-m", "puma_rt.layout"],
            cwd=os.path.dirname(HERE),
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        got = json.loads(out)
        self.assertEqual(set(got), {t.type_name() for t in m.MESSAGE_TYPES})
        self.assertEqual(got["puma::Tick"]["fields"]["q_d"], 40)
        self.assertEqual(got["puma::State"]["fields"]["q"], 112)
        self.assertEqual(got["puma::Voltage"]["fields"]["v"], 64)
        self.assertEqual(got["puma::Voltage"]["fields"]["weight_norm"], 256)
        self.assertEqual(got["puma::ControllerFault"]["size"], 48)
        self.assertEqual(got, m.layout())

    def test_same_fields_as_the_rust_structs(self):
        if not os.path.exists(RUST_MESSAGES):
            self.skipTest("not in the puma-rt workspace")
        with open(RUST_MESSAGES) as f:
            text = f.read()
        for t in m.MESSAGE_TYPES:
            fields = rust_struct(text, t.__name__)
            self.assertEqual([n for n, _ in fields], [n for n, _ in t._fields_], t.__name__)
            off = 0
            for name, ty in fields:
                size, align = RUST_TYPES[ty.strip()]
                off = (off + align - 1) // align * align
                self.assertEqual(getattr(t, name).offset, off, f"{t.__name__}.{name}")
                self.assertEqual(getattr(t, name).size, size, f"{t.__name__}.{name}")
                off += size
            self.assertEqual(ctypes.sizeof(t), off, t.__name__)
            pinned = re.search(r'#\[type_name\("([^"]+)"\)\]\s*#\[repr\(C\)\]\s*pub struct %s\b' % t.__name__, text)
            self.assertIsNotNone(pinned, t.__name__)
            self.assertEqual(pinned.group(1), t.type_name())

    def test_constants(self):
        self.assertEqual(m.NO_SEQ, 0xFFFF_FFFF_FFFF_FFFF)
        self.assertEqual((m.TICK_HELLO, m.TICK_RUN, m.TICK_SAFE_STOP, m.TICK_SHUTDOWN), (0, 1, 2, 3))
        self.assertEqual((m.TICK_FLAG_CARTESIAN, m.TICK_FLAG_LOCKSTEP), (1, 2))
        self.assertEqual(m.CONTROLLER_EXTERNAL, 3)
        self.assertEqual(m.VOLTAGE_FLAG_WITHHELD, 1)


if __name__ == "__main__":
    unittest.main()
