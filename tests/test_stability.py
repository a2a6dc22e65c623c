"""Linear stability (docs/model.md §17): the Jacobian against finite differences, the windless swing
against an independent simulator's release period, eigenvalues against RK4 time histories of small
perturbations, eigenvalue derivatives against finite differences of eigenvalues, tracking through
a crossing, the RK4 step limit, unconverged steady states reported."""

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import balloonjax as bj
from balloonjax.model import aero, dynamics, wind
from balloonjax.model.params import net_lift_n, replace_paths
from balloonjax.solve import integrate
from balloonjax.solve import simulate as sm
from balloonjax.studies import stability

REF = json.loads((Path(__file__).parent / "data" / "reference" / "scaled_periods.json").read_text())


def _host(lin):
    return {k: np.asarray(v) for k, v in lin.items()}


@pytest.fixture(scope="module")
def linearise():
    return jax.jit(stability.linearise, static_argnums=1)


def _modes(lin, p):
    """(eigenvalues, right vectors, left vectors with w_k^H v_k = 1, shares) of one linearisation."""
    lam, v = np.linalg.eig(lin["jacobian"])
    w = np.linalg.inv(v).conj().T
    share, _ = stability.shares(lin, stability.state_layout(p), v)
    return lam, v, w, share


def _slowest_oscillation(lam):
    osc = lam[np.imag(lam) > 1e-9]
    return osc[np.argmin(np.abs(osc))]


@pytest.mark.parametrize("case", ["10m30", pytest.param("5m30", marks=pytest.mark.slow)])
def test_windless_swing_period_matches_the_release_simulation(linearise, case):
    # tests/data/reference/scaled_periods.json: an independent simulator's 30 deg release (large
    # amplitude) of the scaled system; its strongest pitch line is the slowest mode's period
    ref = REF[case]
    p = bj.scaled_system(ref["cable_length_m"], ref["segments"])
    lam, _, _, _ = _modes(_host(linearise(p, ())), p)
    period = 2 * np.pi / np.imag(_slowest_oscillation(lam))
    assert period == pytest.approx(ref["pitch_period_fft_s"], rel=0.03)
    # the buoyant-pendulum estimate (docs/model.md §13): 2 pi sqrt(M_eff l_eff / F_net), M_eff the rigid
    # mass plus the hull's added mass along x, l_eff the cable plus the knot's depth below O; +-20 %
    b = p.balloon
    m_eff = b.mass_kg + b.rho_gas_kg_m3 * b.volume_m3 + float(aero.added_mass(b)[0])
    l_eff = ref["cable_length_m"] + abs(b.r_t_m[1])
    estimate = 2 * np.pi * np.sqrt(m_eff * l_eff / float(net_lift_n(b)))
    assert period == pytest.approx(estimate, rel=0.2)


@pytest.mark.slow  # 25-40 s end to end: the default suite's budget (~10 min)
def test_stability_command_writes_modes_and_flags_windless_modes_neutral(tmp_path, capsys, monkeypatch):
    # the command end to end on the scaled system at 0 and 2 m/s. |V|V drag has zero slope at V = 0:
    # windless, the swing modes are undamped in the linear model (only the cable's structural damping
    # is left), so the output says "neutral", not "damped"
    from layout import capture, check_all

    from balloonjax import cli
    from balloonjax.io import results

    toml = tmp_path / "s.toml"
    toml.write_text(
        '[system]\npreset = "scaled"\nsegments = 5\n[wind]\nspeed_m_s = [0.0, 2.0]\n[risk]\nmin_clearance_m = 1.0\n'
        '[stability]\nparams = ["cd_scale", "rate_factor"]\ntornado_speeds_m_s = [2.0]\nmodes = 3\n'
    )
    out = tmp_path / "o"
    figures = capture(monkeypatch, write=True)
    assert cli.main(["stability", str(toml), "--out", str(out), "--no-progress"]) == 0
    check_all(figures)  # modes against wind, root locus, tornado: laid out readably (tests/layout.py)
    for name in (
        "modes.nc",
        "modes.csv",
        "summary.md",
        "modes_vs_wind.png",
        "root_locus.png",
        "tornado_damping_2ms.png",
    ):
        assert (out / name).stat().st_size > 0, name
    ds = results.open_results(out / "modes.nc").squeeze()
    calm, windy = ds.sel(speed_m_s=0.0), ds.sel(speed_m_s=2.0)
    neutral = calm["neutral"].values == 1
    assert np.all(neutral[:2]) and int(windy["neutral"].sum()) == 0  # pendulum and pitch: neutral at rest
    assert np.all(calm["damping_ratio"].values[neutral] == 0.0)
    assert np.all(windy["damping_ratio"].values[:2] > 0.04)  # ... and aero-damped in 2 m/s of wind
    # the scaled system's weakly growing 11.6 Hz mode (§17) at 2 m/s, not at rest
    assert int(windy["any_growing"]) == 1 and int(calm["any_growing"]) == 0
    grows = np.nonzero(windy["growing"].values)[0]
    assert grows.size == 1 and 11.0 < float(windy["frequency_hz"][grows[0]]) < 12.5
    summary = (out / "summary.md").read_text()
    assert "modes neutral" in summary and "**growing**: mode" in summary
    # with its caveat: k = omega L / 2V by hand (the scaled hull is 5.6 m long, Table 3)
    k = 2 * np.pi * float(windy["frequency_hz"][grows[0]]) * 5.6 / (2 * 2.0)
    assert f"ωL/2V = {k:.3g} lies far outside the quasi-steady aerodynamics" in summary
    assert summary.count("far outside the quasi-steady") == 1  # growing modes only
    rows = (out / "modes.csv").read_text().splitlines()
    assert len(rows) == 1 + 2 * ds.sizes["mode"] and rows[0].startswith("speed_m_s,vertical_m_s,mode,label")
    assert "1 with a growing mode" in capsys.readouterr().out


@pytest.mark.slow
def test_jacobian_matches_central_differences_on_the_low_modes(linearise):
    # central differences along each low mode's (real) shape, Richardson-extrapolated from h and h/2:
    # plain differences cannot reach 1e-6 here (truncation ~h^2 meets the round-off of 1 km positions,
    # ~1e-13 m / h, near 1e-6), the extrapolated ones reach ~3e-7
    from balloonjax.solve import equilibrium

    p = replace_paths(bj.full_system(10), {"wind.speed_m_s": 10.0})
    lin = _host(linearise(p, ()))
    lam, v, _, _ = _modes(lin, p)
    y, _ = equilibrium.steady_state(p)
    x0, _, f = stability._flat(p, y)
    fx = jax.jit(lambda x: f(x, p))

    def central(d, h):
        return (np.asarray(fx(x0 + h * d)) - np.asarray(fx(x0 - h * d))) / (2 * h)

    for k in np.argsort(np.abs(lam))[:8]:  # the low modes: pendulum, pitch, the first cable modes
        d = np.real(v[:, k]) + np.imag(v[:, k])
        d /= np.linalg.norm(d)
        h = 0.1
        fd = (4 * central(d, h / 2) - central(d, h)) / 3
        exact = lin["jacobian"] @ d
        assert np.linalg.norm(fd - exact) <= 1e-6 * np.linalg.norm(exact)


def _fit(times, q):
    """Least-squares (Re lambda, Im lambda) of q(t) = c exp(lambda t): log|q| and unwrapped phase lines."""
    growth = np.polyfit(times, np.log(np.abs(q)), 1)[0]
    omega = np.polyfit(times, np.unwrap(np.angle(q)), 1)[0]
    return growth, omega


@pytest.mark.slow
@pytest.mark.parametrize("which", ["balloon_translation", "balloon_pitch"])
def test_small_perturbations_follow_the_eigenvalues(linearise, which):
    # full system, 10 m/s: start at x* + eps Re(v) along the pendulum (largest translation share) or the
    # pitch eigenvector; the RK4 engine's history projected on the left eigenvector w is
    # (eps / 2) exp(lambda t), whose decay and frequency the fit must give within 2 %
    p = replace_paths(bj.full_system(10), {"wind.speed_m_s": 10.0})
    lin = _host(linearise(p, ()))
    lam, v, w, share = _modes(lin, p)
    slow = [k for k in np.argsort(np.abs(lam)) if np.imag(lam[k]) > 0][:4]
    k = max(slow, key=lambda j: share[j, stability.SHARES.index(which)])
    from balloonjax.solve import equilibrium

    y, _ = equilibrium.steady_state(p)
    x0, unravel, _ = stability._flat(p, y)
    scale = 0.05 / np.max(np.abs(np.real(v[stability.state_layout(p)["pos_m"], k])))  # 5 cm of hull motion
    start = x0 + scale * np.real(v[:, k])
    period = 2 * np.pi / np.imag(lam[k])
    dt, every = 5e-3, 20
    n_out = int(np.ceil(2.0 * period / (dt * every)))
    m = dynamics.prepare(p)
    t0 = wind.steady_time_s(p.wind)

    @jax.jit
    def history(x):
        def block(y, i):
            def step(yy, j):
                return integrate.rk4_step(dynamics.rhs_with_aux, t0 + (i * every + j) * dt, yy, m, dt)[0], None

            y, _ = jax.lax.scan(step, y, jnp.arange(every, dtype=jnp.float64))
            return y, jax.flatten_util.ravel_pytree(y)[0]

        return jax.lax.scan(block, unravel(x), jnp.arange(n_out, dtype=jnp.float64))[1]

    xs = np.asarray(history(jnp.asarray(start)))
    times = (np.arange(n_out) + 1) * dt * every
    q = (xs - np.asarray(x0)[None, :]) @ w[:, k].conj()
    growth, omega = _fit(times, q)
    assert growth == pytest.approx(np.real(lam[k]), rel=0.02)
    assert omega == pytest.approx(np.imag(lam[k]), rel=0.02)


def _damped_fit(t, q):
    """(sigma, omega) of q(t) = c + e^(sigma t) (a cos omega t + b sin omega t) by least squares (scipy),
    the linear coefficients projected out; started from the record's own spectral line and the decay of
    its rms from the first to the last third, not from the eigenvalue it is compared with."""
    from scipy import optimize

    from balloonjax.studies import analysis

    def residual(x):
        e = np.exp(x[0] * t)
        a = np.stack([np.ones_like(t), e * np.cos(x[1] * t), e * np.sin(x[1] * t)], axis=1)
        return a @ np.linalg.lstsq(a, q, rcond=None)[0] - q

    w0 = 2 * np.pi / analysis.dominant_period_s(t, q, min_freq_hz=0.5 / (t[-1] - t[0]))  # half a cycle
    third = len(t) // 3
    s0 = np.log(np.std(q[-third:]) / np.std(q[:third])) / (t[-third // 2] - t[third // 2])
    x = optimize.least_squares(residual, [s0, w0], x_scale=[0.1 * w0, w0], xtol=1e-14, ftol=1e-14).x
    return x[0], abs(x[1])


# each slow mode and the observable its fit reads (RK4 at 2.5 ms fits the heavily damped pitch mode's
# period 0.55 % long too: fit and nonlinearity, not the step; docs/validation.md)
SLOW_MODES = {
    "pendulum": lambda f: f.knot_pos_m[..., 0],
    "bounce": lambda f: f.main_tension_n,
    "pitch": lambda f: f.pitch_rad,
}


@pytest.mark.slow  # a compiled 210 s run of three starts and the n = 20 linearisation: ~1 min
@pytest.mark.parametrize("dt_s", [0.1])  # 0.05 s (recommended) holds too; 0.1 damps more (docs/validation.md)
def test_trbdf2_reproduces_the_slow_modes_damping_and_period(linearise, dt_s):
    # the implicit step's gate (docs/validation.md): full system, n = 20, 10 m/s; each start is
    # x* + eps Re(v) of the pendulum, bounce or pitch mode (each kind's longest-period one, as the
    # mechanism matches them); a damped sinusoid fitted to its first three periods of one observable
    # gives the decay rate and period within 1 % of the eigenvalue
    from balloonjax.solve import equilibrium
    from balloonjax.studies import mechanism

    p = replace_paths(bj.full_system(20), {"wind.speed_m_s": 10.0})
    lin = _host(linearise(p, ()))
    layout = stability.state_layout(p)
    modes = stability.modes_of(lin, layout)
    lam, v, _, _ = _modes(lin, p)
    kind = mechanism.kind_of(lin, modes)
    y, _ = equilibrium.steady_state(p)
    x0, unravel, _ = stability._flat(p, y)
    picks, starts = [], []
    for name in SLOW_MODES:
        osc = np.flatnonzero((np.imag(lam) > 0) & (kind == mechanism.KINDS.index(name)) & ~modes["under_resolved"])
        k = osc[np.argmax(-np.imag(lam[osc]))]  # the kind's longest period
        picks.append(k)
        starts.append(x0 + 0.05 / np.max(np.abs(np.real(v[layout["pos_m"], k]))) * np.real(v[:, k]))  # 5 cm
    periods = 2 * np.pi / np.imag(lam[picks])
    cfg = sm.SimConfig(dt_s=dt_s, duration_s=float(np.ceil(3 * periods.max())), output_dt_s=0.1, method="trbdf2")
    t0 = wind.steady_time_s(p.wind)
    run = jax.jit(jax.vmap(lambda x: sm.simulate(p, cfg, unravel(x), t0=t0)[2]))
    frames = run(jnp.asarray(np.stack(starts)))
    t = cfg.times_s()
    for i, (name, observe) in enumerate(SLOW_MODES.items()):
        window = t <= 3 * periods[i]
        sigma, omega = _damped_fit(t[window], np.asarray(observe(frames))[i][window])
        assert sigma == pytest.approx(np.real(lam[picks[i]]), rel=0.01), (name, "decay rate")
        assert 2 * np.pi / omega == pytest.approx(periods[i], rel=0.01), (name, "period")


@pytest.mark.slow
def test_eigenvalue_derivatives_match_finite_differences(linearise):
    names = ("cd_scale", "rate_factor", "cable_normal_cd")
    p = replace_paths(bj.scaled_system(10.0, 5), {"wind.speed_m_s": 3.0})
    lin = _host(linearise(p, names))
    m = stability.modes_of(lin, stability.state_layout(p))  # what the dataset gathers its derivatives from
    lam, dlam = m["lam"], m["dlam"]
    low = [k for k in np.argsort(np.abs(lam)) if np.imag(lam[k]) > 0][:5]
    from balloonjax.studies import sensitivity

    c0 = np.asarray(sensitivity.get_values(p, names))
    for j, name in enumerate(names):
        h = 1e-5 * max(abs(c0[j]), 1.0)
        shifted = []
        for sign in (1, -1):
            c = c0.copy()
            c[j] += sign * h
            q = sensitivity.with_values(p, names, jnp.asarray(c))
            shifted.append(np.linalg.eigvals(np.asarray(linearise(q, ())["jacobian"])))
        for k in low:
            plus = shifted[0][np.argmin(np.abs(shifted[0] - lam[k]))]
            minus = shifted[1][np.argmin(np.abs(shifted[1] - lam[k]))]
            fd = (plus - minus) / (2 * h)
            assert abs(fd - dlam[k, j]) <= 1e-5 * np.abs(lam[k]) + 1e-4 * abs(dlam[k, j]), (name, k, fd, dlam[k, j])
        zeta_fd = (stability.zeta(np.array([plus])) - stability.zeta(np.array([minus])))[0] / (2 * h)
        zeta_exact = stability.zeta_gradient(lam[low[-1:]], dlam[low[-1:], j : j + 1])[0, 0]
        assert zeta_fd == pytest.approx(zeta_exact, rel=1e-3, abs=1e-9)


def test_tracking_follows_modes_through_a_crossing():
    # two undamped oscillators whose frequencies cross at s = 0.5: sorting by frequency would swap
    # them there; overlap tracking keeps each one's shape
    def system(s):
        w1, w2 = 1.0 + s, 2.0 - s
        a = np.zeros((4, 4))
        a[0, 2] = a[1, 3] = 1.0
        a[2, 0], a[3, 1] = -(w1**2), -(w2**2)
        lam, v = np.linalg.eig(a)
        return lam, v[:2] * np.abs(lam)[None, :]  # position rows, as mode_coordinates would give

    ss = np.linspace(0.0, 1.0, 11)
    pairs = [system(s) for s in ss]
    orders = stability.track([lam for lam, _ in pairs], [eta for _, eta in pairs])
    lam0, eta0 = pairs[0]
    for (lam, eta), order in zip(pairs, orders, strict=True):
        for branch, col in enumerate(order):
            # the branch keeps its oscillator (the coordinate it moves) and its half-plane
            assert np.argmax(np.abs(eta[:, col])) == np.argmax(np.abs(eta0[:, branch]))
            assert np.sign(np.imag(lam[col])) == np.sign(np.imag(lam0[branch]))
    # at the end oscillator 1 runs at 2 rad/s and oscillator 2 at 1 rad/s: the branches crossed
    lam_end = pairs[-1][0][orders[-1]]
    assert np.allclose(np.sort(np.abs(np.imag(lam_end))), [1, 1, 2, 2])


@pytest.mark.slow
def test_rk4_step_limit_from_the_eigenvalues(linearise):
    # RK4's stability region: 2 sqrt(2) on the imaginary axis, 2.785 on the negative real axis
    assert integrate.rk4_dt_limit_s(np.array([100j, -100j])) == pytest.approx(2 * np.sqrt(2) / 100, rel=1e-12)
    assert integrate.rk4_dt_limit_s(np.array([-100.0 + 0j])) == pytest.approx(2.7853 / 100, rel=1e-3)
    assert integrate.rk4_dt_limit_s(np.array([1.0 + 0j])) == np.inf  # a growing mode: no step makes it decay
    # the fastest mode is the highest axial cable mode; the pre-flight estimate 2c/l_u is within 10 %
    # of it and on the safe side
    for p in (bj.full_system(20), bj.scaled_system(10.0, 5)):
        lin = _host(linearise(p, ()))
        lam, v, _, share = _modes(lin, p)
        k = np.argmax(np.abs(lam))
        assert share[k, stability.SHARES.index("cable_axial")] > 0.9
        exact = integrate.rk4_dt_limit_s(lam)
        estimate = sm.max_stable_dt_s(p.cable)
        assert 0.9 * exact < estimate <= exact


@pytest.mark.slow
def test_a_steady_state_that_fails_is_reported_not_linearised(monkeypatch):
    # The steady solve fails at 30 m/s by construction: it hands back the windless state there (as a
    # Newton run that stops short does) with that state's true residual. A physical case is no sure
    # failure: a hull with its lift reversed (cl_scale = -2) found no steady state at 30 m/s on one
    # machine and one with residual 1e-13 on another, by the Newton path's rounding.
    from balloonjax.io import config
    from balloonjax.solve import equilibrium

    solve = equilibrium.steady_state

    def fails_above_20_m_s(p, **kw):
        y, _ = solve(p, **kw)
        bad = p.wind.speed_m_s > 20.0
        y = jax.tree_util.tree_map(lambda a, b: jnp.where(bad, a, b), equilibrium.windless_state(p), y)
        return y, equilibrium.relative_residual(p, y)

    monkeypatch.setattr(equilibrium, "steady_state", fails_above_20_m_s)
    jax.clear_caches()  # no compiled linearisation traced before the patch
    src = {"system": {"preset": "full", "segments": 6}, "wind": {"speed_m_s": [10.0, 30.0]}}
    ds = stability.stability_dataset(config.parse(src, "<t>").sweep, stability.StabilityConfig(params=())).squeeze()
    jax.clear_caches()
    good, bad = ds.sel(speed_m_s=10.0), ds.sel(speed_m_s=30.0)
    assert int(good["converged"]) == 1 and np.all(np.isfinite(good["damping_ratio"].values))
    assert int(bad["converged"]) == 0 and float(bad["residual"]) > 1e-6
    assert np.all(np.isnan(bad["damping_ratio"].values)) and np.isnan(float(bad["least_damped_zeta"]))
    assert np.all(np.isnan(bad["frequency_hz"].values)) and np.isnan(float(bad["rk4_dt_limit_s"]))
    assert int(bad["any_growing"]) == 0 and int(bad["growing"].sum()) == 0 and int(bad["least_damped_mode"]) == -1


@pytest.mark.slow
def test_the_downdraft_growing_mode_grows_in_a_time_simulation(linearise):
    # full system, 7 m/s with a 5 m/s downdraft: the linear model has a growing 0.25 Hz bounce mode
    # (docs/validation.md). The nonlinear RK4 run from the windless start (ramp 10 s) must show the
    # main-node tension oscillating at that frequency with an envelope growing at Re lambda (15 %)
    from balloonjax.solve import simulate as sm

    p = replace_paths(bj.full_system(20), {"wind.speed_m_s": 7.0, "wind.vertical_m_s": -5.0})
    lam, _, _, share = _modes(_host(linearise(p, ())), p)
    k = int(np.argmax(np.real(lam)))
    assert np.real(lam[k]) > 0 and share[k, stability.SHARES.index("balloon_translation")] > 0.5
    f0 = abs(np.imag(lam[k])) / (2 * np.pi)
    hist = sm.scenario("full", wind_m_s=7.0, vertical_m_s=-5.0, duration_s=420.0, output_dt_s=0.1)
    t, tension = hist["time_s"], hist["main_tension_n"]
    mids, amps = [], []
    for lo in range(140, 380, 20):  # after the ramp's transient has decayed, before saturation
        m = (t >= lo) & (t < lo + 40)
        x = tension[m] - tension[m].mean()
        amps.append(2 * np.abs(np.mean(x * np.exp(-2j * np.pi * f0 * t[m]))))
        mids.append(lo + 20)
    rate = np.polyfit(mids, np.log(amps), 1)[0]
    assert rate == pytest.approx(np.real(lam[k]), rel=0.15)


@pytest.mark.slow
def test_a_sweep_with_a_stability_table_carries_the_least_damped_zeta():
    from balloonjax import api
    from balloonjax.io import results

    src = {
        "system": {"preset": "full", "segments": 4},
        "integration": {"dt_s": 0.01, "duration_s": 20.0, "output_dt_s": 0.5},
        "wind": {"speed_m_s": [5.0, 15.0], "ramp_s": [5.0, 8.0], "start_s": 2.0},
        "stability": {},
    }
    ds = api.run_sweep(src)
    modes = api.run_stability(src)
    for r in ds["ramp_s"].values:  # the steady wind ignores the ramp: one value per speed, on every ramp
        np.testing.assert_array_equal(ds["least_damped_zeta"].sel(ramp_s=r).values, modes["least_damped_zeta"].values)
    assert np.all(np.isfinite(ds["least_damped_zeta"].values)) and np.all(ds["least_damped_zeta"].values > 0)
    header = results.risk_table_csv(ds).splitlines()[0].split(",")
    assert header.index("least_damped_zeta") > header.index("ground_contact")  # after the metrics, before the mechanism


@pytest.mark.slow
def test_the_shortest_cable_modes_are_flagged_under_resolved(linearise):
    # full system, n = 10, 10 m/s: the transverse cable modes' aero damping falls with their wavenumber
    # (segment-mid velocities, §17); the top ones (wavelength <= 3 segments, up to the zig-zag) are
    # flagged, the long bows are not, and the flagged are the least damped transverse modes
    p = replace_paths(bj.full_system(10), {"wind.speed_m_s": 10.0})
    lin = _host(linearise(p, ()))
    m = stability.modes_of(lin, stability.state_layout(p))
    lam, share, flagged = m["lam"], m["share"], m["under_resolved"]
    cable_modes = [k for k in np.argsort(np.abs(lam)) if np.imag(lam[k]) > 0 and share[k, 2] > 0.9]
    z = stability.zeta(lam[cable_modes])
    f = flagged[cable_modes]
    assert f[-1] and not np.any(f[:3])  # the zig-zag is flagged, the first bows are not
    assert np.all(np.diff(f.astype(int)) >= 0)  # one block at the top of the spectrum
    assert np.max(z[f]) < np.min(z[~f][:3])  # and damped less than the long bows


@pytest.mark.slow
def test_the_scaled_growing_mode_does_not_need_the_gyroscopic_terms(linearise):
    # the evidence of docs/model.md §17: the scaled system's growing mode at 3 m/s (10 m cable) grows
    # faster without eq 30's gyroscopic added-mass terms (the energy-consistent form), and vanishes
    # without the added mass
    def least(**options):
        p = replace_paths(bj.scaled_system(10.0, 5), {"wind.speed_m_s": 3.0})
        p = p.replace(options=bj.Options(**options))
        lam = np.linalg.eigvals(_host(linearise(p, ()))["jacobian"])
        return float(np.min(stability.zeta(lam)))

    kirchhoff, consistent, none = least(), least(added_mass_gyroscopic=False), least(added_mass=False)
    assert kirchhoff < 0 and consistent < kirchhoff and none > 0


def _zeta_by_hand(lam):
    lam = np.asarray(lam, dtype=complex)
    return -lam.real / np.abs(lam)


def test_the_stability_table_of_hand_made_modes_is_read_back_by_hand(monkeypatch):
    # stability_dataset's host side on eigen-decompositions made by hand (the linearisation replaced):
    # a pair at ~0.5 rad/s, one at ~2 rad/s and a real eigenvalue along five speeds: windless and undamped
    # at 0 m/s, the columns permuted at 10 m/s (a conjugate first), an under-resolved light pair at 20 m/s,
    # a growing pair at 30 m/s, and an unconverged point at 40 m/s
    from balloonjax.io import config
    from balloonjax.solve.integrate import rk4_dt_limit_s

    l1 = [0.5j, -0.05 + 0.6j, -0.001 + 0.7j, -0.1 + 0.5j, 0.0]
    l2 = [-0.2 + 2j, -0.3 + 2.1j, -0.05 + 2.2j, 0.05 + 2.2j, 0.0]
    r = [-3.0, -3.5, -4.0, -4.5, 0.0]
    e = np.eye(3)

    def point(i, order):
        lam = np.array([l1[i], np.conj(l1[i]), l2[i], np.conj(l2[i]), r[i]], dtype=complex)
        eta = np.stack([e[0] * 1j, -e[0] * 1j, e[1], e[1], e[2]], axis=1).astype(complex)  # (3, 5)
        share = np.array([[0.1, 0.6, 0.2, 0.1]] * 2 + [[0.7, 0.1, 0.1, 0.1]] * 2 + [[0.0, 0.1, 0.1, 0.8]])
        flags = np.array([i == 2] * 2 + [False] * 3)
        dlam = np.array([[0.01 + 0.02j], [0.01 - 0.02j], [-0.1 + 0.3j], [-0.1 - 0.3j], [0.5]])
        m = {"lam": lam, "eta": eta, "share": share, "under_resolved": flags, "dlam": dlam}
        return {k: v[:, order] if k == "eta" else v[order] for k, v in m.items()}

    orders = [np.arange(5), np.array([2, 1, 4, 0, 3]), np.arange(5), np.arange(5), np.arange(5)]
    modes = [point(i, o) for i, o in enumerate(orders)]
    scalars = [
        {"residual": 1e-12 * (i + 1), "converged": float(i < 4), "pivot": float(i % 2), "min_tension_n": 1.0}
        for i in range(5)
    ]
    seen = {}

    def modes_grid(sub, names, layout, on_compiled, on_points):
        seen["names"] = names
        return modes, scalars

    monkeypatch.setattr(stability, "_modes_grid", modes_grid)
    monkeypatch.setattr(stability, "state_layout", lambda p: {})  # read by the linearisation only
    src = {"system": {"preset": "full", "segments": 2}, "wind": {"speed_m_s": [0.0, 10.0, 20.0, 30.0, 40.0]}}
    ds = stability.stability_dataset(config.parse(src, "<t>").sweep, stability.StabilityConfig(params=("cd_scale",)))
    assert ds["eigenvalue_real"].dims == ("speed_m_s", "vertical_m_s", "mode") and ds.sizes["vertical_m_s"] == 1
    ds = ds.isel(vertical_m_s=0)
    assert seen["names"] == ["cd_scale"] and list(ds["mode"].values) == [0, 1, 2]
    assert list(ds["parameter"].values) == ["cd_scale"]
    # mode k follows its eigenvalue through the permutation; the unconverged point is NaN
    lam = np.array([[l1[i], l2[i], r[i]] for i in range(4)])
    got = ds["eigenvalue_real"].values + 1j * ds["eigenvalue_imag"].values
    np.testing.assert_allclose(got[:4], lam)
    assert np.all(np.isnan(got[4]))
    imag = np.abs(lam.imag)
    np.testing.assert_allclose(ds["frequency_hz"].values[:4], imag / (2 * np.pi))
    period = ds["period_s"].values
    np.testing.assert_allclose(period[:4, :2], 2 * np.pi / imag[:, :2])
    assert np.all(np.isinf(period[:4, 2])) and np.all(np.isnan(period[4]))  # a real eigenvalue has no period
    zeta = _zeta_by_hand(lam)
    zeta[0, 0] = 0.0  # windless and undamped: neutral
    np.testing.assert_allclose(ds["damping_ratio"].values[:4], zeta, atol=1e-15)
    assert np.all(np.isnan(ds["damping_ratio"].values[4]))
    only = np.zeros((5, 3), dtype=int)
    np.testing.assert_array_equal(ds["neutral"].values, np.where(np.arange(15).reshape(5, 3) == 0, 1, only))
    np.testing.assert_array_equal(ds["under_resolved"].values, np.where(np.arange(15).reshape(5, 3) == 6, 1, only))
    np.testing.assert_array_equal(ds["growing"].values, np.where(np.arange(15).reshape(5, 3) == 10, 1, only))
    np.testing.assert_array_equal(ds["label"].values, [[1, 0, 3]] * 4 + [[-1, -1, -1]])
    np.testing.assert_array_equal(ds["any_growing"].values, [0, 0, 0, 1, 0])
    # least damped: the 2 rad/s pair at 0 m/s (the neutral pair aside), the 0.6 rad/s pair at 10 m/s (found
    # by its conjugate's column), the 2.2 rad/s pair at 20 m/s (the under-resolved one aside), the growing one
    np.testing.assert_allclose(ds["least_damped_zeta"].values[:4], [zeta[0, 1], zeta[1, 0], zeta[2, 1], zeta[3, 1]])
    np.testing.assert_array_equal(ds["least_damped_mode"].values, [1, 0, 1, 1, -1])
    assert np.isnan(float(ds["least_damped_zeta"][4]))
    np.testing.assert_allclose(ds["max_rate_rad_s"].values[:4], [3.0, 3.5, 4.0, 4.5])
    limits = [rk4_dt_limit_s(m["lam"]) for m in modes[:4]]
    np.testing.assert_allclose(ds["rk4_dt_limit_s"].values[:4], limits)
    assert np.isnan(ds["max_rate_rad_s"].values[4]) and np.isnan(ds["rk4_dt_limit_s"].values[4])
    np.testing.assert_allclose(ds["share_balloon_translation"].values[:4], [[0.1, 0.7, 0.0]] * 4)
    np.testing.assert_allclose(ds["share_balloon_pitch"].values[:4], [[0.6, 0.1, 0.1]] * 4)
    np.testing.assert_allclose(ds["share_cable_transverse"].values[:4], [[0.2, 0.1, 0.1]] * 4)
    np.testing.assert_allclose(ds["share_cable_axial"].values[:4], [[0.1, 0.1, 0.8]] * 4)
    np.testing.assert_array_equal(ds["converged"].values, [1, 1, 1, 1, 0])
    np.testing.assert_array_equal(ds["pivot"].values, [0, 1, 0, 1, 0])
    np.testing.assert_allclose(ds["residual"].values, 1e-12 * np.arange(1, 6))
    # the eigenvalue derivative and zeta's, the latter against central differences of zeta by hand
    dlam = np.array([0.01 + 0.02j, -0.1 + 0.3j, 0.5])
    got = ds["eigenvalue_gradient_real"].values[..., 0] + 1j * ds["eigenvalue_gradient_imag"].values[..., 0]
    np.testing.assert_allclose(got[:4], np.broadcast_to(dlam, (4, 3)))
    h = 1e-6
    dzeta = (_zeta_by_hand(lam + h * dlam) - _zeta_by_hand(lam - h * dlam)) / (2 * h)
    np.testing.assert_allclose(ds["damping_ratio_gradient"].values[:4, :, 0], dzeta, rtol=1e-6, atol=1e-9)
    for name, units in [("eigenvalue_real", "1/s"), ("eigenvalue_imag", "rad/s"), ("frequency_hz", "Hz")]:
        assert ds[name].attrs["units"] == units and ds[name].dims == ("speed_m_s", "mode")
    assert ds["damping_ratio"].attrs["units"] == "1" and ds["max_rate_rad_s"].attrs["units"] == "rad/s"
    assert ds["share_cable_axial"].attrs["units"] == "1"
    assert ds["eigenvalue_gradient_imag"].attrs["units"] == "rad/s per parameter unit"
    assert "RK4" in ds["rk4_dt_limit_s"].attrs["description"]
    assert ds["label"].attrs["description"].endswith(", ".join(f"{i} {s}" for i, s in enumerate(stability.SHARES)))


def _diagonal_linearisation(speed, n, n_free, names=1):
    """A hand-made linearisation whose Jacobian is diag(-(1 + speed), -2, ..., -n) and whose derivative
    is diag(0.1 speed, 0, ...) per parameter: eigenvalues and their derivatives readable by eye."""
    xp = jnp if isinstance(speed, jax.Array) else np
    diag = xp.concatenate([xp.reshape(-(1.0 + speed), (1,)), -xp.arange(2.0, n + 1.0)])
    corner = np.zeros((n, n, names))
    corner[0, 0, :] = 1.0
    grad = corner * (0.1 * speed)
    return {
        "jacobian": diag[:, None] * xp.eye(n),
        "jacobian_gradient": grad,
        "knot_jacobian": xp.zeros((2, n)) + xp.eye(2, n),
        "tangent": xp.zeros((2, n_free)) + xp.array([[1.0], [0.0]]),
        "inertia_knot_kg_m2": xp.asarray(4.0),
        "translation_mass_kg": xp.asarray(9.0),
        "node_mass_kg": xp.asarray(1.0),
        "residual": xp.asarray(1e-12) * speed,
        "converged": speed < 25.0,
        "pivot": xp.asarray(1.0) + 0.0 * speed,
        "min_tension_n": 100.0 - speed,
    }


def test_the_grid_is_linearised_in_batches_the_memory_budget_allows(monkeypatch):
    # 30 points: PROGRESS_STEPS (10) batches of 3, unless a point's Jacobian and its derivative (N x N x
    # (P + 1) float64) hold the batch to fewer; each point's modes and scalars in the grid's order
    from balloonjax.io import config
    from balloonjax.studies import sweep

    layout = {"pos_m": np.array([0, 1]), "pitch_rad": np.array([[2]]), "node_pos_m": np.array([[3], [4]])}
    n, per_point = 5, 5 * 5 * 2 * 8
    sizes = []

    def batches(rows, size, one, *, on_compiled=None, on_points=None):
        sizes.append(size)
        for lo in range(0, len(rows), size):
            block = [_diagonal_linearisation(float(row[0]), n, 1) for row in rows[lo : lo + size]]
            yield {k: np.stack([b[k] for b in block]) for k in block[0]}

    monkeypatch.setattr(sweep, "grid_batches", batches)
    speeds = [float(u) for u in range(30)]
    src = {"system": {"preset": "full", "segments": 2}, "wind": {"speed_m_s": speeds}}
    spec = stability.steady_axes(config.parse(src, "<t>").sweep)
    for budget_b, size in [(2 * per_point + 1, 2), (10**9, 3)]:
        sub = dataclasses.replace(spec, memory_budget_mb=budget_b / 2**20)
        modes, scalars = stability._modes_grid(sub, ["cd_scale"], layout, None, None)
        assert sizes[-1] == size and len(modes) == len(scalars) == 30
        for u, m, sc in zip(speeds, modes, scalars, strict=True):
            np.testing.assert_allclose(np.sort(m["lam"].real), np.sort([-(1.0 + u), -2.0, -3.0, -4.0, -5.0]))
            k = int(np.argmin(np.abs(m["lam"] + 1.0 + u)))
            assert m["dlam"][k, 0] == pytest.approx(0.1 * u)
            assert sc == {
                "residual": pytest.approx(1e-12 * u),
                "converged": float(u < 25),
                "pivot": 1.0,
                "min_tension_n": 100.0 - u,
            }


def test_modes_at_pads_its_last_call_and_keeps_the_points_order(monkeypatch):
    # one point (a call padded with seven copies of it) and nine (eight, then one padded): each point's own
    p = bj.full_system(2)
    layout = stability.state_layout(p)
    n, n_free = sum(v.size for v in layout.values()), layout["node_pos_m"].shape[1]
    monkeypatch.setattr(stability, "linearise", lambda q: _diagonal_linearisation(q.wind.speed_m_s, n, n_free))
    for count in (1, 9):
        params = [replace_paths(p, {"wind.speed_m_s": float(u)}) for u in range(count)]
        out = stability.modes_at(params)
        assert len(out) == count
        for u, (lin, m) in enumerate(out):
            assert float(lin["min_tension_n"]) == 100.0 - u
            assert np.min(m["lam"].real) == pytest.approx(-max(1.0 + u, n))


def test_a_zig_zag_cable_mode_is_flagged_under_resolved_and_a_smooth_one_not():
    # four free nodes along x (tangent x): displacements across the cable (y) of +-1 change sign at all
    # three node pairs, +1 +1 -1 -1... at 1 of 3; the flag needs >= 2/3 of the pairs and a transverse share >= 1/2
    layout = {"pos_m": np.array([0, 1]), "pitch_rad": np.array([[2]]), "node_pos_m": np.arange(3, 11).reshape(2, 4)}
    lin = {"tangent": np.tile([[1.0], [0.0]], (1, 4))}
    ys = [[1, -1, 1, -1], [1, -1, -1, 1], [1, 1, -1, -1], [1, 2, 2, 1], [1, -1, 1, -1]]
    eta = np.zeros((11, 5), dtype=complex)
    for j, y in enumerate(ys):
        eta[7:11, j] = np.exp(0.3j) * np.asarray(y, dtype=float)  # any common phase
    eta[0, 4] = 3.0  # the last zig-zag with most of its energy in the hull's translation
    eta[3:7, 3] = [0.5, 0.5, 0.5, 0.5]  # the smooth one with some motion along the cable
    share, flags = stability._shares_of(eta, lin, layout)
    np.testing.assert_array_equal(flags, [True, True, False, False, False])
    np.testing.assert_allclose(share[0], [0, 0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(share[3], [0, 0, 10 / 11, 1 / 11])
    np.testing.assert_allclose(share[4], [9 / 13, 0, 4 / 13, 0])


def test_the_reduced_frequency_is_omega_half_hull_length_over_the_speed():
    assert stability.reduced_frequency(0.5, 5.0, 10.0) == pytest.approx(np.pi)  # 2 pi 0.5 * 10 / (2 * 5)
    assert stability.reduced_frequency(0.1, 4.0, 20.0) == pytest.approx(np.pi / 2)  # 2 pi 0.1 * 20 / 8
    assert stability.reduced_frequency(0.5, 0.0, 10.0) == np.inf


def test_tracking_compares_each_point_with_the_one_before_not_the_first():
    # two modes of nearly equal eigenvalues whose shapes turn by 40 degrees per point: from each point to the
    # next every shape stays nearest itself (cos 40 > sin 40), though after two steps (80 degrees) each is
    # nearer the other's first shape; the last point's columns are swapped
    lam = np.array([-0.1 + 1.0j, -0.1 + 1.05j])

    def shapes(deg):
        t = np.radians(deg)
        return np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]], dtype=complex)  # columns A, B

    etas = [shapes(0.0), shapes(40.0), shapes(80.0)[:, ::-1]]
    orders = stability.track([lam, lam, lam[::-1]], etas)
    np.testing.assert_array_equal(orders[0], [0, 1])
    np.testing.assert_array_equal(orders[1], [0, 1])
    np.testing.assert_array_equal(orders[2], [1, 0])  # A and B, in their swapped columns
