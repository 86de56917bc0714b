"""cast_rays of 1M random rays from numpy against the C++ castRays on the same rays packed beforehand.

    PYTHONPATH=build/python python3 examples/python/bench_cast_rays.py ../shared/data/maps/geb079.bt
"""
import time, sys, numpy as np, surfront
m = surfront.load_map(sys.argv[1])
rng = np.random.default_rng(0)
lo, hi = (np.array(b) for b in m.bounds)
N = 1_000_000
for dtype in (np.float32, np.float64):
    o = rng.uniform(lo, hi, size=(N, 3)).astype(dtype); d = rng.normal(size=(N, 3)).astype(dtype)
    for ignore, r in ((False, -1.0), (True, 3.5)):
        m.cast_rays(o[:1000], d[:1000], r, ignore)
        py = min((lambda t0: (m.cast_rays(o, d, r, ignore), time.perf_counter() - t0)[1])(time.perf_counter()) for _ in range(5))
        cxx = surfront._cxx_cast_rays_seconds(m, o, d, r, ignore, repeats=5)
        print(f"{np.dtype(dtype).name} ignore_unknown={ignore} max_range={r}: python {py*1e3:.1f} ms, C++ castRays {cxx*1e3:.1f} ms, ratio {cxx/py*100:.1f}% ({N/py/1e6:.2f} M rays/s)")
