#!/usr/bin/env python3
"""End-to-end command timings: wall time and peak resident memory of whole surfront runs."""
import argparse
import json
import os
import resource
import subprocess
import sys
import time


def measure(cmd):
    """Runs cmd in a child; returns (seconds, peak RSS in bytes of that child)."""
    start = time.monotonic()
    pid = os.fork()
    if pid == 0:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.execv(cmd[0], cmd)
    _, status, usage = os.wait4(pid, 0)
    seconds = time.monotonic() - start
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"bench_e2e: {' '.join(cmd)} failed")
    return seconds, usage.ru_maxrss * 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cli", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    cases = [("info_fr_campus", [args.cli, "info", os.path.join(args.data, "maps", "fr_campus.bt")])]
    results = []
    for name, cmd in cases:
        if not os.path.exists(cmd[-1]):
            print(f"bench_e2e: skipping {name}: {cmd[-1]} not found", file=sys.stderr)
            continue
        runs = [measure(cmd) for _ in range(3)]
        best = min(runs)
        results.append({"name": name, "command": " ".join(cmd), "seconds": best[0],
                        "peak_rss_bytes": max(r[1] for r in runs)})
        print(f"{name}: {best[0]:.3f} s, peak {max(r[1] for r in runs) / 2**20:.0f} MiB")
    with open(args.out, "w") as f:
        json.dump(results, f, indent=2)


if __name__ == "__main__":
    main()
