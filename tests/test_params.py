"""Parameter presets carry the paper's values exactly; bad values fail at construction, naming the field."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model.params import ParameterError, net_lift_n, windless_cable_length_m


def test_table4_values_exact(full20):
    b, c = full20.balloon, full20.cable
    assert (b.volume_m3, b.length_m, b.mass_kg) == (2439.0, 36.0, 643.4)
    assert tuple(b.r_g_m) == (-2.754, -3.08) and tuple(b.r_b_m) == (0.4, 0.973)
    assert tuple(b.r_t_m) == (1.956, -12.22)  # sign-fixed R_Ty (docs/model.md §1)
    assert (b.rho_air_kg_m3, b.rho_gas_kg_m3) == (1.112, 0.229)
    assert (c.mass_per_length_kg_m, c.diameter_m, c.youngs_modulus_pa) == (0.095, 10.5e-3, 100e9)


def test_table3_values_exact():
    p = bj.scaled_system(5.0, 8)
    b, c = p.balloon, p.cable
    assert (b.volume_m3, b.length_m, b.mass_kg) == (9.4, 5.6, 5.614)
    assert tuple(b.r_g_m) == (-0.613, -0.367) and tuple(b.r_t_m) == (1.085, -1.12)
    assert (b.rho_air_kg_m3, c.mass_per_length_kg_m, c.diameter_m) == (1.204, 5.9e-3, 3e-3)
    assert c.length_m == 5.0 and c.n_segments == 8


def test_sanity_numbers_of_model_note(full20):
    # docs/model.md §13: buoyancy 21127.18 N, weight 6311.75 N, net lift 14815.43 N; S = V^(2/3) = 181.19 m^2
    b = full20.balloon
    assert net_lift_n(b) == pytest.approx(14815.43, abs=0.01)
    assert b.ref_area_m2 == pytest.approx(181.19, abs=0.01)
    assert net_lift_n(bj.scaled_system().balloon) == pytest.approx(34.835, abs=1e-3)
    assert full20.cable.ea_n == pytest.approx(8.659e6, rel=1e-4)


def test_default_cable_length_puts_knot_at_1km():
    # docs/model.md §11: L0 = 998.3455 m for any n
    for n in (5, 20, 40):
        assert bj.full_system(n).cable.length_m == pytest.approx(998.3455, abs=1e-4)
    p = bj.full_system(20, cable={"length_m": 500.0})
    assert p.cable.length_m == 500.0


@pytest.mark.parametrize(
    "build, field",
    [
        (lambda: bj.full_system(balloon={"mass_kg": -1.0}), "mass_kg"),
        (lambda: bj.full_system(0), "n_segments"),
        (lambda: bj.full_system(balloon={"volume_m3": float("nan")}), "volume_m3"),
        (lambda: bj.full_system(balloon={"rho_gas_kg_m3": 1.2}), "rho_gas_kg_m3"),
        (lambda: bj.full_system(cable={"diameter_m": 0.0}), "diameter_m"),
        (lambda: bj.full_system(cable={"high_mode_damping_ratio": -0.1}), "high_mode_damping_ratio"),
        (lambda: bj.full_system(cable={"length_m": -5.0}), "length_m"),
        (lambda: bj.WindParams(ramp_s=0.0), "ramp_s"),
        (lambda: bj.WindParams(speed_m_s=-2.0), "speed_m_s"),
        (lambda: bj.WindParams(start_s=float("inf")), "start_s"),
        (lambda: bj.AeroParams(cl=(1.0, 2.0)), "cl"),
        (lambda: bj.full_system(balloon={"no_such": 1.0}), "no_such"),
        (lambda: bj.full_system(balloon={"envelope_mass_fraction": 1.0}), "envelope_mass_fraction"),
    ],
)
def test_invalid_values_name_the_field(build, field):
    with pytest.raises(ParameterError, match=field):
        build()


def test_net_lift_must_hold_the_cable():
    with pytest.raises(ParameterError, match="net lift"):
        bj.full_system(knot_height_m=1e6)


def test_pytree_roundtrip_does_not_revalidate(full20):
    # gradients of a parameter set are a Params pytree with negative entries: must not raise
    leaves, tree = jax.tree_util.tree_flatten(full20)
    neg = jax.tree_util.tree_unflatten(tree, [-jnp.ones_like(jnp.asarray(x)) for x in leaves])
    assert float(neg.balloon.mass_kg) == -1.0
    g = jax.grad(lambda m: net_lift_n(dataclasses.replace(full20.balloon, mass_kg=m)))(643.4)
    assert g == pytest.approx(-9.81)


def test_windless_length_closed_form_matches_series():
    # L0 + L0 (N - w L0/2)/EA = H, checked by summing the discrete stretched segments
    p = bj.full_system(7)
    c, n = p.cable, 7
    l_u = c.length_m / n
    m = c.mass_per_length_kg_m * l_u
    t = net_lift_n(p.balloon) - 0.5 * m * 9.81 - np.arange(n)[::-1] * m * 9.81
    assert np.sum(l_u * (1 + t / c.ea_n)) == pytest.approx(1000.0, abs=1e-9)
    assert windless_cable_length_m(p.balloon, c, 1000.0) == pytest.approx(c.length_m, abs=1e-12)
    assert math.isfinite(c.length_m)
