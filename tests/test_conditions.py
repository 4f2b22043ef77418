"""Realistic flight conditions checked against mathematics: sensor noise, seeds, wind drag,
the neutrality of conditions that are switched off, the ESO start-up remedies, and refusals.

Compositions used (each costs one numba compile when cold):

* sampled, noisy sensing, wind disturbance (noise, hold, seeds, batch, everything-off);
* sampled, ideal sensing and disturbance (everything-off reference);
* continuous, ideal sensing, wind disturbance (drag);
* continuous ideal loop (payload neutrality, ESO start-up).
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import cache

import numpy as np
import pytest

from quadeso.actuators import reference_rotors
from quadeso.batch import Batch, run_batch
from quadeso.blocks import estimation
from quadeso.blocks.estimation import Discretization, EsoSettings
from quadeso.design import PAPER_GAINS
from quadeso.disturbances import no_disturbance
from quadeso.errors import ConfigError
from quadeso.experiments import experiment_config
from quadeso.params import PAPER_QUADROTOR
from quadeso.scenario import InitialCondition, Payload
from quadeso.sensors import Sensors
from quadeso.simulate import check_run, simulate
from quadeso.status import Status
from quadeso.wind import Wind

RATE = 500.0          # control rate of the sampled runs [Hz]
SIGMA = 1e-3          # position noise [m]
NOISE_DURATION = 8.0  # 4001 samples: relative std of the variance estimate sqrt(2/N) = 2.2 %


def sampled(controller: str = "sf-eso", **overrides):
    """Sampled hover, no disturbance, feedback on the ESO's estimates, zero wind.

    ``wind=Wind()`` (zero) keeps every noisy-sensor run in one composition.
    """
    settings = dict(feedback="estimated", disturbance=no_disturbance(), execution="sampled",
                    control_rate=RATE, duration=2.0, wind=Wind(), seed=0)
    settings.update(overrides)
    return experiment_config("hover", controller, **settings)


@cache
def noisy_run(seed: int = 7, duration: float = NOISE_DURATION):
    return simulate(sampled(sensors=Sensors(position_noise=SIGMA), seed=seed,
                            duration=duration))


# -- 1. noise ---------------------------------------------------------------------------------


def test_position_noise_variance_matches_sigma_squared():
    r = noisy_run()
    assert r.status is Status.OK
    # Samples are taken at grid points 0 .. N-1; the final grid point (t = T) holds the last.
    err = (r.signals["sensing.y_x"] - r.states[:, 0])[:-1]
    n = err.size
    assert n == round(NOISE_DURATION * RATE)
    # Sample variance of N Gaussian values: E = sigma^2, relative std sqrt(2/N) (chi-square).
    rel = np.var(err) / SIGMA**2 - 1.0
    assert abs(rel) < 5.0 * math.sqrt(2.0 / n), rel
    # White: the noise of successive samples is uncorrelated (std of the lag-1 coefficient
    # is 1/sqrt(N)), and it is zero-mean (std of the mean sigma/sqrt(N)).
    rho = np.corrcoef(err[:-1], err[1:])[0, 1]
    assert abs(rho) < 5.0 / math.sqrt(n)
    assert abs(err.mean()) < 5.0 * SIGMA / math.sqrt(n)


def test_slow_position_is_held_between_its_samples():
    # position_rate = control_rate / 5.  At 500 Hz / 100 Hz the ESO diverges (see the xfail
    # below), so this runs at 2500 Hz / 500 Hz, where the same 5-sample hold is stable.
    rate = 2500.0
    sc = sampled(control_rate=rate, duration=0.4, seed=3,
                 sensors=Sensors(position_noise=SIGMA, position_rate=rate / 5))
    assert sc.steps_per_sample == 1
    r = simulate(sc)
    assert r.status is Status.OK
    y = r.signals["sensing.y_x"]
    changes = np.flatnonzero(np.diff(y)) + 1
    n = y.size - 1  # control samples (none is taken at the final grid point t = T)
    assert n == 1000
    np.testing.assert_array_equal(changes, np.arange(5, n, 5))
    # The held value is the true position at the sample that took it, plus noise.
    err = y[:n:5] - r.states[:n:5, 0]
    assert abs(np.var(err) / SIGMA**2 - 1.0) < 5.0 * math.sqrt(2.0 / err.size)


@pytest.mark.parametrize("method", list(Discretization))
@pytest.mark.parametrize(("order", "every"), [(5, 5), (5, 1), (3, 5), (6, 10)])
def test_multirate_predict_places_the_error_map_at_exp_minus_omega_h(method, order, every):
    # Over one measurement period H = every h the error maps by Phi^every (I - L C); its
    # characteristic polynomial must be (z - exp(-omega H))^order (coefficients compared:
    # the eigenvalues of a repeated root are too sensitive to compare one by one).
    h, omega = 1.0 / RATE, 70.0
    gain = estimation.multirate_gains(order, omega, h, every, method)
    m = estimation.error_map(order, gain, h, every, method)
    pole = math.exp(-omega * every * h)
    want = np.poly([pole] * order)
    np.testing.assert_allclose(np.poly(m), want, rtol=1e-8, atol=1e-10)
    assert max(abs(np.linalg.eigvals(m))) < 1.0


def eso_replay(r, every: int) -> np.ndarray:
    """The multirate 'predict' ESO of axis x recomputed in numpy from the recorded y and v.

    At a sample that brings a new position it corrects by L (y - y_hat), then it advances by
    forward Euler of the prediction (the chain driven by v) over one control period.
    """
    p = r.scenario.estimator
    h = r.scenario.sample_period
    gain = estimation.multirate_gains(p.order_q, p.omega_q, h, every, Discretization.EULER)
    y, v = r.signals["sensing.y_x"], r.signals["control.v_x"]
    xe = np.zeros(p.order_q)
    xe[0] = y[0]  # init 'measurement'
    out = []
    for k in range(len(r.t) - 1):  # a sample at every grid point but the last (t = T)
        if k % every == 0:
            xe = xe + gain * (y[k] - xe[0])
        step = np.append(xe[1:], 0.0)
        step[3] += v[k]
        xe = xe + h * step
        out.append(xe.copy())  # the loop records the observer after its sample's update
    return np.array(out)


def multirate_run(multirate: str, duration: float = 2.0, noise: float = 0.0):
    return simulate(sampled(duration=duration, eso_init="measurement", eso_multirate=multirate,
                            sensors=Sensors(position_noise=noise, position_rate=RATE / 5)))


def test_multirate_predict_in_the_loop_equals_its_recursion():
    r = multirate_run("predict")
    assert r.status is Status.OK
    got = r.signals.columns([f"estimation.x_{i}" for i in range(5)])[:-1]
    np.testing.assert_allclose(got, eso_replay(r, 5), rtol=1e-9, atol=1e-9)


def test_motion_capture_rate_at_500_hz_predict_matches_the_single_rate_loop():
    # 100 Hz exact position under 500 Hz control, omega_q = 70.  Predicting between samples
    # gives the single-rate loop's response; correcting against the held position ('hold')
    # makes the disturbance estimate ring at thousands of m/s^4 (with rotor limits, that
    # saturates the rotors and flips the craft).
    def peak(r):
        return float(np.max(np.abs(r.signals["estimation.d_hat_x"])))

    single = simulate(sampled(duration=2.0, eso_init="measurement"))
    predict = multirate_run("predict")
    hold = multirate_run("hold")
    assert predict.status is Status.OK and single.status is Status.OK
    for axis in ("x", "y", "z", "psi"):
        assert predict.metrics.iae[axis] == pytest.approx(single.metrics.iae[axis], rel=0.01)
    assert peak(predict) < 2.0 * peak(single)
    assert peak(hold) > 100.0 * peak(predict)


# -- 2. seeds ---------------------------------------------------------------------------------


def test_same_seed_is_bit_identical_and_another_seed_differs():
    a = noisy_run(seed=11, duration=1.0)
    b = simulate(sampled(sensors=Sensors(position_noise=SIGMA), seed=11, duration=1.0))
    c = noisy_run(seed=12, duration=1.0)
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.signals["sensing.y_x"], b.signals["sensing.y_x"])
    assert not np.array_equal(a.signals["sensing.y_x"], c.signals["sensing.y_x"])
    assert not np.array_equal(a.states[-1], c.states[-1])


def test_batch_over_seeds_equals_single_runs():
    # A batch keeps no final state; every metric (including max |error|) must match.
    seeds = [11, 12]
    base = sampled(sensors=Sensors(position_noise=SIGMA), seed=0, duration=1.0)
    out = run_batch(Batch(base, vary={"seed": seeds}))
    assert out.ok.all()
    for i, s in enumerate(seeds):
        single = noisy_run(seed=s, duration=1.0)
        got, want = out.metrics(i), single.metrics
        for name in ("iae", "ise", "itae", "max_abs", "rms"):
            for axis, value in getattr(want, name).items():
                assert getattr(got, name)[axis] == pytest.approx(value, rel=1e-12, abs=1e-15)
        assert out.t_stop[i] == pytest.approx(single.t[-1], rel=1e-15)
    # The two seeds give different metrics in the batch too (the noise is per scenario).
    assert out.metrics(0).iae["x"] != out.metrics(1).iae["x"]


# -- 3. drag ----------------------------------------------------------------------------------

WIND = Wind(mean=(3.0, 0.0, 0.0), drag_linear=(0.2, 0.2, 0.1),
            drag_quadratic=(0.02, 0.02, 0.02))
F_REST = (0.2 + 0.02 * 3.0) * 3.0  # -(c1 + c2 |v_rel|) v_rel with v_rel = -w: 0.78 N along +x


@cache
def windy_run(controller: str, feedback: str):
    return simulate(experiment_config("hover", controller, disturbance=no_disturbance(),
                                      wind=WIND, feedback=feedback, duration=15.0))


def test_drag_at_rest_matches_formula():
    assert WIND.drag((0.0, 0.0, 0.0)) == pytest.approx((F_REST, 0.0, 0.0), abs=1e-15)
    # A moving craft: v_rel = v - w, |v_rel| over all three axes.
    v = (1.0, -2.0, 0.5)
    rel = np.subtract(v, WIND.mean)
    norm = np.linalg.norm(rel)
    want = -(np.array(WIND.drag_linear) + np.array(WIND.drag_quadratic) * norm) * rel
    np.testing.assert_allclose(WIND.drag(v), want, rtol=1e-14)
    r = windy_run("sf", "nominal")
    assert r.t[0] == 0.0
    assert r.signals["disturbance.force_x"][0] == pytest.approx(F_REST, rel=1e-14)
    assert r.signals["disturbance.force_y"][0] == 0.0
    assert r.signals["disturbance.wind_x"][0] == 3.0


@pytest.mark.parametrize("controller", ["sf", "sf-eso"])
def test_steady_wind_offset_with_nominal_feedback_is_the_linear_prediction(controller):
    # At rest under a constant force F the model-computed q''_nom = -F/m while the true q'' = 0;
    # the nominal chain is constant, so v = 0, and the lumped d = y'''' - v = 0 (d_hat -> 0).
    # v = -k0 (x - x_ref) - k2 q''_nom = 0 gives x - x_ref = k2 F / (m k0) for SF and SF-ESO.
    k0, k2 = PAPER_GAINS.k[0][0], PAPER_GAINS.k[0][2]
    assert PAPER_GAINS.g[0] == k0
    offset = k2 * F_REST / (PAPER_QUADROTOR.mass * k0)
    r = windy_run(controller, "nominal")
    assert r.status is Status.OK
    err = r.states[-1, 0] - r.signals["reference.x"][-1]
    assert err == pytest.approx(offset, rel=1e-4)
    assert r.states[-1, 1] == pytest.approx(0.0, abs=1e-4)   # at rest
    assert abs(r.signals["estimation.d_hat_x"][-1]) < 1e-2 * F_REST / PAPER_QUADROTOR.mass


@pytest.mark.parametrize("controller", ["sf", "sf-eso"])
def test_steady_wind_no_offset_with_estimated_feedback(controller):
    # Fed back the ESO's estimates of the true derivatives (all 0 at rest), v = -k0 (x - x_ref).
    r = windy_run(controller, "estimated")
    assert r.status is Status.OK
    assert abs(r.states[-1, 0] - r.signals["reference.x"][-1]) < 1e-6
    # ... and the SF-on-nominal run is clearly worse than either.
    nominal = windy_run(controller, "nominal")
    assert abs(nominal.states[-1, 0] - nominal.signals["reference.x"][-1]) > 0.5


# -- 4. everything off equals the ideal loop --------------------------------------------------


def test_conditions_switched_off_equal_ideal_sampled_loop():
    ideal = simulate(sampled(wind=None, disturbance=None))
    off = simulate(sampled(disturbance=None, sensors=Sensors(), wind=Wind(), rotors=None))
    assert not off.scenario.ideal and ideal.scenario.ideal
    for axis, value in ideal.metrics.iae.items():
        assert off.metrics.iae[axis] == pytest.approx(value, rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(off.states[-1], ideal.states[-1], rtol=1e-9, atol=1e-12)


def test_payload_after_the_end_is_no_payload():
    base = dict(duration=2.0)
    a = simulate(experiment_config("hover", "sf-eso", **base))
    b = simulate(experiment_config("hover", "sf-eso", payload=Payload(mass=0.2, time=3.0),
                                   **base))
    for axis, value in a.metrics.iae.items():
        assert b.metrics.iae[axis] == pytest.approx(value, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(b.states, a.states, rtol=1e-12, atol=1e-15)


# -- 5. ESO start-up --------------------------------------------------------------------------

STARTUP = 0.5


@cache
def startup_run(**eso):
    # Start away from the origin so that y_hat(0) = 0 is an output error for init 'zero'.
    init = eso.pop("init", "zero")
    settings = EsoSettings(**eso)
    return simulate(experiment_config("hover", "sf-eso", estimator=settings, eso_init=init,
                                      initial=InitialCondition(position=(0.5, 0.0, 0.0)),
                                      duration=STARTUP))


def peak_d_hat(r):
    return float(np.max(np.abs(r.signals["estimation.d_hat_x"])))


@pytest.mark.parametrize("remedy", [{"init": "measurement"}, {"ramp_time": STARTUP},
                                    {"d_limit": 50.0}], ids=["measurement", "ramp", "limit"])
def test_startup_remedies_lower_the_peak_of_d_hat(remedy):
    zero = peak_d_hat(startup_run())
    assert zero > 100.0  # the start from zero peaks (hundreds of m/s^4)
    r = startup_run(**remedy)
    assert r.status is Status.OK
    assert peak_d_hat(r) < 0.5 * zero


def test_d_limit_caps_d_hat_exactly():
    r = startup_run(d_limit=50.0)
    d = r.signals["estimation.d_hat_x"]
    assert np.max(np.abs(d)) == 50.0  # reached, and never exceeded
    # The observer's own state is not limited: it goes beyond the cap.
    assert np.max(np.abs(r.signals["estimation.x_4"])) > 50.0


# -- 6. refusals ------------------------------------------------------------------------------


def _refused(match, build):
    with pytest.raises(ConfigError, match=match):
        build()


def test_sensors_need_sampled_execution():
    _refused("sensors.*sampled execution",
             lambda: experiment_config("hover", "sf-eso", feedback="estimated",
                                       sensors=Sensors()))


def test_true_feedback_refused_with_sensors_and_wind():
    _refused("feedback 'true'", lambda: sampled(feedback="true", sensors=Sensors()))
    _refused("feedback 'true'", lambda: experiment_config("hover", "sf", feedback="true",
                                                          wind=Wind()))


def test_reference_engine_refuses_noisy_sensors():
    sc = sampled(sensors=Sensors(position_noise=SIGMA))
    _refused("reference engine.*random", lambda: check_run(sc, "reference"))
    # Noise-free sensors draw nothing: the reference engine accepts them.
    check_run(sampled(sensors=Sensors()), "reference")


def test_true_eso_init_refused_with_rotors_or_wind():
    _refused("ESO init 'true'", lambda: experiment_config(
        "hover", "sf-eso", feedback="nominal", eso_init="true", wind=Wind()))
    _refused("ESO init 'true'", lambda: experiment_config(
        "hover", "sf-eso", eso_init="true", rotors=reference_rotors()))


def test_ramp_time_refused_with_zoh():
    _refused("ramp_time", lambda: EsoSettings(ramp_time=0.5, discretization="zoh"))


def test_multirate_predict_needs_sampled_execution():
    with pytest.raises(ConfigError, match=r"multirate 'predict'.*sampled execution"):
        experiment_config("hover", "sf-eso", eso_multirate="predict")


def test_multirate_predict_refuses_a_bandwidth_ramp():
    with pytest.raises(ConfigError, match=r"ramp_time.*multirate 'hold'"):
        EsoSettings(ramp_time=0.5, multirate="predict")


def test_batch_over_omega_q_with_predict_equals_single_runs():
    base = sampled(duration=1.0, eso_init="measurement", eso_multirate="predict",
                   sensors=Sensors(position_rate=RATE / 5))
    omegas = [40.0, 70.0]
    out = run_batch(Batch(base, vary={"estimator.omega_q": omegas}))
    assert out.ok.all()
    for i, omega in enumerate(omegas):
        single = simulate(replace(base, estimator=replace(base.estimator, omega_q=omega)))
        for axis, value in single.metrics.iae.items():
            assert out.metrics(i).iae[axis] == pytest.approx(value, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize(("phi", "theta", "want"), [
    (0.0, 0.0, Status.OK), (1.5, -1.5, Status.OK), (1.6, 0.0, Status.FLIPPED),
    (0.0, -1.6, Status.FLIPPED), (-4.0, 0.0, Status.FLIPPED)])
def test_plant_reports_a_flip_beyond_90_degrees(phi, theta, want):
    from quadeso.blocks import plant
    from quadeso.status import status_of

    x = plant.initial_state((0.0, 0.0, 0.0), 0.0)
    x[plant.X.PHI], x[plant.X.THETA] = phi, theta
    assert status_of(plant.divergence(x)) is want


def test_conditions_plan_runs_each_eso_controller_at_each_bandwidth():
    from quadeso.conditions import format_comparison, plan_conditions

    runs = plan_conditions(omega_q=(70.0, 20.0))
    # ideal: SF has no ESO (true feedback), realistic: SF reads the ESO's estimates.
    per = {("ideal", "sf"): 1, ("ideal", "sf-eso"): 2, ("ideal", "pid"): 1,
           ("realistic", "sf"): 2, ("realistic", "sf-eso"): 2, ("realistic", "pid"): 1}
    assert len(runs) == 2 * sum(per.values())
    for labels, sc in runs:
        if labels["omega_q"] is None:
            assert sc.estimator is None
        else:
            assert sc.estimator.omega_q == labels["omega_q"]
        assert (sc.sensors is not None) == (labels["conditions"] == "realistic")
    row = {**runs[0][0], "status": "flipped", "t_stop": 1.25, "iae": None, "saturated_s": None,
           "message": ""}
    assert "flipped at t = 1.25 s" in format_comparison([row])


def test_com_offset_torque_and_its_offset_removed_by_the_eso():
    from quadeso.disturbances import com_offset_disturbance

    m, g, iy = PAPER_QUADROTOR.mass, PAPER_QUADROTOR.gravity, PAPER_QUADROTOR.iyy
    dist = com_offset_disturbance((0.01, 0.0, 0.0), m, g)
    tau = 0.01 * m * g
    assert dist.ttheta.offset == pytest.approx(tau, rel=1e-15)
    assert dist.tphi.offset == 0.0 and dist.tpsi.offset == 0.0
    # A constant pitch torque tau is a constant lumped disturbance g tau / Iy on the
    # horizontal fourth derivative: SF (true feedback) settles off the set point by
    # g tau / (Iy k0); SF-ESO cancels it.
    k0 = PAPER_GAINS.k[0][0]
    errs = {}
    for controller in ("sf", "sf-eso"):
        r = simulate(experiment_config("hover", controller, disturbance=dist, duration=20.0))
        assert r.status is Status.OK
        ex = r.states[-1, 0] - r.signals["reference.x"][-1]
        ey = r.states[-1, 2] - r.signals["reference.y"][-1]
        errs[controller] = math.hypot(ex, ey)
    assert errs["sf"] == pytest.approx(g * tau / (iy * k0), rel=1e-3)
    assert errs["sf-eso"] < 1e-4 * errs["sf"]


def test_turbulence_same_seed_same_series_single_and_batched():
    from quadeso.turbulence import Dryden

    wind = Wind(mean=(3.0, 0.0, 0.0), drag_linear=(0.2, 0.2, 0.1),
                turbulence=Dryden(altitude=2.0, wind_speed_20ft=7.7))
    base = sampled(sensors=Sensors(), wind=wind, duration=1.0)
    a = simulate(replace(base, seed=5))
    b = simulate(replace(base, seed=5))
    c = simulate(replace(base, seed=6))
    np.testing.assert_array_equal(a.signals["disturbance.wind_x"], b.signals["disturbance.wind_x"])
    assert not np.array_equal(a.signals["disturbance.wind_x"], c.signals["disturbance.wind_x"])
    out = run_batch(Batch(base, vary={"seed": [5, 6]}))
    assert out.ok.all()
    for i, single in enumerate((a, c)):
        for axis, value in single.metrics.iae.items():
            assert out.metrics(i).iae[axis] == pytest.approx(value, rel=1e-12, abs=1e-15)


# -- Han's nonlinear ESO ----------------------------------------------------------------------


def test_fal_is_linear_inside_delta_and_grows_like_a_power_beyond():
    delta = 0.01
    for alpha in (1.0, 0.5, 0.25):
        assert estimation.fal(0.004, alpha, delta) == 0.004
        assert estimation.fal(-delta, alpha, delta) == pytest.approx(-delta, rel=1e-15)
        e = 0.64
        assert estimation.fal(e, alpha, delta) == pytest.approx(
            delta ** (1 - alpha) * e**alpha, rel=1e-14)
        assert estimation.fal(-e, alpha, delta) == -estimation.fal(e, alpha, delta)
    # beyond delta, a smaller exponent gives a smaller correction than the linear one
    assert estimation.fal(0.5, 0.25, delta) < estimation.fal(0.5, 0.5, delta) < 0.5


def offset_start(eso: EsoSettings, duration: float = 50.0):
    return simulate(experiment_config("hover", "sf-eso", estimator=eso, duration=duration,
                                      initial=InitialCondition(position=(0.5, 0.0, 0.0))))


def test_fal_with_a_wide_linear_zone_is_the_linear_eso():
    linear = offset_start(EsoSettings(), duration=0.15)
    wide = offset_start(EsoSettings(correction="fal", fal_delta=1e6), duration=0.15)
    np.testing.assert_allclose(wide.states, linear.states, rtol=1e-12, atol=1e-12)


def test_fal_tempers_the_peaking_of_a_start_from_zero():
    # From x = 0.5 m with the ESO started at zero the linear ESO's estimate peaks at about
    # 1.5e6 m/s^4 and the craft flips; Han's correction (delta = 1 cm) flies it.
    linear = offset_start(EsoSettings())
    neso = offset_start(EsoSettings(correction="fal"))
    assert linear.status is Status.FLIPPED
    assert neso.status is Status.OK
    early = neso.t <= 1.0
    assert (np.abs(neso.signals["estimation.d_hat_x"][early]).max()
            < 0.2 * np.abs(linear.signals["estimation.d_hat_x"]).max())


@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"correction": "fal", "discretization": "zoh"}, "nonlinear"),
    ({"correction": "fal", "multirate": "predict"}, "nonlinear"),
    ({"fal_alpha": 1.5}, "fal_alpha must be in"),
    ({"fal_delta": 0.0}, "fal_delta"),
])
def test_fal_options_are_checked(kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        EsoSettings(**kwargs)
