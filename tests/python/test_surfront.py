"""Tests of the surfront Python module: every function on hand-made maps and on geb079, the errors, the CLI agreement."""

import json
import os
import subprocess
import sys
import threading
import tracemalloc

import numpy as np
import pytest

import surfront
from conftest import room_points


# ------------------------------------------------------------------------------------------- maps


def test_import_is_the_built_module():
    assert hasattr(surfront, "Map") and hasattr(surfront, "load_map")
    assert issubclass(surfront.LimitError, surfront.Error)
    assert issubclass(surfront.Error, RuntimeError)


def test_from_points_counts_and_arrays(room):
    occ, free = room_points()
    assert room.resolution == pytest.approx(0.1)
    assert room.occupied_count == len(occ)
    assert room.free_count == len(free)
    c = room.counts
    assert c["occupied_voxels"] == len(occ) and c["free_voxels"] == len(free)
    assert c["known_voxels"] == len(occ) + len(free)
    o = room.occupied()
    assert o.shape == (len(occ), 3) and o.dtype == np.float64
    np.testing.assert_allclose(np.sort(o.view("f8,f8,f8"), axis=0).view("f8").reshape(-1, 3),
                               np.sort(occ.view("f8,f8,f8"), axis=0).view("f8").reshape(-1, 3), atol=1e-9)
    f = room.free()
    assert f.shape == (len(free), 3)
    e = room.exposed()
    assert e.shape == (room.exposed_count, 3) and 0 < len(e) <= len(occ)
    lo, hi = room.bounds
    np.testing.assert_allclose(lo, (0, 0, 0), atol=1e-9)
    np.testing.assert_allclose(hi, (3.0, 3.0, 2.0), atol=1e-9)
    assert "surfront.Map" in repr(room)


def test_from_points_float32_and_free_none():
    occ, _ = room_points()
    m = surfront.Map.from_points(occ.astype(np.float32), None, 0.1)
    assert m.occupied_count == len(occ) and m.free_count == 0


def test_from_points_errors():
    with pytest.raises(ValueError, match="occupied.*\\(N, 3\\)"):
        surfront.Map.from_points(np.zeros((4, 2)), None, 0.1)
    with pytest.raises(ValueError, match="occupied row 1"):
        surfront.Map.from_points(np.array([[0, 0, 0], [np.nan, 0, 0]], float), None, 0.1)
    with pytest.raises(ValueError, match="resolution"):
        surfront.Map.from_points(np.zeros((1, 3)), None, -1.0)
    with pytest.raises(ValueError, match="key range"):
        surfront.Map.from_points(np.array([[1e9, 0, 0]]), None, 0.1)
    with pytest.raises(ValueError, match="free"):
        surfront.Map.from_points(np.zeros((1, 3)), np.zeros((3,), dtype=complex), 0.1)


def test_save_and_load_roundtrip(room, tmp_path):
    p = tmp_path / "room.bt"
    room.save(p)
    m = surfront.load_map(str(p))
    assert m.counts["occupied_voxels"] == room.occupied_count
    assert m.counts["free_voxels"] == room.free_count
    assert m.bounds == room.bounds
    assert m.tree_type == "OcTree"


def test_load_errors(tmp_path):
    missing = tmp_path / "nope.bt"
    with pytest.raises(OSError) as e:
        surfront.load_map(missing)
    assert str(missing) in str(e.value) and e.value.filename == str(missing)
    bad = tmp_path / "bad.bt"
    bad.write_bytes(b"# Octomap OcTree binary file\nnonsense\n")
    with pytest.raises(OSError, match="bad.bt"):
        surfront.load_map(bad)
    with pytest.raises(OSError, match="m.bt"):
        surfront.Map.from_points(np.zeros((1, 3)), None, 0.1).save(tmp_path / "no" / "such" / "dir" / "m.bt")
    with pytest.raises(ValueError, match="max_memory"):
        surfront.load_map(missing, max_memory="lots")


def test_limit_error(room, tmp_path):
    p = tmp_path / "room.bt"
    room.save(p)
    with pytest.raises(surfront.LimitError):
        surfront.load_map(p, max_memory=1000)
    with pytest.raises(surfront.LimitError):
        surfront.load_map(p, max_memory="1K")
    assert surfront.load_map(p, max_memory="1G").occupied_count == room.occupied_count


def test_geb079_map(geb079, cli, geb079_path):
    info = json.loads(subprocess.run([cli, "info", str(geb079_path), "--json"], check=True,
                                     capture_output=True, text=True).stdout)
    c = geb079.counts
    assert c["occupied_voxels"] == info["occupied_voxels"]
    assert c["free_voxels"] == info["free_voxels"]
    assert c["exposed_voxels"] == info["exposed_voxels"]
    assert c["blocks"] == info["blocks"]
    np.testing.assert_allclose(geb079.bounds[0], info["bounds_min"])
    np.testing.assert_allclose(geb079.bounds[1], info["bounds_max"])
    assert geb079.resolution == info["resolution"]
    assert geb079.occupied().shape == (info["occupied_voxels"], 3)
    assert geb079.free().shape == (info["free_voxels"], 3)
    assert geb079.exposed().shape == (info["exposed_voxels"], 3)


# -------------------------------------------------------------------------------------- frontiers


def check_frontier_arrays(f):
    n = len(f)
    assert f.method == "sf"
    for a in (f.p, f.n, f.s, f.f_grad):
        assert a.shape == (n, 3) and a.dtype == np.float64
    for a in (f.length, f.parent_length):
        assert a.shape == (n,) and a.dtype == np.float64
    assert f.is_floor.shape == (n,) and f.is_floor.dtype == np.bool_
    assert f.segment.shape == (n,) and np.issubdtype(f.segment.dtype, np.integer)
    assert f.counts["representatives"] == n
    assert list(f.stages) == ["normals", "edges", "boundary", "thinning", "contours", "segmentation",
                              "representatives"]


def compare_with_cli_json(f, j):
    reps = j["representatives"]
    assert len(reps) == len(f)
    if reps:
        np.testing.assert_array_equal(f.p, np.array([r["p"] for r in reps]))
        np.testing.assert_array_equal(f.n, np.array([r["n"] for r in reps]))
        np.testing.assert_array_equal(f.s, np.array([r["s"] for r in reps]))
        np.testing.assert_array_equal(f.f_grad, np.array([r["f_grad"] for r in reps]))
        np.testing.assert_array_equal(f.length, np.array([r["length"] for r in reps]))
        np.testing.assert_array_equal(f.parent_length, np.array([r["parent_length"] for r in reps]))
        np.testing.assert_array_equal(f.is_floor, np.array([r["is_floor"] for r in reps]))
        np.testing.assert_array_equal(f.segment, np.array([r["segment"] for r in reps]))
    assert f.counts == j["counts"]
    assert [s["name"] for s in j["stages"]] == list(f.stages)
    assert [s["count"] for s in j["stages"]] == list(f.stage_counts.values())
    d = f.to_dict()
    for k in ("stages", "total_ms"):
        d.pop(k)
        j.pop(k)
    assert d == j


def run_cli_frontiers(cli, path, out, sets=()):
    cmd = [cli, "frontiers", str(path), "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    subprocess.run(cmd, check=True, capture_output=True)
    return json.loads(out.read_text())


def test_frontiers_room_equals_cli(room, cli, tmp_path):
    p = tmp_path / "room.bt"
    room.save(p)
    f = room.frontiers()
    check_frontier_arrays(f)
    assert len(f) > 0
    compare_with_cli_json(f, run_cli_frontiers(cli, p, tmp_path / "f.json"))
    assert f.voxels("frontier").shape == (f.counts["frontier_voxels"], 3)
    assert f.voxels("exposed").shape == (f.counts["exposed_voxels"], 3)
    assert f.voxels("edges").shape == (f.counts["edge_voxels"], 3)
    assert f.voxels("thinned").shape == (f.counts["thinned_voxels"], 3)
    assert len(f.contours()) == f.counts["contours"]


def test_frontiers_geb079_equals_cli(geb079, geb079_path, cli, tmp_path):
    f = geb079.frontiers(method="sf")
    check_frontier_arrays(f)
    compare_with_cli_json(f, run_cli_frontiers(cli, geb079_path, tmp_path / "f.json"))


def test_frontiers_params_equal_cli_set(geb079, geb079_path, cli, tmp_path):
    params = {"edges.theta_gap_rad": 1.2, "representatives.interval_m": 0.4, "thinning.remove_stacked": False}
    f = geb079.frontiers(params=params)
    j = run_cli_frontiers(cli, geb079_path, tmp_path / "f.json",
                          ["edges.theta_gap_rad=1.2", "representatives.interval_m=0.4", "thinning.remove_stacked=0"])
    assert j["params"]["edges.theta_gap_rad"] == 1.2
    compare_with_cli_json(f, j)


def test_frontiers_ff(room, geb079, geb079_path, cli, tmp_path):
    for m, path in ((geb079, geb079_path),):
        f = m.frontiers(method="ff")
        out = tmp_path / "ff.json"
        subprocess.run([cli, "frontiers", str(path), "--method", "ff", "--out", str(out)], check=True,
                       capture_output=True)
        j = json.loads(out.read_text())
        assert f.method == "ff" and f.s is None
        assert f.p.shape == (len(j["patches"]), 3)
        np.testing.assert_array_equal(f.p, np.array([p["p"] for p in j["patches"]]))
        np.testing.assert_array_equal(f.nvx, np.array([p["nvx"] for p in j["patches"]]))
        assert f.counts == j["counts"]
    g = room.frontiers(method="ff", params={"cluster.radius_m": 0.5})
    assert g.to_dict()["params"]["cluster.radius_m"] == 0.5


def test_frontier_parameter_errors(room):
    with pytest.raises(ValueError, match="no.such"):
        room.frontiers(params={"no.such": 1})
    with pytest.raises(ValueError, match="edges.theta_gap_rad"):
        room.frontiers(params={"edges.theta_gap_rad": 99.0})
    with pytest.raises(ValueError, match="edges.kappa"):
        room.frontiers(params={"edges.kappa": "abc"})
    with pytest.raises(ValueError, match="edges.kappa"):
        room.frontiers(params={"edges.kappa": [1]})
    with pytest.raises(ValueError, match="method"):
        room.frontiers(method="xx")
    with pytest.raises(ValueError, match="cluster.radius_m"):
        room.frontiers(method="ff", params={"edges.kappa": 0.3})
    with pytest.raises(ValueError, match="radius"):
        room.frontiers(method="ff", params={"cluster.radius_m": -1.0})
    names = [p["name"] for p in surfront.pipeline_params()]
    assert "edges.theta_gap_rad" in names


# -------------------------------------------------------------------------------------- cast_rays


def random_rays(m, n, seed=0, dtype=np.float64):
    rng = np.random.default_rng(seed)
    lo, hi = (np.array(b) for b in m.bounds)
    o = rng.uniform(lo, hi, size=(n, 3)).astype(dtype)
    d = rng.normal(size=(n, 3)).astype(dtype)
    return o, d


def test_cast_rays_room_equals_octomap(room):
    o, d = random_rays(room, 20000, 1)
    r = np.random.default_rng(2).uniform(-1, 4, size=len(o))
    for ignore in (False, True):
        hit, end = room.cast_rays(o, d, max_range=r, ignore_unknown=ignore)
        assert hit.dtype == np.bool_ and hit.shape == (len(o),)
        assert end.dtype == np.float32 and end.shape == (len(o), 3)
        rh, re = room._octomap_cast_rays(o, d, max_range=np.where(r > 0, r, 50.0) if ignore else r,
                                         ignore_unknown=ignore)
        if ignore:  # the reference gets a finite range, so compare the bounded rays only
            sel = r > 0
            np.testing.assert_array_equal(hit[sel], rh[sel])
            np.testing.assert_array_equal(end[sel], re[sel])
        else:
            np.testing.assert_array_equal(hit, rh)
            np.testing.assert_array_equal(end, re)
        assert 0 < hit.sum() < len(hit)


def test_cast_rays_geb079_100k(geb079, geb079_path):
    o, d = random_rays(geb079, 100_000, 3, np.float32)
    for ignore, rng in ((False, -1.0), (True, 6.0), (False, 3.5)):
        hit, end = geb079.cast_rays(o, d, max_range=rng, ignore_unknown=ignore)
        rh, re = surfront._octomap_cast_rays_file(geb079_path, o, d, max_range=rng, ignore_unknown=ignore)
        np.testing.assert_array_equal(hit, rh)
        np.testing.assert_array_equal(end, re)
        # the per-ray C++ castRay agrees with the batch
        for i in range(0, len(o), 997):
            h, e = geb079.cast_ray(o[i], d[i], max_range=rng, ignore_unknown=ignore)
            assert h == hit[i] and np.array_equal(np.float32(e), end[i])
        assert hit.any()


def test_cast_rays_float32_float64_and_strides(geb079):
    o, d = random_rays(geb079, 5000, 4)
    h64, e64 = geb079.cast_rays(o, d, 4.0)
    h32, e32 = geb079.cast_rays(o.astype(np.float32), d.astype(np.float32), 4.0)
    np.testing.assert_array_equal(h64, h32)
    np.testing.assert_array_equal(e64, e32)
    big = np.zeros((5000, 6))
    big[:, :3], big[:, 3:] = o, d
    hs, es = geb079.cast_rays(big[:, :3], big[:, 3:], np.full(5000, 4.0))  # strided views, (N,) range
    np.testing.assert_array_equal(hs, h64)
    np.testing.assert_array_equal(es, e64)
    ho, eo = geb079.cast_rays(np.asfortranarray(o), d, 4.0)
    np.testing.assert_array_equal(ho, h64)
    hl, el = geb079.cast_rays(o[:3].tolist(), d[:3].tolist(), 4.0)  # lists are converted
    np.testing.assert_array_equal(hl, h64[:3])
    h0, e0 = geb079.cast_rays(np.zeros((0, 3)), np.zeros((0, 3)))
    assert h0.shape == (0,) and e0.shape == (0, 3)


def _strided_layouts(o, d, r):
    """(origins, directions, max_range) views holding the values of o, d and r in other layouts."""
    n, dtype = len(o), o.dtype
    big = np.full((2 * n, 6), np.nan, dtype)  # origin and direction side by side, every other row
    big[::2, :3], big[::2, 3:] = o, d
    ranges = np.full(2 * n, np.nan)
    ranges[::2] = r
    yield "rows and columns strided", big[::2, :3], big[::2, 3:], ranges[::2]
    wide = np.hstack([o, d])
    yield "(N, 6) column slices", wide[:, :3][:, ::1], wide[:, 3:][:, ::1], r
    yield "Fortran order", np.asfortranarray(o), np.asfortranarray(d), r.astype(np.float32)
    yield "rows reversed", np.ascontiguousarray(o[::-1])[::-1], np.ascontiguousarray(d[::-1])[::-1], r
    # No whole-element strides, or misaligned data: read from a converted copy.
    rec = np.zeros(n, dtype=[("p", dtype, 3), ("tag", np.uint8)])
    rec["p"] = o
    raw = np.zeros(d.nbytes + 1, np.uint8)
    raw[1:] = np.frombuffer(d.tobytes(), np.uint8)
    misaligned = raw[1:].view(dtype).reshape(n, 3)
    assert not misaligned.flags.aligned and rec["p"].strides[0] % dtype.itemsize != 0
    yield "record field, misaligned", rec["p"], misaligned, r


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_cast_rays_strided_inputs_equal_contiguous(geb079, dtype):
    o, d = random_rays(geb079, 4000, 8, dtype)
    r = np.random.default_rng(9).uniform(-1, 6, size=len(o))
    r[::50] = np.inf
    for ignore in (False, True):
        want_hit, want_end = geb079.cast_rays(o, d, r, ignore)
        assert want_hit.any() and not want_hit.all()
        for name, vo, vd, vr in _strided_layouts(o, d, r):
            for a in (vo, vd):
                a.setflags(write=False)  # read, never written
            assert vo.dtype == dtype and np.array_equal(vo, o) and np.array_equal(vd, d)
            hit, end = geb079.cast_rays(vo, vd, vr, ignore)
            np.testing.assert_array_equal(hit, want_hit, err_msg=name)
            np.testing.assert_array_equal(end, want_end, err_msg=name)
        # One scalar range for all rays, from strided views.
        h1, e1 = geb079.cast_rays(o, d, 3.5, ignore)
        big = np.hstack([o, d])
        h2, e2 = geb079.cast_rays(big[:, :3], big[:, 3:], 3.5, ignore)
        np.testing.assert_array_equal(h1, h2)
        np.testing.assert_array_equal(e1, e2)


def test_cast_rays_reads_float_arrays_in_place(geb079):
    """float32 and float64 rays, strided or not, are not copied: numpy allocates the answers only."""
    n = 100_000
    for dtype in (np.float32, np.float64):
        o, d = random_rays(geb079, n, 10, dtype)
        big = np.zeros((n, 7), dtype)
        big[:, :3], big[:, 4:] = o, d
        per_ray = np.full(2 * n, 3.0)[::2]
        for vo, vd, r, copied in ((big[:, :3], big[:, 4:], 3.0, 0), (o, d, per_ray, 0),
                                  (big[:, :3].astype(np.int32), big[:, 4:], 3.0, n * 3 * 8)):
            tracemalloc.start()
            try:
                hit, end = geb079.cast_rays(vo, vd, r)
                _, peak = tracemalloc.get_traced_memory()
            finally:
                tracemalloc.stop()
            answers = hit.nbytes + end.nbytes
            assert answers + copied <= peak < answers + copied + (64 << 10), (dtype, vo.dtype, peak)


def test_cast_rays_errors_name_origins_before_directions_before_max_range(room):
    o, d = np.zeros((6, 3)), np.ones((6, 3))
    big = np.hstack([o, d]).astype(np.float32)
    big[4, 1] = np.nan  # origins row 4
    big[1, 5] = np.inf  # directions row 1
    r = np.ones(6)
    r[0] = np.nan
    with pytest.raises(ValueError, match="origins row 4"):
        room.cast_rays(big[:, :3], big[:, 3:], r)
    big[4, 1] = 0
    with pytest.raises(ValueError, match="directions row 1"):
        room.cast_rays(big[:, :3], big[:, 3:], r)
    big[1, 5] = 1
    with pytest.raises(ValueError, match="max_range row 0"):
        room.cast_rays(big[:, :3], big[:, 3:], r)
    with pytest.raises(ValueError, match="directions row 2 .*float32's range"):
        room.cast_rays(o, np.where(np.arange(6)[:, None] == 2, 1e39, d))  # float64 beyond float32
    hit, _ = room.cast_rays(o, np.full((6, 3), 3e38), 1.0)  # float32's own large values are no error
    assert hit.shape == (6,)


def test_cast_rays_embree(geb079):
    o, d = random_rays(geb079, 20000, 5, np.float32)
    he, ee = geb079.cast_rays(o, d, 5.0, ignore_unknown=True, backend="embree")
    hx, ex = geb079.cast_rays(o, d, 5.0, ignore_unknown=True)
    assert he.shape == hx.shape and ee.dtype == np.float32
    assert (he == hx).mean() > 0.99  # agrees up to grazing ties
    both = he & hx
    assert (np.abs(ee[both] - ex[both]).max(axis=1) < 1e-4).mean() > 0.99
    with pytest.raises(ValueError, match="ignore_unknown"):
        geb079.cast_rays(o, d, backend="embree")


def test_cast_rays_errors(room):
    o = np.zeros((4, 3))
    with pytest.raises(ValueError, match=r"origins must be an \(N, 3\) array"):
        room.cast_rays(np.zeros((4, 2)), o)
    with pytest.raises(ValueError, match=r"directions must be an \(N, 3\) array"):
        room.cast_rays(o, np.zeros(12))
    with pytest.raises(ValueError, match="directions.*complex"):
        room.cast_rays(o, np.zeros((4, 3), complex))
    with pytest.raises(ValueError, match="origins"):
        room.cast_rays(o.astype(object), o)
    with pytest.raises(ValueError, match="origins"):
        room.cast_rays("abc", o)
    with pytest.raises(ValueError, match="same number of rows"):
        room.cast_rays(o, np.zeros((5, 3)))
    bad = o.copy()
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="origins row 2"):
        room.cast_rays(bad, o + 1)
    with pytest.raises(ValueError, match="directions row 2"):
        room.cast_rays(o, bad.astype(np.float32))
    inf = o + 1
    inf[3, 0] = np.inf
    with pytest.raises(ValueError, match="directions row 3"):
        room.cast_rays(o, inf)
    with pytest.raises(ValueError, match="max_range"):
        room.cast_rays(o, o + 1, max_range=np.zeros(3))
    with pytest.raises(ValueError, match="max_range"):
        room.cast_rays(o, o + 1, max_range=float("nan"))
    with pytest.raises(ValueError, match="max_range row 1"):
        room.cast_rays(o, o + 1, max_range=np.array([1, np.nan, 1, 1]))
    with pytest.raises(ValueError, match="backend"):
        room.cast_rays(o, o + 1, backend="gpu")
    with pytest.raises(ValueError, match="origin"):
        room.cast_ray((0, 0), (1, 0, 0))
    with pytest.raises(ValueError, match="direction"):
        room.cast_ray((0, 0, 0), (np.nan, 0, 0))


def test_cast_rays_releases_the_gil(geb079):
    o, d = random_rays(geb079, 300_000, 6, np.float32)
    ticks = []
    stop = threading.Event()

    def ticker():
        while not stop.is_set():
            ticks.append(1)
            stop.wait(0.001)

    t = threading.Thread(target=ticker)
    t.start()
    try:
        n0 = len(ticks)
        geb079.cast_rays(o, d, -1.0, ignore_unknown=False)
        geb079.cast_rays(o, d, 8.0, ignore_unknown=True)
        n1 = len(ticks)
    finally:
        stop.set()
        t.join()
    assert n1 - n0 > 3  # the other thread ran while the engine worked


# --------------------------------------------------------------------------- next best view, missions


def test_next_best_view_geb079_equals_cli(geb079, geb079_path, cli):
    pose = (12.36, -0.36, 0.5, 0.0)
    v = geb079.next_best_view(pose=pose, method="sf", seed=1)
    j = json.loads(subprocess.run([cli, "nbv", str(geb079_path), "--pose", "12.36,-0.36,0.5,0", "--json"],
                                  check=True, capture_output=True, text=True).stdout)
    assert v["counts"] == j["counts"]
    assert len(v["views"]) == len(j["views"]) > 0
    assert v["positions"].shape == (len(j["views"]), 3)
    np.testing.assert_array_equal(v["positions"], np.array([w["position"] for w in j["views"]]))
    np.testing.assert_array_equal(v["path"], np.array(j["views"][0]["path"]).reshape(-1, 2))
    assert isinstance(v["views"][0]["position"], np.ndarray)
    assert [w["U"] for w in v["views"]] == [w["U"] for w in j["views"]]
    assert v["params"] == j["params"]
    assert v["target_positions"].shape == (len(j["representatives"]), 3)


def test_next_best_view_room_and_errors(room):
    v = room.next_best_view(pose=(1.0, 1.0, 0.6, 0.0), method="ff", seed=2)
    assert v["method"] == "ff" and v["seed"] == 2
    assert v["positions"].shape[1] == 3
    with pytest.raises(ValueError, match="pose"):
        room.next_best_view(pose=(1.0, 1.0, 0.5))
    with pytest.raises(ValueError, match="pose"):
        room.next_best_view(pose=(1.0, np.nan, 0.5, 0))
    with pytest.raises(ValueError, match="no.such"):
        room.next_best_view(pose=(1.0, 1.0, 0.6, 0.0), params={"no.such": 1})
    with pytest.raises(ValueError, match="method"):
        room.next_best_view(pose=(1.0, 1.0, 0.6, 0.0), method="zz")
    assert any(p["name"].startswith("sensor.") for p in surfront.nbv_params())


def test_explore_tiny(tmp_path):
    steps = []
    m = surfront.explore(world="tiny", method="sf", seed=1, progress=steps.append, cache_dir=str(tmp_path))
    s = m.summary
    assert s["world"] == "tiny" and s["method"] == "sf"
    assert 0 < len(steps) <= s["steps"]  # once per decision step that did not end the mission
    assert [x["step"] for x in steps] == list(range(len(steps)))
    assert m.trajectory.shape == (s["scans"], 4)
    assert m.distance.shape == m.coverage.shape == (s["scans"],)
    assert np.all(np.diff(m.trajectory[:, 0]) >= 0)
    assert m.coverage[-1] == pytest.approx(s["coverage"])
    assert isinstance(m.final_map, surfront.Map) and m.final_map.occupied_count > 0
    assert m.trajectory_csv.startswith("time_s")
    assert m.steps_csv.count("\n") >= s["steps"]


def test_explore_equals_cli(tmp_path, cli):
    m = surfront.explore(world="tiny", method="ff", seed=3, params={"mission.max_steps": 4},
                         cache_dir=str(tmp_path / "cache"))
    out = tmp_path / "out"
    subprocess.run([cli, "explore", "--world", "tiny", "--method", "ff", "--seed", "3", "--set", "mission.max_steps=4",
                    "--cache-dir", str(tmp_path / "cache"), "--out", str(out), "--json"], check=True,
                   capture_output=True)
    j = json.loads((out / "summary.json").read_text())
    for k in ("coverage", "distance_m", "time_s", "steps", "termination", "scans", "params"):
        assert m.summary[k] == j[k], k
    assert m.trajectory_csv == (out / "trajectory.csv").read_text()
    f = surfront.load_map(out / "final_map.bt")
    assert f.counts["occupied_voxels"] == m.final_map.counts["occupied_voxels"]


def test_explore_errors(tmp_path):
    with pytest.raises(ValueError, match="mission.max_steps"):
        surfront.explore(world="tiny", params={"mission.max_steps": -3})
    with pytest.raises(ValueError, match="no.such"):
        surfront.explore(world="tiny", params={"no.such": 1})
    with pytest.raises(ValueError, match="method"):
        surfront.explore(world="tiny", method="nope")
    with pytest.raises(OSError, match="nowhere"):
        surfront.explore(world=str(tmp_path / "nowhere.world"))
    with pytest.raises(ValueError, match="progress"):
        surfront.explore(world="tiny", progress=3)

    class Stop(Exception):
        pass

    def stop(_):
        raise Stop()

    with pytest.raises(Stop):
        surfront.explore(world="tiny", progress=stop, cache_dir=str(tmp_path))


# ---------------------------------------------------------------------------------------- live map


def scan_of(occ, origin, rng):
    """Points of `occ` within 3 m of origin, as a depth sensor might return them."""
    sel = np.linalg.norm(occ - origin, axis=1) < 3.0
    pts = occ[sel] + rng.uniform(-0.02, 0.02, size=(sel.sum(), 3))
    return pts


def test_live_map():
    occ, _ = room_points()
    rng = np.random.default_rng(0)
    live = surfront.LiveMap(0.1)
    assert live.map.occupied_count == 0
    u = live.insert_point_cloud(scan_of(occ, np.array([1.5, 1.5, 1.0]), rng), (1.5, 1.5, 1.0), 3.5)
    assert u["full"] and u["points"] > 0
    assert u["added"].dtype == np.uint64 and len(u["added"]) == u["representatives"]
    assert live.map.occupied_count > 0
    f = live.frontiers()
    check_frontier_arrays(f)
    g = live.map.frontiers()
    np.testing.assert_array_equal(f.p, g.p)
    u2 = live.insert_point_cloud(scan_of(occ, np.array([2.5, 1.5, 1.0]), rng).astype(np.float32),
                                 np.array([2.5, 1.5, 1.0]), 3.5)
    assert not u2["full"]
    ids = live.representative_ids()
    assert len(ids) == len(live.frontiers())
    assert set(u2["added"]).issubset(set(ids))
    np.testing.assert_array_equal(live.frontiers().p, live.map.frontiers().p)
    # the live map casts rays on its current state
    hit, _ = live.map.cast_rays(np.full((10, 3), [1.5, 1.5, 1.0]), rng.normal(size=(10, 3)), 5.0, True)
    assert hit.shape == (10,)
    with pytest.raises(ValueError, match="points row 0"):
        live.insert_point_cloud(np.full((2, 3), np.nan), (0, 0, 0), 3.0)
    with pytest.raises(ValueError, match="points"):
        live.insert_point_cloud(np.zeros((2, 4)), (0, 0, 0), 3.0)
    with pytest.raises(ValueError, match="resolution"):
        surfront.LiveMap(-1.0)


def test_live_map_ff():
    """The free-space baseline kept up to date: equal to Map.frontiers(method="ff") after every scan."""
    occ, _ = room_points()
    rng = np.random.default_rng(1)
    live = surfront.LiveMap(0.1, method="ff")
    assert live.method == "ff"
    total = 0
    for k, x in enumerate((1.5, 2.5, 3.5)):
        u = live.insert_point_cloud(scan_of(occ, np.array([x, 1.5, 1.0]), rng), (x, 1.5, 1.0), 3.5)
        assert u["full"] == (k == 0)
        total += len(u["added"]) - len(u["removed"])
        assert total == u["patches"] == len(live.representative_ids())
        f, g = live.frontiers(), live.map.frontiers(method="ff")
        for name in ("p", "n", "nvx"):
            np.testing.assert_array_equal(getattr(f, name), getattr(g, name))
    with pytest.raises(ValueError, match="cluster.radius_m"):
        surfront.LiveMap(0.1, params={"edges.kappa": 0.4}, method="ff")
    with pytest.raises(ValueError, match="method"):
        surfront.LiveMap(0.1, method="xx")


# ------------------------------------------------------------------------------------ misc, leaks


def test_docstrings():
    for f in (surfront.load_map, surfront.Map.cast_rays, surfront.Map.frontiers, surfront.Map.from_points,
              surfront.Map.next_best_view, surfront.explore, surfront.LiveMap.insert_point_cloud, surfront.Map.save):
        assert f.__doc__ and len(f.__doc__) > 60, f
    assert "castRay" in surfront.Map.cast_rays.__doc__
    stub = os.path.join(os.path.dirname(surfront.__file__), "__init__.pyi")
    assert os.path.exists(stub)


def test_import_time():
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-X", "importtime", "-c", "import surfront"], env=env, capture_output=True,
                       text=True, check=True)
    total = [line for line in r.stderr.splitlines() if line.rstrip().endswith("| surfront")]
    us = int(total[-1].split("|")[1])
    assert us < 300_000, f"import surfront took {us / 1e3:.0f} ms"


def rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_rss_flat_over_1000_calls(room):
    o, d = random_rays(room, 2000, 7)
    occ, free = room_points()
    small_occ = occ[:500]

    def one():
        room.cast_rays(o, d, 2.0)
        room.cast_ray(o[0], d[0])
        room.occupied()
        _ = room.counts, room.bounds
        m = surfront.Map.from_points(small_occ, None, 0.1)
        f = m.frontiers()
        _ = f.p, f.stages
        try:
            room.cast_rays(o[:, :2], d)
        except ValueError:
            pass
        try:
            room.frontiers(params={"no.such": 1})
        except ValueError:
            pass

    for _ in range(100):
        one()
    before = rss_bytes()
    for _ in range(1000):
        one()
    grown = rss_bytes() - before
    assert grown < 8 << 20, f"RSS grew by {grown / 2**20:.1f} MiB over 1000 calls"


def test_threads():
    surfront.set_num_threads(1)
    surfront.set_num_threads(0)
    with pytest.raises(ValueError):
        surfront.set_num_threads(-1)
