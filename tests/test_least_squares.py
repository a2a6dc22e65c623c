"""The host-stepped Levenberg-Marquardt (solve/least_squares.py) against optimistix's own one-program
loop (optx.least_squares): the same iterates, step count and result, one report per step, each piece
compiled once."""

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from balloonjax.solve import least_squares

T = jnp.linspace(0.0, 3.0, 20)
# a decay plus offset with a small misfit (the sine): the optimum's cost is not zero
OBSERVED = 2.0 * jnp.exp(-1.3 * T) + 0.5 + 0.01 * jnp.sin(7.0 * T)
STARTS = ([1.0, 1.0, 0.0], [5.0, 0.1, -2.0], [0.1, 4.0, 3.0])


def misfit(y, observed):
    return y[0] * jnp.exp(-y[1] * T) + y[2] - observed


def test_stepped_levenberg_marquardt_is_optimistix_least_squares_step_for_step():
    traces = []

    def residuals(y, observed):
        traces.append(1)  # runs only while JAX traces
        return misfit(y, observed)

    lm = least_squares.LevenbergMarquardt(residuals, rtol=1e-10, atol=1e-12, max_steps=64)
    solver = optx.LevenbergMarquardt(rtol=1e-10, atol=1e-12)

    @jax.jit
    def reference(y0, observed):
        sol = optx.least_squares(residuals, solver, y0, args=observed, max_steps=64, throw=False)
        return sol.value, sol.stats["num_steps"], sol.result == optx.RESULTS.successful

    for y0 in STARTS:
        events = []
        sol = lm.solve(jnp.array(y0), OBSERVED, on_step=lambda i, cost, events=events: events.append((i, cost)))
        value, steps, ok = reference(jnp.array(y0), OBSERVED)
        if y0 is STARTS[0]:
            compiled = len(traces)  # both traced once
        # the same operations in the same order: equal to round-off (1e-12 leaves XLA room to fuse the
        # loop body differently from the stepped program; on CPU they agree to the last bit)
        np.testing.assert_allclose(sol.value, value, rtol=1e-12, atol=0)
        assert sol.num_steps == int(steps) > 3 and sol.successful and bool(ok)
        # one report per step, numbered 1..n; the cost is the last accepted point's, so never rises,
        # and the last one is the cost at the fit
        assert [i for i, _ in events] == list(range(1, sol.num_steps + 1))
        costs = np.array([c for _, c in events])
        assert np.all(np.diff(costs) <= 0.0)
        r = misfit(sol.value, OBSERVED)
        np.testing.assert_allclose(costs[-1], 0.5 * float(jnp.sum(r * r)), rtol=1e-12)
    assert len(traces) == compiled  # later starts reuse the compiled programs (no retrace)


def test_max_steps_stops_the_loop_and_says_so():
    lm = least_squares.LevenbergMarquardt(misfit, rtol=1e-10, atol=1e-12, max_steps=3)
    events = []
    sol = lm.solve(jnp.array(STARTS[1]), OBSERVED, on_step=lambda i, cost: events.append(i))
    assert sol.num_steps == 3 and events == [1, 2, 3] and not sol.successful
