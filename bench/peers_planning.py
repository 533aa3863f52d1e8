"""Planning and Riccati against peers measured in the same run.

* eq. (13): estop (banded and clarabel paths) vs a dense KKT solve in numpy, clarabel's own
  Python interface on the same QP, and cvxpy (with clarabel) on the same QP;
* ``plan_stop`` (constant and friction-aware);
* the Riccati solve and the gain schedule vs ``scipy.linalg.solve_continuous_are`` and
  python-control's ``lqr``.

Writes JSON to the path given (default: stdout).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.linalg
import scipy.sparse as sp
from tests.test_min_jerk import falling, kkt_min_jerk

import estop
from bench.timing import measure, write_result

SPEED = 15.0
SIZES = (5, 10, 30, 100)


def lane_change(n: int) -> npt.NDArray[np.float64]:
    """The paper's lane change resampled to ``n`` waypoints over the same 70 m."""
    x = np.linspace(0.0, 70.0, n)
    s = np.clip((x - 15.0) / 25.0, 0.0, 1.0)
    return np.column_stack([x, 4.0 * (s - np.sin(2 * np.pi * s) / (2 * np.pi))])


def knot_times(w: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    d = float(np.sum(np.linalg.norm(np.diff(w, axis=0), axis=1)))
    return estop.arrival_times(w, SPEED, estop.constant_acceleration(SPEED, d))


def qp_matrices(
    t: npt.NDArray[np.float64],
) -> tuple[sp.csc_matrix, list[npt.NDArray[np.float64]]]:
    """Jerk Hessian (block-diagonal, τ-monomials) and the constraint rows of eq. (13)."""
    durations = np.diff(t)
    ns = len(durations)
    n = 6 * ns
    blocks = []
    for T in durations:
        h = np.zeros((6, 6))
        for k in range(3, 6):
            for j in range(3, 6):
                p = k + j - 5
                h[k, j] = falling(k, 3) * falling(j, 3) * T**p / p
        blocks.append(h)
    hess = sp.block_diag(blocks, format="csc")

    def row(seg: int, tau: float, order: int) -> npt.NDArray[np.float64]:
        r = np.zeros(n)
        for k in range(order, 6):
            r[6 * seg + k] = falling(k, order) * tau ** (k - order)
        return r

    rows = []
    for s, T in enumerate(durations):
        rows += [row(s, 0.0, 0), row(s, T, 0)]
    for s in range(ns - 1):
        rows += [row(s, durations[s], o) - row(s + 1, 0.0, o) for o in (1, 2)]
    rows += [row(0, 0.0, 1), row(0, 0.0, 2), row(ns - 1, durations[-1], 1)]
    rows.append(row(ns - 1, durations[-1], 2))
    return hess, rows


def rhs(w: npt.NDArray[np.float64], axis: int, v0: float) -> npt.NDArray[np.float64]:
    ns = len(w) - 1
    b = []
    for s in range(ns):
        b += [w[s, axis], w[s + 1, axis]]
    b += [0.0] * (2 * (ns - 1))
    b += [v0, 0.0, 0.0, 0.0]
    return np.array(b)


def clarabel_python(w: npt.NDArray[np.float64], t: npt.NDArray[np.float64]) -> None:
    """The same QP through clarabel's Python interface (assembly included)."""
    import clarabel

    hess, rows = qp_matrices(t)
    a = sp.csc_matrix(np.array(rows))
    p = sp.triu(2 * hess, format="csc")
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    for axis, v0 in ((0, SPEED), (1, 0.0)):
        b = rhs(w, axis, v0)
        solver = clarabel.DefaultSolver(
            p, np.zeros(p.shape[0]), a, b, [clarabel.ZeroConeT(len(b))], settings
        )
        solution = solver.solve()
        if str(solution.status) != "Solved":
            raise RuntimeError(f"clarabel: {solution.status}")


def cvxpy_clarabel(w: npt.NDArray[np.float64], t: npt.NDArray[np.float64]) -> None:
    """The same QP modelled in cvxpy and solved with clarabel."""
    import cvxpy as cp

    hess, rows = qp_matrices(t)
    a = np.array(rows)
    h = hess.toarray()
    h = 0.5 * (h + h.T)
    for axis, v0 in ((0, SPEED), (1, 0.0)):
        c = cp.Variable(h.shape[0])
        problem = cp.Problem(
            cp.Minimize(cp.quad_form(c, cp.psd_wrap(h))), [a @ c == rhs(w, axis, v0)]
        )
        problem.solve(solver=cp.CLARABEL)
        if problem.status != "optimal":
            raise RuntimeError(f"cvxpy: {problem.status}")


def planning() -> dict[str, Any]:
    out: dict[str, Any] = {}
    for n in SIZES:
        w = lane_change(n)
        t = knot_times(w)
        v0 = np.array([SPEED, 0.0])
        row: dict[str, Any] = {
            "estop_banded": measure(lambda: estop.min_jerk(w, t, start_velocity=v0)),
            "estop_clarabel": measure(
                lambda: estop.min_jerk(w, t, start_velocity=v0, solver="clarabel")
            ),
            "numpy_dense_kkt": measure(lambda: kkt_min_jerk(w, t, v0, np.zeros(2))),
            "clarabel_python": measure(lambda: clarabel_python(w, t)),
        }
        try:
            row["cvxpy_clarabel"] = measure(lambda: cvxpy_clarabel(w, t), samples=5)
        except ImportError:
            pass
        out[str(n)] = {k: v.as_dict() for k, v in row.items()}
    stop: dict[str, Any] = {}
    for n in (10, 30, 100):
        w = lane_change(n)
        for profile in ("constant", "friction_aware"):
            stop[f"{profile}/{n}"] = measure(
                lambda: estop.plan_stop(w, SPEED, profile=profile)
            ).as_dict()
    return {"min_jerk": out, "plan_stop": stop}


def riccati() -> dict[str, Any]:
    import control

    vehicle = estop.Vehicle.mkz()
    q, r = estop.default_lqr_weights()
    a, b = estop.path_model(vehicle, SPEED)
    b1 = b[:, :1]

    def scipy_gain() -> npt.NDArray[np.float64]:
        p = scipy.linalg.solve_continuous_are(a, b1, q, r)
        return np.linalg.solve(np.atleast_2d(r), b1.T @ p)

    speeds = np.asarray(estop.GainSchedule(vehicle).speeds)

    def scipy_schedule() -> None:
        for v in speeds:
            av, bv = estop.path_model(vehicle, float(v))
            scipy.linalg.solve_continuous_are(av, bv[:, :1], q, r)

    return {
        "lqr_gain": {
            "estop": measure(lambda: estop.lqr_gain(vehicle, SPEED)).as_dict(),
            "scipy_solve_continuous_are": measure(scipy_gain).as_dict(),
            "python_control_lqr": measure(lambda: control.lqr(a, b1, q, r)).as_dict(),
        },
        "gain_schedule": {
            "grid_points": len(speeds),
            "estop": measure(lambda: estop.GainSchedule(vehicle), samples=9).as_dict(),
            "scipy_loop": measure(scipy_schedule, samples=9).as_dict(),
        },
    }


def main() -> None:
    result = {"planning": planning(), "riccati": riccati()}
    write_result(result)


if __name__ == "__main__":
    main()
