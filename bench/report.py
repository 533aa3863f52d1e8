"""Assembles BENCHMARKS.md from one `make bench` run.

Reads criterion's estimates (target/criterion/*/new/{benchmark,estimates,sample}.json) and the
JSON/text the other harnesses wrote to the run directory (default out/bench): the Python peers,
the Monte Carlo timings, the gateway on loopback, the instruction counts and the heap test.

`python -m bench.report RUN_DIR OUTPUT.md`
"""

from __future__ import annotations

import json
import platform
import re
import statistics
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CRITERION = ROOT / "target" / "criterion"
# Pi Zero 2: Cortex-A53 at 1 GHz, in order, dual issue. The stated IPC for this scalar,
# branchy double-precision code (ARM's published A53 figures and common measurements put
# such code between 0.5 and 1): the estimate uses 0.7 and shows 0.5 as the pessimistic bound.
PI_HZ = 1e9
PI_IPC = 0.7
PI_IPC_LOW = 0.5
PAPER_PLAN_S = 0.5
PAPER_RATE_HZ = 700.0


def criterion() -> dict[str, dict[str, float]]:
    """full_id → median, quartiles (of the per-iteration sample means) and the 95 % CI of the
    median, in seconds."""
    out: dict[str, dict[str, float]] = {}
    for bench in CRITERION.glob("**/new/benchmark.json"):
        meta = json.loads(bench.read_text())
        est = json.loads((bench.parent / "estimates.json").read_text())
        sample = json.loads((bench.parent / "sample.json").read_text())
        per_iter = [t / n for t, n in zip(sample["times"], sample["iters"], strict=True)]
        q = statistics.quantiles(per_iter, n=4)
        med = est["median"]
        out[meta["full_id"]] = {
            "median": med["point_estimate"] * 1e-9,
            "lo": med["confidence_interval"]["lower_bound"] * 1e-9,
            "hi": med["confidence_interval"]["upper_bound"] * 1e-9,
            "q1": q[0] * 1e-9,
            "q3": q[2] * 1e-9,
            "samples": len(per_iter),
        }
    return out


def fmt_time(s: float) -> str:
    if s >= 1.0:
        return f"{s:.3g} s"
    if s >= 1e-3:
        return f"{s * 1e3:.3g} ms"
    if s >= 1e-6:
        return f"{s * 1e6:.3g} µs"
    return f"{s * 1e9:.3g} ns"


def spread(r: dict[str, float]) -> str:
    return f"IQR {fmt_time(r['q1'])}–{fmt_time(r['q3'])}"


def met(ok: bool) -> str:
    return "**met**" if ok else "**missed**"


def machine() -> list[str]:
    cpu = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    cores = len(
        [ln for ln in Path("/proc/cpuinfo").read_text().splitlines() if ln.startswith("processor")]
    )
    mem = Path("/proc/meminfo").read_text().splitlines()[0].split()[1]
    load = Path("/proc/loadavg").read_text().split()[:3]

    def run(*cmd: str) -> str:
        try:
            return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT).stdout.strip()
        except OSError:
            return "?"

    status = run("git", "status", "--porcelain", "--untracked-files=no").splitlines()
    dirty = [ln for ln in status if not ln.endswith("BENCHMARKS.md")]
    return [
        f"- CPU: {cpu}, {cores} logical cores, {int(mem) // 1024} MiB RAM",
        f"- OS: {platform.system()} {platform.release()}; {run('rustc', '--version')}; "
        f"Python {platform.python_version()}",
        f"- Load average at the end of the run: {' '.join(load)} (the machine is shared: "
        "other builds ran beside this one, which inflates every wall-clock figure)",
        f"- Commit: {run('git', 'rev-parse', '--short', 'HEAD')}"
        f"{' (with uncommitted changes)' if dirty else ''}",
    ]


def load(run: Path, name: str) -> Any:
    path = run / name
    return json.loads(path.read_text()) if path.exists() else None


def monte_carlo_line(run: Path, name: str) -> dict[str, float] | None:
    path = run / name
    if not path.exists():
        return None
    text = path.read_text()
    m = re.search(
        r"(\d+) trials on (\d+) threads: ([\d.]+) s wall \(([\d.]+) µs per control step per core",
        text,
    )
    parts = re.search(
        r"controller (\d+), plant step (\d+), forces (\d+), sensors (\d+) \((\d+) steps", text
    )
    stats = re.search(r"(\d+) failures, (\d+) steps, hash", text)
    if m is None:
        return None
    out = {
        "trials": float(m.group(1)),
        "threads": float(m.group(2)),
        "wall": float(m.group(3)),
        "us_per_step_core": float(m.group(4)),
    }
    if stats is not None:
        out["failures"] = float(stats.group(1))
        out["campaign_steps"] = float(stats.group(2))
    if parts is not None:
        for key, value in zip(
            ("controller_ns", "plant_ns", "forces_ns", "sensors_ns", "steps"),
            parts.groups(),
            strict=True,
        ):
            out[key] = float(value)
    return out


#: Instructions per control step of the campaigns before the closed-loop step was made cheaper
#: (callgrind, the same bench at the commit that added the realistic plant).
PREVIOUS_INSTRUCTIONS = {"paper": 11_928, "realistic": 12_133}


def _cell(row: dict[str, float], scale: float) -> str:
    return f"{scale * row['value']:.3g} [{scale * row['low']:.3g}, {scale * row['high']:.3g}]"


def tail_tables(tails: dict[str, Any], summary: list[str]) -> list[str]:
    """The 10^5-trial realistic campaigns of `bench/campaign_tails.py`: cost, failure
    probability and tail quantiles per speed and profile."""
    runs = tails["runs"]
    out = [
        "### The realistic campaign at scale",
        "",
        f"`{tails['command']}`: each campaign in its own process through the Python API "
        "(chunks of trials, the worst 10 and 200 sampled traces kept), so its peak resident "
        "memory is its own. A stop fails when it leaves the path by more than 0.3 m, an axle "
        "reaches its friction circle or it is still moving at the timeout; intervals are "
        "95 %.",
        "",
        "| speed | profile | plant | trials | wall | trials/s | peak RSS | failures | P(fail) | "
        "Wilson | Clopper-Pearson |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        if not r.get("available"):
            out.append(
                f"| {r['speed']:g} m/s | {r['profile']} | {r.get('plant', 'realistic')} | — | — | "
                "— | — | — | not available "
                f"yet ({r.get('reason', '')}) | | |"
            )
            continue
        f = r["failure_probability"]
        out.append(
            f"| {r['speed']:g} m/s | {r['profile']} | {r.get('plant', 'realistic')} | "
            f"{r['trials']:,} | {r['wall_s']:.0f} s | "
            f"{r['trials_per_s']:.1f} | {r['peak_rss_mb']:.0f} MB | {f['failures']:,} | "
            f"{f['estimate']:.4f} | {f['wilson'][0]:.4f}–{f['wilson'][1]:.4f} | "
            f"{f['clopper_pearson'][0]:.4f}–{f['clopper_pearson'][1]:.4f} |"
        )
    done = [r for r in runs if r.get("available")]
    if done:
        worst_rss = max(r["peak_rss_mb"] for r in done)
        big = [r for r in done if r["trials"] >= 100_000]
        if big:
            summary.append(
                f"| 5 | 10^5 realistic trials: peak RSS ≤ 500 MB | {worst_rss:.0f} MB | "
                f"{met(worst_rss <= 500)} |"
            )
            summary.append(
                "| 5 | 10^5 realistic trials: wall time | "
                + ", ".join(f"{r['speed']:g} m/s {r['wall_s']:.0f} s" for r in big)
                + " | measured |"
            )
        for r in done:
            f = r["failure_probability"]
            summary.append(
                f"| 5 | realistic {r['speed']:g} m/s {r['profile']}: P(fail) | "
                f"{f['estimate']:.4f} (CP {f['clopper_pearson'][0]:.4f}–"
                f"{f['clopper_pearson'][1]:.4f}) | measured |"
            )
    out += ["", "Tail quantiles (value [95 % bootstrap interval]):", ""]
    units = {
        "max_lateral_error": ("peak \\|e1\\| (cm)", 100.0),
        "stop_error": ("stop error (m)", 1.0),
        "max_utilization": ("worst-axle utilisation", 1.0),
        "time_off_path": ("time off the path (s)", 1.0),
    }
    for r in done:
        out += [
            f"{r['speed']:g} m/s, {r['profile']}:",
            "",
            "| metric | p50 | p90 | p99 | p99.9 | max |",
            "|---|---|---|---|---|---|",
        ]
        for metric, (label, scale) in units.items():
            q = r["quantiles"][metric]
            cells = " | ".join(_cell(q[k], scale) for k in ("p50", "p90", "p99", "p99.9", "max"))
            out.append(f"| {label} | {cells} |")
        out.append("")
    return out


def peer_row(speed: str, r: dict[str, Any], peer: str, ours: str, theirs: str) -> str:
    """One speed's row: estop's time, the peer's, their ratio and both results."""
    e, p = r["estop"]["median"], r.get(peer, {}).get("median")
    return (
        f"| {speed} m/s | {fmt_time(e)} | {fmt_time(p) if p else '—'} | "
        f"{f'{p / e:.0f}×' if p else '—'} | {r[ours]:.4f} | {r.get(theirs, float('nan')):.4f} |"
    )


def optimal_section(
    c: dict[str, dict[str, float]], peers: dict[str, Any] | None, summary: list[str]
) -> list[str]:
    """The optimal profile's plan (criterion) and its peers (`bench/peers_optimal.py`)."""
    rows = [
        (f"lane change {v} m/s", c.get(f"plan_stop_optimal/lane_change/{v}"))
        for v in ("13.4", "15", "18", "20")
    ] + [
        (f"30 waypoints, random turns (seed {k})", c.get(f"plan_stop_optimal/random_30/{k}"))
        for k in (1, 3)
    ]
    out = [
        "",
        "### The optimal profile",
        "",
        '`plan_stop(..., profile="optimal")`: the profile\'s SOCP and the constrained fit, both '
        "solved by the structured interior-point method (`planning/optimal/ipm.rs`; clarabel "
        "only where it does not converge). Target ≤ 1 ms median.",
        "",
        "| path | median (Rust) |",
        "|---|---|",
    ]
    out += [f"| {name} | {fmt_time(r['median'])} ({spread(r)}) |" for name, r in rows if r]
    measured = [r["median"] for _, r in rows if r]
    if measured:
        worst = max(measured)
        summary.append(
            f"| 2 | optimal `plan_stop` ≤ 1 ms median (lane change, random 30 wp) | "
            f"worst {fmt_time(worst)} | {met(worst <= 1e-3)} |"
        )
    if not peers:
        return out
    socp = peers.get("socp", {})
    if socp:
        out += [
            "",
            "Peers on the lane change (`bench/peers_optimal.py`): cvxpy + clarabel on the same "
            "profile SOCP (two Dinkelbach steps, no steering rows) against estop's whole plan; "
            "peak = worse-axle utilisation (cvxpy: its profile on the grid; estop: the fitted "
            "trajectory, kept within 1 % of its profile).",
            "",
            "| speed | estop plan (Python) | cvxpy + clarabel SOCP | ratio | estop peak | "
            "cvxpy peak |",
            "|---|---|---|---|---|---|",
        ]
        out += [
            peer_row(v, r, "cvxpy_clarabel", "estop_peak", "cvxpy_peak") for v, r in socp.items()
        ]
    sub = peers.get("subproblem", {})
    if sub:
        out += [
            "",
            "The speed- and acceleration-limited subproblem (point-mass circle, brakes, no "
            "throttle; no jerk, no load transfer): the lowest utilisation from which a stop "
            "within the path exists, `estop.utilization_bound` (O(N) forward pass, bisection) "
            "against TOPP-RA's reachability analysis in a bisection.",
            "",
            "| speed | estop | TOPP-RA | ratio | estop u* | TOPP-RA u* |",
            "|---|---|---|---|---|---|",
        ]
        out += [peer_row(v, r, "toppra", "estop_bound", "toppra_bound") for v, r in sub.items()]
    return out


def main() -> None:
    run = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "bench"
    output = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "BENCHMARKS.md"
    c = criterion()
    peers = load(run, "peers_planning.json") or {}
    gw = load(run, "gateway_loopback.json")
    insn = load(run, "instructions.json")
    mc_peer = load(run, "peers_monte_carlo.json")
    mc1k = monte_carlo_line(run, "monte_carlo_1000.txt")
    mc_real = monte_carlo_line(run, "monte_carlo_realistic_1000.txt")
    mc_insn = load(run, "monte_carlo_instructions.json")
    tails = load(run, "campaign_tails.json") or load(run, "campaign_scale.json")
    dask = load(run, "dask_overhead.json")
    heap_text = (run / "heap.txt").read_text() if (run / "heap.txt").exists() else ""
    command = (run / "command.txt").read_text().strip() if (run / "command.txt").exists() else ""

    lines: list[str] = [
        "# Benchmarks",
        "",
        f"Written by `bench/report.py` from one run of `{command or 'make bench'}` on "
        f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}. Rerun with `make bench`.",
        "",
        "## Machine",
        "",
        *machine(),
        "",
        "Rust figures are criterion's (short measurement: `--warm-up-time 1 --measurement-time "
        "2`): the median per call with its 95 % confidence interval and the interquartile "
        "range (IQR) of the samples. Python peers are timed in the same run by "
        "`bench/timing.py` (median and IQR of 15 samples), with single-threaded BLAS. A ratio is "
        "peer median / estop median.",
        "",
        "## Summary of targets",
        "",
        "| # | target | measured | status |",
        "|---|---|---|---|",
    ]
    summary_at = len(lines)
    body: list[str] = []
    summary: list[str] = []

    # 1. Planning.
    mj = peers.get("planning", {}).get("min_jerk", {})
    body += [
        "## 1. Planning: eq. (13), both axes",
        "",
        "| waypoints | estop banded (Rust) | estop clarabel (Rust) | numpy dense KKT | "
        "clarabel (Python) | cvxpy + clarabel | banded vs numpy | banded vs clarabel-py | "
        "banded vs cvxpy |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    banded: dict[int, float] = {}
    for n in (5, 10, 30, 100):
        b = c.get(f"min_jerk/banded/{n}")
        k = c.get(f"min_jerk/clarabel/{n}")
        row = mj.get(str(n), {})
        if b is None:
            continue
        banded[n] = b["median"]

        def peer(key: str, row: dict[str, Any] = row, b: dict[str, float] = b) -> tuple[str, str]:
            p = row.get(key)
            if p is None:
                return "—", "—"
            return fmt_time(p["median"]), f"{p['median'] / b['median']:.0f}×"

        (np_t, np_r), (cl_t, cl_r), (cv_t, cv_r) = (
            peer("numpy_dense_kkt"),
            peer("clarabel_python"),
            peer("cvxpy_clarabel"),
        )
        body.append(
            f"| {n} | {fmt_time(b['median'])} ({spread(b)}) | "
            f"{fmt_time(k['median']) if k else '—'} | {np_t} | {cl_t} | {cv_t} | {np_r} | "
            f"{cl_r} | {cv_r} |"
        )
    if mj:
        body += [
            "",
            "The estop rows through the Python binding, same run (binding overhead included): "
            + ", ".join(
                f"{n} wp {fmt_time(mj[str(n)]['estop_banded']['median'])}"
                for n in (5, 10, 30, 100)
                if str(n) in mj
            )
            + ".",
        ]
    if 30 in banded:
        t30 = banded[30]
        np30 = mj.get("30", {}).get("numpy_dense_kkt", {}).get("median")
        summary.append(f"| 1 | min-jerk 30 wp ≤ 100 µs | {fmt_time(t30)} | {met(t30 <= 100e-6)} |")
        if np30:
            summary.append(
                f"| 1 | ≥ 50× faster than dense numpy KKT (30 wp) | {np30 / t30:.0f}× | "
                f"{met(np30 / t30 >= 50)} |"
            )
    mj_insn = (insn or {}).get("x86_64_min_jerk", {})
    if 5 in banded and 100 in banded:
        growth = (banded[100] / banded[30]) / (100 / 30)
        body += [
            "",
            f"Growth in time: time(100)/time(30) = {banded[100] / banded[30]:.2f} for 3.33× the "
            f"waypoints (per-waypoint cost ratio {growth:.2f}; 1.0 is exactly linear); "
            f"time(100)/time(5) = {banded[100] / banded[5]:.1f} for 20× the waypoints.",
        ]
    if mj_insn:
        counts = {int(k): v for k, v in mj_insn.items()}
        growth_i = (counts[100] / counts[30]) / (100 / 30)
        body += [
            "",
            "Growth in instructions (callgrind, one banded solve, deterministic): "
            + ", ".join(f"{n} wp {v:,.0f}" for n, v in sorted(counts.items()))
            + f"; per-waypoint cost ratio 100 vs 30 wp {growth_i:.2f} (a fixed per-call cost "
            "plus a cost per waypoint: linear).",
        ]
        summary.append(
            f"| 1 | cost linear in waypoints (per-waypoint instruction ratio 100 vs 30 wp "
            f"≤ 1.25) | {growth_i:.2f} (time: {growth:.2f}) | {met(growth_i <= 1.25)} |"
        )
    body.append("")

    # 2. plan_stop.
    ps = peers.get("planning", {}).get("plan_stop", {})
    body += [
        "## 2. `plan_stop` (constant and friction-aware re-plan)",
        "",
        "| waypoints | constant (Rust) | friction-aware (Rust) | friction-aware via Python |",
        "|---|---|---|---|",
    ]
    for n in (10, 30, 100):
        k = c.get(f"plan_stop/constant/{n}")
        f = c.get(f"plan_stop/friction_aware/{n}")
        py = ps.get(f"friction_aware/{n}")
        body.append(
            f"| {n} | {fmt_time(k['median']) if k else '—'} | "
            f"{fmt_time(f['median']) + ' (' + spread(f) + ')' if f else '—'} | "
            f"{fmt_time(py['median']) if py else '—'} |"
        )
    f30 = c.get("plan_stop/friction_aware/30")
    if f30:
        summary.append(
            f"| 2 | friction-aware `plan_stop` 30 wp ≤ 300 µs | {fmt_time(f30['median'])} | "
            f"{met(f30['median'] <= 300e-6)} |"
        )
        parts = (insn or {}).get("x86_64_plan_parts", {})
        if parts.get("plan_stop") and parts.get("friction_report"):
            body += [
                "",
                f"Where a friction-aware 30-waypoint plan's work goes (callgrind, x86-64, "
                f"deterministic): {parts['plan_stop']:,.0f} instructions, of which the friction "
                f"checks (`FrictionReport::of`, the sampled peak utilisation of each candidate) "
                f"{parts['friction_report'] / parts['plan_stop']:.0%} and the eq. (13) solves "
                f"{parts.get('min_jerk', 0) / parts['plan_stop']:.0%}."
                + (
                    " Target missed in this run: the median is above 300 µs on the loaded "
                    "machine; what bounds it is the sampled friction check above, not the QP."
                    if f30["median"] > 300e-6
                    else ""
                ),
            ]
    body += optimal_section(c, load(run, "peers_optimal.json"), summary)
    body.append("")

    # 3. Riccati.
    ric = peers.get("riccati", {})
    care = c.get("CARE solve / lqr_gain at 15 m/s")
    sched = next((v for k, v in c.items() if k.startswith("GainSchedule::mkz")), None)
    body += ["## 3. Riccati solve and gain schedule", "", "| | estop (Rust) | peer | ratio |"]
    body.append("|---|---|---|---|")
    if care and ric:
        for key, label in (
            ("scipy_solve_continuous_are", "scipy `solve_continuous_are` (+ gain)"),
            ("python_control_lqr", "python-control `lqr`"),
        ):
            p = ric["lqr_gain"][key]["median"]
            body.append(
                f"| one LQR gain at 15 m/s vs {label} | {fmt_time(care['median'])} "
                f"({spread(care)}) | {fmt_time(p)} | {p / care['median']:.0f}× |"
            )
    if sched and ric:
        p = ric["gain_schedule"]["scipy_loop"]["median"]
        n = ric["gain_schedule"]["grid_points"]
        body.append(
            f"| gain schedule ({n} speeds) vs a scipy CARE loop | {fmt_time(sched['median'])} "
            f"({spread(sched)}) | {fmt_time(p)} | {p / sched['median']:.0f}× |"
        )
    if care and ric:
        summary.append(
            f"| 3 | CARE vs scipy / python-control | "
            f"{ric['lqr_gain']['scipy_solve_continuous_are']['median'] / care['median']:.0f}× / "
            f"{ric['lqr_gain']['python_control_lqr']['median'] / care['median']:.0f}× faster | "
            "measured (no numeric target) |"
        )
    body.append("")

    # 4. Controller::step.
    step = next((v for k, v in c.items() if k.startswith("Controller::step")), None)
    lookup = c.get("GainSchedule::gain")
    body += ["## 4. `Controller::step`", ""]
    if step:
        body.append(
            f"One step on the lane change at 500 Hz, 0.2 m off the path: "
            f"{fmt_time(step['median'])} (95 % CI {fmt_time(step['lo'])}–{fmt_time(step['hi'])}, "
            f"{spread(step)})."
            + (f" Gain-schedule lookup alone: {fmt_time(lookup['median'])}." if lookup else "")
        )
        summary.append(
            f"| 4 | `Controller::step` ≤ 2 µs | {fmt_time(step['median'])} | "
            f"{met(step['median'] <= 2e-6)} |"
        )
    mpc = next((v for k, v in c.items() if k.startswith("MPC solve")), None)
    if mpc:
        body += [
            "",
            'The model-predictive law (`law="mpc"`), one solve: a `Controller::step` at 50 Hz '
            "in closed loop with the drive-by-wire plant on the friction-aware lane change from "
            "15 m/s (24 stages, ADMM with a Riccati x-update, warm-started): "
            f"{fmt_time(mpc['median'])} (95 % CI {fmt_time(mpc['lo'])}–{fmt_time(mpc['hi'])}, "
            f"{spread(mpc)}).",
        ]
        ok = mpc["median"] <= 25e-6
        summary.append(f"| 4 | MPC solve ≤ 25 µs | {fmt_time(mpc['median'])} | {met(ok)} |")
    qp = load(run, "peers_mpc.json")
    if qp:
        e = qp["estop"]
        rows = [
            f"| {name} | {fmt_time(r['time']['median'])} | {r['ratio_to_estop_cold']:.0f}× | "
            f"{r['objective_gap']:.2e} | {r['first_input_error']:.2e} |"
            for name, r in qp["peers"].items()
            if r.get("solved")
        ]
        body += [
            "",
            f"The same QP (the lane change {qp['problem']['time_s']} s in: "
            f"{qp['problem']['variables']} variables written out in full, "
            f"{qp['problem']['equalities']} equalities, {qp['problem']['inequalities']} "
            "inequalities) solved by the peers through `qpsolvers` at their default settings, "
            "cold, setup included (`bench/peers_mpc.py`); the gaps are to clarabel at 1e-9. "
            f"estop: {fmt_time(e['cold_solve_s'])} cold ({e['cold_iterations']} iterations), "
            f"{fmt_time(e['warm_step_s'])} for the warm step in the loop "
            f"({e['warm_iterations']} iteration), objective gap {e['objective_gap']:.2e}, "
            f"first input {e['first_input_error']:.2e}.",
            "",
            "| peer | time | ÷ estop cold | objective gap | first input error |",
            "|---|---|---|---|---|",
            *rows,
        ]
    body.append("")

    # 5. Monte Carlo.
    body += [
        "## 5. Monte Carlo: friction-aware lane change, the paper's noise, both plants",
        "",
        "The paper plant is section 4.3's campaign (Table 3 draws, linear tyres, ideal "
        "actuators, the paper's design vehicle in the controller); the realistic plant draws "
        "Fiala tyres, drive-by-wire actuator lags, delays and rate limits, brake efficiency, "
        "road friction and sensor noise per trial (`estop.RealisticPlant`), the MKZ "
        "controller. Today's LQR loses many realistic stops; a lost stop runs on to the "
        "timeout (10 s after the plan's end), so the realistic campaign simulates more steps "
        "per trial.",
        "",
    ]
    rows = [("paper", mc1k), ("realistic", mc_real)]
    if mc1k or mc_real:
        body += [
            "| plant, 15 m/s, 1000 trials | wall (2 threads) | µs per control step per core | "
            "trials/s per core | control steps | failures |",
            "|---|---|---|---|---|---|",
        ]
        for name, r in rows:
            if r is None:
                continue
            per_core = r["trials"] / (r["wall"] * r["threads"])
            body.append(
                f"| {name} | {r['wall']:.2f} s | {r['us_per_step_core']:.2f} | "
                f"{per_core:.1f} | {r.get('campaign_steps', 0):,.0f} | "
                f"{r.get('failures', 0):.0f} |"
            )
        body.append("")
    if mc1k:
        ok = mc1k["wall"] <= 1.0
        summary.append(
            f"| 5 | 1000 trials (paper plant, 15 m/s) ≤ 1 s wall on 2 cores | "
            f"{mc1k['wall']:.2f} s | {met(ok)} |"
        )
        if "steps" in mc1k:
            per = mc1k["controller_ns"] + mc1k["plant_ns"] + mc1k["forces_ns"] + mc1k["sensors_ns"]
            total_steps = mc1k["steps"] * mc1k["trials"]
            body.append(
                f"- Where the time goes (one nominal run on one thread, "
                f"{mc1k['steps']:.0f} control steps per run at 500 Hz): controller "
                f"{mc1k['controller_ns']:.0f} ns, plant step {mc1k['plant_ns']:.0f} ns, "
                f"forces {mc1k['forces_ns']:.0f} ns, sensors {mc1k['sensors_ns']:.0f} ns per "
                f"step. 1000 trials are {total_steps / 1e6:.2f} M control steps: at "
                f"{per:.0f} ns each on {mc1k['threads']:.0f} cores that is "
                f"{total_steps * per * 1e-9 / mc1k['threads']:.2f} s; 1 s would need ≤ "
                f"{1e9 * mc1k['threads'] / total_steps:.0f} ns per step."
            )
        if not ok:
            body.append(
                "- Target missed: the campaign is bounded by (control steps) × (cost per "
                "step) / cores. The instruction counts below are the load-independent measure."
            )
    if mc_insn:
        body.append(
            "- Instructions per control step (callgrind, `bench/monte_carlo_instructions.py`: "
            "sensors, controller, plant, summary and per-trial set-up, 10 trials at 15 m/s): "
            + ", ".join(
                f"{name} {v['per_step']:,.0f}"
                + (
                    f" (was {PREVIOUS_INSTRUCTIONS[name]:,} before the step was made cheaper)"
                    if name in PREVIOUS_INSTRUCTIONS
                    else ""
                )
                for name, v in mc_insn.items()
            )
            + "."
        )
        summary.append(
            "| 5 | instructions per control step, paper / realistic | "
            + " / ".join(f"{v['per_step']:,.0f}" for v in mc_insn.values())
            + " | measured |"
        )
    if mc1k and mc_real:
        per_trial = {n: r["wall"] * r["threads"] / r["trials"] for n, r in rows if r is not None}
        ratio = per_trial["realistic"] / per_trial["paper"]
        summary.append(
            f"| 5 | realistic campaign within 2× the paper's per trial | {ratio:.2f}× | "
            f"{met(ratio <= 2.0)} |"
        )
        summary.append(
            "| 5 | trials/s per core, paper / realistic | "
            + " / ".join(f"{1 / per_trial[n]:.1f}" for n in ("paper", "realistic"))
            + " | measured |"
        )
    if mc_peer and mc1k:
        rust_per_trial_core = mc1k["wall"] * mc1k["threads"] / mc1k["trials"]
        ratio = mc_peer["seconds_per_trial"] / rust_per_trial_core
        body.append(
            f"- Peer: a straightforward numpy implementation of the same closed loop "
            f"(`bench/peers_monte_carlo.py`; its own plant, filter and controller code, a "
            f"timing peer): {mc_peer['trials_run']} trials run, "
            f"{mc_peer['seconds_per_trial']:.2f} s per trial on one core "
            f"({mc_peer['us_per_step']:.0f} µs per step), extrapolated to 1000 trials: "
            f"{mc_peer['extrapolated_1000_trials_one_core_s']:.0f} s on one core, "
            f"{mc_peer['extrapolated_1000_trials_two_cores_s']:.0f} s on two at best. "
            f"estop per trial per core: {rust_per_trial_core * 1e3:.1f} ms: "
            f"**{ratio:.0f}× faster**."
        )
        summary.append(f"| 5 | ratio to numpy closed loop | {ratio:.0f}× | measured |")
    body.append("")
    if tails:
        body += tail_tables(tails, summary)
    if dask:
        body += [
            "### The Dask executor on a LocalCluster",
            "",
            f"`bench/dask_overhead.py`: {dask['trials']} realistic trials at 15 m/s in one "
            f"process (2 threads) {dask['single_process_s']:.2f} s; on a LocalCluster of two "
            f"single-threaded worker processes in chunks of {dask['chunk']} "
            f"{dask['dask_s']:.2f} s ({100 * dask['overhead']:+.0f} %), after "
            f"{dask['cluster_startup_s']:.2f} s to start the cluster; results identical: "
            f"{'yes' if dask['identical'] else '**no**'}.",
            "",
        ]
        summary.append(
            f"| 5 | Dask LocalCluster overhead (2 workers) | {100 * dask['overhead']:+.0f} % "
            f"(+{dask['cluster_startup_s']:.1f} s start-up), identical: "
            f"{'yes' if dask['identical'] else 'no'} | measured |"
        )

    # 6. Gateway.
    body += ["## 6. Gateway on loopback (release binary, socketcand on 127.0.0.1)", ""]
    if gw:
        pt, st = gw["pass_through"], gw["stop"]
        body += [
            f"Binary: `{Path(gw['binary']).relative_to(ROOT) if gw['binary'].startswith(str(ROOT)) else gw['binary']}`"  # noqa: E501
            f", harness `bench/gateway_loopback.py` (5000 frames each way at 1000 frames/s).",
            "",
            "| pass-through latency | p50 | p99 | max |",
            "|---|---|---|---|",
        ]
        for key, label in (
            ("gateway_autonomy_to_vehicle_us", "in the gateway, autonomy → vehicle (rx→tx)"),
            ("gateway_vehicle_to_autonomy_us", "in the gateway, vehicle → autonomy (rx→tx)"),
            ("end_to_end_autonomy_to_vehicle_us", "end to end via Python client, a → v"),
            ("end_to_end_vehicle_to_autonomy_us", "end to end via Python client, v → a"),
        ):
            q = pt[key]
            body.append(
                f"| {label} | {fmt_time(q['p50'] * 1e-6)} | {fmt_time(q['p99'] * 1e-6)} | "
                f"{fmt_time(q['max'] * 1e-6)} |"
            )
        worst_p99 = max(
            pt["gateway_autonomy_to_vehicle_us"]["p99"], pt["gateway_vehicle_to_autonomy_us"]["p99"]
        )
        rss = max(
            st["rss_bytes_after_stop"].get("VmHWM", 0), pt["rss_bytes_passive"].get("VmHWM", 0)
        )
        ci = st["command_interval_ms"]
        jit = st["command_interval_jitter_ms"]
        body += [
            "",
            "The in-gateway figure is the added latency (the gateway's own receive and send "
            "timestamps of the same frame, from its candump log, 1 µs resolution); the "
            "end-to-end figure adds "
            "two TCP hops and python-can on a loaded machine and is an upper bound.",
            "",
            f"- Trigger to first command: {st['trigger_to_first_command_us'] / 1e3:.2f} ms "
            f"after the trigger instant (last autonomy command + 50 ms timeout; silence to "
            f"first own BrakeCmd {st['silence_to_first_command_ms']:.1f} ms).",
            f"- Command period during the stop (own SteeringCmd, gateway timestamps; the "
            f"default command rate is 50 Hz, 20 ms): median "
            f"{ci['p50']:.3f} ms, min {ci['min']:.3f}, p99 {ci['p99']:.3f}, max "
            f"{ci['max']:.3f} ms; jitter |Δ − median| p99 {jit['p99_abs']:.3f} ms, max "
            f"{jit['max_abs']:.3f} ms, σ {jit['stdev']:.3f} ms; deadline misses reported by the "
            f"gateway: {st['deadline_misses']}.",
            f"- Resident memory: VmRSS {st['rss_bytes_after_stop'].get('VmRSS', 0) / 1e6:.2f} "
            f"MB after the stop, peak (VmHWM, passive or stopping) {rss / 1e6:.2f} MB "
            f"({rss / 2**20:.2f} MiB).",
        ]
        if worst_p99 > 100:
            body.append(
                f"- Pass-through p99 target missed: {worst_p99:.0f} µs in this run (p50 "
                f"{pt['gateway_autonomy_to_vehicle_us']['p50']:.0f} µs). The tail is "
                "scheduling, not work: forwarding a frame takes microseconds (the median), but "
                "the gateway's threads share 2 cores with this harness's four Python threads "
                "(2000 frames/s sent and received), the gateway's control loop and whatever "
                "else the shared machine runs; a frame that arrives while no core is free "
                "waits for one."
            )
        summary += [
            f"| 6 | trigger to first command ≤ one control period (2 ms) | "
            f"{st['trigger_to_first_command_us'] / 1e3:.2f} ms | "
            f"{met(st['trigger_to_first_command_us'] <= 2000)} |",
            f"| 6 | pass-through added latency p99 ≤ 100 µs | {worst_p99:.0f} µs | "
            f"{met(worst_p99 <= 100)} |",
            f"| 6 | command-period jitter | p99 {jit['p99_abs']:.3f} ms | measured |",
            f"| 6 | resident memory ≤ 8 MB | {rss / 1e6:.2f} MB peak | {met(rss <= 8e6)} |",
        ]
    else:
        body.append("Not measured in this run (see `make bench`'s output).")
    body.append("")

    # 7. Pi Zero 2.
    body += ["## 7. Pi Zero 2 estimate", ""]
    if insn:
        body += [
            "Instruction counts from `examples/one_plan_one_step` (`bench/instructions.py`): "
            "one friction-aware `plan_stop` of the 30-waypoint lane change from 15 m/s, and one "
            f"`Controller::step` averaged over the first {insn['steps']} steps of that stop. "
            "x86-64: callgrind (instructions retired). aarch64 (Cortex-A53 build): qemu-user "
            "7.2 has no plugin support in Debian, so the count is qemu's own trace in "
            "single-step mode (one logged block per guest instruction). Time at 1 GHz with "
            f"IPC {PI_IPC} (IPC {PI_IPC_LOW} in brackets, a pessimistic in-order A53).",
            "",
            "| | x86-64 instructions | aarch64 instructions | Pi Zero 2 time | paper |",
            "|---|---|---|---|---|",
        ]
        x86 = insn.get("x86_64_callgrind", {})
        arm = insn.get("aarch64_qemu", {})
        for key, label, paper in (
            ("plan", "one plan (30 wp, friction-aware)", f"{PAPER_PLAN_S} s (QP on the Pi)"),
            ("step", "one control step", f"{1e3 / PAPER_RATE_HZ:.2f} ms period (700 Hz)"),
        ):
            n = arm.get(key) or x86.get(key)
            t = n / (PI_IPC * PI_HZ)
            t_low = n / (PI_IPC_LOW * PI_HZ)
            body.append(
                f"| {label} | {x86.get(key, 0):,.0f} | "
                f"{arm[key] if arm else 0:,.0f} | {fmt_time(t)} ({fmt_time(t_low)}) | {paper} |"
            )
            if key == "plan":
                summary.append(
                    f"| 7 | Pi plan vs paper's 0.5 s | {fmt_time(t)} "
                    f"({PAPER_PLAN_S / t:.0f}× less) | estimate |"
                )
            else:
                summary.append(
                    f"| 7 | Pi control step vs 700 Hz | {fmt_time(t)} → "
                    f"{1 / t:,.0f} Hz possible ({1 / t / PAPER_RATE_HZ:.0f}× 700 Hz) | estimate |"
                )
        mpc_n = insn.get("aarch64_mpc_step") or insn.get("x86_64_mpc_step")
        if mpc_n:
            t = mpc_n / (PI_IPC * PI_HZ)
            t_low = mpc_n / (PI_IPC_LOW * PI_HZ)
            body.append(
                f"| one MPC step (one QP solve, mean of the first {insn.get('mpc_steps', 0)} "
                f"steps at 50 Hz) | {insn.get('x86_64_mpc_step', 0):,.0f} | "
                f"{insn.get('aarch64_mpc_step', 0):,.0f} | {fmt_time(t)} ({fmt_time(t_low)}) | "
                "20 ms period (50 Hz) |"
            )
            summary.append(
                f"| 7 | Pi MPC step ≤ 2 ms | {fmt_time(t)} ({fmt_time(t_low)} at IPC "
                f"{PI_IPC_LOW}) | estimate, {met(t <= 2e-3)} |"
            )
        if not arm:
            body.append("")
            body.append("aarch64 count not available in this run: the time uses the x86 count.")
    body.append("")

    # 8. Heap.
    m = re.search(r"peak heap (\d+) B", heap_text)
    body += ["## 8. Memory: peak heap of a 30-waypoint plan", ""]
    if m:
        peak = int(m.group(1))
        body.append(
            f"Counting global allocator (`crates/estop-core/tests/heap.rs`, release build): one "
            f"friction-aware `plan_stop` of 30 waypoints peaks at **{peak:,} B "
            f"({peak / 1024:.1f} KiB)** of heap above what was in use before it; the test "
            "asserts ≤ 256 KiB and that `Controller::step` allocates nothing over a whole stop."
        )
        summary.append(
            f"| 8 | plan peak heap ≤ 256 KB | {peak / 1024:.1f} KiB | {met(peak <= 256 * 1024)} |"
        )
    body.append("")

    lines[summary_at:summary_at] = summary
    lines += ["", *body]
    output.write_text("\n".join(lines).rstrip() + "\n")
    print(f"wrote {output}")


if __name__ == "__main__":
    main()
