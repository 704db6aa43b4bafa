"""Driver models of the simulator: IDM car following and MOBIL lane changes.

Pure, vectorised numpy functions: every argument is a scalar or an array that
broadcasts against the others (one element per vehicle), SI units (m, m/s, m/s^2).

**IDM**, the Intelligent Driver Model (M. Treiber, A. Hennecke, D. Helbing,
"Congested traffic states in empirical observations and microscopic
simulations", Phys. Rev. E 62 (2000) 1805-1824)::

    a_IDM = a_max * [1 - (v / v0)^delta - (s*(v, dv) / s)^2]
    s*(v, dv) = s0 + max(0, v*T + v*dv / (2*sqrt(a_max*b)))

with ``v`` the speed, ``s`` the bumper-to-bumper gap to the leader and ``dv`` the
approach rate ``v - v_leader``. Parameters: ``v0`` desired speed, ``T`` desired
time gap, ``a_max`` maximum acceleration, ``b`` comfortable deceleration, ``s0``
minimum (jam) gap, ``delta`` acceleration exponent (4). An infinite gap means a
free road: only the free-road term ``a_max * (1 - (v/v0)^delta)`` remains.

**MOBIL**, "Minimizing Overall Braking Induced by Lane changes" (A. Kesting,
M. Treiber, D. Helbing, "General lane-changing model MOBIL for car-following
models", Transportation Research Record 1999 (2007) 86-94). A driver ``c``
changes to a neighbouring lane when it is safe for the new follower ``n``::

    a~_n >= -b_safe

and the change is worth it, weighing the others' gains by the politeness ``p``::

    a~_c - a_c + p * [(a~_n - a_n) + (a~_o - a_o)] > a_thr + a_bias

with ``o`` the old follower, a tilde marking accelerations after the change,
``a_thr`` the threshold that stops lane hopping and ``a_bias`` a per-lane bias
(positive makes a lane less attractive, negative more: keep-right rules, or the
mandatory merge off an ending on-ramp lane).

>>> round(float(idm_acceleration(20.0, np.inf, 0.0, v0=40.0, T=1.5, a_max=1.0, b=2.0, s0=2.0)), 4)
0.9375
"""

from __future__ import annotations

import numpy as np

IDM_DELTA = 4.0  # Treiber et al. 2000 use delta = 4 throughout


def idm_desired_gap(v, dv, *, T, a_max, b, s0):
    """IDM's desired gap ``s*(v, dv)`` in metres (never below ``s0``)."""
    dynamic = v * T + v * dv / (2.0 * np.sqrt(a_max * b))
    return s0 + np.maximum(dynamic, 0.0)


def idm_acceleration(v, gap, dv, *, v0, T, a_max, b, s0, delta=IDM_DELTA):
    """IDM acceleration (m/s^2) for speed ``v``, gap ``gap`` and approach rate ``dv``.

    ``gap = inf`` is a free road. Gaps at or below zero are treated as a tiny
    positive gap, which yields the strong braking the model intends there.

    >>> # Free road: a_max * (1 - (v/v0)^4) = 1.5 * (1 - 0.5^4)
    >>> float(idm_acceleration(15.0, np.inf, 0.0, v0=30.0, T=1.0, a_max=1.5, b=2.0, s0=2.0))
    1.40625
    >>> # Standing at the jam gap behind a standing leader: s* = s0 = s, so it stays put
    >>> float(idm_acceleration(0.0, 2.0, 0.0, v0=30.0, T=1.0, a_max=1.5, b=2.0, s0=2.0))
    0.0
    """
    v = np.asarray(v, dtype=float)
    gap = np.maximum(np.asarray(gap, dtype=float), 1e-3)
    free = 1.0 - (v / v0) ** delta
    interaction = (idm_desired_gap(v, dv, T=T, a_max=a_max, b=b, s0=s0) / gap) ** 2
    return a_max * (free - interaction)


def mobil_incentive(acc_self, acc_self_new, acc_new_follower, acc_new_follower_new,
                    acc_old_follower, acc_old_follower_new, *, politeness):
    """MOBIL's incentive: own gain plus ``politeness`` times the followers' gains (m/s^2).

    Arguments are accelerations before and after (``*_new``) the change; pass 0
    for both of a follower that does not exist.

    >>> float(mobil_incentive(0.0, 1.0, 0.5, 0.1, -0.2, 0.3, politeness=0.5))
    1.05
    """
    others = (acc_new_follower_new - acc_new_follower) + (acc_old_follower_new - acc_old_follower)
    return (acc_self_new - acc_self) + politeness * others


def mobil_decision(acc_self, acc_self_new, acc_new_follower, acc_new_follower_new,
                   acc_old_follower, acc_old_follower_new, *, politeness, threshold,
                   b_safe, bias=0.0):
    """MOBIL lane-change decision: ``(change, incentive - threshold - bias)``.

    ``change`` is True where the safety criterion ``a~_n >= -b_safe`` and the
    incentive criterion both hold; the margin ranks candidate lanes.

    >>> ok, margin = mobil_decision(-1.0, 0.5, 0.2, -1.0, 0.0, 0.0,
    ...                             politeness=0.2, threshold=0.1, b_safe=4.0)
    >>> bool(ok), round(float(margin), 2)
    (True, 1.16)
    >>> ok, _ = mobil_decision(-1.0, 0.5, 0.2, -5.0, 0.0, 0.0,
    ...                        politeness=0.0, threshold=0.1, b_safe=4.0)
    >>> bool(ok)  # the new follower would have to brake at 5 m/s^2 > b_safe
    False
    """
    incentive = mobil_incentive(acc_self, acc_self_new, acc_new_follower, acc_new_follower_new,
                                acc_old_follower, acc_old_follower_new, politeness=politeness)
    margin = incentive - threshold - bias
    safe = np.asarray(acc_new_follower_new) >= -np.asarray(b_safe)
    return safe & (margin > 0.0), margin
