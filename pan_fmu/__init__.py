"""pan-fmu: adaptive fault-tolerant control allocation as FMI co-simulation components.

The allocation method is PAN, "pseudo inverse along the null space" (Tohidi, Khaki Sedigh &
Buzorgnia, Int. J. Robust Nonlinear Control 26, 2016), adapted on line by recursive least squares
estimation of actuator effectiveness. Pure numerics live in this package and never import FMI;
the FMU slaves in ``models/`` are thin adapters over it.
"""

__version__ = "0.1.0"
