"""Variance components: the noise an unweighted fit gives its base references' rows.

The base references are often more precise than the targets (several shots, a better
nest). With a noise model (or their sx,sy,sz) their rows are whitened by it; otherwise by
robot.yaml ``base_reference_sigma`` when given (``stated``), by their own σ̂ when their
scatter has at least BASE_DOF_MIN degrees of freedom (``separate``: four references, or
repeated sets), else by one σ̂ pooled with the targets' (``pooled``: three references have 3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BASE_DOF_MIN = 6
"""An unweighted fit estimates the base references' σ̂ apart from the targets' when their
scatter has at least this many degrees of freedom; below, it pools one σ̂ over both."""


@dataclass
class BaseNoise:
    """How a fit's base references (``count`` points of every set, rows of the fit) are
    weighed: ``mode`` is ``weighted``, ``stated``, ``separate``, ``pooled`` or, for a
    weighted fit whose references have no noise model, ``scatter`` (their rigid fit's σ)."""

    mode: str
    count: int
    stated: float | None = None
    scatter: float = 0.0
    redundancy: float | None = None
    """Their residuals' degrees of freedom (:meth:`update`); None: 3M − 6."""

    @classmethod
    def of(cls, unweighted: bool, weighted: bool, count: int, stated: float | None,
           scatter: float) -> BaseNoise:
        if weighted:
            mode = "weighted"
        elif not unweighted:
            mode = "scatter"
        elif stated is not None:
            mode = "stated"
        else:
            mode = "separate" if 3 * count - 6 >= BASE_DOF_MIN else "pooled"
        return cls(mode, count, stated, scatter)

    @property
    def dof(self) -> int:
        """3M − 6: the scatter of M points about their rigid fit."""
        return 3 * self.count - 6

    def own(self, r_base: np.ndarray) -> float:
        """Their own σ̂ per coordinate, √(‖r_b‖² / redundancy) (mm)."""
        dof = self.dof if self.redundancy is None else self.redundancy
        return float(np.sqrt(np.sum(r_base**2) / max(dof, 1.0)))

    def sigma(self, r_base: np.ndarray, pooled: float) -> float:
        """The σ per coordinate that whitens their rows (not ``weighted``); ``pooled``: the
        fit's one σ̂ (targets and references)."""
        return {"stated": self.stated, "separate": self.own(r_base), "pooled": pooled,
                "scatter": self.scatter}[self.mode]

    def update(self, A_b: np.ndarray, R: np.ndarray) -> None:
        """The redundancy of their whitened rows A_b in the system R factors (``separate``):
        3M − tr(H_bb), H the hat matrix — what the targets fix of the registration adds to
        the 3M − 6 of the references' rigid fit alone."""
        if self.mode == "separate":
            X = np.linalg.lstsq(R.T, A_b.T, rcond=None)[0]
            self.redundancy = float(A_b.shape[0] - np.sum(X**2))

    def result_sigma(self, r_base: np.ndarray) -> float | None:
        """What the result states as their σ: their own, or the stated one; else None."""
        if self.mode == "separate":
            return max(self.own(r_base), 1e-12)
        return self.stated if self.mode == "stated" else None

    def describe(self) -> str:
        """How an unweighted fit took their noise, for the result's description."""
        if self.mode == "pooled":
            return (f"; one σ̂ pooled over targets and base references (these have "
                    f"{self.dof} degrees of freedom, {BASE_DOF_MIN} needed for their own)")
        if self.mode == "separate":
            return (f"; σ̂ of targets and of base references estimated separately (these "
                    f"with {self.dof} degrees of freedom)")
        if self.mode == "stated":
            return (f"; base references at robot.yaml base_reference_sigma "
                    f"{self.stated:g} mm, targets' σ̂ estimated")
        return ""
