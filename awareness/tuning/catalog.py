"""What can be tuned (:mod:`awareness.tuning`), without the machinery: the filters, their noise
figures and the default sets, so that the command line builds its parser and help without
importing scipy, the filters and the harness."""

from __future__ import annotations

import dataclasses

#: The filters the replay builds.
FILTERS: tuple[str, ...] = ("attitude", "soc")


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A noise figure a filter assumes: ``name`` (the field it replaces, unit in the name),
    ``filter`` (one of :data:`FILTERS`), ``doc``, and ``truth_is_nominal``: whether the truth
    draws its noise from the design's figure (a sensor's noise), or is a model allowance with
    no one figure in the truth (the truth's current sensor has no bias; the voltage model's
    error is whatever the onboard model leaves out), its truth then NaN."""

    name: str
    filter: str
    doc: str
    truth_is_nominal: bool = True


PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        Parameter("sigma_v_rad_sqrt_s", "attitude", "gyro angle random walk (ARW)"),
        Parameter("sigma_u_rad_s1p5", "attitude", "gyro rate random walk of the bias (RRW)"),
        Parameter("sigma_cross_rad", "attitude", "star tracker noise across the boresight"),
        Parameter("sigma_about_rad", "attitude", "star tracker noise about the boresight"),
        Parameter("current_sigma_a", "soc", "battery current noise (the SoC process noise)"),
        Parameter(
            "bias_walk_a_sqrt_s", "soc", "current-sensor bias random walk", truth_is_nominal=False
        ),
        Parameter(
            "resistance_rel_sigma",
            "soc",
            "voltage model's IR-drop allowance (fraction)",
            truth_is_nominal=False,
        ),
    )
}


#: What :func:`tune` fits when not told: every noise figure of the filter that the data can
#: hold. The attitude filter's all four (the rate random walk reported not identified in a
#: short run). The SoC filter's current noise and its voltage model's resistance allowance:
#: with the allowance left at its ``[estimation]`` 0.03 the voltage NIS stays conservative
#: (0.85 over 2 x 30 min, README "Consistency"), whatever the current noise; the bias walk
#: (the truth's current sensor has no bias) is not identified, and left out.
DEFAULT_PARAMETERS: dict[str, tuple[str, ...]] = {
    "attitude": ("sigma_v_rad_sqrt_s", "sigma_u_rad_s1p5", "sigma_cross_rad", "sigma_about_rad"),
    "soc": ("current_sigma_a", "resistance_rel_sigma"),
}


__all__ = ["DEFAULT_PARAMETERS", "FILTERS", "PARAMETERS", "Parameter"]
