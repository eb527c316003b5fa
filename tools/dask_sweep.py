#!/usr/bin/env python3
"""Run a puma-rt sweep campaign as shards on a Dask cluster, then merge them.

Each of the N tasks runs, as a subprocess on a Dask worker,

    EXE sweep CAMPAIGN --shard i/N --jobs J --out DIR/shards/i --quiet

and once all are done the driver runs, on this machine,

    EXE sweep-merge DIR/shards/0 ... DIR/shards/N-1 --out DIR

which writes the same results.csv (byte for byte), sweep.json and figures as one
unsharded `puma-supervisor sweep CAMPAIGN --out DIR`.

Install: python3 -m pip install -r tools/requirements.txt
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
EXE_NAME = "puma-supervisor"

EPILOG = f"""\
shared filesystem: on a real cluster (--scheduler tcp://...) every worker runs
EXE and reads CAMPAIGN at the same absolute paths as this machine, and writes
into DIR/shards/ which this machine then merges: the binary, the campaign and DIR
must be on a filesystem that the workers and this machine share (NFS, Lustre...).
The driver checks that the connected workers see EXE and CAMPAIGN before it starts.

without Dask, a Slurm job array does the same (16 shards):

  #!/bin/bash
  #SBATCH --array=0-15
  #SBATCH --cpus-per-task=1
  puma-supervisor sweep C.toml --shard $SLURM_ARRAY_TASK_ID/16 --jobs 1 \\
      --out out/shards/$SLURM_ARRAY_TASK_ID --quiet

  then, once the array is done (e.g. sbatch --dependency=afterok:JOBID):
  puma-supervisor sweep-merge out/shards/* --out out

exit status: 0 done; 2 bad arguments (or the campaign refused by {EXE_NAME}, exit 2);
1 a shard failed after its retries, or the merge failed.
"""


class UsageError(Exception):
    """A bad argument: exit 2 with a message naming it."""


def parse_args(argv: list[str]) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="dask_sweep.py",
        description=(
            "Run a puma-rt sweep campaign as N shards on a Dask cluster "
            f"(`{EXE_NAME} sweep --shard i/N` per task), then merge them "
            f"(`{EXE_NAME} sweep-merge`) into DIR."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("campaign", metavar="CAMPAIGN.toml", help="the campaign file")
    p.add_argument(
        "--scheduler",
        required=True,
        metavar="tcp://HOST:8786|local",
        help="address of a running Dask scheduler, or `local` to start a "
        "LocalCluster on this machine",
    )
    p.add_argument("--shards", required=True, type=int, metavar="N", help="number of shards (tasks)")
    p.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="output folder: the merged results; the shards go to DIR/shards/i",
    )
    p.add_argument(
        "--workers",
        type=int,
        metavar="W",
        help="with --scheduler local: worker processes, one thread each "
        "(default: the number of cores)",
    )
    p.add_argument(
        "--exe",
        metavar="PATH",
        help=f"the {EXE_NAME} binary (default: `{EXE_NAME}` on PATH, else "
        f"target/release/{EXE_NAME}, else target/debug/{EXE_NAME} of the repository)",
    )
    p.add_argument(
        "--retries",
        type=int,
        default=2,
        metavar="R",
        help="times a failed shard is run again, maybe on another worker (default 2)",
    )
    p.add_argument(
        "--jobs-per-shard",
        type=int,
        default=1,
        metavar="J",
        help="--jobs of each shard's sweep (default 1: the worker is the unit of parallelism)",
    )
    args = p.parse_args(argv)
    try:
        validate(args)
    except UsageError as e:
        p.error(str(e))  # prints the usage and the message, exits 2
    return args


def default_exe() -> Path | None:
    on_path = shutil.which(EXE_NAME)
    if on_path:
        return Path(on_path)
    for profile in ("release", "debug"):
        cand = REPO / "target" / profile / EXE_NAME
        if cand.is_file() and os.access(cand, os.X_OK):
            return cand
    return None


def validate(args: argparse.Namespace) -> None:
    if args.shards < 1:
        raise UsageError(f"argument --shards: must be at least 1 (got {args.shards})")
    if args.retries < 0:
        raise UsageError(f"argument --retries: must be 0 or more (got {args.retries})")
    if args.jobs_per_shard < 1:
        raise UsageError(
            f"argument --jobs-per-shard: must be at least 1 (got {args.jobs_per_shard})"
        )
    sched = args.scheduler.strip()
    if sched == "local":
        if args.workers is None:
            args.workers = os.cpu_count() or 1
        if args.workers < 1:
            raise UsageError(f"argument --workers: must be at least 1 (got {args.workers})")
    else:
        if args.workers is not None:
            raise UsageError(
                "argument --workers: only with --scheduler local (a remote "
                "cluster's workers are started by whoever runs it)"
            )
        if "://" not in sched:
            sched = "tcp://" + sched
        rest = sched.split("://", 1)[1]
        if not rest or rest.startswith(":"):
            raise UsageError(
                f"argument --scheduler: expected tcp://HOST:PORT or local (got {args.scheduler!r})"
            )
    args.scheduler = sched

    campaign = Path(args.campaign).expanduser()
    if not campaign.is_file():
        raise UsageError(f"argument CAMPAIGN.toml: no such file: {args.campaign}")
    args.campaign = campaign.resolve()

    if args.exe is not None:
        given = Path(args.exe).expanduser()
        if os.sep not in args.exe and not given.exists():
            found = shutil.which(args.exe)
            if found:
                given = Path(found)
        if not given.is_file() or not os.access(given, os.X_OK):
            raise UsageError(f"argument --exe: not an executable file: {args.exe}")
        args.exe = given.resolve()
    else:
        exe = default_exe()
        if exe is None:
            raise UsageError(
                f"argument --exe: no {EXE_NAME} on PATH nor in {REPO / 'target'}/"
                f"{{release,debug}} (build it with `cargo build --release -p {EXE_NAME}`)"
            )
        args.exe = exe.resolve()

    out = Path(args.out).expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise UsageError(f"argument --out: exists and is not a folder: {args.out}")
    shards = out / "shards"
    if shards.exists() and not (
        shards.is_dir() and all(c.is_dir() and c.name.isdigit() for c in shards.iterdir())
    ):
        # The driver empties DIR/shards before it starts: only if it holds shard folders.
        raise UsageError(
            f"argument --out: {shards} exists and is not a folder of shards (0, 1, ...)"
        )
    args.out = out


# ---------------------------------------------------------------------------
# What a worker runs. Self-contained (cloudpickle ships it by value).


class ShardFailed(RuntimeError):
    """A shard's sweep exited non-zero; carries its exit status and stderr."""

    def __init__(self, shard: int, rc: int, host: str, cmd: str, stderr: str):
        super().__init__(shard, rc, host, cmd, stderr)
        self.shard, self.rc, self.host, self.cmd, self.stderr = shard, rc, host, cmd, stderr

    def __str__(self) -> str:
        tail = self.stderr.strip()
        if len(tail) > 4000:
            tail = "...\n" + tail[-4000:]
        return f"shard {self.shard}: `{self.cmd}` exited {self.rc} on {self.host}:\n{tail}"


def run_shard(exe: str, campaign: str, shard: int, n: int, jobs: int, out: str) -> dict:
    import os
    import shlex
    import shutil
    import socket
    import subprocess
    import time

    host = socket.gethostname()
    if not os.access(exe, os.X_OK):
        raise ShardFailed(shard, -1, host, exe, f"{exe}: not found or not executable on this worker (shared filesystem?)")
    # A retry starts from an empty folder: an earlier attempt may have left part of one.
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    cmd = [exe, "sweep", campaign, "--shard", f"{shard}/{n}", "--jobs", str(jobs), "--out", out, "--quiet"]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True)
    elapsed = time.monotonic() - t0
    if proc.returncode != 0:
        raise ShardFailed(shard, proc.returncode, host, shlex.join(cmd), proc.stderr or proc.stdout)
    return {"shard": shard, "host": host, "elapsed_s": elapsed, "out": out}


def worker_sees(exe: str, campaign: str) -> str | None:
    import os

    if not os.access(exe, os.X_OK):
        return f"cannot run {exe}"
    if not os.path.isfile(campaign):
        return f"cannot read {campaign}"
    return None


# ---------------------------------------------------------------------------


def say(msg: str) -> None:
    print(msg, flush=True)


def main(argv: list[str]) -> int:
    args = parse_args(argv)
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError as e:
        print(
            f"dask_sweep.py: cannot import dask.distributed ({e}): "
            "python3 -m pip install -r tools/requirements.txt",
            file=sys.stderr,
        )
        return 1

    n = args.shards
    exe, campaign, out = str(args.exe), str(args.campaign), args.out
    shards_dir = out / "shards"
    shard_dirs = [shards_dir / str(i) for i in range(n)]
    # Shards of an earlier run (maybe another N) would be merged too: start afresh.
    if shards_dir.exists():
        shutil.rmtree(shards_dir)
    shards_dir.mkdir(parents=True)

    say(f"campaign {campaign}")
    say(f"exe      {exe}")
    cluster = None
    if args.scheduler == "local":
        cluster = LocalCluster(
            n_workers=args.workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        client = Client(cluster)
        say(f"local cluster: {args.workers} worker process(es), one thread each")
    else:
        client = Client(args.scheduler)
        say(f"scheduler {args.scheduler}")

    try:
        if not client.scheduler_info().get("workers"):
            say("waiting for a worker to join the scheduler ...")
            client.wait_for_workers(1)
        problems = {w: p for w, p in client.run(worker_sees, exe, campaign).items() if p}
        if problems:
            for w, p in sorted(problems.items()):
                print(f"dask_sweep.py: worker {w}: {p}", file=sys.stderr)
            print(
                "dask_sweep.py: argument --exe / CAMPAIGN.toml: the workers must see the binary "
                "and the campaign at the same paths as this machine (a shared filesystem)",
                file=sys.stderr,
            )
            return 2
        nworkers = len(client.scheduler_info().get("workers", {}))
        say(f"{n} shard(s) on {nworkers} worker(s), --jobs {args.jobs_per_shard} each, retries {args.retries}")

        t0 = time.monotonic()
        tag = f"{socket.gethostname()}-{os.getpid()}-{int(time.time())}"
        futures = [
            client.submit(
                run_shard,
                exe,
                campaign,
                i,
                n,
                args.jobs_per_shard,
                str(shard_dirs[i]),
                key=f"puma-sweep-{tag}-shard-{i}",
                retries=args.retries,
                pure=False,
            )
            for i in range(n)
        ]
        done = 0
        failure: BaseException | None = None
        for fut in as_completed(futures):
            if fut.status == "error":
                failure = fut.exception()
                break
            res = fut.result()
            done += 1
            say(f"[{done}/{n}] shard {res['shard']} done on {res['host']} in {res['elapsed_s']:.1f} s")
        if failure is not None:
            for f in futures:
                f.cancel()
            print(f"dask_sweep.py: {failure}", file=sys.stderr)
            print(
                f"dask_sweep.py: {done}/{n} shard(s) done; a shard failed after "
                f"{args.retries} retr{'y' if args.retries == 1 else 'ies'}",
                file=sys.stderr,
            )
            return 2 if getattr(failure, "rc", None) == 2 else 1
        say(f"all {n} shard(s) done in {time.monotonic() - t0:.1f} s")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

    cmd = [exe, "sweep-merge", *map(str, shard_dirs), "--out", str(out)]
    say("merging: " + " ".join([Path(exe).name, "sweep-merge", f"{shards_dir}/{{0..{n - 1}}}", "--out", str(out)]))
    merged = subprocess.run(cmd, stdin=subprocess.DEVNULL)
    if merged.returncode != 0:
        print(f"dask_sweep.py: sweep-merge exited {merged.returncode}", file=sys.stderr)
        return merged.returncode if merged.returncode in (1, 2) else 1

    say(f"results  {out / 'results.csv'}")
    if (out / "sweep.json").exists():
        say(f"summary  {out / 'sweep.json'}")
    for png in sorted(out.glob("*.png")):
        say(f"figure   {png}")
    say(f"shards   {shards_dir}")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:]))
    except KeyboardInterrupt:
        print("dask_sweep.py: interrupted", file=sys.stderr)
        sys.exit(130)
