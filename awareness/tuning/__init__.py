"""Estimator tuning by likelihood (ground software, outside awareness.onboard).

:mod:`awareness.tuning.replay` simulates seeded runs once and replays their recorded
measurements through the onboard filters built with candidate noise parameters;
:mod:`awareness.tuning.fit` maximises the innovations' log-likelihood over the runs
(scipy.optimize) and checks NIS and NEES against their chi-square bands before and after;
:mod:`awareness.tuning.cli` is ``awareness tune``.
"""
