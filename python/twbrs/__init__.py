"""twbrs: flutter and limit-cycle analysis of swept composite wings.

Reduced-order model of Farsadi, Rahmanian & Kayran (J. Fluids Struct. 92, 2020, 102812): a cantilever beam
reduced on its linear modes, strip aerodynamics from compressible indicial functions with lag states, linear
flutter from the state matrix, RK4 time integration in a Rust core, and the post-critical analysis of
:mod:`twbrs.dynamics` (bifurcation diagrams, spectra, Poincaré sections, Lyapunov exponents).

Quick start::

    import twbrs
    case = twbrs.cases.load("goland")
    result = twbrs.flutter(case)
    print(result.critical)
"""

from . import cases, dynamics
from ._checks import TwbrsInputError
from .case import Case
from .flutter import CriticalPoint, FlutterResult, flutter
from .simulate import SimulationResult, simulate
from .system import System, SystemBuilder

__version__ = "0.1.0"

__all__ = [
    "Case",
    "CriticalPoint",
    "FlutterResult",
    "SimulationResult",
    "System",
    "SystemBuilder",
    "TwbrsInputError",
    "cases",
    "dynamics",
    "flutter",
    "simulate",
]
