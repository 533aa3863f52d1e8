"""The model-predictive law's QP against peer QP solvers on the same data.

``examples/mpc_qp_export`` writes one stage QP of the friction-aware lane change (15 m/s, 1 s
in, the drive-by-wire plant at 50 Hz: 24 stages, 8 states, 2 inputs, 7 rows per stage, the
friction facets soft) with estop's solution and solve times. This script writes the same QP
out in full (the dynamics as equalities, each soft row's L1 penalty as a slack) and solves it
with OSQP, DAQP and clarabel through ``qpsolvers`` (their default settings, cold), clarabel
again at 1e-9 as the reference; it compares each solution's objective and first input with the
reference and its median time with estop's own cold solve (zero iterates, the same data) and
with the law's in-loop warm solve.

Writes JSON to the path given (default: stdout).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import qpsolvers
import scipy.sparse as sp

from bench.timing import measure, write_result

ROOT = Path(__file__).resolve().parents[1]
EXPORT = ROOT / "target" / "release" / "examples" / "mpc_qp_export"
PEERS = ("osqp", "daqp", "clarabel")

Array = npt.NDArray[np.float64]


def export() -> dict[str, Any]:
    """The QP of ``examples/mpc_qp_export`` (built by ``make bench``)."""
    out = subprocess.run([str(EXPORT)], capture_output=True, text=True, check=True).stdout
    data: dict[str, Any] = json.loads(out)
    return data


def full_qp(data: dict[str, Any]) -> dict[str, Any]:
    """The stage QP in full: variables [x₁ … x_N, u₀ … u_{N−1}, s⁺, s⁻ of each soft row]."""
    stages = data["stages"]
    n = len(stages) - 1
    nx = len(stages[0]["x"])
    nu = len(stages[0]["u"])
    x0 = np.array(stages[0]["x"])
    soft = [
        (k, i)
        for k, st in enumerate(stages)
        for i, w in enumerate(st["soft"])
        if np.isfinite(w) and (k > 0 or np.any(st["gu"][i]))
    ]
    nv = n * nx + n * nu + 2 * len(soft)

    def xi(k: int) -> int:
        return (k - 1) * nx

    def ui(k: int) -> int:
        return n * nx + k * nu

    p = np.zeros((nv, nv))
    q = np.zeros(nv)
    for k, st in enumerate(stages):
        if k > 0:
            p[xi(k) : xi(k) + nx, xi(k) : xi(k) + nx] += np.array(st["q"])
            q[xi(k) : xi(k) + nx] += np.array(st["q_lin"])
        if k < n:
            p[ui(k) : ui(k) + nu, ui(k) : ui(k) + nu] += np.array(st["r"])
            q[ui(k) : ui(k) + nu] += np.array(st["r_lin"])
    slack = n * nx + n * nu
    for j, (k, i) in enumerate(soft):
        q[slack + 2 * j] = q[slack + 2 * j + 1] = stages[k]["soft"][i]
    # Dynamics x_{k+1} − A x_k − B u_k = c (A x₀ on the right at k = 0).
    a_eq = np.zeros((n * nx, nv))
    b_eq = np.zeros(n * nx)
    for k in range(n):
        st = stages[k]
        a, b = np.array(st["a"]), np.array(st["b"])
        rows = slice(k * nx, (k + 1) * nx)
        a_eq[rows, xi(k + 1) : xi(k + 1) + nx] = np.eye(nx)
        if k > 0:
            a_eq[rows, xi(k) : xi(k) + nx] = -a
        a_eq[rows, ui(k) : ui(k) + nu] = -b
        b_eq[rows] = np.array(st["c"]) + (a @ x0 if k == 0 else 0.0)
    # Rows lo ≤ G w ≤ hi (a soft row's excess in its slacks); rows on x₀ alone are constants.
    g_rows: list[Array] = []
    h: list[float] = []
    soft_index = {ki: j for j, ki in enumerate(soft)}
    for k, st in enumerate(stages):
        gx, gu = np.array(st["gx"]), np.array(st["gu"])
        for i in range(len(st["lo"])):
            row = np.zeros(nv)
            constant = 0.0
            if k == 0:
                constant = float(gx[i] @ x0)
            else:
                row[xi(k) : xi(k) + nx] = gx[i]
            if k < n:
                row[ui(k) : ui(k) + nu] = gu[i]
            if not row.any():
                continue
            lo, hi = st["lo"][i], st["hi"][i]
            j = soft_index.get((k, i))
            if np.isfinite(hi):
                r = row.copy()
                if j is not None:
                    r[slack + 2 * j] = -1.0
                g_rows.append(r)
                h.append(hi - constant)
            if np.isfinite(lo):
                r = -row
                if j is not None:
                    r[slack + 2 * j + 1] = -1.0
                g_rows.append(r)
                h.append(-lo + constant)
    lb = np.full(nv, -np.inf)
    lb[slack:] = 0.0
    return {
        "P": sp.csc_matrix(0.5 * (p + p.T)),
        "q": q,
        "G": sp.csc_matrix(np.array(g_rows)),
        "h": np.array(h),
        "A": sp.csc_matrix(a_eq),
        "b": b_eq,
        "lb": lb,
        "u0": slice(ui(0), ui(0) + nu),
        "variables": nv,
        "equalities": n * nx,
        "inequalities": len(h),
    }


def objective(qp: dict[str, Any], w: Array) -> float:
    """½ wᵀ P w + qᵀ w (the soft rows' penalties included through the slacks)."""
    return float(0.5 * w @ (qp["P"] @ w) + qp["q"] @ w)


def solve(qp: dict[str, Any], solver: str, **settings: Any) -> Array | None:
    """One solve with ``solver`` (dense matrices for DAQP)."""
    dense = solver == "daqp"
    mats = {key: (qp[key].toarray() if dense else qp[key]) for key in ("P", "G", "A")}
    w = qpsolvers.solve_qp(
        mats["P"],
        qp["q"],
        G=mats["G"],
        h=qp["h"],
        A=mats["A"],
        b=qp["b"],
        lb=qp["lb"],
        solver=solver,
        **settings,
    )
    return None if w is None else np.asarray(w, dtype=float)


def compare() -> dict[str, Any]:
    """Every peer on the exported QP, against clarabel at 1e-9 and estop's own solve."""
    data = export()
    qp = full_qp(data)
    reference = solve(qp, "clarabel", tol_gap_abs=1e-9, tol_gap_rel=1e-9, tol_feas=1e-9)
    if reference is None:
        raise RuntimeError("the reference solve failed")
    ref_objective = objective(qp, reference)
    ref_u0 = reference[qp["u0"]]
    estop_u0 = np.array(data["stages"][0]["u"])
    estop = data["estop"]
    result: dict[str, Any] = {
        "problem": {
            "time_s": data["time"],
            "speed": data["speed"],
            "stages": data["horizon"],
            "variables": qp["variables"],
            "equalities": qp["equalities"],
            "inequalities": qp["inequalities"],
        },
        "reference_objective": ref_objective,
        "estop": {
            "objective": estop["objective"],
            "objective_gap": estop["objective"] - ref_objective,
            "first_input_error": float(np.max(np.abs(estop_u0 - ref_u0))),
            "cold_solve_s": estop["cold_solve_s"],
            "cold_iterations": estop["cold_iterations"],
            "warm_step_s": estop["warm_step_s"],
            "warm_iterations": estop["warm_iterations"],
        },
        "peers": {},
    }
    for name in PEERS:
        w = solve(qp, name)
        if w is None:
            result["peers"][name] = {"solved": False}
            continue
        stats = measure(lambda name=name: solve(qp, name), samples=9)
        result["peers"][name] = {
            "solved": True,
            "objective_gap": objective(qp, w) - ref_objective,
            "first_input_error": float(np.max(np.abs(w[qp["u0"]] - ref_u0))),
            "time": stats.as_dict(),
            "ratio_to_estop_cold": stats.median / estop["cold_solve_s"],
            "ratio_to_estop_warm": stats.median / estop["warm_step_s"],
        }
    return result


def main() -> None:
    write_result(compare())


if __name__ == "__main__":
    main()
