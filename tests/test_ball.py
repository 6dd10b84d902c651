"""harness.ball against closed forms, scipy's integrator, and the facts in parameters.md."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from harness.ball import (
    GRAVITY,
    LACROSSE,
    TENNIS,
    BallParams,
    Predictor,
    acceleration,
    aero_force,
    ballistic,
    integrate,
    lift_coefficient,
    rk4_step,
)

# a mechanical-thrower release (conf/thrower/mechanical.yaml): 3.9 m out, 4.5 m/s horizontal, 46 deg
P0 = np.array([3.9, 0.05, 0.7])
V0 = np.array([-4.5, 0.3, 4.5 * np.tan(np.radians(46.0))])
BACKSPIN_10HZ = np.array([0.0, 2 * np.pi * 10.0, 0.0])  # axis u x z = +y for u = -x
TIMES = np.linspace(0.0, 1.0, 41)


def _scipy_flight(p0, v0, spin, times, params):
    def rhs(_t, s):
        return np.concatenate([s[3:], acceleration(s[3:], spin, params)])

    sol = solve_ivp(
        rhs, (0.0, times[-1]), np.concatenate([p0, v0]), t_eval=times, rtol=1e-10, atol=1e-12,
        method="DOP853",
    )
    assert sol.success
    return sol.y[:3].T, sol.y[3:].T


# --------------------------------------------------------------------------- closed form


def test_integrate_without_aero_is_the_closed_form():
    vacuum = replace(LACROSSE, drag_coefficient=0.0, lift_scale=0.0)
    flight = integrate(P0, V0, BACKSPIN_10HZ, TIMES, vacuum)
    p, v = flight.position, flight.velocity
    flight = ballistic(P0, V0, TIMES)
    pb, vb = flight.position, flight.velocity
    np.testing.assert_allclose(p, pb, rtol=0, atol=1e-9)
    np.testing.assert_allclose(v, vb, rtol=0, atol=1e-9)


def test_ballistic_closed_form_values_and_shapes():
    flight = ballistic(P0, V0, 0.5)
    p, v = flight.position, flight.velocity
    assert p.shape == (3,) and v.shape == (3,)
    np.testing.assert_allclose(p, P0 + 0.5 * V0 + 0.5 * GRAVITY * 0.25)
    np.testing.assert_allclose(v, V0 + 0.5 * GRAVITY)
    flight = ballistic(P0, V0, TIMES)
    p, v = flight.position, flight.velocity
    assert p.shape == (len(TIMES), 3) and v.shape == (len(TIMES), 3)
    np.testing.assert_array_equal(p[0], P0)


# --------------------------------------------------------------------------- full physics


@pytest.mark.parametrize("params", [LACROSSE, TENNIS], ids=lambda b: b.name)
def test_integrate_with_drag_and_spin_matches_scipy(params):
    spin = np.array([3.0, 2 * np.pi * 8.0, -5.0])
    flight = integrate(P0, V0, spin, TIMES, params)
    p, v = flight.position, flight.velocity
    ps, vs = _scipy_flight(P0, V0, spin, TIMES, params)
    assert np.max(np.linalg.norm(p - ps, axis=1)) < 1e-6
    assert np.max(np.linalg.norm(v - vs, axis=1)) < 1e-5


def test_integrate_arbitrary_time_grid():
    # uneven times, a repeated time, a first time > 0: the same as integrating the fine grid
    times = np.array([0.013, 0.2, 0.2, 0.2 + 1e-15, 0.51, 0.9])
    flight = integrate(P0, V0, BACKSPIN_10HZ, times, LACROSSE)
    p, v = flight.position, flight.velocity
    grid = np.array([0.0, 0.013, 0.2, 0.51, 0.9])
    ps, _ = _scipy_flight(P0, V0, BACKSPIN_10HZ, grid, LACROSSE)
    np.testing.assert_allclose(p, ps[[1, 2, 2, 2, 3, 4]], atol=1e-6)
    np.testing.assert_array_equal(p[1], p[2])
    flight = integrate(P0, V0, BACKSPIN_10HZ, np.array([0.0]), LACROSSE)
    p0, v0 = flight.position, flight.velocity
    np.testing.assert_array_equal(p0[0], P0)
    np.testing.assert_array_equal(v0[0], V0)


def test_integrate_tiny_positive_span_does_not_divide_by_zero():
    # a time a rounding error past the previous one (e.g. stamp + k*dt recomputed) made the
    # sub-step count 0 (a divide-by-zero warning, ZeroDivisionError for Python floats)
    import warnings

    times = np.array([1e-17, 0.1, 0.1 + 1e-16])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = integrate(P0, V0, BACKSPIN_10HZ, times, LACROSSE).position
        p2 = integrate(P0, V0, BACKSPIN_10HZ, [1e-17, 0.1], LACROSSE).position
    assert np.all(np.isfinite(p)) and np.all(np.isfinite(p2))
    np.testing.assert_allclose(p[1], p[2], atol=1e-12)


def test_rk4_step_broadcasts_over_a_batch():
    ps = np.stack([P0, P0 + 0.1, P0 - 0.2])
    vs = np.stack([V0, V0 * 0.9, V0 * 1.1])
    ws = np.stack([BACKSPIN_10HZ, np.zeros(3), -BACKSPIN_10HZ])
    pb, vb = rk4_step(ps, vs, ws, 0.01, LACROSSE)
    for i in range(3):
        p1, v1 = rk4_step(ps[i], vs[i], ws[i], 0.01, LACROSSE)
        np.testing.assert_array_equal(pb[i], p1)
        np.testing.assert_array_equal(vb[i], v1)


# --------------------------------------------------------------------------- predictor


def test_predictor_ballistic_is_the_closed_form_at_absolute_times():
    pred = Predictor("ballistic")
    stamp = 0.3
    times = stamp + np.array([0.0, 0.1, 0.45])
    flight = pred.predict(P0, V0, stamp, times)
    p, v = flight.position, flight.velocity
    flight = ballistic(P0, V0, times - stamp)
    pb, vb = flight.position, flight.velocity
    np.testing.assert_allclose(p, pb, atol=1e-12)
    np.testing.assert_allclose(v, vb, atol=1e-12)
    p1 = pred.predict(P0, V0, stamp, stamp + 0.2).position  # scalar time -> (1, 3)
    assert p1.shape == (1, 3)


def test_predictor_drag_matches_scipy_without_spin_and_keeps_the_query_order():
    pred = Predictor("drag", ball=LACROSSE)
    stamp = 1.25
    rel = np.array([0.6, 0.05, 0.3, 0.0, 0.6])  # unsorted, repeated
    flight = pred.predict(P0, V0, stamp, stamp + rel)
    p, v = flight.position, flight.velocity
    grid = np.unique(rel)
    ps, vs = _scipy_flight(P0, V0, np.zeros(3), grid, LACROSSE)
    idx = np.searchsorted(grid, rel)
    assert np.max(np.linalg.norm(p - ps[idx], axis=1)) < 1e-6
    assert np.max(np.linalg.norm(v - vs[idx], axis=1)) < 1e-5
    np.testing.assert_array_equal(p[0], p[4])


def test_predictor_drag_differs_from_ballistic_by_the_drag_effect():
    stamp = 0.0
    t = np.array([0.85])
    pd = Predictor("drag").predict(P0, V0, stamp, t).position
    pb = Predictor("ballistic").predict(P0, V0, stamp, t).position
    gap = np.linalg.norm(pd - pb)
    assert 0.02 < gap < 0.15  # metres: drag matters at the catch, but is a correction


def test_predictor_rejects_unknown_model():
    with pytest.raises(ValueError, match="predictor.model"):
        Predictor("kalman")


# --------------------------------------------------------------------------- parameters.md


def _plane_crossing(params, spin=np.zeros(3)):
    """(time, height) where the paper's 0.87 s / 4.5 m/s flight crosses x = 0, and gravity-only."""
    t = np.arange(0.0, 1.1, 4e-3)  # linear interpolation error ~ g dt^2 / 8 = 20 um
    p = integrate(P0, V0, spin, t, params).position
    tc = np.interp(0.0, -p[:, 0], t)
    zc = np.interp(tc, t, p[:, 2])
    tg = P0[0] / -V0[0]
    zg = ballistic(P0, V0, tg).position[2]
    return tc, zc, tg, zg


def test_gravity_only_flight_is_the_papers_0_87_s():
    _, _, tg, _ = _plane_crossing(LACROSSE)
    assert tg == pytest.approx(0.867, abs=0.005)


def test_drag_drop_and_delay_at_the_catch_plane():
    """parameters.md: lacrosse ~44 mm / ~9 ms, tennis ~143 mm / ~29 ms.

    With the published C_D, size and mass the model gives ~70 mm / ~12.5 ms (lacrosse) and
    ~210 mm / ~37 ms (tennis) on this flight: the tennis/lacrosse ratio (~3) and order of
    magnitude agree, the absolute figures are ~1.4x the reference's. The bands hold the model
    to the physically plausible range without pretending to a match the reference lacks.
    """
    tl, zl, tg, zg = _plane_crossing(LACROSSE)
    tt, zt, _, _ = _plane_crossing(TENNIS)
    drop_l, delay_l = zg - zl, tl - tg
    drop_t, delay_t = zg - zt, tt - tg
    assert 0.030 < drop_l < 0.090
    assert 0.005 < delay_l < 0.015
    assert 0.100 < drop_t < 0.250
    assert 0.020 < delay_t < 0.045
    assert 2.5 < drop_t / drop_l < 4.0
    assert 2.5 < delay_t / delay_l < 4.0


def test_backspin_lift_at_the_catch_plane():
    """parameters.md: 10 Hz of spin adds ~19 mm (lacrosse), ~55 mm (tennis)."""
    lifts = {}
    for params in (LACROSSE, TENNIS):
        _, z0, _, _ = _plane_crossing(params)
        _, zs, _, _ = _plane_crossing(params, BACKSPIN_10HZ)
        lifts[params.name] = zs - z0
    assert 0.010 < lifts["lacrosse"] < 0.030
    assert 0.030 < lifts["tennis"] < 0.080
    # topspin pushes the other way
    _, z0, _, _ = _plane_crossing(LACROSSE)
    _, zt, _, _ = _plane_crossing(LACROSSE, -BACKSPIN_10HZ)
    assert zt < z0


def test_ball_parameters_are_within_published_specifications():
    assert 0.0627 <= 2 * LACROSSE.radius_m <= 0.0647
    assert 0.140 <= LACROSSE.mass_kg <= 0.149
    assert 0.77 <= LACROSSE.restitution <= 0.84
    assert 0.47 <= LACROSSE.drag_coefficient <= 0.50
    assert 0.0654 <= 2 * TENNIS.radius_m <= 0.0686
    assert 0.056 <= TENNIS.mass_kg <= 0.0594
    assert 0.73 <= TENNIS.restitution <= 0.76
    assert 0.507 - 0.024 <= TENNIS.drag_coefficient <= 0.507 + 0.024
    for b in (LACROSSE, TENNIS):
        assert b.air_density == pytest.approx(1.2)
        assert b.lift_scale == 1.0
        assert b.area_m2 == pytest.approx(np.pi * b.radius_m**2)
        assert b.drag_k == pytest.approx(0.5 * 1.2 * b.area_m2 * b.drag_coefficient / b.mass_kg)
    assert LACROSSE.name == "lacrosse" and TENNIS.name == "tennis"
    assert BallParams() == LACROSSE
    # a tennis ball is a third of the mass for about the same size: ~3x the drag deceleration
    assert 2.5 < TENNIS.drag_k / LACROSSE.drag_k < 3.5


# --------------------------------------------------------------------------- forces


def test_lift_coefficient_fit():
    r = LACROSSE.radius_m
    v = 5.0
    for s in (0.05, 0.2, 1.0):
        w = s * v / r
        assert lift_coefficient(v, w, LACROSSE) == pytest.approx(1.0 / (2.022 + 0.981 / s))
    assert lift_coefficient(v, 0.0, LACROSSE) == 0.0
    assert lift_coefficient(v, 1e9, LACROSSE) == pytest.approx(1.0 / 2.022, rel=1e-3)
    half = replace(LACROSSE, lift_scale=0.5)
    full = lift_coefficient(v, 60.0, LACROSSE)
    assert lift_coefficient(v, 60.0, half) == pytest.approx(0.5 * full)


def test_drag_opposes_velocity_with_the_quadratic_magnitude():
    rng = np.random.default_rng(3)
    vel = rng.normal(size=(50, 3)) * 4.0
    f = aero_force(vel, np.zeros((50, 3)), LACROSSE)
    speed = np.linalg.norm(vel, axis=1)
    expected = 0.5 * 1.2 * LACROSSE.area_m2 * LACROSSE.drag_coefficient * speed**2
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), expected, rtol=1e-12)
    cos = np.sum(f * vel, axis=1) / (np.linalg.norm(f, axis=1) * speed)
    np.testing.assert_allclose(cos, -1.0, atol=1e-12)
    np.testing.assert_array_equal(aero_force(np.zeros(3), np.zeros(3), LACROSSE), np.zeros(3))


def test_magnus_is_perpendicular_to_velocity_and_spin():
    rng = np.random.default_rng(4)
    vel = rng.normal(size=(50, 3)) * 4.0
    spin = rng.normal(size=(50, 3)) * 40.0
    magnus = aero_force(vel, spin, LACROSSE) - aero_force(vel, np.zeros_like(spin), LACROSSE)
    fn = np.linalg.norm(magnus, axis=1)
    assert np.all(fn > 0)
    cos_v = np.sum(magnus * vel, axis=1) / (fn * np.linalg.norm(vel, axis=1))
    cos_w = np.sum(magnus * spin, axis=1) / (fn * np.linalg.norm(spin, axis=1))
    np.testing.assert_allclose(cos_v, 0, atol=1e-12)
    np.testing.assert_allclose(cos_w, 0, atol=1e-12)
    # magnitude 1/2 rho A C_L |v|^2 |w_hat x v_hat|
    speed = np.linalg.norm(vel, axis=1)
    rate = np.linalg.norm(spin, axis=1)
    sin = np.linalg.norm(np.cross(spin, vel), axis=1) / (speed * rate)
    cl = lift_coefficient(speed, rate, LACROSSE)
    np.testing.assert_allclose(fn, 0.5 * 1.2 * LACROSSE.area_m2 * cl * speed**2 * sin, rtol=1e-10)
    # direction w x v: backspin on a ball flying toward -x lifts it
    up = aero_force(np.array([-5.0, 0, 0]), BACKSPIN_10HZ, LACROSSE)
    assert up[2] > 0 and abs(up[1]) < 1e-15
    # spin along the velocity (rifle spin) gives no Magnus force
    rifle = aero_force(np.array([-5.0, 0, 0]), np.array([30.0, 0, 0]), LACROSSE)
    np.testing.assert_allclose(rifle, aero_force(np.array([-5.0, 0, 0]), np.zeros(3), LACROSSE))


def test_acceleration_is_gravity_plus_force_over_mass():
    v = np.array([-4.0, 1.0, 2.0])
    a = acceleration(v, BACKSPIN_10HZ, TENNIS)
    np.testing.assert_allclose(a, GRAVITY + aero_force(v, BACKSPIN_10HZ, TENNIS) / TENNIS.mass_kg)
    off = replace(TENNIS, drag_coefficient=0.0, lift_scale=0.0)
    np.testing.assert_array_equal(acceleration(v, BACKSPIN_10HZ, off), GRAVITY)


def test_trial_ball_draws_replay_differ_and_stay_in_the_spread():
    """draw_trial_ball: the same stream gives the same ball, other streams other balls, every draw
    inside the catalogue spread; mass, radius and restitution stay nominal."""
    from harness.ball import AeroVariation, draw_trial_ball

    a = draw_trial_ball(LACROSSE, np.random.default_rng(5))
    assert a == draw_trial_ball(LACROSSE, np.random.default_rng(5))
    draws = [draw_trial_ball(LACROSSE, np.random.default_rng(s)) for s in range(50)]
    cds = np.array([d.drag_coefficient for d in draws])
    lifts = np.array([d.lift_scale for d in draws])
    var = LACROSSE.variation
    assert var.drag_coefficient_min <= cds.min() and cds.max() <= var.drag_coefficient_max
    assert var.lift_scale_min <= lifts.min() and lifts.max() <= var.lift_scale_max
    assert np.ptp(cds) > 0.5 * (var.drag_coefficient_max - var.drag_coefficient_min)
    assert len(set(cds.tolist())) == 50
    assert all((d.mass_kg, d.radius_m, d.restitution) == (0.145, 0.0318, 0.80) for d in draws)
    fixed = replace(LACROSSE, variation=AeroVariation(0.48, 0.48, 1.0, 1.0))
    assert draw_trial_ball(fixed, np.random.default_rng(1)).drag_coefficient == 0.48
    with pytest.raises(ValueError, match=r"ball\.variation\.drag_coefficient_max must be in \[0\.6, 2\], got 0\.5"):
        AeroVariation(drag_coefficient_min=0.6, drag_coefficient_max=0.5)


def test_integrate_flies_a_ball_back_to_where_it_came_from():
    """A negative time integrates backwards (the tracker client's release fit): forward 0.3 s then
    back to 0 returns the start to the integrator's accuracy."""
    from harness.ball import BallParams, integrate

    p0, v0, spin = np.array([3.9, 0.1, 1.2]), np.array([-4.5, 0.2, 3.0]), np.array([0.0, -30.0, 5.0])
    ball = BallParams()
    ahead = integrate(p0, v0, spin, [0.3], ball)
    back = integrate(ahead.position[0], ahead.velocity[0], spin, [-0.3], ball)
    np.testing.assert_allclose(back.position[0], p0, atol=1e-9)
    np.testing.assert_allclose(back.velocity[0], v0, atol=1e-9)
    assert not np.allclose(ahead.position[0], p0)
