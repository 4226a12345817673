"""Uncertainty propagation (issue 20): linearisation, the unscented transform and Monte Carlo
through a model or a chain of models (:mod:`.propagate`), the paper's three chains built from the
toolkit's own models (:mod:`.chains`), their figures (:mod:`.plots`) and ``awareness propagate``
(:mod:`.cli`). DESIGN.md, "What it is for" (3); paper Example ex:navigation-uncertainty.

Import from the modules (``from awareness.uncertainty.propagate import propagate, Chain,
Model``): this package imports nothing, so that the command line can build its parser from
:mod:`.catalog` without loading filterpy, scipy and the flight software.
"""
