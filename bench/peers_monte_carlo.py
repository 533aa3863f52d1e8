"""Peer of the Monte Carlo timing: a straightforward numpy implementation of the same closed
loop, written for the benchmark (a timing peer, not a numerical reference).

Per trial, every 2 ms (500 Hz) until the car stops, as in `estop_core::sim`: sensor noise;
the closest point on the plan (33 samples over a 2 s window ahead of the previous one, then
Newton on (r − p)·ṙ); the error states; the lateral-velocity Kalman filter (discretised each
step by the exponential of Van Loan's block matrix, its series); the LQR gain interpolated
from the nominal gain schedule, the eq. 18-19 feed-forward and the steering limits; eq. 12's
longitudinal PID on the planned speed; then the plant: the single-track model of eq. 1-4 with
Fiala tyres on the friction circle, longitudinal load transfer, first-order actuator lags and
one RK4 step. The plan (estop's friction-aware `plan_stop`) and the gain schedule are computed
once, as in the Rust campaign; each trial draws its plant from Table 3's spreads.

Python is slow per step, so this runs a few trials and extrapolates the time per trial to
1000 and 10 000 trials on one core (numpy here is single-threaded per step; a process pool
would at best divide by the number of cores, which the report states). Writes JSON to the
path given (default: stdout).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import numpy.typing as npt

import estop
from bench.timing import write_result

SPEED = 15.0
DT = 0.002
G = 9.81
MU = 1.0
TRIALS = 2

Array = npt.NDArray[np.float64]


def lane_change() -> Array:
    """The paper's lane change, 15 waypoints over 70 m (the Rust campaign's)."""
    x = 5.0 * np.arange(15)
    s = np.clip((x - 15.0) / 25.0, 0.0, 1.0)
    return np.column_stack([x, 4.0 * (s - np.sin(2 * np.pi * s) / (2 * np.pi))])


class Path2:
    """The planned quintic spline, evaluated with numpy."""

    def __init__(self, trajectory: Any) -> None:
        self.knots = np.asarray(trajectory.knot_times, dtype=float)
        c = np.asarray(trajectory.coefficients, dtype=float)
        self.coef = c.reshape(len(self.knots) - 1, 2, 6)  # segment, axis, ascending power
        self.end = float(self.knots[-1])

    def kinematics(self, t: Array) -> tuple[Array, Array, Array]:
        t = np.clip(t, self.knots[0], self.end)
        i = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, len(self.coef) - 1)
        tau = (t - self.knots[i])[:, None]
        c = self.coef[i]  # (n, 2, 6)
        powers = tau[..., None] ** np.arange(6)  # (n, 1, 6)
        p = np.sum(c * powers, axis=-1)
        d1 = np.arange(1, 6) * c[..., 1:]
        v = np.sum(d1 * powers[..., :5], axis=-1)
        d2 = np.arange(1, 5) * d1[..., 1:]
        a = np.sum(d2 * powers[..., :4], axis=-1)
        return p, v, a


def closest(path: Path2, p: Array, t0: float) -> float:
    ts = np.linspace(t0, min(t0 + 2.0, path.end), 33)
    pos, _, _ = path.kinematics(ts)
    t = float(ts[int(np.argmin(np.sum((pos - p) ** 2, axis=1)))])
    for _ in range(8):
        r, v, a = (x[0] for x in path.kinematics(np.array([t])))
        g, dg = float((r - p) @ v), float(v @ v + (r - p) @ a)
        if dg <= 0.0:
            break
        step = g / dg
        t = min(max(t - step, ts[0]), ts[-1])
        if abs(step) < 1e-12:
            break
    return t


def van_loan(m: Array) -> Array:
    """exp(m) by its Taylor series (‖m‖ ≪ 1 here: ten terms are exact to rounding)."""
    term = np.eye(len(m))
    out = term.copy()
    for k in range(1, 10):
        term = term @ m / k
        out += term
    return out


def fiala(alpha: Array, c: Array, fz: Array, fx: Array) -> Array:
    fy_max = np.sqrt(np.maximum((MU * fz) ** 2 - fx**2, 1.0))
    z = np.tan(alpha)
    sl = 3.0 * fy_max / c
    fy = -c * z + c**2 / (3 * fy_max) * np.abs(z) * z - c**3 / (27 * fy_max**2) * z**3
    return np.where(np.abs(z) < sl, fy, -fy_max * np.sign(alpha))


def trial(path: Path2, schedule: Any, nominal: Any, rng: np.random.Generator) -> int:
    # Table 3: the plant's a, b, m, I_z, C_αf, C_αr drawn around the nominal vehicle.
    a, b, m, iz, caf, car = (
        nominal.a * (1 + 0.05 * rng.standard_normal()),
        nominal.b * (1 + 0.05 * rng.standard_normal()),
        nominal.m * (1 + 0.1 * rng.standard_normal()),
        nominal.iz * (1 + 0.1 * rng.standard_normal()),
        nominal.c_af * (1 + 0.1 * rng.standard_normal()),
        nominal.c_ar * (1 + 0.1 * rng.standard_normal()),
    )
    L, h, rw, share = a + b, nominal.cg_height, nominal.wheel_radius, nominal.front_brake_share
    na, nb, nm, ncaf, ncar = nominal.a, nominal.b, nominal.m, nominal.c_af, nominal.c_ar
    speeds, gains = np.asarray(schedule.speeds), np.asarray(schedule.gains)
    p0, v0, _ = path.kinematics(np.array([0.0]))
    x = np.array([p0[0, 0], p0[0, 1], np.arctan2(v0[0, 1], v0[0, 0]), SPEED, 0.0, 0.0])
    delta, torque, t_ref, integral = 0.0, 0.0, 0.0, 0.0
    kf_x, kf_p = np.array([0.0, 0.0, x[2]]), np.diag([0.25, 1e-4, 1e-4])
    qc, r_kf = np.diag([0.5**2, 0.1**2, 0.0]), np.diag([0.002**2, 0.002**2])
    hm = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    steps = 0

    def rates(s: Array, d: float, tq: float) -> Array:
        _, _, psi, vx, vy, r = s
        fxf = share * 0.85 * tq / rw if tq < 0 else tq / rw
        fxr = (1 - share) * 0.85 * tq / rw if tq < 0 else 0.0
        ax = (fxf + fxr) / m
        fz = np.array([m * G * b / L - m * h * ax / L, m * G * a / L + m * h * ax / L])
        v = max(vx, 0.5)
        alpha = np.array([np.arctan2(vy + a * r, v) - d, np.arctan2(vy - b * r, v)])
        fy = fiala(alpha, np.array([caf, car]), fz, np.array([fxf, fxr]))
        return np.array(
            [
                vx * np.cos(psi) - vy * np.sin(psi),
                vx * np.sin(psi) + vy * np.cos(psi),
                r,
                (fxf * np.cos(d) - fy[0] * np.sin(d) + fxr) / m + vy * r,
                (fy[0] * np.cos(d) + fxf * np.sin(d) + fy[1]) / m - vx * r,
                (a * (fy[0] * np.cos(d) + fxf * np.sin(d)) - b * fy[1]) / iz,
            ]
        )

    while x[3] > 0.0 and steps < 20_000:
        # Sensors.
        yaw = x[2] + 0.002 * rng.standard_normal()
        yaw_rate = x[5] + 0.002 * rng.standard_normal()
        vx = x[3] + 0.02 * rng.standard_normal()
        # Kalman filter on (v_y, r, ψ), nominal model, exact discretisation (Van Loan).
        v = max(vx, 1.0)
        ac = np.array(
            [
                [-(ncaf + ncar) / (nm * v), (ncar * nb - ncaf * na) / (nm * v) - v, 0.0],
                [
                    (ncar * nb - ncaf * na) / (nominal.iz * v),
                    -(ncaf * na**2 + ncar * nb**2) / (nominal.iz * v),
                    0.0,
                ],
                [0.0, 1.0, 0.0],
            ]
        )
        bc = np.array([ncaf / nm, ncaf * na / nominal.iz, 0.0])
        block = np.zeros((7, 7))
        block[:3, :3], block[:3, 3], block[4:, 4:] = ac, bc, -ac.T
        block[:3, 4:] = qc
        e = van_loan(block * DT)
        phi, gam = e[:3, :3], e[:3, 3]
        qd = e[:3, 4:] @ phi.T
        kf_x = phi @ kf_x + gam * delta
        kf_p = phi @ kf_p @ phi.T + qd
        res = np.array([yaw - kf_x[2], yaw_rate - kf_x[1]])
        s_mat = hm @ kf_p @ hm.T + r_kf
        k_gain = kf_p @ hm.T @ np.linalg.inv(s_mat)
        kf_x = kf_x + k_gain @ res
        ikh = np.eye(3) - k_gain @ hm
        kf_p = ikh @ kf_p @ ikh.T + k_gain @ r_kf @ k_gain.T
        # Reference and error states.
        pos = x[:2]
        t_ref = closest(path, pos, t_ref)
        rp, rv, ra = (q[0] for q in path.kinematics(np.array([t_ref])))
        speed_ref = float(np.hypot(*rv))
        tangent = rv / max(speed_ref, 1e-9)
        psi_des = float(np.arctan2(tangent[1], tangent[0]))
        cross = rv[0] * ra[1] - rv[1] * ra[0]
        kappa = float(np.clip(cross / max(speed_ref, 1e-3) ** 3, -0.2, 0.2))
        e1 = float(-tangent[1] * (pos[0] - rp[0]) + tangent[0] * (pos[1] - rp[1]))
        e2 = float((yaw - psi_des + np.pi) % (2 * np.pi) - np.pi)
        e1d = vx * np.sin(e2) + kf_x[0] * np.cos(e2)
        e2d = yaw_rate - vx * kappa
        k = np.array([np.interp(vx, speeds, gains[:, j]) for j in range(4)])
        ff = kappa * (L + nm * vx**2 / L * (nb / ncaf - na / ncar + na / ncar * k[2]) - k[2] * nb)
        command = float(np.clip(-k @ np.array([e1, e1d, e2, e2d]) + ff, -0.5, 0.5))
        # Eq. 12 on the planned speed, brake only.
        ev = speed_ref - vx
        integral += ev * DT
        accel = float(ra @ tangent)
        tq_cmd = min(nm * rw * accel + 2000.0 * ev + 200.0 * integral, 0.0)
        tq_cmd = max(tq_cmd, -3250.0)
        # Actuators: first-order lags, rate limit on the steering.
        delta += float(np.clip((command - delta) * DT / 0.05, -0.6 * DT, 0.6 * DT))
        torque += (tq_cmd - torque) * DT / 0.1
        # Plant: one RK4 step.
        k1 = rates(x, delta, torque)
        k2 = rates(x + 0.5 * DT * k1, delta, torque)
        k3 = rates(x + 0.5 * DT * k2, delta, torque)
        k4 = rates(x + DT * k3, delta, torque)
        x = x + DT / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        steps += 1
    return steps


def main() -> None:
    waypoints = lane_change()
    vehicle = estop.Vehicle.mkz()
    start = time.perf_counter()
    plan = estop.plan_stop(waypoints, SPEED, profile="friction_aware")
    schedule = estop.GainSchedule(vehicle)
    setup = time.perf_counter() - start
    path = Path2(plan.trajectory)
    rng = np.random.default_rng(1)
    times, steps = [], []
    for _ in range(TRIALS):
        start = time.perf_counter()
        steps.append(trial(path, schedule, vehicle, rng))
        times.append(time.perf_counter() - start)
    per_trial = float(np.median(times))
    out = {
        "trials_run": TRIALS,
        "setup_s": setup,
        "seconds_per_trial": per_trial,
        "seconds_per_trial_spread": [min(times), max(times)],
        "steps_per_trial": float(np.mean(steps)),
        "us_per_step": per_trial / float(np.mean(steps)) * 1e6,
        "extrapolated_1000_trials_one_core_s": 1000 * per_trial,
        "extrapolated_1000_trials_two_cores_s": 500 * per_trial,
        "trials_per_s_one_core": 1.0 / per_trial,
    }
    write_result(out)


if __name__ == "__main__":
    main()
