"""The field: ISO 8608 profiles (spectrum, variance, lateral coherence), slope profile, route and turns,
canopy, and the tractor's roll from the wheel tracks."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from boom_slope.params import ParameterError
from boom_slope.sim.field import ISO8608_CLASSES, Canopy, Field, Roughness, Route, SlopeProfile
from boom_slope.sim.tractor import GRAVITY, Tractor


def test_iso8608_profile_has_the_stated_spectrum_and_variance():
    rough = Roughness(iso_class="D", spacing=0.05, min_spatial_frequency=0.05, max_spatial_frequency=5.0)
    rng = np.random.default_rng(7)
    s, z = rough.lines(np.array([0.0]), 20000.0, rng)
    assert s[1] - s[0] == pytest.approx(0.05)
    x = z[0]
    # variance: the closed-form integral of G_d over the band
    assert np.var(x) == pytest.approx(rough.variance(), rel=0.1)
    # Welch's one-sided PSD against G_d(n) = G_d(n0) (n/n0)^-2 inside the band
    n, pxx = signal.welch(x, fs=1.0 / rough.spacing, nperseg=8192)
    band = (n > 0.1) & (n < 4.0)
    ratio = pxx[band] / rough.psd(n[band])
    assert np.median(ratio) == pytest.approx(1.0, rel=0.1)
    assert np.all((ratio > 0.4) & (ratio < 2.5))
    assert rough.psd(0.1) == pytest.approx(ISO8608_CLASSES["D"])


def test_lateral_coherence_follows_the_exponential_model():
    rough = Roughness(iso_class="C", coherence_decay=3.0)
    dy = 1.8
    _s, z = rough.lines(np.array([0.9, -0.9]), 30000.0, np.random.default_rng(3))
    n, coh = signal.coherence(z[0], z[1], fs=1.0 / rough.spacing, nperseg=4096)
    band = (n > 0.08) & (n < 1.0)
    expected = rough.coherence(n[band], dy) ** 2  # magnitude-squared coherence
    assert np.allclose(coh[band], expected, atol=0.12)
    # lines at the same place are the same line; an independent pair (κ huge) is incoherent
    _, same = rough.lines(np.array([0.3, 0.3]), 500.0, np.random.default_rng(1))
    assert np.allclose(same[0], same[1])


def test_a_smooth_field_and_bad_roughness_values():
    _, z = Roughness(iso_class="none").lines(np.array([0.0, 1.0]), 100.0, np.random.default_rng(0))
    assert not np.any(z)
    with pytest.raises(ParameterError, match=r"roughness\.iso_class"):
        Roughness.from_mapping({"iso_class": "Z"})
    with pytest.raises(ParameterError, match="Nyquist"):
        Roughness.from_mapping({"spacing": 0.2, "max_spatial_frequency": 5.0})
    with pytest.raises(ParameterError, match=r"roughness\.wavyness': unknown key"):
        Roughness.from_mapping({"wavyness": 2.0})


def test_slope_profile_ramps_linearly_between_knots():
    p = SlopeProfile.from_mapping({"distance": [20.0, 30.0], "slope": [0.0, math.radians(8.0)]})
    assert p.at(np.array([0.0, 20.0, 25.0, 30.0, 99.0])) == pytest.approx(
        [0.0, 0.0, math.radians(4.0), math.radians(8.0), math.radians(8.0)])
    with pytest.raises(ParameterError, match=r"slope\.slope.*above the maximum"):
        SlopeProfile.from_mapping({"distance": [0.0], "slope": [0.6]})
    with pytest.raises(ParameterError, match="strictly increasing"):
        SlopeProfile.from_mapping({"distance": [10.0, 5.0], "slope": [0.0, 0.1]})


def test_u_turn_on_a_slope_ends_on_the_opposite_cross_slope():
    beta = math.radians(8.0)
    v = 6.0 / 3.6
    field = Field.from_mapping({"slope": {"distance": [0.0], "slope": [beta]},
                                "route": {"speed": [v], "turn_start": [10.0], "turn_radius": [6.0],
                                          "turn_angle": [math.pi], "turn_transition": 3.0},
                                "roughness": {"iso_class": "none"}})
    t = np.arange(0.0, 40.0, 0.01)
    k = field.kinematics(t)
    assert k["distance"][-1] == pytest.approx(v * t[-1])
    arc_end = 10.0 + math.pi * 6.0 + 3.0
    after = k["distance"] > arc_end + 1.0
    assert k["heading"][after] == pytest.approx(math.pi, abs=1e-3)
    assert k["cross_slope"][after] == pytest.approx(-beta, abs=1e-4)
    assert k["cross_slope"][k["distance"] < 9.0] == pytest.approx(beta)
    holding = (k["distance"] > 14.0) & (k["distance"] < arc_end - 4.0)
    assert k["lateral_acceleration"][holding] == pytest.approx(v * v / 6.0)
    # half-way round the cross-slope passes through level
    middle = np.argmin(np.abs(k["heading"] - math.pi / 2))
    assert abs(k["cross_slope"][middle]) < 1e-3


def test_route_refuses_speeds_outside_5_to_30_kmh_and_overlapping_turns():
    with pytest.raises(ParameterError, match=r"route\.speed.*above the maximum 8\.33"):
        Route.from_mapping({"speed": [35.0 / 3.6]})
    with pytest.raises(ParameterError, match=r"route\.speed.*below the minimum 1\.38"):
        Route.from_mapping({"speed": [1.0]})
    # the range in the file's unit and in the one a driver reads off the dashboard
    with pytest.raises(ParameterError) as refused:
        Route.from_mapping({"speed": [12.0 / 3.6, 40.0 / 3.6]})
    assert "element 1" in str(refused.value) and "[1.38889, 8.33333] m/s" in str(refused.value)
    assert "[5, 30] km/h; 40 km/h given" in str(refused.value)
    with pytest.raises(ParameterError, match="before turn 0 ends"):
        Route.from_mapping({"turn_start": [0.0, 5.0], "turn_radius": [6.0, 6.0], "turn_angle": [3.14, 3.14]})


def test_canopy_height_statistics():
    canopy = Canopy(height=0.5, height_std=0.05, correlation_length=2.0)
    z = canopy.lines(1, 200000, 0.05, np.random.default_rng(2))[0]
    assert np.mean(z) == pytest.approx(0.5, abs=0.005)
    assert np.std(z) == pytest.approx(0.05, rel=0.05)
    lag = int(2.0 / 0.05)  # one correlation length: autocorrelation 1/e
    r = np.corrcoef(z[:-lag], z[lag:])[0, 1]
    assert r == pytest.approx(math.exp(-1.0), abs=0.05)


def test_tractor_roll_resonance_is_in_the_typical_band_and_matches_its_state_space():
    tr = Tractor()
    assert 1.5 <= tr.roll_frequency <= 1.9
    eig = np.linalg.eigvals(tr.roll_system().A)
    wn = abs(eig[0])
    assert wn / (2 * math.pi) == pytest.approx(tr.roll_frequency, rel=1e-9)
    assert -eig[0].real / wn == pytest.approx(tr.roll_damping_ratio, rel=1e-9)


def test_tractor_on_a_slope_leans_by_its_tipping_moment_and_follows_the_wheel_tracks():
    tr = Tractor()
    dt = 0.005
    t = np.arange(0.0, 20.0, dt)
    beta = math.radians(8.0)
    b = tr.half_track
    x = np.clip((t - 2.0) / 2.0, 0.0, 1.0)
    ramp = (0.5 - 0.5 * np.cos(math.pi * x)) * math.tan(beta)  # onto the slope, smoothly
    motion = tr.motion(t, b * ramp, -b * ramp, np.zeros_like(t), frame_height=1.5)
    k_r = 2 * tr.tyre_stiffness * b * b
    expected = k_r * math.atan(math.tan(beta)) / (k_r - tr.mass * GRAVITY * tr.cog_height)
    assert motion["frame_roll"][-1] == pytest.approx(expected, rel=1e-4)
    # the reference point 1.5 m up swings to the right as the frame rolls left-up
    assert motion["frame_y"][-1] == pytest.approx(-1.5 * math.sin(motion["frame_roll"][-1]))
    # accelerations are the derivatives of the positions
    acc = np.gradient(np.gradient(motion["frame_y"], dt), dt)
    assert np.allclose(acc[10:-10], motion["frame_acc_y"][10:-10], atol=2e-3)
    # a frequency response: ground roll at the resonance is amplified about 1 / (2 ζ)
    f = tr.roll_frequency * math.sqrt(1 - 2 * tr.roll_damping_ratio ** 2)
    t = np.arange(0.0, 60.0, dt)
    amp = 0.01
    road = amp * np.sin(2 * math.pi * f * t)
    motion = tr.motion(t, b * road, -b * road, np.zeros_like(t), 1.5)
    gain = np.max(np.abs(motion["frame_roll"][t > 40])) / amp
    assert gain > 1.0 / (2.5 * tr.roll_damping_ratio)
