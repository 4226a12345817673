"""What the spacecraft knows (awareness.onboard) and the tools to study it (awareness.harness).

awareness.onboard is flight software: it sees only measurements and commands. It may import
sim.models and nothing else of sim, and nothing of faults or awareness.harness
(machine-checked by tests/test_import_boundary.py).
"""

from sim import jit as _jit  # the kernels' cache directory, before any kernel is defined

_jit.configure()
