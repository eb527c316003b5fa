"""``python3 -m puma_rt.layout``: the ctypes layout of the samples as JSON (for the Rust test
that compares it with ``std::mem::offset_of!``)."""

import json
import sys

from .messages import layout


def main() -> int:
    json.dump(layout(), sys.stdout, indent=2, sort_keys=False)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
