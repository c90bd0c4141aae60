"""The vessel's Allocator FMU alone under ``fmpy.simulate_fmu``: PAN on a growing demand.

The demand v(t) turns in the surge-sway plane and grows until the six thrusters (|u| <= 1,
B of equation (55)) can no longer produce it: the status goes from 0 (exact) to 1 (scaled
along v, equations (42)-(43)) and u stays within its bounds throughout. The estimator is off
(``adaptive = False``), so y is not needed.

    python examples/allocator_fmu.py [--stop-time T] [--fmu PATH] [--out DIR]
"""

import argparse
from pathlib import Path

import numpy as np
from fmpy import simulate_fmu
from fmpy.util import write_csv

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--stop-time", type=float, default=60.0, help="s (default 60)")
parser.add_argument("--fmu", type=Path, default=Path("build/fmus/Allocator_n3m6.fmu"))
parser.add_argument("--out", type=Path, default=Path("out/examples/allocator_fmu"))
args = parser.parse_args()

step = 0.2785  # the vessel's sampling time, 0.1 bis
t = np.arange(0.0, args.stop_time + step, step)
magnitude = 0.04 * t / args.stop_time  # bis force, up to about twice what the thrusters give
signals = np.zeros(t.size, dtype=[("time", float)] + [(f"{n}[{i}]", float)
                                                       for n in "vy" for i in (1, 2, 3)])
signals["time"] = t
signals["v[1]"] = magnitude * np.cos(0.05 * t)
signals["v[2]"] = magnitude * np.sin(0.05 * t)
signals["v[3]"] = 0.2 * signals["v[2]"]

result = simulate_fmu(args.fmu, stop_time=args.stop_time, step_size=step, input=signals,
                      start_values={"method": "pan", "adaptive": False, "excitation": 0.0},
                      output=[f"u[{j}]" for j in range(1, 7)] + ["status", "iterations"])

u = np.column_stack([result[f"u[{j}]"] for j in range(1, 7)])
print(f"{'t [s]':>7} {'|v|':>8} {'status':>6}  u")
for row in range(0, len(result), max(1, len(result) // 12)):
    time = result["time"][row]
    v = np.interp(time, t, magnitude)
    status = result["status"][row]
    print(f"{time:7.2f} {v:8.4f} {status:6d}  {np.array2string(u[row], precision=3)}")
print(f"max |u| = {np.abs(u).max():.6f} (bound 1); statuses seen: "
      f"{sorted(int(s) for s in set(result['status']))}")
args.out.mkdir(parents=True, exist_ok=True)
write_csv(args.out / "allocator.csv", result)
print("wrote", args.out / "allocator.csv")
