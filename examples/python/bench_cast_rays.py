"""cast_rays of 1M random rays from numpy against the C++ castRays on the same rays packed beforehand.

    PYTHONPATH=build/python python3 examples/python/bench_cast_rays.py ../shared/data/maps/geb079.bt [repeats]

The C++ side is surfront._cxx_cast_rays_seconds: castRays on std::vector<RayQuery> built before the
clock starts, its answers into a std::vector<RayAnswer>. Each case alternates the two, one call of each
per round, and keeps each one's best time, so that the shared machine's load moves both alike.
Cases: float32 and float64 rays, as (N, 3) arrays in C order and as the column slices of one (N, 6)
array (strided); unlimited rays that stop at the first Unknown cell, and 3.5 m rays that ignore them.
"""
import sys
import time

import numpy as np

import surfront

m = surfront.load_map(sys.argv[1])
repeats = int(sys.argv[2]) if len(sys.argv) > 2 else 7
rng = np.random.default_rng(0)
lo, hi = (np.array(b) for b in m.bounds)
N = 1_000_000
for dtype in (np.float32, np.float64):
    rays = np.empty((N, 6), dtype)
    rays[:, :3] = rng.uniform(lo, hi, size=(N, 3))
    rays[:, 3:] = rng.normal(size=(N, 3))
    o, d = np.ascontiguousarray(rays[:, :3]), np.ascontiguousarray(rays[:, 3:])
    for layout, (vo, vd) in (("C order", (o, d)), ("(N, 6) slices", (rays[:, :3], rays[:, 3:]))):
        for ignore, r in ((False, -1.0), (True, 3.5)):
            m.cast_rays(vo[:1000], vd[:1000], r, ignore)
            py = cxx = float("inf")
            for _ in range(repeats):
                t0 = time.perf_counter()
                m.cast_rays(vo, vd, r, ignore)
                py = min(py, time.perf_counter() - t0)
                cxx = min(cxx, surfront._cxx_cast_rays_seconds(m, o, d, r, ignore, repeats=1))
            print(f"{np.dtype(dtype).name} {layout} ignore_unknown={ignore} max_range={r}: python {py*1e3:.1f} ms, "
                  f"C++ castRays {cxx*1e3:.1f} ms, ratio {cxx/py*100:.1f}% ({N/py/1e6:.2f} M rays/s)")
