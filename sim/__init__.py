"""The truth world: physics models (sim.models), truth state and propagation, scenarios."""

from sim import jit as _jit

_jit.configure()  # before any kernel is defined: numba picks its cache locator then
