"""pytest of the `fastcal` Python module (docs/python.md).

Run by ctest (python/pytest) with PYTHONPATH at the built module and FASTCAL_BIN at the
fastcal program; builds a small database once (19 paraboloids x 3 temperatures) and
checks the module's answers against `fastcal query`'s CSV (17 significant digits: reads
back bit for bit), bit for bit; and that bad input raises with a message.
"""
import csv
import math
import os
import subprocess

import numpy as np
import pytest

import fastcal

FASTCAL_BIN = os.environ.get("FASTCAL_BIN", "fastcal")
POINTS = [(30, 15, 20), (28, 14, 15), (33, 16.2, 27.5), (25.4, 15.04, 10), (30.5, 15.5, 30)]


@pytest.fixture(scope="session")
def db_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("db") / "small.h5"
    subprocess.run([FASTCAL_BIN, "-q", "build", "--layout", "small", "--temperatures-c", "10:10:30", "--out", str(path)],
                   check=True, env=dict(os.environ, OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "2")))
    return str(path)


@pytest.fixture(scope="session")
def db(db_path):
    return fastcal.open(db_path)


def cli_query(db_path, tmp_path, az, zen, t, method="improved"):
    out = tmp_path / "q.csv"
    subprocess.run([FASTCAL_BIN, "-q", "query", "--db", db_path, "--azimuth-deg", repr(az), "--zenith-deg", repr(zen),
                    "--temperature-c", repr(t), "--method", method, "--out", str(out)], check=True)
    with open(out) as f:
        rows = list(csv.DictReader(f))
    return [r["id"] for r in rows], np.array([float(r["stroke_m"]) for r in rows])


def test_metadata(db, db_path):
    assert db.path == db_path
    assert db.num_actuators == 2226
    assert db.temperatures_c.dtype == np.float64 and list(db.temperatures_c) == [10.0, 20.0, 30.0]
    assert len(db.actuator_ids) == 2226 and len(set(db.actuator_ids)) == 2226
    assert db.s0_m.shape == (2226,) and np.all(np.isfinite(db.s0_m))
    assert db.node_positions_m.shape == (2226, 3)
    # Base nodes lie on the 300.4 m base sphere (within 1 mm: the CUMCM geometry).
    r = np.linalg.norm(db.node_positions_m, axis=1)
    assert np.max(np.abs(r - 300.4)) < 1e-3
    assert db.layout_azimuth_deg.shape == db.layout_zenith_deg.shape == (19,)
    assert db.layout_triangles.shape[1] == 6 and db.layout_triangles.dtype == np.int32
    assert db.layout_triangles.min() >= 0 and db.layout_triangles.max() < 19
    ident = db.identity
    assert len(ident["model_sha256"]) == 64 and len(ident["layout_sha256"]) == 64 and ident["shard"] == "1/1"
    qa = db.entry_qa
    assert qa["status"].shape == (3, 19) and np.all(qa["status"] == 1)
    assert qa["shape_rms_m"].shape == (3, 19) and np.all(qa["shape_rms_m"] >= 0)
    assert db.open_s > 0


@pytest.mark.parametrize("method", ["improved", "initial", "edge-model"])
def test_single_query_equals_cli_bit_for_bit(db, db_path, tmp_path, method):
    for az, zen, t in POINTS:
        ids, expected = cli_query(db_path, tmp_path, az, zen, t, method)
        strokes, flags = db.query(az, zen, t, method=method)
        assert flags["ok"] and flags["status"] == "ok", flags
        assert ids == db.actuator_ids
        assert strokes.dtype == np.float64 and strokes.shape == (2226,)
        assert strokes.tobytes() == expected.tobytes(), f"differs from fastcal query at {(az, zen, t)}"


def test_batch_equals_single_bit_for_bit(db):
    rng = np.random.default_rng(7)
    n = 200
    az = rng.uniform(24, 36, n)
    zen = rng.uniform(13, 17.5, n)
    t = rng.uniform(10, 30, n)
    strokes, status = db.query_batch(az, zen, t)
    assert strokes.shape == (n, 2226) and status.shape == (n,)
    ok = 0
    for i in range(n):
        s1, flags = db.query(float(az[i]), float(zen[i]), float(t[i]))
        assert fastcal.STATUS_NAMES[status[i]] == flags["status"]
        if flags["ok"]:
            ok += 1
            assert strokes[i].tobytes() == s1.tobytes()
        else:
            assert np.all(np.isnan(strokes[i]))
    assert ok > n // 4, f"only {ok} of {n} random points inside the small layout"


def test_refusals_are_statuses(db):
    strokes, flags = db.query(0.0, 60.0, 20.0)
    assert not flags["ok"] and flags["status"] == "apex outside the calibrated cap" and flags["message"]
    assert np.all(np.isnan(strokes))
    _, flags = db.query(30.0, 15.0, 45.0)
    assert flags["status"] == "temperature outside the database range"
    s, st = db.query_batch(np.array([30.0, 0.0]), np.array([15.0, 60.0]), np.array([20.0, 20.0]))
    assert fastcal.STATUS_NAMES[st[0]] == "ok" and fastcal.STATUS_NAMES[st[1]] == "apex outside the calibrated cap"
    assert np.all(np.isfinite(s[0])) and np.all(np.isnan(s[1]))


def test_bad_input_raises(db, tmp_path):
    with pytest.raises(ValueError, match="azimuth_deg must be a finite number"):
        db.query(math.nan, 15, 20)
    with pytest.raises(ValueError, match="temperature_c must be a finite number"):
        db.query(30, 15, math.inf)
    with pytest.raises(ValueError, match="method: expected 'improved', 'initial' or 'edge-model'"):
        db.query(30, 15, 20, method="cubic")
    v = np.array([30.0, 31.0])
    with pytest.raises(TypeError, match="zenith_deg: expected dtype float64, got int64"):
        db.query_batch(v, np.array([15, 16], dtype=np.int64), v)
    with pytest.raises(TypeError, match="azimuth_deg: expected a numpy float64 array"):
        db.query_batch([30.0, 31.0], v, v)
    with pytest.raises(ValueError, match="temperature_c: expected a 1-D array"):
        db.query_batch(v, v, np.zeros((2, 1)))
    with pytest.raises(ValueError, match="must have the same length"):
        db.query_batch(v, v, np.array([20.0]))
    with pytest.raises(ValueError, match="row 1: .* must be finite"):
        db.query_batch(v, np.array([15.0, math.nan]), np.array([20.0, 20.0]))
    with pytest.raises(ValueError, match="threads must be >= 0"):
        fastcal.open("x.h5", threads=-1)


def test_open_errors_carry_the_cpp_message(tmp_path):
    with pytest.raises(RuntimeError, match="nowhere.h5"):
        fastcal.open(str(tmp_path / "nowhere.h5"))
    bad = tmp_path / "bad.h5"
    bad.write_text("not a database")
    with pytest.raises(RuntimeError, match="bad.h5"):
        fastcal.open(str(bad))


def test_batch_into_out_reuses_the_callers_array(db):
    rng = np.random.default_rng(11)
    n = 50
    az, zen, t = rng.uniform(24, 36, n), rng.uniform(13, 17.5, n), rng.uniform(10, 30, n)
    expected, status = db.query_batch(az, zen, t)
    out = np.full((n, db.num_actuators), 7.0)
    got, status2 = db.query_batch(az, zen, t, out=out)
    assert np.shares_memory(got, out), "out= must be written in place, not copied"
    assert out.tobytes() == expected.tobytes() and (status2 == status).all()
    with pytest.raises(ValueError, match=r"out: expected shape \(50, 2226\)"):
        db.query_batch(az, zen, t, out=np.zeros((n, 3)))
    with pytest.raises(TypeError, match="out: expected dtype float64, got float32"):
        db.query_batch(az, zen, t, out=np.zeros((n, db.num_actuators), dtype=np.float32))
    with pytest.raises(ValueError, match="out: expected a writable C-contiguous array"):
        db.query_batch(az, zen, t, out=np.zeros((db.num_actuators, n)).T)


def test_query_batch_releases_the_gil(db):
    """While one thread is inside query_batch, another Python thread executes bytecode.

    The main thread stamps perf_counter() in a loop while a worker runs six batches into
    one result array allocated and written beforehand (so that no call faults in fresh
    pages: the kernel's page population of a new 140 MB result holds the process's
    memory-map lock, which stalls the stamping thread's own allocations whatever the
    GIL does). If query_batch held the GIL, no Python bytecode could run between the
    worker's entry into a call and its return, so no stamp could fall in the middle half
    of any call (the GIL is only handed over between bytecodes, never inside a C call
    that keeps it). With the GIL released there are thousands. The batches together are
    checked to last at least 0.1 s (20 switch intervals of 0.005 s).
    """
    import threading
    import time
    rng = np.random.default_rng(5)
    n = 8000
    az, zen, t = rng.uniform(24, 36, n), rng.uniform(13, 17.5, n), rng.uniform(10, 30, n)
    out = np.zeros((n, db.num_actuators))
    spans = []

    def worker():
        for _ in range(6):
            start = time.perf_counter()
            db.query_batch(az, zen, t, out=out)
            spans.append((start, time.perf_counter()))

    th = threading.Thread(target=worker)
    stamps = []
    th.start()
    while th.is_alive():
        stamps.append(time.perf_counter())
    th.join()
    total = sum(end - start for start, end in spans)
    assert total > 0.1, f"the batches took {total:.3f} s: too short to tell"
    stamps = np.array(stamps)
    inside = []
    for start, end in spans:
        lo, hi = start + 0.25 * (end - start), end - 0.25 * (end - start)
        inside.append(int(np.count_nonzero((stamps > lo) & (stamps < hi))))
    assert sum(inside) > 100 and min(inside) > 0, (
        f"Python steps of another thread during the middle halves of six batches ({total:.2f} s in all): {inside}: the GIL is held")
