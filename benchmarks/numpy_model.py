"""NumPy reference of the coupled balloon + cable RHS (benchmark baseline only).

What an engineer would write by hand, written well: vectorised over cable nodes and over a
leading batch axis (B scenarios), constants (mass matrix inverse, added masses, damping) taken
once from balloonjax's own ``dynamics.prepare``. Same equations as balloonjax.dynamics (eq 22-30,
docs/model.md §2-§9); the benchmark checks both give the same final tension to 1e-6.

Flat state per scenario (D = 6 + 4 (n-1)): x_O, y_O, theta, u, v, omega, node x (n-1),
node y (n-1), node vx (n-1), node vy (n-1).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from balloonjax.model import aero as A
from balloonjax.model import balloon as BL
from balloonjax.model import cable as C
from balloonjax.model import dynamics
from balloonjax.model.constants import G_M_S2


@dataclasses.dataclass
class Consts:
    n: int
    l_u: float
    m_node: float
    ea: float
    eta: float
    d: float
    cn: float
    cf: float
    rho: float
    s_ref: float
    vol: float
    rate_k: float  # k_q * S_e * a_t * L_ro (times 1/2 rho V omega)
    l_ro: float
    cl: np.ndarray
    cd: np.ndarray
    cm: np.ndarray
    m_ball: float
    m_top: float
    lift: float  # buoyant mass (rho_A - rho_b) V_b [kg]; force = -lift * g_body
    r_g: np.ndarray
    r_b: np.ndarray
    r_t: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    l1: float
    l2: float
    m_t: float
    cx: float
    cy: float
    max_: float
    may: float
    minv: np.ndarray
    semi_b: float
    smooth_ramp: bool  # C1 smoothstep ramp instead of the linear one (docs/model.md §10)


def consts(p) -> Consts:
    m = dynamics.prepare(p)
    b, c, a = p.balloon, p.cable, p.aero
    s_e, l_ro = (float(x) for x in A.tail_geometry(b))
    p1, p2, rt = np.asarray(b.r_p1_m, float), np.asarray(b.r_p2_m, float), np.asarray(b.r_t_m, float)
    return Consts(
        n=c.n_segments,
        l_u=float(C.unstretched_segment_m(c)),
        m_node=float(C.node_mass_kg(c)),
        ea=float(c.ea_n),
        eta=float(C.damping_n_s(c)),
        d=float(c.diameter_m),
        cn=float(a.cable_normal_cd),
        cf=float(a.cable_friction_cd),
        rho=float(b.rho_air_kg_m3),
        s_ref=float(b.ref_area_m2),
        vol=float(b.volume_m3),
        rate_k=float(a.rate_factor) * s_e * float(a.tail_lift_slope_rad) * l_ro,
        l_ro=l_ro,
        cl=float(a.cl_scale) * np.asarray(a.cl, float),
        cd=float(a.cd_scale) * np.asarray(a.cd, float),
        cm=float(a.cm_scale) * np.asarray(a.cm, float),
        m_ball=float(b.mass_kg),
        m_top=float(m.mass.m_top_kg),
        lift=float((b.rho_air_kg_m3 - b.rho_gas_kg_m3) * b.volume_m3),
        r_g=np.asarray(b.r_g_m, float),
        r_b=np.asarray(b.r_b_m, float),
        r_t=rt,
        p1=p1,
        p2=p2,
        l1=float(np.linalg.norm(p1 - rt)),
        l2=float(np.linalg.norm(p2 - rt)),
        m_t=float(m.mass.m_t_kg),
        cx=float(m.mass.first_moment_kg_m[0]),
        cy=float(m.mass.first_moment_kg_m[1]),
        max_=float(m.mass.added_kg[0]),
        may=float(m.mass.added_kg[1]),
        minv=np.asarray(m.mass.mass_matrix_inv),
        semi_b=float(A.semi_axes_m(b)[1]),
        smooth_ramp=bool(p.wind.smooth_ramp),
    )


def flatten_state(y: dynamics.State) -> np.ndarray:
    return np.concatenate(
        [
            np.asarray(y.pos_m),
            [float(y.pitch_rad)],
            np.asarray(y.vel_body_m_s),
            [float(y.rate_rad_s)],
            np.asarray(y.node_pos_m).ravel(),
            np.asarray(y.node_vel_m_s).ravel(),
        ]
    )


def _poly(c, x):
    acc = np.zeros_like(x)
    for k in range(len(c) - 1, -1, -1):
        acc = acc * x + c[k]
    return acc


def wind(t, speed, vert, start, ramp, smooth=False):
    """Ramp, linear or C1 smoothstep (docs/model.md §10): returns (wx, wy, awx, awy), each (B,)."""
    s = np.clip((t - start) / ramp, 0.0, 1.0)
    inside = (t >= start) & (t < start + ramp)
    if smooth:
        r, dr = s * s * (3.0 - 2.0 * s), np.where(inside, 6.0 * s * (1.0 - s) / ramp, 0.0)
    else:
        r, dr = s, np.where(inside, 1.0 / ramp, 0.0)
    return -speed * r, vert * r, -speed * dr, vert * dr


def rhs(t: float, y: np.ndarray, k: Consts, w: tuple) -> np.ndarray:
    """dY/dt for a batch: y (B, D); w = (speed, vertical, start, ramp) arrays (B,)."""
    n1 = k.n - 1
    xo, yo, th, u, v, om = (y[:, i] for i in range(6))
    nx, ny = y[:, 6 : 6 + n1], y[:, 6 + n1 : 6 + 2 * n1]
    nvx, nvy = y[:, 6 + 2 * n1 : 6 + 3 * n1], y[:, 6 + 3 * n1 :]
    c, s = np.cos(th), np.sin(th)
    vox, voy = c * u - s * v, s * u + c * v
    lx = nx[:, -1] if n1 else np.zeros_like(xo)
    ly = ny[:, -1] if n1 else np.zeros_like(xo)
    lvx = nvx[:, -1] if n1 else np.zeros_like(xo)
    lvy = nvy[:, -1] if n1 else np.zeros_like(xo)
    # first free node in body axes and its body-frame rate
    dx, dy = lx - xo, ly - yo
    bx, by = c * dx + s * dy, -s * dx + c * dy
    dvx, dvy = lvx - vox, lvy - voy
    bdx = c * dvx + s * dvy + om * by
    bdy = -s * dvx + c * dvy - om * bx
    # knot position (pivot switching, docs/model.md §7) and its rate
    tkx, tky = k.r_t[0] - bx, k.r_t[1] - by
    u1, u2 = k.p1 - k.r_t, k.p2 - k.r_t
    below1 = (u1[0] * tky - u1[1] * tkx) < 0
    above2 = (tkx * u2[1] - tky * u2[0]) < 0

    def branch(p, length):
        ex, ey = bx - p[0], by - p[1]
        r = np.sqrt(ex * ex + ey * ey)
        kx, ky = p[0] + length * ex / r, p[1] + length * ey / r
        # d/dt of p + l e/|e|: l (I - e e^T / |e|^2) e_dot / |e|
        dot = (ex * bdx + ey * bdy) / (r * r)
        return kx, ky, length * (bdx - ex * dot) / r, length * (bdy - ey * dot) / r

    k1x, k1y, k1dx, k1dy = branch(k.p1, k.l1)
    k2x, k2y, k2dx, k2dy = branch(k.p2, k.l2)
    kx = np.where(below1, k1x, np.where(above2, k2x, k.r_t[0]))
    ky = np.where(below1, k1y, np.where(above2, k2y, k.r_t[1]))
    kdx = np.where(below1, k1dx, np.where(above2, k2dx, 0.0))
    kdy = np.where(below1, k1dy, np.where(above2, k2dy, 0.0))
    xkx, xky = xo + c * kx - s * ky, yo + s * kx + c * ky
    bvx, bvy = u - om * ky + kdx, v + om * kx + kdy
    vkx, vky = c * bvx - s * bvy, s * bvx + c * bvy
    # cable
    z = np.zeros((y.shape[0], 1))
    px = np.concatenate([z, nx, xkx[:, None]], 1)
    py = np.concatenate([z, ny, xky[:, None]], 1)
    pvx = np.concatenate([z, nvx, vkx[:, None]], 1)
    pvy = np.concatenate([z, nvy, vky[:, None]], 1)
    sx, sy = np.diff(px, axis=1), np.diff(py, axis=1)
    l2 = sx * sx + sy * sy
    ln = np.sqrt(l2)
    ex, ey = sx / ln, sy / ln
    strain = (ln - k.l_u) / k.l_u
    srate = (ex * np.diff(pvx, axis=1) + ey * np.diff(pvy, axis=1)) / k.l_u
    ten = np.where(strain > 0, np.maximum(k.ea * strain + k.eta * srate, 0.0), 0.0)
    wx, wy, awx, awy = wind(t, *w, smooth=k.smooth_ramp)
    rvx = 0.5 * (pvx[:, 1:] + pvx[:, :-1]) - wx[:, None]
    rvy = 0.5 * (pvy[:, 1:] + pvy[:, :-1]) - wy[:, None]
    cr = ex * rvy - ey * rvx  # V_n = cr (-e_y, e_x), |V_n| = |cr| (2-D)
    kk = -0.5 * k.rho * k.d * ln
    kn = kk * k.cn * np.abs(cr) * cr
    kf = kk * k.cf * np.sqrt(rvx * rvx + rvy * rvy + 1e-16)
    fx = kf * rvx - kn * ey
    fy = kf * rvy + kn * ex
    tx, ty = ten * ex, ten * ey
    ax = (tx[:, 1:] - tx[:, :-1] + 0.5 * (fx[:, 1:] + fx[:, :-1])) / k.m_node
    ay = (ty[:, 1:] - ty[:, :-1] + 0.5 * (fy[:, 1:] + fy[:, :-1])) / k.m_node - G_M_S2
    fcx = -ten[:, -1] * ex[:, -1] + 0.5 * fx[:, -1]
    fcy = -ten[:, -1] * ey[:, -1] + 0.5 * fy[:, -1]
    # balloon (docs/model.md §2)
    wbx, wby = c * wx + s * wy, -s * wx + c * wy
    abx, aby = c * awx + s * awy, -s * awx + c * awy
    ua, va = u - wbx, v - wby
    v2 = ua * ua + va * va
    still = v2 < 1e-24
    speed = np.where(still, 0.0, np.sqrt(np.where(still, 1.0, v2)))
    alpha = np.degrees(np.arctan2(np.where(still, 0.0, -va), np.where(still, 1.0, ua)))
    q = 0.5 * k.rho * speed * speed
    rate = 0.5 * k.rho * speed * k.rate_k * om
    fax = _poly(k.cd, alpha) * q * k.s_ref
    fay = _poly(k.cl, alpha) * q * k.s_ref + rate
    ma = _poly(k.cm, alpha) * q * k.vol - rate * k.l_ro
    gx, gy = -G_M_S2 * s, -G_M_S2 * c  # body components of g
    fbx = (k.m_ball + k.m_top) * gx - k.lift * gx + fax + (c * fcx + s * fcy)
    fby = (k.m_ball + k.m_top) * gy - k.lift * gy + fay + (-s * fcx + c * fcy)
    fcbx, fcby = c * fcx + s * fcy, -s * fcx + c * fcy

    def cr(r, fx_, fy_):
        return r[0] * fy_ - r[1] * fx_

    mo = (
        cr(k.r_g, k.m_ball * gx, k.m_ball * gy)
        + cr(k.r_t, k.m_top * gx, k.m_top * gy)
        + cr(k.r_b, -k.lift * gx, -k.lift * gy)
        + ma
        + kx * fcby
        - ky * fcbx
    )
    r0 = fbx + k.m_t * om * v + om * om * k.cx + k.may * om * va + k.max_ * (om * wby + abx)
    r1 = fby - k.m_t * om * u + om * om * k.cy - k.max_ * om * ua + k.may * (-om * wbx + aby)
    r2 = mo - k.cx * om * u - k.cy * om * v
    mi = k.minv
    du = mi[0, 0] * r0 + mi[0, 1] * r1 + mi[0, 2] * r2
    dv = mi[1, 0] * r0 + mi[1, 1] * r1 + mi[1, 2] * r2
    dom = mi[2, 0] * r0 + mi[2, 1] * r1 + mi[2, 2] * r2
    head = np.stack([vox, voy, om, du, dv, dom], 1)
    return np.concatenate([head, nvx, nvy, ax, ay], 1), ten[:, -1]


def rk4(y: np.ndarray, k: Consts, w: tuple, dt: float, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Classic RK4 (eq 32), time k dt; returns (final state, main-node tension at the final state)."""
    for j in range(n_steps):
        t = j * dt
        k1, _ = rhs(t, y, k, w)
        k2, _ = rhs(t + 0.5 * dt, y + 0.5 * dt * k1, k, w)
        k3, _ = rhs(t + 0.5 * dt, y + 0.5 * dt * k2, k, w)
        k4, _ = rhs(t + dt, y + dt * k3, k, w)
        y = y + (dt / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return y, rhs(n_steps * dt, y, k, w)[1]


__all__ = ["consts", "flatten_state", "rhs", "rk4", "BL"]
