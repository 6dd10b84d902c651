"""The per-frame compiled path (sim.stereo capture -> harness.stereo_model.measure_kernel ->
harness.estimation) gives the bits of the plain-Python arithmetic it replaced."""

import math

import numpy as np

from harness.ball import LACROSSE
from harness.estimation import BallKalmanFilter, FilterConfig, Measurement, StereoNoiseModel, lateral_projector
from harness.stereo_model import FRAME_STATUS, StereoCamera, draw_frame, draw_frame_arrays, measure_frame
from sim.stereo import PerceptionConfig


def test_one_normal_draw_of_six_is_two_of_three():
    a, b = np.random.default_rng(11), np.random.default_rng(11)
    for _ in range(2000):
        u, normals = draw_frame_arrays(a)
        np.testing.assert_array_equal(u, b.random(3))
        np.testing.assert_array_equal(normals, np.concatenate([b.standard_normal(3), b.standard_normal(3)]))


def _covariance_session6(model: StereoNoiseModel, z, origin, axis) -> np.ndarray:
    """StereoNoiseModel.covariance as session 6 computed it (numpy and Python floats)."""
    r = np.asarray(z, dtype=float) - origin
    depth = max(float(r @ axis), 0.01)
    scale = depth / model.reference_depth_m
    sig_depth = model.depth_sigma_m * scale * scale
    sig_lat = model.lateral_sigma_m * scale
    return np.outer(r, r) * (sig_depth / depth) ** 2 + sig_lat * sig_lat * (np.eye(3) - np.outer(axis, axis))


def test_nominal_covariance_is_the_plain_python_arithmetic():
    """Including the ray term's square, which C's pow (Python's x ** 2) rounds differently from
    x * x in ~1e-3 of cases: 20,000 points hit such cases."""
    rng = np.random.default_rng(2)
    model = StereoNoiseModel(0.007, 0.002, 3.5)
    origin = np.array([-1.2, 0.0, 1.9])
    axes = [np.array([math.cos(0.2), 0.0, -math.sin(0.2)])] + [v / np.linalg.norm(v) for v in rng.standard_normal((3, 3))]
    for i in range(20000):
        axis = axes[i % len(axes)]
        z = origin + rng.standard_normal(3) * rng.choice([0.001, 0.3, 3.0])
        np.testing.assert_array_equal(model.covariance(z, origin, axis), _covariance_session6(model, z, origin, axis))
    np.testing.assert_array_equal(lateral_projector(axes[0]), np.eye(3) - np.outer(axes[0], axes[0]))


def _measure_session6(camera, draws, p_true, occluded, dropout_prob, outlier_prob, outlier_sigma_m, noise_model):
    """measure_frame as session 6 composed it."""
    if occluded:
        return "occluded", None, None, False
    z = camera.observe_with(p_true, draws.noise_xi)
    if z is None:
        return "out_of_view", None, None, False
    if draws.uniforms[0] < dropout_prob:
        return "dropped", None, None, False
    outlier = bool(draws.uniforms[1] < outlier_prob)
    if outlier:
        z = z + outlier_sigma_m * draws.outlier_xi
    return "measured", z, _covariance_session6(noise_model, z, camera.position, camera.axis), outlier


def test_measure_kernel_is_measure_frame_of_session6():
    rng = np.random.default_rng(4)
    camera = StereoCamera.from_config(PerceptionConfig())
    noise = StereoNoiseModel()
    seen = set()
    for k in range(3000):
        p = camera.position + 3.0 * camera.axis + rng.normal(0.0, 1.5, 3)
        draws = draw_frame(rng)
        faults = dict(dropout_prob=0.2, outlier_prob=0.3, outlier_sigma_m=0.2)
        got = measure_frame(camera, draws, p, k % 11 == 0, noise_model=noise, **faults)
        status, z, r, outlier = _measure_session6(camera, draws, p, k % 11 == 0, noise_model=noise, **faults)
        seen.add((status, outlier))
        assert (got.status, got.outlier) == (status, outlier)
        if z is not None:
            np.testing.assert_array_equal(got.position, z)
            np.testing.assert_array_equal(got.covariance, r)
    assert {(s, False) for s in FRAME_STATUS} | {("measured", True)} <= seen  # every branch


def test_update_values_is_update():
    rng = np.random.default_rng(8)
    noise, origin, axis = StereoNoiseModel(), np.array([-1.2, 0.0, 1.9]), np.array([1.0, 0.0, 0.0])
    a, b = (BallKalmanFilter(LACROSSE, FilterConfig(max_rejects=3), 1 / 125) for _ in range(2))
    p, v, t, verdicts = np.array([3.9, 0.1, 0.7]), np.array([-4.5, 0.2, 4.6]), 0.0, set()
    for k in range(400):
        t += 0.008 * (1 + (k % 5 == 0))
        v = v + np.array([0.0, 0.0, -9.81]) * 0.008
        p = p + v * 0.008
        z = p + rng.normal(0, 0.003, 3) + (rng.normal(0, 0.5, 3) if rng.random() < 0.15 else 0.0)
        r = noise.covariance(z, origin, axis)
        stamp = t if k % 37 else t - 0.02  # now and then a stale frame
        got, want = a.update_values(stamp, z.copy(), r.copy()), b.update(Measurement(stamp, z, r))
        verdicts.add(want.value)
        assert got == want
        ea, eb = a.estimate(), b.estimate()
        assert (ea is None) == (eb is None)
        if ea is not None:
            np.testing.assert_array_equal(ea.position, eb.position)
            np.testing.assert_array_equal(ea.covariance, eb.covariance)
    assert {"accepted", "rejected", "reinitialised", "stale", "buffered", "initialised"} <= verdicts
    assert (a.n_rejected, a.n_reinit, a.n_fused_total) == (b.n_rejected, b.n_reinit, b.n_fused_total)
