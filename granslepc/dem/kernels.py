"""Compiled (numba) kernels of the DEM: contact forces, velocity Verlet, FIRE.

Contact law of a pair (i, j), all SI (PHYSICS.md section 2):

- branch vector d = x_j + s L - x_i, r = |d|, n = d / r (from i to j),
  overlap delta = R_i + R_j - r, 1/R* = 1/R_i + 1/R_j, a = sqrt(R* delta);
- Hertz normal force on j: F_n = (4/3) E* sqrt(R*) delta^{3/2}, tangent
  stiffness dF_n/d delta = 2 E* a;
- Mindlin tangential spring, incremental: the stored force (on j) is rotated
  with the contact (the minimal rotation taking the old normal to the new one,
  then the twist about n by the mean spin of the pair), then
  F_t <- F_t - k_t Du_t with k_t = 8 G* a and Du_t the tangential relative
  displacement of the contact points,
  Du_t = P (Du_j - Du_i) + n x (l_i Dtheta_i + l_j Dtheta_j), lever arms
  l = R - delta/2 (so a rigid rotation of the pair makes no slip); Coulomb cap
  |F_t| <= mu F_n (the excess is dissipated);
- dashpots on the relative velocity of the contact points, normal c_n and
  tangential c_t: constant coefficients (``damp_mode == 0``) or
  c = xi * (tangent stiffness of the contact) (``damp_mode == 1``); with
  mu = 0 (frictionless, the linear model's "slip") there is no tangential
  dashpot either;
- torques: tau_i = -l_i n x F_j, tau_j = -l_j n x F_j (F_j the force on j).

Energies: elastic (8/15) E* sqrt(R*) delta^{5/2} + |F_t|^2 / (2 k_t) per
contact; dashpot power c_n v_n^2 + c_t |v_t|^2. The incremental spring with
k_t varying as sqrt(delta) is not exactly conservative: with small vibrations
about a loaded state (the linear regime) the energy error is higher order in
dt, but a contact that opens with a loaded stick spring releases its stored
|F_t|^2/(2 k_t) unaccounted. The stored force is not rescaled on unloading
(as LAMMPS's mindlin_rescale does): that ratchet would dissipate energy in
the small-amplitude vibrations that the linear model describes without loss.
"""

from __future__ import annotations

import math

import numba as nb

from .._numba import ensure_cache

ensure_cache(__file__)  # a writable numba cache for the cache=True kernels below

__all__ = ["contact_forces", "normal_forces", "advance", "advance_implicit", "fire"]

# indices into the ``stats`` output array of contact_forces
ELASTIC, POWER, SLIP, NCONTACT = 0, 1, 2, 3


@nb.njit(cache=True, error_model="numpy",
         fastmath={"nsz", "arcp", "contract", "afn", "reassoc"})  # no nnan/ninf: mu may be inf
def contact_forces(x, du, dth, v, w, radii, pi, pj, ps, box, ft, fn_out, delta_out,
                   estar, gstar, mu, damp_mode, cn0, ct0, F, T, Fd, Td, stats):
    """Forces and torques of all pairs after the increments (du, dth); updates ``ft``.

    Parameters are arrays of shape (n, 3) (x, du, dth, v, w, F, T) or per pair
    (pi, pj, ps (n_pairs, 3), ft (n_pairs, 3), fn_out, delta_out). ``F`` and ``T``
    are overwritten with the contact forces and torques, ``Fd`` and ``Td`` with
    their dashpot parts (when there are dashpots); ``stats`` (4,) receives
    elastic energy [J], dashpot power [W], slip dissipation [J] and contact count.
    """
    n = x.shape[0]
    damped = cn0 != 0.0 or ct0 != 0.0
    for i in range(n):
        for a in range(3):
            F[i, a] = 0.0
            T[i, a] = 0.0
    if damped:
        for i in range(n):
            for a in range(3):
                Fd[i, a] = 0.0
                Td[i, a] = 0.0
    elastic = 0.0
    power = 0.0
    slip = 0.0
    ncont = 0
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        d0 = x[j, 0] + ps[k, 0] * box[0] - x[i, 0]
        d1 = x[j, 1] + ps[k, 1] * box[1] - x[i, 1]
        d2 = x[j, 2] + ps[k, 2] * box[2] - x[i, 2]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        rsum = radii[i] + radii[j]
        if r >= rsum:
            ft[k, 0] = 0.0
            ft[k, 1] = 0.0
            ft[k, 2] = 0.0
            fn_out[k] = 0.0
            delta_out[k] = rsum - r
            continue
        ncont += 1
        delta = rsum - r
        n0 = d0 / r
        n1 = d1 / r
        n2 = d2 / r
        rstar = radii[i] * radii[j] / rsum
        ac = math.sqrt(rstar * delta)
        fn = 4.0 / 3.0 * estar * ac * delta
        kn = 2.0 * estar * ac
        kt = 8.0 * gstar * ac
        li = radii[i] - 0.5 * delta
        lj = radii[j] - 0.5 * delta
        # relative displacement of the centres during the increment
        e0 = du[j, 0] - du[i, 0]
        e1 = du[j, 1] - du[i, 1]
        e2 = du[j, 2] - du[i, 2]
        t0 = ft[k, 0]
        t1 = ft[k, 1]
        t2 = ft[k, 2]
        if t0 != 0.0 or t1 != 0.0 or t2 != 0.0:
            # old normal, from the separation before the increment
            o0 = d0 - e0
            o1 = d1 - e1
            o2 = d2 - e2
            ro = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
            o0 /= ro
            o1 /= ro
            o2 /= ro
            # minimal rotation o -> n (Rodrigues with k = o x n, c = o . n)
            k0 = o1 * n2 - o2 * n1
            k1 = o2 * n0 - o0 * n2
            k2 = o0 * n1 - o1 * n0
            c = o0 * n0 + o1 * n1 + o2 * n2
            kx0 = k1 * t2 - k2 * t1
            kx1 = k2 * t0 - k0 * t2
            kx2 = k0 * t1 - k1 * t0
            kkx0 = k1 * kx2 - k2 * kx1
            kkx1 = k2 * kx0 - k0 * kx2
            kkx2 = k0 * kx1 - k1 * kx0
            f = 1.0 / (1.0 + c)
            t0 = t0 + kx0 + kkx0 * f
            t1 = t1 + kx1 + kkx1 * f
            t2 = t2 + kx2 + kkx2 * f
            # twist about n by the mean spin of the pair
            phi = 0.5 * ((dth[i, 0] + dth[j, 0]) * n0 + (dth[i, 1] + dth[j, 1]) * n1
                         + (dth[i, 2] + dth[j, 2]) * n2)
            if phi != 0.0:
                if abs(phi) < 1e-3:
                    # Taylor series, exact to double precision here (next terms < 1e-19)
                    p2 = phi * phi
                    cp = 1.0 - 0.5 * p2 * (1.0 - p2 / 12.0)
                    sp = phi * (1.0 - p2 / 6.0 * (1.0 - 0.05 * p2))
                else:
                    cp = math.cos(phi)
                    sp = math.sin(phi)
                q0 = n1 * t2 - n2 * t1
                q1 = n2 * t0 - n0 * t2
                q2 = n0 * t1 - n1 * t0
                t0 = t0 * cp + q0 * sp
                t1 = t1 * cp + q1 * sp
                t2 = t2 * cp + q2 * sp
            tn = t0 * n0 + t1 * n1 + t2 * n2
            t0 -= tn * n0
            t1 -= tn * n1
            t2 -= tn * n2
        # tangential relative displacement of the contact points
        en = e0 * n0 + e1 * n1 + e2 * n2
        a0 = li * dth[i, 0] + lj * dth[j, 0]
        a1 = li * dth[i, 1] + lj * dth[j, 1]
        a2 = li * dth[i, 2] + lj * dth[j, 2]
        u0 = e0 - en * n0 + (n1 * a2 - n2 * a1)
        u1 = e1 - en * n1 + (n2 * a0 - n0 * a2)
        u2 = e2 - en * n2 + (n0 * a1 - n1 * a0)
        t0 -= kt * u0
        t1 -= kt * u1
        t2 -= kt * u2
        if mu == 0.0:
            t0 = 0.0
            t1 = 0.0
            t2 = 0.0
        elif mu < math.inf:
            tm2 = t0 * t0 + t1 * t1 + t2 * t2
            cap = mu * fn
            if tm2 > cap * cap:
                slip += (tm2 - cap * cap) / (2.0 * kt)
                s = cap / math.sqrt(tm2)
                t0 *= s
                t1 *= s
                t2 *= s
        ft[k, 0] = t0
        ft[k, 1] = t1
        ft[k, 2] = t2
        fn_out[k] = fn
        delta_out[k] = delta
        elastic += 0.4 * fn * delta
        if kt > 0.0:
            elastic += (t0 * t0 + t1 * t1 + t2 * t2) / (2.0 * kt)
        # dashpots on the relative velocity of the contact points
        if damp_mode == 1:
            cn = cn0 * kn
            ct = ct0 * kt
        else:
            cn = cn0
            ct = ct0
        if mu == 0.0:
            ct = 0.0  # frictionless: no tangential force of any kind
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        fdn = 0.0
        if cn != 0.0 or ct != 0.0:
            b0 = li * w[i, 0] + lj * w[j, 0]
            b1 = li * w[i, 1] + lj * w[j, 1]
            b2 = li * w[i, 2] + lj * w[j, 2]
            v0 = v[j, 0] - v[i, 0] + (n1 * b2 - n2 * b1)
            v1 = v[j, 1] - v[i, 1] + (n2 * b0 - n0 * b2)
            v2 = v[j, 2] - v[i, 2] + (n0 * b1 - n1 * b0)
            vn = v0 * n0 + v1 * n1 + v2 * n2
            v0 -= vn * n0
            v1 -= vn * n1
            v2 -= vn * n2
            fdn = -cn * vn
            g0 = -ct * v0
            g1 = -ct * v1
            g2 = -ct * v2
            power += cn * vn * vn + ct * (v0 * v0 + v1 * v1 + v2 * v2)
            p0 = fdn * n0 + g0
            p1 = fdn * n1 + g1
            p2 = fdn * n2 + g2
            Fd[j, 0] += p0
            Fd[j, 1] += p1
            Fd[j, 2] += p2
            Fd[i, 0] -= p0
            Fd[i, 1] -= p1
            Fd[i, 2] -= p2
            m0 = n1 * g2 - n2 * g1
            m1 = n2 * g0 - n0 * g2
            m2 = n0 * g1 - n1 * g0
            Td[i, 0] -= li * m0
            Td[i, 1] -= li * m1
            Td[i, 2] -= li * m2
            Td[j, 0] -= lj * m0
            Td[j, 1] -= lj * m1
            Td[j, 2] -= lj * m2
        # total tangential force on j, then the force on j
        h0 = t0 + g0
        h1 = t1 + g1
        h2 = t2 + g2
        fnt = fn + fdn
        f0 = fnt * n0 + h0
        f1 = fnt * n1 + h1
        f2 = fnt * n2 + h2
        F[j, 0] += f0
        F[j, 1] += f1
        F[j, 2] += f2
        F[i, 0] -= f0
        F[i, 1] -= f1
        F[i, 2] -= f2
        # n x h
        m0 = n1 * h2 - n2 * h1
        m1 = n2 * h0 - n0 * h2
        m2 = n0 * h1 - n1 * h0
        T[i, 0] -= li * m0
        T[i, 1] -= li * m1
        T[i, 2] -= li * m2
        T[j, 0] -= lj * m0
        T[j, 1] -= lj * m1
        T[j, 2] -= lj * m2
    stats[ELASTIC] = elastic
    stats[POWER] = power
    stats[SLIP] = slip
    stats[NCONTACT] = ncont


@nb.njit(cache=True)
def _left_skin(x, x_build, h2):
    """True when some grain moved more than sqrt(h2) since the last neighbour-list build."""
    for i in range(x.shape[0]):
        e0 = x[i, 0] - x_build[i, 0]
        e1 = x[i, 1] - x_build[i, 1]
        e2 = x[i, 2] - x_build[i, 2]
        if e0 * e0 + e1 * e1 + e2 * e2 > h2:
            return True
    return False


@nb.njit(cache=True, error_model="numpy")
def advance(nsteps, dt, x, v, w, F, T, x_build, half_skin, inv_m, inv_I, mobile, masses,
            gravity, wall_du, wall_v, wall_ref, wall_targets, rigid, radii, pi, pj, ps, box, ft,
            fn_out, delta_out, estar, gstar, mu, damp_mode, cn0, ct0, du, dth, vp, wp, Fd, Td,
            stats, energy):
    """Velocity-Verlet steps; stops early when a grain moved more than the half skin.

    ``F``/``T`` hold the total forces/torques of the current state on entry and
    on exit. Fixed grains move by ``wall_du`` per step with velocity ``wall_v``,
    or, if ``rigid``, to ``wall_ref + wall_targets[k + 1]`` at step k (all walls
    together; ``wall_targets`` (nsteps + 2, 3) holds the wall displacement at the
    times t, t + dt, ..., t + (nsteps + 1) dt) with the central-difference
    velocity; they do not rotate. The dashpots act on the velocities at the end
    of the step, predicted as v(t) + dt a(t) (``vp``, ``wp``) so that the
    damping force is second-order accurate (the half-step velocity would put it
    dt/2 late, a first-order phase error of the damped response).
    ``energy[0]`` accumulates the dissipated energy: Coulomb slip, and the work
    of the dashpot forces of step k over the displacement they drive,
    x_{k+1/2} -> x_{k+3/2}, i.e. -dt sum_i (Fd_i . v_i + Td_i . w_i) with the
    full-step velocities (second order in dt), over mobile and moving fixed
    grains alike. ``energy[1]`` accumulates the work done on the grains by the
    moving fixed grains, -sum (F(t) + F(t + dt)) / 2 . du over their steps
    (trapezoidal, second order). Returns the number of steps done.
    """
    n = x.shape[0]
    hdt = 0.5 * dt
    h2 = half_skin * half_skin
    done = 0
    for step in range(nsteps):
        for i in range(n):
            if mobile[i]:
                for a in range(3):
                    ha = hdt * F[i, a] * inv_m[i]
                    hb = hdt * T[i, a] * inv_I[i]
                    v[i, a] += ha
                    w[i, a] += hb
                    vp[i, a] = v[i, a] + ha
                    wp[i, a] = w[i, a] + hb
                    du[i, a] = v[i, a] * dt
                    dth[i, a] = w[i, a] * dt
                    x[i, a] += du[i, a]
            elif rigid:
                for a in range(3):
                    xn = wall_ref[i, a] + wall_targets[step + 1, a]
                    du[i, a] = xn - x[i, a]
                    energy[1] -= 0.5 * F[i, a] * du[i, a]  # trapezoid: force at the start
                    dth[i, a] = 0.0
                    v[i, a] = (wall_targets[step + 2, a] - wall_targets[step, a]) / (2.0 * dt)
                    vp[i, a] = v[i, a]
                    w[i, a] = 0.0
                    wp[i, a] = 0.0
                    x[i, a] = xn
            else:
                for a in range(3):
                    du[i, a] = wall_du[i, a]
                    energy[1] -= 0.5 * F[i, a] * du[i, a]  # trapezoid: force at the start
                    dth[i, a] = 0.0
                    v[i, a] = wall_v[i, a]
                    vp[i, a] = wall_v[i, a]
                    w[i, a] = 0.0
                    wp[i, a] = 0.0
                    x[i, a] += du[i, a]
        contact_forces(x, du, dth, vp, wp, radii, pi, pj, ps, box, ft, fn_out, delta_out,
                       estar, gstar, mu, damp_mode, cn0, ct0, F, T, Fd, Td, stats)
        energy[0] += stats[SLIP]
        damped = cn0 != 0.0 or ct0 != 0.0
        for i in range(n):
            if mobile[i]:
                for a in range(3):
                    F[i, a] += masses[i] * gravity[a]
                    v[i, a] += hdt * F[i, a] * inv_m[i]
                    w[i, a] += hdt * T[i, a] * inv_I[i]
                if damped:
                    for a in range(3):
                        energy[0] -= dt * (Fd[i, a] * v[i, a] + Td[i, a] * w[i, a])
            else:
                # work of the walls on the grains: minus the work of the grains on the walls,
                # trapezoidal in the force (second order), and the dashpots' power on the
                # moving walls, part of what the dashpots dissipate (walls do not spin)
                for a in range(3):
                    energy[1] -= 0.5 * F[i, a] * du[i, a]
                if damped:
                    for a in range(3):
                        energy[0] -= dt * Fd[i, a] * v[i, a]
        done += 1
        if _left_skin(x, x_build, h2):
            break
    return done


@nb.njit(cache=True)
def _scaled_inverse_masses(radii, pi, pj, delta, estar, k_floor, mass_factor, inv_m):
    """inv_m_i = 1 / (mass_factor max(sum_c 2 E* a_c, k_floor)) (FIRE masses, dt ~ 1)."""
    for i in range(inv_m.shape[0]):
        inv_m[i] = 0.0
    for k in range(pi.shape[0]):
        if delta[k] > 0.0:
            i = pi[k]
            j = pj[k]
            kn = 2.0 * estar * math.sqrt(radii[i] * radii[j] / (radii[i] + radii[j]) * delta[k])
            inv_m[i] += kn
            inv_m[j] += kn
    for i in range(inv_m.shape[0]):
        inv_m[i] = 1.0 / (mass_factor * max(inv_m[i], k_floor))


@nb.njit(cache=True)
def fire(nmax, x, v, F, x_build, half_skin, inv_m, k_floor, mass_factor, max_move, mobile,
         masses, gravity,
         fscale_inv, tol, radii, pi, pj, ps, box, ft, fn_out, delta_out, estar, state, du, dth,
         zero, stats):
    """FIRE energy minimisation of frictionless Hertz grains (translations only).

    FIRE (Bitzek et al., PRL 97, 170201 (2006)) with the backtracking of
    FIRE 2.0 (Guenole et al., Comput. Mater. Sci. 175, 109584 (2020)).
    ``state`` = [dt, alpha, n_positive, dt_max, n_resets]. The masses are
    scaled to the local stiffness, 1/inv_m_i = mass_factor max(sum_c k_n,c,
    k_floor) with time in units where the stable step is ~1, recomputed every
    step; no grain
    moves more than ``max_move`` per step; the FIRE mixing uses mass-weighted
    norms (FIRE in the coordinates sqrt(m) x). Stops when
    max_i |F_i| * fscale_inv[i] < tol over mobile grains (returns +steps), when
    a grain left its skin (returns -steps) or after nmax steps (returns nmax).
    """
    n = x.shape[0]
    h2 = half_skin * half_skin
    _scaled_inverse_masses(radii, pi, pj, delta_out, estar, k_floor, mass_factor, inv_m)
    dt = state[0]
    alpha = state[1]
    npos = state[2]
    dt_max = state[3]
    for step in range(1, nmax + 1):
        pw = 0.0
        vv = 0.0
        ff = 0.0
        # mass-weighted norms: FIRE in the coordinates sqrt(m) x
        for i in range(n):
            if mobile[i]:
                for a in range(3):
                    pw += F[i, a] * v[i, a]
                    vv += v[i, a] * v[i, a] / inv_m[i]
                    ff += F[i, a] * F[i, a] * inv_m[i]
        if pw > 0.0:
            scale = alpha * math.sqrt(vv / ff) if ff > 0.0 else 0.0
            for i in range(n):
                if mobile[i]:
                    for a in range(3):
                        v[i, a] = (1.0 - alpha) * v[i, a] + scale * F[i, a] * inv_m[i]
            npos += 1
            if npos > 5:
                dt = min(dt * 1.1, dt_max)
                alpha *= 0.99
        else:
            npos = 0
            state[4] += 1.0
            dt *= 0.5
            alpha = 0.1
            for i in range(n):
                if mobile[i]:
                    for a in range(3):
                        x[i, a] -= 0.5 * dt * v[i, a]
                        v[i, a] = 0.0
        for i in range(n):
            if mobile[i]:
                s2 = 0.0
                for a in range(3):
                    v[i, a] += dt * F[i, a] * inv_m[i]
                    s2 += v[i, a] * v[i, a]
                move = dt * math.sqrt(s2)
                if move > max_move:
                    for a in range(3):
                        v[i, a] *= max_move / move
                for a in range(3):
                    du[i, a] = dt * v[i, a]
                    x[i, a] += du[i, a]
        contact_forces(x, du, dth, zero, zero, radii, pi, pj, ps, box, ft, fn_out, delta_out,
                       estar, 0.0, 0.0, 0, 0.0, 0.0, F, zero, zero, zero, stats)
        _scaled_inverse_masses(radii, pi, pj, delta_out, estar, k_floor, mass_factor, inv_m)
        worst = 0.0
        for i in range(n):
            if mobile[i]:
                s = 0.0
                for a in range(3):
                    F[i, a] += masses[i] * gravity[a]
                    s += F[i, a] * F[i, a]
                s = math.sqrt(s) * fscale_inv[i]
                if s > worst:
                    worst = s
        state[0] = dt
        state[1] = alpha
        state[2] = npos
        if worst < tol:
            return step
        for i in range(n):
            e0 = x[i, 0] - x_build[i, 0]
            e1 = x[i, 1] - x_build[i, 1]
            e2 = x[i, 2] - x_build[i, 2]
            if e0 * e0 + e1 * e1 + e2 * e2 > h2:
                return -step
    return nmax


@nb.njit(cache=True)
def normal_forces(x, radii, pi, pj, ps, box, fn_out, delta_out, estar, F, stats):
    """Frictionless Hertz forces of all pairs (no tangential history, no torques).

    The frictionless ("slip") counterpart of :func:`contact_forces` without
    dashpots: ``F`` is overwritten with the normal contact forces, ``stats``
    receives the elastic energy and the contact count (power and slip zero).
    """
    n = x.shape[0]
    for i in range(n):
        F[i, 0] = 0.0
        F[i, 1] = 0.0
        F[i, 2] = 0.0
    elastic = 0.0
    ncont = 0
    for k in range(pi.shape[0]):
        i = pi[k]
        j = pj[k]
        d0 = x[j, 0] + ps[k, 0] * box[0] - x[i, 0]
        d1 = x[j, 1] + ps[k, 1] * box[1] - x[i, 1]
        d2 = x[j, 2] + ps[k, 2] * box[2] - x[i, 2]
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        rsum = radii[i] + radii[j]
        if r2 >= rsum * rsum:
            fn_out[k] = 0.0
            delta_out[k] = rsum - math.sqrt(r2)
            continue
        r = math.sqrt(r2)
        ncont += 1
        delta = rsum - r
        rstar = radii[i] * radii[j] / rsum
        fn = 4.0 / 3.0 * estar * math.sqrt(rstar * delta) * delta
        fn_out[k] = fn
        delta_out[k] = delta
        elastic += 0.4 * fn * delta
        s = fn / r
        F[j, 0] += s * d0
        F[j, 1] += s * d1
        F[j, 2] += s * d2
        F[i, 0] -= s * d0
        F[i, 1] -= s * d1
        F[i, 2] -= s * d2
    stats[ELASTIC] = elastic
    stats[POWER] = 0.0
    stats[SLIP] = 0.0
    stats[NCONTACT] = ncont


@nb.njit(cache=True)
def _lu_solve(Lp, Li, Lx, Up, Ui, Ux, Ud, perm_r, perm_c, b, y, out):
    """Solve A out = b with SuperLU's Pr A Pc = L U (CSC factors, L unit lower, Ud = diag U)."""
    n = b.shape[0]
    for i in range(n):
        y[perm_r[i]] = b[i]
    for c in range(n):  # forward: L unit lower triangular, diagonal stored first
        yc = y[c]
        if yc != 0.0:
            for q in range(Lp[c], Lp[c + 1]):
                r = Li[q]
                if r > c:
                    y[r] -= Lx[q] * yc
    for c in range(n - 1, -1, -1):  # backward: U upper triangular
        yc = y[c] / Ud[c]
        y[c] = yc
        if yc != 0.0:
            for q in range(Up[c], Up[c + 1]):
                r = Ui[q]
                if r < c:
                    y[r] -= Ux[q] * yc
    for i in range(n):
        out[i] = y[perm_c[i]]


@nb.njit(cache=True)
def advance_implicit(nsteps, dt, x, v, w, F, T, x_build, half_skin, inv_m, inv_I, mobile,
                     masses, inertia, gravity, wall_ref, wall_targets, radii, pi, pj, ps, box,
                     ft, fn_out, delta_out, estar, gstar, mu, rot, du, dth, Fd, Td, stats,
                     energy, mdofs, Lp, Li, Lx, Up, Ui, Ux, Ud, perm_r, perm_c, Bp, Bi, Bx, bw,
                     rhs, ybuf, sol, fdbuf, state, closed0, opened, slipped, trace):
    """Steps of velocity Verlet with the linear dashpots treated implicitly.

    The scheme (Newmark beta = 0, gamma = 1/2 with the damping force at the
    new velocity, i.e. central differences with averaged-velocity damping),
    second order, stable for omega_max dt < 2 whatever the damping:

        v_half = v_n + dt/2 a_n,   x_{n+1} = x_n + dt v_half,
        (M + dt/2 B_mm) v_{n+1} = M v_half + dt/2 (F_s(x_{n+1}) + m g - B_mw v_w(t_{n+1})),
        M a_{n+1} = F_s(x_{n+1}) + m g - B_mm v_{n+1} - B_mw v_w(t_{n+1}).

    F_s are the DEM's spring forces (Hertz, and incremental Mindlin with the
    Coulomb cap when ``rot``; frictionless normal forces otherwise, with no
    tangential history and no rotations). B is the frozen dashpot matrix
    (generalized velocities v, and w when ``rot``, per grain; rows all dofs,
    ``Bp, Bi, Bx`` CSR with columns the mobile dofs ``mdofs``), ``bw`` (3,
    n_dofs) its columns summed over the wall dofs of each axis (the walls move
    rigidly). (M + dt/2 B_mm) is factored once (``Lp ... perm_c``, SuperLU).
    The walls go to ``wall_ref + wall_targets[k + 1]`` at step k with the
    central-difference velocity. F/T hold total forces (dashpots included) on
    entry and exit; fixed grains get the force of the grains on them.
    ``energy``: [dissipated, wall work]; ``state[0]`` the dashpot power of the
    last step (trapezoidal dissipated energy). ``opened[k]`` / ``slipped[k]``
    are set for pairs in contact at the start (``closed0``) whose overlap
    vanished, or whose tangential force reached the Coulomb cap. If
    ``trace`` has rows, ``trace[k]`` receives the total force on the fixed
    grains after step k. Returns the number of steps done (stops early when a
    grain left its half skin).
    """
    n = x.shape[0]
    bs = 6 if rot else 3
    hdt = 0.5 * dt
    h2 = half_skin * half_skin
    nm = mdofs.shape[0]
    done = 0
    for step in range(nsteps):
        vw0 = (wall_targets[step + 2, 0] - wall_targets[step, 0]) / (2.0 * dt)
        vw1 = (wall_targets[step + 2, 1] - wall_targets[step, 1]) / (2.0 * dt)
        vw2 = (wall_targets[step + 2, 2] - wall_targets[step, 2]) / (2.0 * dt)
        for i in range(n):
            if mobile[i]:
                for a in range(3):
                    v[i, a] += hdt * F[i, a] * inv_m[i]
                    du[i, a] = v[i, a] * dt
                    x[i, a] += du[i, a]
                if rot:
                    for a in range(3):
                        w[i, a] += hdt * T[i, a] * inv_I[i]
                        dth[i, a] = w[i, a] * dt
            else:
                for a in range(3):
                    xn = wall_ref[i, a] + wall_targets[step + 1, a]
                    du[i, a] = xn - x[i, a]
                    energy[1] -= 0.5 * F[i, a] * du[i, a]
                    x[i, a] = xn
                    dth[i, a] = 0.0
                    w[i, a] = 0.0
                v[i, 0] = vw0
                v[i, 1] = vw1
                v[i, 2] = vw2
        if rot:
            contact_forces(x, du, dth, v, w, radii, pi, pj, ps, box, ft, fn_out, delta_out,
                           estar, gstar, mu, 0, 0.0, 0.0, F, T, Fd, Td, stats)
            energy[0] += stats[SLIP]
        else:
            normal_forces(x, radii, pi, pj, ps, box, fn_out, delta_out, estar, F, stats)
        # right-hand side over the mobile dofs
        for q in range(nm):
            dof = mdofs[q]
            i = dof // bs
            c = dof % bs
            wall = vw0 * bw[0, dof] + vw1 * bw[1, dof] + vw2 * bw[2, dof]
            if c < 3:
                f = F[i, c] + masses[i] * gravity[c]
                rhs[q] = masses[i] * v[i, c] + hdt * (f - wall)
            else:
                rhs[q] = inertia[i] * w[i, c - 3] + hdt * (T[i, c - 3] - wall)
        _lu_solve(Lp, Li, Lx, Up, Ui, Ux, Ud, perm_r, perm_c, rhs, ybuf, sol)
        for q in range(nm):
            dof = mdofs[q]
            i = dof // bs
            c = dof % bs
            if c < 3:
                v[i, c] = sol[q]
            else:
                w[i, c - 3] = sol[q]
        # dashpot forces -B v on every dof (walls included), and their power
        nd = Bp.shape[0] - 1
        power = 0.0
        for r in range(nd):
            s = vw0 * bw[0, r] + vw1 * bw[1, r] + vw2 * bw[2, r]
            for q in range(Bp[r], Bp[r + 1]):
                s += Bx[q] * sol[Bi[q]]
            fdbuf[r] = -s
            i = r // bs
            c = r % bs
            if c < 3:
                power += s * v[i, c]
            else:
                power += s * w[i, c - 3]
        for i in range(n):
            for c in range(3):
                F[i, c] += fdbuf[i * bs + c]
            if rot:
                for c in range(3):
                    T[i, c] += fdbuf[i * bs + 3 + c]
            if mobile[i]:
                for c in range(3):
                    F[i, c] += masses[i] * gravity[c]
            else:
                for c in range(3):
                    energy[1] -= 0.5 * F[i, c] * du[i, c]
        energy[0] += hdt * (state[0] + power)
        state[0] = power
        if trace.shape[0] > step:
            t0 = 0.0
            t1 = 0.0
            t2 = 0.0
            for i in range(n):
                if not mobile[i]:
                    t0 += F[i, 0]
                    t1 += F[i, 1]
                    t2 += F[i, 2]
            trace[step, 0] = t0
            trace[step, 1] = t1
            trace[step, 2] = t2
        for k in range(pi.shape[0]):
            if closed0[k]:
                if delta_out[k] <= 0.0:
                    opened[k] = 1
                elif rot and mu < math.inf:
                    t2 = ft[k, 0] * ft[k, 0] + ft[k, 1] * ft[k, 1] + ft[k, 2] * ft[k, 2]
                    cap = mu * fn_out[k]
                    if t2 >= cap * cap * (1.0 - 1e-12):
                        slipped[k] = 1
        done += 1
        if _left_skin(x, x_build, h2):
            break
    return done
