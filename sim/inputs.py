"""Declared inputs of sim components.

A component (wheel, thruster, array, battery, sensor, transmitter) declares the inputs that
commands and faults may drive, with their nominal values. Faults act only through these declared
inputs (``component.inputs.set(name, value)``), never by reassigning attributes of the component.
An undeclared name is an error that names the component and what it declares.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Changes of any DeclaredInputs in this process (a cheap "has anything changed?" for readers
#: that cache what they derive from many components' inputs; each keeps its own ``version``).
CHANGES = [0]


class DeclaredInputs:
    """A fixed set of named inputs with nominal values."""

    __slots__ = ("_nominal", "_owner", "_values", "version")

    def __init__(self, owner: str, **nominal: Any) -> None:
        self._owner = owner
        self._nominal = dict(nominal)
        self._values = dict(nominal)
        #: Counts the changes (set, reset): a reader that caches what it derives from the
        #: inputs (sim.sensors.groups) re-derives only when this has moved.
        self.version = 0

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._nominal)

    def set(self, name: str, value: Any) -> None:
        if name not in self._nominal:
            raise KeyError(
                f"{self._owner} has no input {name!r}; it declares {sorted(self._nominal)}"
            )
        self._values[name] = value
        self.version += 1
        CHANGES[0] += 1

    def reset(self, name: str | None = None) -> None:
        """Back to nominal (one input, or all)."""
        if name is None:
            self._values = dict(self._nominal)
            self.version += 1
            CHANGES[0] += 1
        else:
            self.set(name, self._nominal[name])

    def get(self, name: str) -> Any:
        return self._values[name]

    def __getitem__(self, name: str) -> Any:
        return self._values[name]

    def is_nominal(self) -> bool:
        return all(
            self._values[k] is v or bool(np.array_equal(self._values[k], v))
            for k, v in self._nominal.items()
        )

    def __repr__(self) -> str:
        return f"DeclaredInputs({self._owner!r}, {self._values!r})"
