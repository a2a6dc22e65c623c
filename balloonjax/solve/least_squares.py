"""Levenberg-Marquardt one step at a time: the loop ``optimistix.least_squares`` runs inside one
``while_loop`` (the solver's init, step and terminate), driven from the host instead, so that a caller
sees every step (its number and cost) while the fit runs. Generic: it imports no physics.

The pieces compute what the loop's body computes (optimistix ``_iterate``: terminate is asked of the new
state, a non-finite iterate stops it, at most ``max_steps`` steps), compiled into other programs: the
iterates are ``least_squares``'s to round-off (to 1e-12 on a small fit, tests/test_least_squares.py), which
the iteration may carry to the stopping tolerance (a calibration's fit and cost within 2e-11,
tests/test_calibration.py); past convergence, accepting a trial step is decided by round-off, so the
step count may differ. Forward pass only: there is no adjoint
through the loop (a caller that needs d y / d args differentiates at the optimum itself). Each piece is
one program compiled once per residual function and shapes (equinox's filter_jit: the solver's state
carries its linearisation's jaxpr as a static leaf, which a step passes on unchanged). A host callback
inside the one-program loop would report the same steps, but XLA's persistent cache does not store a
program with host callbacks (jax._src.compiler), so every run would compile afresh.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class Solution:
    """The fit: ``value`` (P,), ``num_steps`` (optimistix's count: a rejected trial step counts too) and
    ``successful`` (the Cauchy test passed within max_steps, every iterate finite)."""

    value: jax.Array
    num_steps: int
    successful: bool


class LevenbergMarquardt:
    """``optimistix.LevenbergMarquardt(rtol, atol)`` on ``fn(y, args) -> r`` (y (P,), r (R,)), stepped
    from the host; ``solve(y0, args, on_step)`` calls ``on_step(i, cost)`` after step i = 1, 2, ...
    with cost = 1/2 sum r^2 at the last accepted point (so it never increases)."""

    def __init__(self, fn: Callable, *, rtol: float, atol: float, max_steps: int):
        import equinox as eqx
        import optimistix as optx

        solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
        options, tags = {}, frozenset()
        self.max_steps = max_steps
        self._successful = optx.RESULTS.successful

        def with_aux(y, args):  # what least_squares hands its solver: (residuals, aux)
            return fn(y, args), None

        def finish(y, state, args):  # optimistix _iterate's terminate_and_result
            terminate, result = solver.terminate(with_aux, y, args, options, state, tags)
            result = optx.RESULTS.where(jnp.all(jnp.isfinite(y)), result, optx.RESULTS.nonfinite)
            return terminate, result, 0.5 * jnp.sum(state.f_info.residual**2)

        def init(y0, args):
            f_struct = jax.eval_shape(fn, y0, args)
            state = solver.init(with_aux, y0, args, options, f_struct, None, tags)
            return (state, *finish(y0, state, args))

        def step(y, state, args):  # _iterate's body_fun; terminate sees the step's input y
            new_y, new_state, _ = solver.step(with_aux, y, args, options, state, tags)
            return (new_y, new_state, *finish(y, new_state, args))

        self._init, self._step = eqx.filter_jit(init), eqx.filter_jit(step)

    def solve(self, y0, args=None, on_step: Callable[[int, float], None] | None = None) -> Solution:
        """From ``y0`` until optimistix's Cauchy test passes, a non-finite iterate, or max_steps."""
        y = jnp.asarray(y0)
        state, terminate, result, _ = self._init(y, args)
        n = 0
        while n < self.max_steps and not bool(terminate) and bool(result == self._successful):
            y, state, terminate, result, cost = self._step(y, state, args)
            n += 1
            if on_step is not None:
                on_step(n, float(cost))
        ok = bool(terminate) and bool(result == self._successful)
        return Solution(value=y, num_steps=n, successful=ok)
