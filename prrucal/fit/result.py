"""The outcome of an identification: :class:`Result` and the residual statistics :class:`Fit`."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..measurement.registration import Registration
from ..model import kinematics as kin
from .diagnostics import PriorCheck
from .identifiability import Sizes

MANUFACTURING = Sizes(0.5, 1e-3)
"""Tolerance of the held parameters for the bias bounds when neither a prior nor robot.yaml
``tolerances`` gives one (0.5 mm, 1 mrad: common machining and assembly tolerances)."""


@dataclass
class Fit:
    """Residual statistics of one model on the measured points (3-D distances, mm)."""

    rms: float
    max: float
    mean: float

    @classmethod
    def of(cls, residuals: np.ndarray) -> Fit:
        e = np.linalg.norm(residuals, axis=-1)
        if e.size == 0:
            return cls(float("nan"), float("nan"), float("nan"))
        return cls(float(np.sqrt(np.mean(e**2))), float(e.max()), float(e.mean()))


@dataclass
class Result:
    """The outcome of :func:`identify`. Standard errors and covariance in mm and rad."""

    model: kin.Model
    kind: str
    solver: str
    registration: Registration
    unknowns: list[str]
    """Names of all candidate unknowns (parameters, then REG.* when they are unknowns)."""
    estimated: list[str]
    """The unknowns fitted (the structurally identifiable set, plus REG.*)."""
    status: dict[str, str]
    """Per estimated parameter: ``identified`` (own standard error within ``tolerance``) or
    ``combination``; the candidate parameters not estimated are ``held``."""
    combination: dict[str, list[tuple[str, float]]]
    """Per ``combination`` parameter: Φ_j ≈ Σ c·Φ_k over the listed unknowns (scaled)."""
    unidentifiable: dict[str, list[tuple[str, float]]]
    """Per held unknown: what absorbs it (scaled coefficients)."""
    std_errors: dict[str, float]
    """Per estimated unknown: √diag of ``covariance`` (with the prior, if any)."""
    covariance: np.ndarray
    """(k,k) covariance of the ``estimated`` unknowns (mm, rad)."""
    rank: int
    condition: float
    poses: int
    equations: int
    iterations: int
    converged: bool
    stop_reason: str
    before: Fit
    after: Fit
    sigma: float
    """Noise per coordinate from the unweighted residuals, √(‖r‖² / (m − n)) (mm)."""
    chi2_dof: float | None
    """Weighted fit: χ²/dof of the whitened residuals (≈ 1 when the noise model fits)."""
    noise: str
    """The noise model used (``unweighted`` without one)."""
    tolerance: Sizes
    prior: Sizes | None
    fitted_poses: list[str]
    """Pose ids with at least one point in the final fit."""
    outliers: list[tuple[str, str, float]]
    """(pose_id, target, residual mm) of excluded points."""
    registration_nuisance: bool = False
    """REG.* estimated with the base references as rows (their uncertainty in ``covariance``)."""
    data_std_errors: dict[str, float] = field(default_factory=dict)
    """Standard errors from the data alone (without the prior); they decide ``status``."""
    bias_bound: dict[str, float] = field(default_factory=dict)
    """Per estimated parameter: Σ |alias|·tolerance of the held parameters (mm, rad)."""
    held_tolerance: Sizes = MANUFACTURING
    """The tolerance of the held parameters the bias bounds assume."""
    fixed: list[str] = field(default_factory=list)
    """Parameters held at nominal because ``fix`` named them."""
    correlations: list[tuple[str, str, float]] = field(default_factory=list)
    """(a, b, ρ) of estimated parameters with |ρ| > 0.9, strongest first."""
    prior_check: PriorCheck | None = None
    probes: dict[str, dict] = field(default_factory=dict)
    """Per 6-D probe: ``R`` its mounting R_BP (3×3), ``given`` (robot.yaml's) or estimated
    with its 1-sigma ``sigma`` (rad, per axis of ψ), ``orientations`` fitted and the
    orientation residuals' ``rms`` (rad, per measurement: ‖e‖)."""
    probe_noise: float | None = None
    """The orientation rows' 1-sigma (rad): given, or estimated by an unweighted fit."""
    probe_noise_given: bool = False
    prior_bias: np.ndarray | None = None
    """(k,) x̂ − x_d over ``estimated`` (mm, rad): what the prior holds the estimate from
    the data-only one (:func:`prrucal.fit.diagnostics.prior_bias`)."""
    base_parameters: list = field(default_factory=list)
    """The :class:`~prrucal.fit.base_parameters.BaseParameter` list of the fit."""
    base_sigma: float | None = None
    """Unweighted fit with enough base references (identify.BASE_DOF_MIN): their own noise
    estimate per coordinate (mm), or robot.yaml ``base_reference_sigma`` when given;
    ``sigma`` is then the targets' alone. None: pooled, or a noise model."""

    @property
    def identified(self) -> list[str]:
        return [n for n, s in self.status.items() if s == "identified"]
