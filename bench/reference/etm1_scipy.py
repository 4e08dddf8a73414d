"""Reference implementation of the etic ETM1 loop in SciPy, used by the benchmarks to cross-check event times and to time a well-known solver side by side.

Model (event-triggered impulsive control with actuation delay):

    x' = A x + B h(x),  A = -I,  h(x) = clip(x, -1, 1) componentwise,
    u_k = C(t_k) x(t_k),  x(t_k + tau) = x((t_k + tau)^-) + u_k.

ETM1 (continuous monitoring): t_1 = inf{t >= 0 : ||x(t)|| >= a e^{-bt}},
t_{k+1} = inf{t >= t_k + tau : ||x(t)|| >= a e^{-bt}}; nothing is monitored in
(t_k, t_k + tau). If the norm is already on or above the line right after an
impulse, the next event is at once (t_{k+1} = t_k + tau).

The loop is a chain of solve_ivp(method="DOP853") segments: integrate from the
current time with a terminal event phi(t, x) = ||x|| - a e^{-bt} (direction +1)
until it fires or the horizon is reached; then integrate without events exactly
to t_k + tau, apply the jump and repeat. Event times are located by solve_ivp's
root finder on the DOP853 dense output.

Horizon convention (same as the Rust loop): an event found at t_k <= horizon is
reported; its impulse is applied only if t_k + tau <= horizon, otherwise its
t_impulse / norm fields are null. "impulses" counts impulses actually applied.

Usage (python3 of the bench's environment, bench/reference/venv.sh):
    python3 etm1_scipy.py events --horizon 10 --rtol 1e-13 --atol 1e-15
    python3 etm1_scipy.py time   --horizon 10 --rtol 1e-10 --repeat 7

The fixture etm1_scipy_events.json, read by the bench's tests where SciPy may be missing, is
    python3 etm1_scipy.py events --horizon 10 --rtol 1e-13 --atol 1e-15 > etm1_scipy_events.json

Defaults: horizon 10, rtol 1e-11, atol 1e-12.
"""

import argparse
import json
import math
import statistics
import sys
import time

import numpy as np
import scipy
from scipy.integrate import solve_ivp

# --- model ------------------------------------------------------------------

A_DIAG = -1.0  # A = -I
B = np.array(
    [
        [1.25, -3.2, -3.2],
        [-3.2, 1.1, -4.4],
        [-3.2, 4.4, 1.0],
    ]
)
X0 = (0.1, 0.2, -0.1)

LINE_A = 0.294
LINE_B = 0.1
TAU = 0.05


def rhs(_t, x):
    """x' = -x + B clip(x, -1, 1)."""
    return A_DIAG * x + B @ np.clip(x, -1.0, 1.0)


def gain(t):
    """The time-varying impulse gain C(t)."""
    return np.array(
        [
            [-1.0, 0.0, -0.4 * math.cos(math.pi * t)],
            [0.0, -1.0 - 0.4 * math.sin(math.pi * t), 0.0],
            [-0.4 * math.sin(2.0 * t), 0.0, -1.0],
        ]
    )


def line(t):
    return LINE_A * math.exp(-LINE_B * t)


def norm(x):
    return float(np.linalg.norm(x))


def crossing(t, x):
    """phi(t, x) = ||x|| - a e^{-bt}; the event fires when it rises through 0."""
    return norm(x) - line(t)


crossing.terminal = True
crossing.direction = 1.0


# --- loop -------------------------------------------------------------------


def run_loop(horizon, rtol, atol, x0=X0):
    """Runs the ETM1 loop over [0, horizon]. Returns (events, final_norm, impulses)."""
    t = 0.0
    x = np.array(x0, dtype=float)
    events = []
    impulses = 0
    # Guard against a pile-up of events at one instant (not expected here).
    max_events = 1_000_000

    while t < horizon and len(events) < max_events:
        # 1. Find the next event t_k >= t (or reach the horizon).
        if crossing(t, x) >= 0.0:
            # Already on/above the line (e.g. right after an impulse): event at once.
            t_event, x_event = t, x
        else:
            sol = solve_ivp(
                rhs,
                (t, horizon),
                x,
                method="DOP853",
                rtol=rtol,
                atol=atol,
                events=crossing,
            )
            if sol.status == -1:
                raise RuntimeError(f"solve_ivp failed at t={sol.t[-1]}: {sol.message}")
            if sol.status != 1:  # horizon reached, no event
                t, x = float(sol.t[-1]), sol.y[:, -1]
                break
            t_event = float(sol.t_events[0][0])
            x_event = sol.y_events[0][0]

        k = len(events) + 1
        u = gain(t_event) @ x_event
        record = {
            "k": k,
            "t_event": t_event,
            "norm_at_event": norm(x_event),
            "t_impulse": None,
            "norm_before_impulse": None,
            "norm_after_impulse": None,
        }
        events.append(record)

        # 2. Integrate without monitoring to t_k + tau (or to the horizon).
        fire_at = t_event + TAU
        t_end = min(fire_at, horizon)
        if t_end > t_event:
            sol = solve_ivp(
                rhs,
                (t_event, t_end),
                x_event,
                method="DOP853",
                rtol=rtol,
                atol=atol,
            )
            if sol.status == -1:
                raise RuntimeError(f"solve_ivp failed at t={sol.t[-1]}: {sol.message}")
            x = sol.y[:, -1]
        else:
            x = x_event
        t = t_end
        if fire_at > horizon:
            break

        # 3. Apply the delayed impulse.
        record["t_impulse"] = fire_at
        record["norm_before_impulse"] = norm(x)
        x = x + u
        record["norm_after_impulse"] = norm(x)
        impulses += 1
        t = fire_at

    return events, norm(x), impulses


# --- command line -------------------------------------------------------------


def cmd_events(args):
    events, final_norm, impulses = run_loop(args.horizon, args.rtol, args.atol)
    doc = {
        "solver": "scipy DOP853",
        "scipy_version": scipy.__version__,
        "command": " ".join(["etm1_scipy.py"] + sys.argv[1:]),
        "rtol": args.rtol,
        "atol": args.atol,
        "horizon": args.horizon,
        "events": events,
        "impulses": impulses,
        "final_norm": final_norm,
    }
    json.dump(doc, sys.stdout, indent=1)
    sys.stdout.write("\n")


def cmd_time(args):
    samples = []
    impulses = None
    for _ in range(args.repeat):
        start = time.perf_counter()
        _, _, impulses = run_loop(args.horizon, args.rtol, args.atol)
        samples.append((time.perf_counter() - start) * 1e3)
    median_ms = statistics.median(samples)
    doc = {
        "solver": "scipy DOP853",
        "scipy_version": scipy.__version__,
        "horizon": args.horizon,
        "rtol": args.rtol,
        "atol": args.atol,
        "repeat": args.repeat,
        "median_ms": median_ms,
        "min_ms": min(samples),
        "ms_per_10_model_s": median_ms * 10.0 / args.horizon,
        "impulses": impulses,
    }
    json.dump(doc, sys.stdout, indent=1)
    sys.stdout.write("\n")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name, func, help_text in (
        ("events", cmd_events, "print the event list as JSON"),
        ("time", cmd_time, "time the whole loop, print JSON"),
    ):
        p = sub.add_parser(name, help=help_text)
        p.add_argument("--horizon", type=float, default=10.0)
        p.add_argument("--rtol", type=float, default=1e-11)
        p.add_argument("--atol", type=float, default=1e-12)
        if name == "time":
            p.add_argument("--repeat", type=int, default=7)
        p.set_defaults(func=func)
    args = parser.parse_args(argv)
    if args.horizon <= 0.0:
        parser.error("--horizon must be positive")
    if getattr(args, "repeat", 1) < 1:
        parser.error("--repeat must be at least 1")
    args.func(args)


if __name__ == "__main__":
    main()
