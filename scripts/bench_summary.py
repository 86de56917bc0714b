#!/usr/bin/env python3
"""Markdown summary of Google Benchmark JSON files: each implementation against its baseline.

Benchmark names are <Group>/<impl>/<case>[/...]; an impl starting with "baseline" is the baseline of
its group and case. The speed-up is baseline time / impl time, both from the same binary and run.
"""
import glob
import json
import os
import sys


def parse(name):
    parts = [p for p in name.split("/") if p not in ("real_time", "process_time") and not p.startswith(("min_time:", "iterations:"))]
    if len(parts) < 3:
        return None
    return parts[0], parts[1], "/".join(parts[2:])


def main():
    folder = sys.argv[1]
    rows = {}
    meta = None
    for path in sorted(glob.glob(os.path.join(folder, "bench_*.json"))):
        with open(path) as f:
            data = json.load(f)
        meta = meta or data.get("context", {})
        for b in data.get("benchmarks", []):
            if b.get("run_type") == "aggregate":
                continue
            key = parse(b["name"])
            if key is None:
                continue
            group, impl, case = key
            rows.setdefault((os.path.basename(path)[:-5], group, case), {})[impl] = b
    print("# surfront benchmark summary\n")
    if meta:
        print(f"host: {meta.get('host_name', '?')}, {meta.get('num_cpus', '?')} CPUs, "
              f"date {meta.get('date', '?')}\n")
    print("| binary | group | case | impl | time | items/s | baseline | speed-up |")
    print("|---|---|---|---|---|---|---|---|")
    for (binary, group, case), impls in sorted(rows.items()):
        base_name = next((i for i in impls if i.startswith("baseline")), None)
        base = impls.get(base_name)
        for impl, b in sorted(impls.items()):
            t = b["real_time"]
            unit = b.get("time_unit", "ns")
            ips = b.get("items_per_second")
            ips_s = f"{ips / 1e6:.1f} M" if ips else ""
            if base is not None and impl != base_name:
                ratio = f"**{base['real_time'] / t:.1f}x**" if t > 0 else ""
                base_s = base_name
            else:
                ratio, base_s = "", ""
            print(f"| {binary} | {group} | {case} | {impl} | {t:.3f} {unit} | {ips_s} | {base_s} | {ratio} |")
    e2e = os.path.join(folder, "e2e.json")
    if os.path.exists(e2e):
        with open(e2e) as f:
            runs = json.load(f)
        if runs:
            print("\n| end-to-end command | wall time | peak memory |")
            print("|---|---|---|")
            for r in runs:
                print(f"| `{r['command']}` | {r['seconds']:.3f} s | {r['peak_rss_bytes'] / 2**20:.0f} MiB |")


if __name__ == "__main__":
    main()
