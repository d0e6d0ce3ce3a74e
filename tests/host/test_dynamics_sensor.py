"""Mocap sensor model: rate, latency, noise, dropouts, reproducibility."""

import math

import numpy as np
import pytest
from mamr_host.dynamics import MocapParams, MocapSensor, ParameterError, wrap_angle


def feed(sensor, duration, dt, pose_at):
    out = []
    for k in range(round(duration / dt) + 1):
        t = k * dt
        out += sensor.update(t, pose_at(t))
    return out


def line(t):
    return (0.1 * t, -0.05 * t, 0.2 * t)


def test_rate_latency_and_exact_interpolation():
    params = MocapParams(rate_hz=120.0, latency=0.0125, sigma_xy=0.0, sigma_theta=0.0)
    frames = feed(MocapSensor(params), 2.0, 0.005, line)
    times = np.array([f.t for f in frames])
    assert np.allclose(np.diff(times), 1 / 120.0)
    assert all(f.t_arrival == pytest.approx(f.t + 0.0125) for f in frames)
    assert all(f.t_arrival <= 2.0 + 1e-9 for f in frames)
    assert len(frames) == math.floor((2.0 - 0.0125) * 120) + 1
    for f in frames:  # frames between simulation samples are interpolated, not held
        assert (f.x, f.y, f.theta) == pytest.approx(line(f.t), abs=1e-12)


def test_noise_has_the_configured_spread():
    params = MocapParams(rate_hz=200.0, latency=0.0, sigma_xy=0.002,
                         sigma_theta=math.radians(0.5))
    frames = feed(MocapSensor(params, np.random.default_rng(3)), 20.0, 0.01, lambda t: (1, 2, 0))
    x = np.array([f.x for f in frames])
    th = np.array([f.theta for f in frames])
    assert x.mean() == pytest.approx(1.0, abs=3e-4)
    assert x.std() == pytest.approx(0.002, rel=0.1)
    assert th.std() == pytest.approx(math.radians(0.5), rel=0.1)


def test_dropouts_rate_bursts_and_seed():
    params = MocapParams(rate_hz=100.0, dropout_prob=0.2, dropout_burst=5.0)
    frames = feed(MocapSensor(params, np.random.default_rng(7)), 100.0, 0.01, line)
    valid = np.array([f.valid for f in frames])
    assert (~valid).mean() == pytest.approx(0.2, abs=0.05)
    starts = np.sum(valid[:-1] & ~valid[1:])
    assert (~valid).sum() / starts == pytest.approx(5.0, rel=0.3)
    assert all((f.x, f.y, f.theta) == (0.0, 0.0, 0.0) for f in frames if not f.valid)
    again = feed(MocapSensor(params, np.random.default_rng(7)), 100.0, 0.01, line)
    assert again == frames
    iid = MocapParams(dropout_prob=0.3)
    v = np.array([f.valid for f in feed(MocapSensor(iid, np.random.default_rng(1)), 100, 0.01,
                                        line)])
    # Independent losses: P(lost | previous lost) equals the loss rate.
    assert (~v[1:][~v[:-1]]).mean() == pytest.approx(0.3, abs=0.05)


def test_heading_is_wrapped_and_bad_params_are_refused():
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    assert wrap_angle(-math.pi) == math.pi
    sensor = MocapSensor(MocapParams(sigma_xy=0, sigma_theta=0, latency=0))
    assert sensor.update(0.0, (0, 0, 7.0))[0].theta == pytest.approx(7.0 - 2 * math.pi)
    with pytest.raises(ParameterError, match="time went back"):
        sensor.update(-1.0, (0, 0, 0))
    with pytest.raises(ParameterError, match="rate_hz"):
        MocapParams(rate_hz=0.0)
    with pytest.raises(ParameterError, match="dropout_burst"):
        MocapParams(dropout_prob=0.8, dropout_burst=2.0)
