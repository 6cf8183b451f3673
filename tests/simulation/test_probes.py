"""Pressure and height probes: the compiled sums against a naive reference, the surface read on
known fields, the scene keys that describe them, and the experiment's record. The still tank's
wall and height probes against hydrostatics are in test_validation.py."""

import numpy as np
import pytest
from helpers.reference import kernel_values

from surfview.errors import ConfigError
from surfview.physics import interpolation
from surfview.scene.loader import load_scene
from surfview.validation import spheric2


def naive_shepard(points, pos, values, volume, h):
    out = []
    for x in points:
        r = np.sqrt(((pos - x) ** 2).sum(axis=1))
        w = kernel_values(r, h) * volume
        out.append((values * w).sum() / w.sum() if w.sum() > 0 else np.nan)
    return np.array(out)


def naive_fraction(xz, bottom, dy, samples, pos, volume, h):
    phi = np.zeros((len(xz), samples))
    for k in range(len(xz)):
        for i in range(samples):
            x = np.array([xz[k, 0], bottom[k] + (i + 0.5) * dy, xz[k, 1]])
            r = np.sqrt(((pos - x) ** 2).sum(axis=1))
            phi[k, i] = (kernel_values(r, h) * volume).sum()
    return phi


@pytest.fixture
def cloud():
    rng = np.random.default_rng(3)
    pos = rng.uniform(0.0, 0.2, size=(800, 3))
    values = 1000.0 + 500.0 * pos[:, 1] + rng.normal(0, 10, 800)
    volume = rng.uniform(0.8, 1.2, 800) * 0.02**3
    return pos, values, volume


def test_shepard_sums_match_the_naive_sum(cloud):
    pos, values, volume = cloud
    points = np.array([[0.1, 0.1, 0.1], [0.05, 0.15, 0.02], [0.0, 0.0, 0.0], [5.0, 5.0, 5.0]])
    got = interpolation.shepard_interpolate(points, pos, values, volume, 0.02)
    want = naive_shepard(points, pos, values, volume, 0.02)
    np.testing.assert_allclose(got[:3], want[:3], rtol=1e-12)
    assert np.isnan(got[3])  # nothing within the kernel's reach: no estimate, not 0


def test_a_point_reached_by_a_few_splash_particles_is_dry():
    """Two particles at the edge of the kernel's reach: the normalised sum would read their
    pressure as the water's; under a fluid fraction of 1/2 the probe says dry (NaN)."""
    pos = np.array([[0.0, 0.03, 0.0], [0.0, -0.03, 0.0]])
    values = np.array([-5e4, -5e4])
    volume = np.full(2, 0.02**3)
    point = np.zeros((1, 3))
    assert interpolation.shepard_interpolate(point, pos, values, volume, 0.02)[0] == -5e4
    wet = interpolation.shepard_interpolate(point, pos, values, volume, 0.02,
                                            wet_fraction=interpolation.SURFACE_FRACTION)
    assert np.isnan(wet[0])


def test_fraction_on_lines_matches_the_naive_sum(cloud):
    pos, _, volume = cloud
    xz = np.array([[0.1, 0.1], [0.03, 0.17], [0.3, 0.3]])
    bottom = np.array([0.0, -0.05, 0.02])
    got = interpolation.fraction_on_lines(xz, bottom, 0.005, 60, pos, volume, 0.02)
    want = naive_fraction(xz, bottom, 0.005, 60, pos, volume, 0.02)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("depth", [0.1, 0.2237, 0.3])
def test_a_lattice_column_reads_its_height(depth):
    """Water on the lattice (centres at (k + 1/2) dx) up to ``depth``: the height probe reads it
    within a tenth of a spacing wherever the top falls between lattice planes."""
    dx = 0.02
    n = int(round(depth / dx))
    axis = (np.arange(10) + 0.5) * dx
    ys = (np.arange(n) + 0.5) * dx
    x, y, z = (a.ravel() for a in np.meshgrid(axis, ys, axis, indexing="ij"))
    pos = np.stack([x, y, z], axis=1)
    volume = np.full(len(pos), dx**3)
    dy = dx / 4
    phi = interpolation.fraction_on_lines(np.array([[0.1, 0.1]]), np.zeros(1), dy, 200, pos,
                                          volume, dx)
    (height,) = interpolation.surface_heights(phi, dy)
    assert abs(height - n * dx) < 0.1 * dx


def test_surface_heights_on_known_fractions():
    dy = 0.01
    phi = np.array([[0.9, 0.8, 0.6, 0.4, 0.1, 0.0],    # crosses 1/2 between samples 2 and 3
                    [0.2, 0.9, 0.9, 0.9, 0.9, 0.9],    # dry at the bottom: a dry bed
                    [0.9, 0.9, 0.9, 0.9, 0.9, 0.9]])   # never dries: the line's length
    heights = interpolation.surface_heights(phi, dy)
    np.testing.assert_allclose(heights, [(2.5 + 0.5) * dy, 0.0, 6 * dy])


@pytest.mark.parametrize("probe, message", [
    ("{name: 'P 1', point: [0, 0, 0]}", "must start with a letter"),
    ("{name: max_speed, point: [0, 0, 0]}", "has this name already"),
    ("{name: t, point: [0, 0, 0]}", "has this name already"),  # the time column
    ("{name: P1, point: [0, 0, 0], normal: [0.1, 0, 0]}", "unit vector"),
])
def test_a_bad_pressure_probe_is_refused_with_its_key(probe, message):
    from surfview.simulation.simulation import Simulation

    config = load_scene("still-tank", [f"observe.pressure_probes=[{probe}]"])
    with pytest.raises(ConfigError, match=message) as err:
        Simulation(config)
    assert "observe.pressure_probes.0" in str(err.value)


def test_height_probe_names_must_differ_from_the_pressure_probes():
    from surfview.simulation.simulation import Simulation

    config = load_scene("still-tank", ["observe.pressure_probes=[{name: A, point: [0, 0, 0]}]",
                                       "observe.height_probes=[{name: A, x: 0.1, z: 0.1}]"])
    with pytest.raises(ConfigError, match="observe.height_probes.0.name"):
        Simulation(config)


def test_a_height_probe_must_point_up():
    from surfview.simulation.simulation import Simulation

    config = load_scene("still-tank", ["observe.height_probes=[{x: 0.1, z: 0.1, top: -1}]"])
    with pytest.raises(ConfigError, match="observe.height_probes.0.top"):
        Simulation(config)


def test_the_experiment_s_probes_wet_in_the_order_the_front_reaches_them():
    """H3 (x = 1.488 m, nearest the door) gets water first, then H2 (0.992), then H1 (0.496,
    behind the box); H4 in the reservoir starts at the column's 0.55 m."""
    exp = spheric2.experiment()
    wet = {n: spheric2.first_passage(exp["t"], exp[n], 0.01) for n in ("H1", "H2", "H3")}
    assert wet["H3"] < wet["H2"] < wet["H1"]
    assert abs(exp["H4"][0] - 0.55) < 0.01


def test_first_passage_interpolates_between_the_samples_around_the_level():
    """A ramp p = 1000 (t - 0.3) Pa/s sampled every 1 ms from t = 0.3005 s crosses 2 kPa at
    exactly 0.302 s, between two samples; a series that starts above the level passes it at
    its first sample, one that never reaches it never does."""
    times = 0.3005 + 0.001 * np.arange(10)
    values = 1e6 * (times - 0.3)
    assert spheric2.first_passage(times, values, 2000.0) == pytest.approx(0.302, abs=1e-12)
    # between 0.3015 s (1.5 kPa) and 0.3025 s (2.5 kPa), not at either sample
    assert spheric2.first_passage(times, values, 1600.0) == pytest.approx(0.3016, abs=1e-12)
    assert spheric2.first_passage(times, values, 0.0) == times[0]
    assert np.isnan(spheric2.first_passage(times, values, 1e9))


def test_the_running_mean_spreads_a_spike_over_its_window():
    """A one-sample spike of 5 kPa in 1-kHz samples: the centred 5-ms mean is 1 kPa over five
    samples and 0 elsewhere, and a steady value stays as it is."""
    times = 0.001 * np.arange(40)
    spike = np.zeros(40)
    spike[20] = 5000.0
    smooth = spheric2.running_mean(times, spike, spheric2.RUNNING_MEAN_S)
    assert np.allclose(smooth[18:23], 1000.0) and np.allclose(np.delete(smooth, range(18, 23)),
                                                              0.0)
    assert np.allclose(spheric2.running_mean(times, np.full(40, 7.0), 0.005)[2:-2], 7.0)


def test_the_figures_against_the_experiment_shifted_scaled_and_offset():
    """The experiment's own record, changed as a run might differ from it: P1 10 ms late
    reads an arrival error of 10 ms, P1 1.2 times as strong a peak and a mean 20 % high; each
    height 1 cm high a mean error of 1 cm over 0-6 s; a surge that has run d = 0.3 t / 0.2 s
    from the door reads X = d / 0.55 at T' = 0.85 (t = 0.85 sqrt(0.55 / 9.81) s); a run
    shorter than that has no front figure."""
    exp = spheric2.experiment()
    t = exp["t"]
    late = spheric2.spheric2_figures(t + 0.010, {"P1": exp["P1"]})
    assert 0.39 < late["P1_arrival_experiment_s"] < 0.40
    assert late["P1_arrival_s"] == pytest.approx(late["P1_arrival_experiment_s"] + 0.010,
                                                 abs=1e-12)
    assert late["P1_arrival_error_s"] == pytest.approx(0.010, abs=1e-12)
    strong = spheric2.spheric2_figures(t, {"P1": 1.2 * exp["P1"]})
    assert strong["P1_peak_5ms_relative_error"] == pytest.approx(0.2, rel=1e-9)
    assert strong["P1_mean_relative_error"] == pytest.approx(0.2, rel=1e-9)
    high = {**{name: exp[name] + 0.01 for name in spheric2.HEIGHTS}, "surge_run": 0.3 * t / 0.2}
    figures = spheric2.spheric2_figures(t, high)
    for name in spheric2.HEIGHTS:
        assert figures[f"{name}_mean_abs_error_m"] == pytest.approx(0.01, rel=1e-9)
        assert figures[f"{name}_compared_until_s"] == 6.0
    t_front = 0.85 * np.sqrt(0.55 / 9.81)
    assert figures["front_X_at_T085"] == pytest.approx(0.3 * t_front / 0.2 / 0.55, rel=1e-9)
    assert figures["front_X_at_T085_experiment"] == pytest.approx((1.992 - 1.488) / 0.55)
    early = t < t_front - 0.001
    short = spheric2.spheric2_figures(t[early], {"surge_run": high["surge_run"][early]})
    assert "front_X_at_T085" not in short


def test_p1_dry_samples_count_as_the_air_s_zero_and_a_short_run_has_no_mean():
    """NaN (no water within the probe's reach) is 0 Pa; the 0.5-2 s mean needs the samples up
    to 2 s (less the running mean's half window)."""
    t = 0.001 * np.arange(2001)
    p1 = np.where(t < 0.5, np.nan, 1000.0)
    figures = spheric2.pressure_figures(t, p1)
    assert figures["mean_pa"] == pytest.approx(1000.0)
    assert figures["arrival_s"] != figures["arrival_s"]  # never 2 kPa: NaN
    assert figures["peak_5ms_pa"] == pytest.approx(1000.0)
    cut = t <= 1.99
    assert np.isnan(spheric2.pressure_figures(t[cut], p1[cut])["mean_pa"])
    assert spheric2.pressure_figures(t[t <= 1.9965], p1[t <= 1.9965])["mean_pa"] == 1000.0


# the still tank at its start: water at rest on the lattice up to H = 0.3 m, each particle's
# density the Tait EOS inverted for rho0 g (H - y), so every probe's reading is known
KNOWN_COLUMN_PROBES = (
    "observe.pressure_probes=["
    "{name: deep, point: [0.2, 0.05, 0.1]}, {name: middle, point: [0.13, 0.15, 0.07]},"
    "{name: near_surface, point: [0.2, 0.27, 0.1]},"  # 1.5 spacings below the surface: wet
    "{name: just_above, point: [0.2, 0.31, 0.1]},"  # within the kernel's reach of the water
    "{name: far_above, point: [0.2, 0.37, 0.1]},"
    "{name: floor, point: [0.2, 0.0, 0.1], normal: [0, 1, 0]},"
    "{name: floor_far, point: [0.2, 0.0, 0.1], normal: [0, 1, 0], standoff: 2},"
    "{name: left_wall, point: [0.0, 0.1, 0.1], normal: [1, 0, 0]},"
    "{name: right_wall, point: [0.4, 0.2, 0.13], normal: [-1, 0, 0]}]",
    "observe.height_probes=[{name: level, x: 0.2, z: 0.1, bottom: 0.0, top: 0.4},"
    "{name: short, x: 0.11, z: 0.05, bottom: 0.1, top: 0.2}]",
)


def test_every_probe_reads_a_known_column_through_the_observables():
    """Observables.sample() on water at rest: a probe in the water reads rho0 g (H - y) at its
    point (a probe on a surface, sampled ``standoff`` h out along its normal and carried back
    by rho0 g.(x - x_sample), at the surface's point), one above the free surface is dry
    (NaN), and a height line reads H above its bottom, or its length where the water covers
    it (measured: 0.0 % in the water, 0.13 % on the floor, H within 0.001 dx)."""
    from surfview.simulation.simulation import Simulation

    sim = Simulation(load_scene("still-tank", list(KNOWN_COLUMN_PROBES)))
    row = sim.sample()
    rho0_g, surface = 1000.0 * 9.81, 0.3
    expected = {"deep": 0.05, "middle": 0.15, "near_surface": 0.27, "floor": 0.0,
                "floor_far": 0.0, "left_wall": 0.1, "right_wall": 0.2}
    for name, y in expected.items():
        assert row[name] == pytest.approx(rho0_g * (surface - y), rel=0.005), name
    assert np.isnan(row["just_above"]) and np.isnan(row["far_above"])
    assert row["level"] == pytest.approx(surface, abs=0.01 * 0.02)
    assert row["short"] == pytest.approx(0.1)  # the water covers the whole line
