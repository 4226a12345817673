"""The fast constructors of the types that cross the knowledge seam every control step
(Knowledge.trusted, Command.trusted) make what their dataclass constructors make."""

from __future__ import annotations

import dataclasses

import numpy as np

from awareness.onboard.knowledge import Knowledge
from sim.models.interfaces import Command


def test_knowledge_trusted_is_the_dataclass_s_knowledge():
    arrays = [np.arange(3.0) + k for k in range(8)]
    args = (12.5, "perfect", *arrays, 0.75, 177.0, 2e8, 4.0)
    a, b = Knowledge(*args), Knowledge.trusted(*args)
    assert type(b) is Knowledge and a == b
    for f in dataclasses.fields(Knowledge):  # every field, the defaults included
        assert getattr(a, f.name) is getattr(b, f.name) or getattr(a, f.name) == getattr(
            b, f.name
        ), f.name
    assert b.health == {} and b.innovations == () and b.P_attitude is None
    assert Knowledge.trusted(*args).health is not b.health  # a mapping of its own


def test_command_trusted_is_the_dataclass_s_command():
    tau = np.array([1e-3, -2e-3, 0.0, 4e-3])
    a, b = Command(3.0, "wheels", tau), Command.trusted(3.0, "wheels", tau)
    assert type(b) is Command and (a.t_s, a.target, a.value, a.meta) == (
        b.t_s,
        b.target,
        b.value,
        b.meta,
    )
    assert Command.trusted(3.0, "wings", 0.1).meta is not b.meta
