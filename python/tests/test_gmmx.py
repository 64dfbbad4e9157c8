"""pytest suite of the gmmx Python module (ctest python_gmmx, with PYTHONPATH=<build>/python).

References: the `gmmx` command line (GMMX_CLI) for fits and configs, the analytic moments of a
mixture for sampling, scikit-learn's GaussianMixture.score_samples for mixture densities, and
round trips for files and link messages.
"""

import json
import os
import subprocess
import threading

import numpy as np
import pytest

import gmmx

CLI = os.environ.get("GMMX_CLI", "gmmx")
DATA = os.environ.get("GMMX_SHARED_DATA", os.path.join(os.path.dirname(__file__), "../../../shared/data"))
VELODYNE = os.path.join(DATA, "velodyne-hdl32", "251370668.pcd")


def cli(*args):
    return subprocess.run([CLI, *args], check=True, capture_output=True, text=True).stdout


def gmm_arrays_from_json(j):
    comps = j["components"]
    w = np.array([c["weight"] for c in comps], dtype=np.float32)
    mu = np.array([c["mean"] for c in comps], dtype=np.float32).reshape(-1, 3)
    cov = np.array([c["cov"] for c in comps], dtype=np.float32).reshape(-1, 6)
    return w, mu, cov


def assert_same_as_cli(gmm, j):
    w, mu, cov = gmm_arrays_from_json(j)
    assert gmm.support == j["support"]
    np.testing.assert_array_equal(gmm.weights, w)
    np.testing.assert_array_equal(gmm.means, mu)
    np.testing.assert_array_equal(gmm.packed[:, :6], cov)


def assert_same_keyframe(a, b):
    for ga, gb in ((a.occupied, b.occupied), (a.free, b.free)):
        assert ga.support == gb.support
        np.testing.assert_array_equal(ga.packed, gb.packed)
    # the link format stores the rotation as a quaternion: equal to rounding
    np.testing.assert_allclose(a.pose, b.pose, rtol=0, atol=1e-12)
    assert a.id == b.id and a.t == b.t


@pytest.fixture(scope="module")
def cave_scan():
    points, pose = gmmx.simulate_scan("cave", start=0, seed=3)
    return points, pose


@pytest.fixture(scope="module")
def cave_keyframe(cave_scan):
    points, pose = cave_scan
    return gmmx.fit_scan(points, pose)


def test_fit_of_the_velodyne_scan_equals_gmmx_fit(tmp_path):
    if not os.path.exists(VELODYNE):
        pytest.skip(VELODYNE + " is absent")
    out = tmp_path / "cli.json"
    cli("-q", "fit", VELODYNE, "--out", str(out))
    j = json.loads(out.read_text())
    kf = gmmx.fit_scan(gmmx.read_point_cloud(VELODYNE))
    assert len(kf.occupied) == len(j["occupied"]["components"]) > 0
    assert_same_as_cli(kf.occupied, j["occupied"])
    assert_same_as_cli(kf.free, j["free"])


def test_fit_with_a_pose_and_config_equals_gmmx_fit(tmp_path, cave_scan):
    points, _ = cave_scan
    scan = tmp_path / "scan.xyz"
    np.savetxt(scan, points, fmt="%.9g")  # 9 significant digits: float32 round-trips exactly
    out = tmp_path / "cli.json"
    # A half turn about z: its rotation matrix is exact in both, so both fit the same world points.
    cli("-q", "fit", str(scan), "--pose", "1,2,0.5,0,0,0,1", "--windows", "4", "--components", "6", "--out", str(out))
    j = json.loads(out.read_text())
    pose = np.diag([-1.0, -1.0, 1.0, 1.0])
    pose[:3, 3] = [1, 2, 0.5]
    np.testing.assert_array_equal(j["T_W_S"]["translation"], pose[:3, 3])
    kf = gmmx.fit_scan(points, pose, config={"mapping": {"windows": 4, "components": 6}})
    assert len(kf.occupied) <= 24
    np.testing.assert_allclose(kf.pose, pose, atol=1e-12)
    assert_same_as_cli(kf.occupied, j["occupied"])
    assert_same_as_cli(kf.free, j["free"])


def test_default_configs_are_the_clis():
    assert gmmx.default_config("fit") == json.loads(cli("fit", "--synthetic", "--dump-config", "-"))
    explore = gmmx.default_config("explore")
    assert explore["onboard"]["mapping"]["windows"] == 10 and explore["duration_s"] == 300


def test_mixture_views_and_covariances(cave_keyframe):
    g = cave_keyframe.occupied
    assert g.means.shape == (len(g), 3) and g.weights.shape == (len(g),) and g.covariances.shape == (len(g), 3, 3)
    assert np.shares_memory(g.means, g.packed) and np.shares_memory(g.weights, g.packed)
    assert not g.means.flags.writeable
    np.testing.assert_allclose(g.weights.sum(), 1.0, atol=1e-4)
    cov = g.covariances
    np.testing.assert_array_equal(cov, np.transpose(cov, (0, 2, 1)))
    assert (np.linalg.eigvalsh(cov.astype(np.float64)) > 0).all()
    np.testing.assert_array_equal(cov[:, 0, 1], g.packed[:, 1])
    np.testing.assert_array_equal(cov[:, 1, 2], g.packed[:, 4])


def test_gmm_from_arrays_and_its_density_matches_scikit_learn():
    sklearn_mixture = pytest.importorskip("sklearn.mixture")
    rng = np.random.default_rng(0)
    w = np.array([0.2, 0.3, 0.5], dtype=np.float32)
    mu = rng.normal(size=(3, 3)).astype(np.float32)
    a = rng.normal(size=(3, 3, 3))
    cov = (a @ np.transpose(a, (0, 2, 1)) + 0.1 * np.eye(3)).astype(np.float32)
    g = gmmx.Gmm(w, mu, cov, support=1000)
    np.testing.assert_array_equal(g.covariances, cov)
    # gmmx's own mixture density is not exposed; the samples' histogram is compared through the
    # mean log-likelihood under the same mixture in scikit-learn, against that of its own samples.
    sk = sklearn_mixture.GaussianMixture(3, covariance_type="full")
    sk.weights_, sk.means_, sk.covariances_ = w.astype(np.float64), mu.astype(np.float64), cov.astype(np.float64)
    sk.precisions_cholesky_ = np.linalg.cholesky(np.linalg.inv(sk.covariances_))
    ours = gmmx.sample(g, 200000, seed=5)
    theirs, _ = sk.sample(200000)
    ll_ours, ll_theirs = sk.score_samples(ours).mean(), sk.score_samples(theirs).mean()
    # Both are means of 2e5 draws of the same distribution; their standard error is ~0.004 nats.
    assert abs(ll_ours - ll_theirs) < 0.03, (ll_ours, ll_theirs)


def test_sample_moments_match_the_mixture(cave_keyframe):
    g = cave_keyframe.occupied
    n = 400000
    x = gmmx.sample(g, n, seed=11).astype(np.float64)
    assert x.shape == (n, 3) and x.dtype == np.float64
    w = g.weights.astype(np.float64) / g.weights.astype(np.float64).sum()
    mu = g.means.astype(np.float64)
    cov = g.covariances.astype(np.float64)
    mean = w @ mu
    second = np.einsum("m,mij->ij", w, cov + np.einsum("mi,mj->mij", mu, mu))
    total_cov = second - np.outer(mean, mean)
    # Counts per component are apportioned (not multinomial), so the error is below the CLT bound:
    # 5 standard errors of the mean per axis.
    se = np.sqrt(np.diag(total_cov) / n)
    assert (np.abs(x.mean(axis=0) - mean) < 5 * se).all()
    np.testing.assert_allclose(np.cov(x.T), total_cov, rtol=0.02, atol=1e-3)
    np.testing.assert_array_equal(gmmx.sample(g, 1000, seed=11), gmmx.sample(g, 1000, seed=11))


def test_map_file_and_link_message_round_trips(tmp_path, cave_keyframe, cave_scan):
    m = gmmx.Map()
    kf2 = gmmx.fit_scan(cave_scan[0], cave_scan[1] @ np.diag([1.0, 1, 1, 1]) + np.array(
        [[0, 0, 0, 6.0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]), id=1, t=0.1)
    assert m.add(cave_keyframe) == 0 and m.add(kf2) == 1
    assert len(m) == 2 and m.component_count == sum(len(k.occupied) + len(k.free) for k in (cave_keyframe, kf2))
    path = str(tmp_path / "map.gmmx")
    m.save(path)
    back = gmmx.Map.load(path)
    assert len(back) == 2
    for a, b in zip(m.keyframes, back.keyframes):
        assert_same_keyframe(a, b)
    msg = gmmx.encode_keyframe(kf2)
    assert isinstance(msg, bytes)
    assert_same_keyframe(gmmx.decode_keyframe(msg), kf2)


def test_submap_selects_components_of_the_box(cave_keyframe):
    m = gmmx.Map()
    m.add(cave_keyframe)
    origin = cave_keyframe.pose[:3, 3]
    sub = m.submap(origin - 1.0, origin + 1.0)
    assert len(sub) == 1 and sub[0].keyframe_index == 0
    np.testing.assert_array_equal(sub[0].occupied.packed, cave_keyframe.occupied.packed[sub[0].occupied_index])
    np.testing.assert_array_equal(sub[0].free.packed, cave_keyframe.free.packed[sub[0].free_index])
    assert m.submap(origin + 1000.0, origin + 1001.0) == []


def test_reconstruction_puts_the_returns_in_occupied_cells(tmp_path, cave_keyframe, cave_scan):
    points, pose = cave_scan
    m = gmmx.Map()
    m.add(cave_keyframe)
    origin = pose[:3, 3]
    occ = m.reconstruct(origin - 5.0, origin + 5.0, resolution=0.2)
    log_odds, observed = occ.log_odds, occ.observed
    assert log_odds.shape == observed.shape and log_odds.ndim == 3 and occ.samples > 0
    world = points.astype(np.float64) @ pose[:3, :3].T + origin
    near = world[np.linalg.norm(points, axis=1) < 5.0]
    cells = np.floor((near - np.asarray(occ.origin)) / occ.resolution).astype(int)
    inside = ((cells >= 0) & (cells < np.array(log_odds.shape))).all(axis=1)
    c = cells[inside]
    occupied = observed[c[:, 0], c[:, 1], c[:, 2]].astype(bool) & (log_odds[c[:, 0], c[:, 1], c[:, 2]] > occ.occupied_threshold_log_odds)
    assert occupied.mean() > 0.5, occupied.mean()
    o = np.floor((origin - np.asarray(occ.origin)) / occ.resolution).astype(int)
    assert observed[tuple(o)] and log_odds[tuple(o)] < 0  # the sensor's own cell is free
    assert occ.write_octomap(str(tmp_path / "box.ot")) == int(observed.sum())


def test_errors_are_python_exceptions_with_the_cpp_message(tmp_path, cave_keyframe):
    with pytest.raises(ValueError, match="points: expected an N x 3 array"):
        gmmx.fit_scan(np.zeros((10, 2), dtype=np.float32))
    with pytest.raises(ValueError, match="mapping.window: unknown key"):
        gmmx.fit_scan(np.zeros((10, 3), dtype=np.float32), config={"mapping": {"window": 3}})
    with pytest.raises(ValueError, match="mapping.windows: expected an integer, got a string"):
        gmmx.fit_scan(np.zeros((10, 3), dtype=np.float32), config={"mapping": {"windows": "3"}})
    with pytest.raises(ValueError, match="pose: the top-left 3 x 3 block must be a rotation"):
        gmmx.fit_scan(np.zeros((10, 3), dtype=np.float32), pose=2 * np.eye(4))
    with pytest.raises(RuntimeError, match="no_such.gmmx"):
        gmmx.load_map(str(tmp_path / "no_such.gmmx"))
    msg = bytearray(gmmx.encode_keyframe(cave_keyframe))
    msg[-1] ^= 0xFF
    with pytest.raises(RuntimeError, match="link: "):
        gmmx.decode_keyframe(bytes(msg))
    with pytest.raises(RuntimeError, match="link: "):
        gmmx.decode_keyframe(bytes(msg[:10]))
    with pytest.raises(ValueError):
        gmmx.Gmm(np.array([0.5, 0.2], np.float32), np.zeros((2, 3), np.float32), np.tile(np.eye(3, dtype=np.float32), (2, 1, 1)))
    with pytest.raises(ValueError, match="box: every max must exceed its min"):
        gmmx.Map().reconstruct([0, 0, 0], [0, 1, 1])
    with pytest.raises(ValueError, match="unknown config"):
        gmmx.default_config("nope")


def test_concurrent_fits_release_the_gil_and_agree(cave_scan, cave_keyframe):
    points, pose = cave_scan
    results = [None] * 4

    def work(i):
        results[i] = gmmx.fit_scan(points, pose)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for r in results:
        assert_same_keyframe(r, cave_keyframe)


def test_a_short_exploration_returns_its_summary(tmp_path):
    out = tmp_path / "run"
    s = gmmx.explore("cave", start=0, config={"duration_s": 3.0, "reachable_coverage": False}, out=str(out))
    assert s["mode"] == "mcg" and s["duration_s"] == pytest.approx(3.0, abs=0.2)
    assert s["frames"] > 0 and s["bytes_sent"] > 0
    assert json.loads((out / "summary.json").read_text())["bytes_sent"] == s["bytes_sent"]


def test_build_info():
    b = gmmx.build_info()
    assert b["version"] == gmmx.__version__
    assert b["git_describe"] and b["isa_simd"]
    assert b["isa"] in b["compiled_isas"].split()
