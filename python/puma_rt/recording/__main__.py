"""``python3 -m puma_rt.recording summary run.mcap``: the figures of ``review.json``,
recomputed in Python, as JSON on stdout. ``python3 -m puma_rt.recording info run.mcap``: the
run metadata, the topics and their message counts."""

import argparse
import json
import os
import sys

from . import RecordingError, open as open_recording, summary_json


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python3 -m puma_rt.recording", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)
    for name, what in (
        ("summary", "the figures of review.json, as JSON"),
        ("review", "what puma-supervisor review prints: the table, the timing, the gaps"),
        ("info", "the run metadata and the topics"),
    ):
        c = sub.add_parser(name, help=what)
        c.add_argument("mcap", help="the recording (run.mcap)")
    args = p.parse_args(argv)
    try:
        rec = open_recording(args.mcap)
        if args.command == "summary":
            print(summary_json(rec.summary()))
        elif args.command == "review":
            sys.stdout.write(rec.review_text())
        else:
            print(
                json.dumps(
                    {
                        "path": rec.path,
                        "complete": rec.complete,
                        "topics": rec.message_counts or rec.topics,
                        "metadata": rec.metadata,
                    },
                    indent=2,
                )
            )
    except BrokenPipeError:  # `... | head`: the reader left
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except (OSError, RecordingError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
