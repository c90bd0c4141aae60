"""Co-simulating your own FMUs with the allocator: a hexacopter plant and controller of your own,
the Allocator FMU exported from its vehicle file, packed into an SSP and run by our master.

``examples/own_fmus/hexacopter_plant.py`` and ``hexacopter_controller.py`` are slave scripts
(``pan_fmu.fmi.slave.BlockSlave``: every output declares the inputs it depends on directly), built
here into FMUs that ``fmpy validate`` accepts; ``examples/vehicles/hexacopter.toml`` is exported
as ``pan-fmu export allocator`` exports it. The three are wired element by element, packed with
``pack_ssp`` (which checks every connection as the master does) and run under the chosen
algorithm; motor 2 keeps half its thrust from 8 s, the allocator's estimate finds it.
See docs/cosimulating-your-fmus.md.

    python examples/cosimulate_own_fmus.py [--stop-time T] [--algorithm A] [--out DIR]
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

from pan_fmu.cosim import Component, Connection, System, pack_ssp, simulate
from pan_fmu.fmi.build import build_fmu, compile_front
from pan_fmu.fmi.export import export_allocator

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--stop-time", type=float, default=20.0, help="s (default 20)")
parser.add_argument("--algorithm", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
parser.add_argument("--out", type=Path, default=Path("out/examples/cosimulate_own_fmus"))
args = parser.parse_args()

HERE = Path(__file__).resolve().parent
fmus = args.out / "fmus"
with tempfile.TemporaryDirectory() as scratch:
    front = compile_front(Path(scratch))  # the FMUs' native front: their calls made in C
    plant = build_fmu(HERE / "own_fmus" / "hexacopter_plant.py", fmus, front)
    controller = build_fmu(HERE / "own_fmus" / "hexacopter_controller.py", fmus, front)
    allocator = export_allocator(HERE / "vehicles" / "hexacopter.toml", fmus, front)
print("built", plant.name, controller.name, allocator.name, "(each checked by fmpy validate)")

# the allocator pairs each y with the command that produced it: one output ago when the plant
# steps first (Gauss-Seidel), two under Jacobi (each of the links u -> plant, plant -> y is
# one step late). Its default, measurement_delay = 0, finds that itself; the output `delay`
# says which it uses.
links = [("plant", f"q[{i}]", "controller", f"q[{i}]") for i in range(1, 5)]
links += [("plant", f"dq[{i}]", "controller", f"dq[{i}]") for i in range(1, 5)]
links += [("controller", f"v[{i}]", "allocator", f"v[{i}]") for i in range(1, 5)]
links += [("plant", f"y[{i}]", "allocator", f"y[{i}]") for i in range(1, 5)]
links += [("allocator", f"u[{j}]", "plant", f"u[{j}]") for j in range(1, 7)]
system = System(
    "hexacopter",
    (Component("plant", plant), Component("controller", controller),
     Component("allocator", allocator)),
    tuple(Connection(*link) for link in links), stop_time=args.stop_time, step_size=0.01)
ssp = pack_ssp(system, args.out / "hexacopter.ssp")
print("packed", ssp)

result = simulate(ssp, algorithm=args.algorithm)
w_hat = np.column_stack([result[f"allocator.w_hat[{j}]"] for j in range(1, 7)])
u = np.column_stack([result[f"allocator.u[{j}]"] for j in range(1, 7)])
print(f"{'t [s]':>6} {'altitude':>8} {'status':>6}  w_hat (motors 1-6)")
for row in range(0, len(result), 100):
    print(f"{result['time'][row]:6.2f} {result['plant.q[1]'][row]:8.4f} "
          f"{result['allocator.status'][row]:6d}  {np.array2string(w_hat[row], precision=2)}")
print(f"{args.algorithm}: {result.status}, {len(result)} rows, {len(result.warnings)} warnings; "
      f"u within [{u.min():.3f}, {u.max():.3f}]; final w_hat[2] = {w_hat[-1, 1]:.3f}; "
      f"measurement delay found: {result['allocator.delay'][-1]}")
