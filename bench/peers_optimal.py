"""The optimal stop's speed profile against peers measured in the same run.

* **cvxpy + clarabel**: the profile's second-order cone program (``estop``'s
  ``planning::optimal::profile``) written in cvxpy on the same path and grid: b = v² at the nodes
  of a uniform arc-length grid of the constant plan's path, both axles' friction circles with
  the load transfer, the brake limit (with its taper over the last waypoint segment), no throttle,
  the longitudinal jerk bound, the smoothing term, and the two Dinkelbach steps of the first
  iteration. The steering actuator's rows are left out (they do not bind on the lane change
  below 18 m/s). Compared with ``estop.plan_stop(..., profile="optimal")`` as a whole (both
  programs and everything else of the plan): the ratio is of time, the agreement of the peak
  worse-axle utilisation (the profile's on its grid against the fitted trajectory's, which the
  plan keeps within 1 % of its profile's).
* **TOPP-RA** (``toppra``, which has neither a jerk bound nor load transfer): the speed- and
  acceleration-limited subproblem, the lowest point-mass utilisation u from which a stop within
  the path exists (|a| ≤ u μ g as a 32-gon, the brake limit, no throttle). TOPP-RA's
  reachability analysis decides each u of a bisection; ``estop.utilization_bound`` (its O(N)
  forward pass with a bisection) is the same quantity.

Writes JSON to the path given (default: stdout).
"""

from __future__ import annotations

import itertools
from functools import partial
from typing import Any

import numpy as np
import numpy.typing as npt

import estop
from bench.timing import measure, write_result

SPEEDS = (13.4, 15.0, 18.0, 20.0)
#: estop's defaults (``OptimalSettings``, ``profile.rs``).
GRID_SPACING, MIN_INTERVALS, MAX_INTERVALS = 1.5, 16, 64
MAX_JERK, BRAKE_SHARE, SMOOTHING = 25.0, 0.995, 1e-3
SAMPLES_PER_SEGMENT, SLOW_FRACTION = 16, 0.05
GRAVITY = 9.80665
FACETS = 32
BISECTION_TOLERANCE = 1e-4


def grid(plan: Any) -> tuple[float, npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The path of ``plan``'s trajectory on estop's uniform arc-length grid: spacing, curvature
    at the nodes and arc length at the waypoints (``planning::optimal::path``)."""
    tr = plan.trajectory
    knots = np.asarray(tr.knot_times)
    t = np.concatenate(
        [knots[:1]]
        + [np.linspace(a, b, SAMPLES_PER_SEGMENT + 1)[1:] for a, b in itertools.pairwise(knots)]
    )
    speed = np.asarray(tr.speed(t))
    kappa = np.asarray(tr.curvature(t))
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))])
    held = kappa.copy()
    for i in range(1, len(held)):
        if speed[i] <= SLOW_FRACTION * speed.max():
            held[i] = held[i - 1]
    length = s[-1]
    n = int(np.clip(round(length / GRID_SPACING), MIN_INTERVALS, MAX_INTERVALS))
    nodes = np.linspace(0.0, length, n + 1)
    knot_distance = s[::SAMPLES_PER_SEGMENT]
    return length / n, np.interp(nodes, s, held), knot_distance


def circles(vehicle: estop.Vehicle) -> list[tuple[float, float, float]]:
    """(brake share σ, load share β, transfer τ) of the front and rear circles."""
    wheelbase, h = vehicle.wheelbase, vehicle.cg_height
    return [
        (vehicle.front_brake_share, vehicle.b / wheelbase, -h / wheelbase),
        (1.0 - vehicle.front_brake_share, vehicle.a / wheelbase, h / wheelbase),
    ]


def node_accelerations(b: npt.NDArray[np.float64], spacing: float) -> npt.NDArray[np.float64]:
    a = np.diff(b) / (2.0 * spacing)
    return np.concatenate([[a[0]], 0.5 * (a[:-1] + a[1:]), [a[-1]]])


def peak(b: npt.NDArray[np.float64], spacing: float, kappa: Any, vehicle: estop.Vehicle) -> float:
    a = node_accelerations(b, spacing)
    u = []
    for sigma, beta, tau in circles(vehicle):
        load = GRAVITY * beta + tau * a
        u.append(np.hypot(sigma * a, beta * kappa * b) / np.where(load > 0, load, np.nan))
    return float(np.nanmax(np.maximum(*u)))


def cvxpy_profile(w: npt.NDArray[np.float64], speed: float, vehicle: estop.Vehicle) -> float:
    """The first iteration's two Dinkelbach steps of estop's profile SOCP, in cvxpy with clarabel
    (from the path to the profile's peak: what one call of the optimal profile's programs does)."""
    import cvxpy as cp

    plan = estop.plan_stop(w, speed, profile="constant", vehicle=vehicle)
    spacing, kappa, knot_distance = grid(plan)
    n = len(kappa) - 1
    v2 = speed * speed
    a_max = BRAKE_SHARE * vehicle.max_deceleration
    # The taper of the brake limit over the last waypoint segment (`terminal_envelope`).
    last = knot_distance[-1] - knot_distance[-2]
    d = knot_distance[-1] - spacing * (np.arange(n) + 0.5)
    taper = np.where(d < last, np.cbrt(np.clip(d, 0.0, None) / last), 1.0)
    b_prev = v2 * (1.0 - np.linspace(0.0, 1.0, n + 1))
    a_ref = max(a_max, 1.0)
    for _ in range(2):
        lam = min(peak(b_prev, spacing, kappa, vehicle), 100.0)
        x = cp.Variable(n - 1)
        t = cp.Variable()
        b = cp.hstack([v2, x, 0.0])
        a = (b[1:] - b[:-1]) / (2.0 * spacing)
        a_node = cp.hstack([a[0], 0.5 * (a[:-1] + a[1:]), a[-1]])
        a_prev = node_accelerations(b_prev, spacing)
        v_prev = np.sqrt(np.clip(b_prev, 0.0, None))
        change = a[1:] - a[:-1]
        jerk = cp.multiply(v_prev[1:-1], change / spacing - cp.multiply(kappa[1:-1] ** 2, x))
        constraints = [a <= 0, a >= -taper * a_max, cp.abs(jerk) <= MAX_JERK]
        for sigma, beta, tau in circles(vehicle):
            load_prev = np.maximum(GRAVITY * beta + tau * a_prev, 0.1 * GRAVITY * beta)
            r = lam * (GRAVITY * beta + tau * a_node) + t * load_prev
            constraints.append(
                cp.SOC(
                    r,
                    cp.vstack([sigma * a_node, beta * cp.multiply(np.abs(kappa), b)]),
                    axis=0,
                )
            )
        objective = t + SMOOTHING / a_ref**2 * cp.sum_squares(change)
        problem = cp.Problem(cp.Minimize(objective), constraints)
        problem.solve(solver=cp.CLARABEL)
        if problem.status != "optimal" or x.value is None:
            raise RuntimeError(f"cvxpy: {problem.status}")
        b_prev = np.concatenate([[v2], np.clip(x.value, 0.0, None), [0.0]])
    return peak(b_prev, spacing, kappa, vehicle)


def toppra_bound(w: npt.NDArray[np.float64], speed: float, vehicle: estop.Vehicle) -> float:
    """The lowest point-mass utilisation from which a stop within the path exists, by TOPP-RA's
    reachability analysis and a bisection on u (point-mass circle as a 32-gon, brake limit, no
    throttle) on estop's bound path (the constant plan's) at 0.25 m."""
    import toppra

    plan = estop.plan_stop(w, speed, profile="constant", vehicle=vehicle)
    tr = plan.trajectory
    t = np.linspace(tr.start_time, tr.end_time, 4000)
    s = np.asarray(tr.arc_length(t))
    kappa = np.asarray(tr.curvature(t))
    keep = np.concatenate([[True], np.diff(s) > 1e-9])
    s, kappa = s[keep], kappa[keep]
    length = s[-1]
    # The path as a one-dimensional "joint" q = s: q̈ = s̈ is the tangential acceleration and
    # κ(s) ṡ² the normal one.
    path = toppra.SplineInterpolator(np.array([0.0, length]), np.array([[0.0], [length]]))
    gridpoints = np.linspace(0.0, length, int(length / 0.25) + 1)
    theta = 2.0 * np.pi * np.arange(FACETS) / FACETS
    a_max = vehicle.max_deceleration

    def inv_dyn(q: Any, qd: Any, qdd: Any) -> Any:
        k = np.interp(np.asarray(q).reshape(-1)[0], s, kappa)
        return np.array([qdd[0], k * qd[0] ** 2])

    def feasible(u: float) -> bool:
        f = np.vstack([np.column_stack([np.cos(theta), np.sin(theta)]), [[1.0, 0.0], [-1.0, 0.0]]])
        g = np.concatenate([np.full(FACETS, np.cos(np.pi / FACETS) * u * GRAVITY), [0.0, a_max]])
        constraint = toppra.constraint.SecondOrderConstraint(
            inv_dyn, lambda q: f, lambda q: g, dof=1
        )
        instance = toppra.algorithm.TOPPRA([constraint], path, gridpoints=gridpoints)
        _, sd, _ = instance.compute_parameterization(speed, 0.0)
        return sd is not None

    lo, hi = 0.0, 2.0
    while hi - lo > BISECTION_TOLERANCE * hi:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return hi


def main() -> None:
    w = estop.scenarios.lane_change()
    vehicle = estop.Vehicle.mkz()
    out: dict[str, Any] = {"socp": {}, "subproblem": {}}
    for speed in SPEEDS:
        plan = estop.plan_stop(w, speed, profile="optimal", vehicle=vehicle)
        row: dict[str, Any] = {
            "estop": measure(
                partial(estop.plan_stop, w, speed, profile="optimal", vehicle=vehicle),
                samples=9,
            ).as_dict(),
            "estop_peak": plan.peak_worse_axle_utilization,
        }
        try:
            row["cvxpy_clarabel"] = measure(
                partial(cvxpy_profile, w, speed, vehicle), samples=5
            ).as_dict()
            row["cvxpy_peak"] = cvxpy_profile(w, speed, vehicle)
        except ImportError:
            pass
        out["socp"][str(speed)] = row
    for speed in SPEEDS[:2]:
        # The brake limit does not bind at these speeds (u μ g stays below it), so the
        # point-mass bound is the circle's alone in both.
        row = {
            "estop": measure(partial(estop.utilization_bound, w, speed, vehicle=vehicle)).as_dict(),
            "estop_bound": estop.utilization_bound(w, speed, vehicle=vehicle)[1],
        }
        try:
            row["toppra"] = measure(partial(toppra_bound, w, speed, vehicle), samples=3).as_dict()
            row["toppra_bound"] = toppra_bound(w, speed, vehicle)
        except ImportError:
            pass
        out["subproblem"][str(speed)] = row
    write_result(out)


if __name__ == "__main__":
    main()
