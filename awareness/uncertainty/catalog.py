"""The names ``awareness propagate`` offers, importable without the models (the command line
builds its parser from them on every ``awareness`` call; :mod:`.chains` and :mod:`.propagate`
import filterpy, scipy and the flight software, about 1.5 s)."""

from __future__ import annotations

__all__ = ["CHAIN_KEYS", "RATE_MODES"]

#: The chains by their command-line name (:data:`awareness.uncertainty.chains.CASES` keys):
#: (a) attitude to link throughput, (b) orbit knowledge at a TCM to the miss, (c) array health
#: and attitude to the recharge time.
CHAIN_KEYS: tuple[str, ...] = ("link", "tcm", "recharge")

#: The rate modes of chain (a): ``"planned"`` (the toolkit's link: the rate planned before the
#: pass from the predicted C/N0 on boresight and held, sim.models.comms docstring, so that a
#: pointing loss lowers the delivered Eb/N0 and the ARQ term acts), ``"adaptive"`` (eq:data-rate
#: evaluated at the realised C/N0, the paper's low-fidelity reading: the rate follows the loss and
#: the delivered Eb/N0 stays at the required one plus the margin).
RATE_MODES: tuple[str, ...] = ("planned", "adaptive")
