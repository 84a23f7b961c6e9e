#!/usr/bin/env python3
"""Run a command and print the peak resident memory of its whole process tree (Linux).

    python tools/peak_rss.py -- notc-pin sweep examples/sweep_mc_paper.toml --out /tmp/mc

Samples /proc every 0.2 s and sums the RSS of the command and all its descendants (the sweep's
worker processes included); prints the peak sum and the peak of the largest single process.
Not part of the test suite: a measurement, its figures go into the docs.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time


def _children() -> dict[int, list[int]]:
    tree: dict[int, list[int]] = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            continue
        tree.setdefault(ppid, []).append(int(name))
    return tree


def _rss_kib(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


def main(argv: list[str]) -> int:
    if "--" in argv:
        argv = argv[argv.index("--") + 1 :]
    if not argv:
        print(__doc__)
        return 2
    proc = subprocess.Popen(argv)
    peak_sum = peak_one = 0
    while proc.poll() is None:
        tree = _children()
        todo, pids = [proc.pid], []
        while todo:
            pid = todo.pop()
            pids.append(pid)
            todo.extend(tree.get(pid, []))
        sizes = [_rss_kib(p) for p in pids]
        peak_sum = max(peak_sum, sum(sizes))
        peak_one = max(peak_one, max(sizes, default=0))
        time.sleep(0.2)
    print(
        f"peak RSS of the process tree: {peak_sum / 1024:.0f} MiB "
        f"(largest single process {peak_one / 1024:.0f} MiB); exit status {proc.returncode}",
        file=sys.stderr,
    )
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
