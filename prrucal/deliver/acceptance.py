"""The acceptance verdict: a measurement's 3-D errors against the machine's limits.

The limits are robot.yaml ``acceptance: {rms, max}`` (mm, :class:`prrucal.model.robot.
Acceptance`) or ``report --accept RMS[,MAX]``; the figures are validate's for the held-out
targets (or for a verification run after compensation): the 3-D distance between measured
and predicted (or commanded) target positions, which is the same in the tracker frame and in
{A} (the registration is rigid). A machine is accepted when every given limit holds; without
limits there is no verdict, and the report says none were given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ..errors import PrrucalError
from ..model.robot import Acceptance


@dataclass
class Verdict:
    """The outcome: ``accepted`` (None: no limits, or no figures to judge), and per limit
    (quantity, limit mm, measured mm or None, held)."""

    accepted: bool | None
    checks: list[tuple[str, float, float | None, bool]]
    reason: str
    """One sentence: what was judged, or why nothing was."""

    @property
    def word(self) -> str:
        return {True: "ACCEPTED", False: "NOT ACCEPTED", None: "NO VERDICT"}[self.accepted]


def parse_accept(text: str) -> Acceptance:
    """``--accept RMS[,MAX]`` (mm, each > 0 and finite, MAX ≥ RMS)."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if not 1 <= len(values) <= 2 or not all(math.isfinite(v) and 0 < v <= 1e5 for v in values):
        raise PrrucalError(f"--accept: expected RMS[,MAX] in mm (numbers > 0), got {text!r}")
    if len(values) == 2 and values[1] < values[0]:
        raise PrrucalError(f"--accept: MAX {values[1]:g} mm is below RMS {values[0]:g} mm")
    return Acceptance(values[0], values[1] if len(values) == 2 else None)


def judge(limits: Acceptance | None, figures: dict[str, Any] | None, what: str) -> Verdict:
    """The verdict of validate's ``after`` statistics (``figures``: its JSON, or None when
    there is no held-out measurement) against ``limits``; ``what`` names the measurement."""
    if limits is None or (limits.rms is None and limits.max is None):
        return Verdict(None, [], "no acceptance limits were given (robot.yaml acceptance: "
                                 "{rms: MM, max: MM}, or report --accept RMS[,MAX])")
    stats = (figures or {}).get("after") or {}
    checks = []
    for name, limit in (("rms", limits.rms), ("max", limits.max)):
        if limit is not None:
            value = stats.get(name)
            checks.append((name, limit, value, value is not None and value <= limit))
    if figures is None or stats.get("rms") is None:
        return Verdict(False, checks, f"{what}: no held-out point to judge on (measure poses "
                                      "the fit did not use)")
    return Verdict(all(ok for *_, ok in checks), checks, what)
