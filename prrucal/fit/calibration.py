"""The calibration YAML (README: File formats): identified deviations, registration, fit statistics.

Angles are degrees in the file, radians in memory. Loading checks that the calibration was
made for the same robot: the sha256 of the robot's canonical content (numbers and names, so
comments and layout do not count); the content itself is recorded too, so that a refusal can
name the keys that differ.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import PrrucalError
from ..io import dump_yaml, load_yaml, read_text
from ..measurement.registration import Registration
from ..model import kinematics as kin
from ..model.error_model import REGISTRATION_NAMES
from ..model.robot import Robot, canonical, content_sha256, differences
from .base_parameters import BaseParameter
from .limits import MAX_TRANSLATION, MAX_VARIANCE, PSD_TOL, deviation_limit, deviation_ok
from .probe_rows import mounting_angles, mounting_matrix

if TYPE_CHECKING:
    from ..measurement.tables import Columns
    from .identify import Result

FORMAT = "prrucal-calibration/1"


@dataclass
class Calibration:
    """A loaded calibration: the calibrated model and the tracker registration it used."""

    model: kin.Model
    registration: Registration
    kind: str
    source: str
    data: dict[str, Any]
    covariance: np.ndarray | None = None
    """Covariance (k, k) of the estimated unknowns, internal units (mm, rad), or None."""
    covariance_names: tuple[str, ...] = ()
    """The k unknowns: parameter names of the catalogue and ``REG.*`` registration terms."""
    probe_mounts: dict[str, np.ndarray] = field(default_factory=dict)
    """The 6-D probes' mountings R_BP (3,3) known to the calibration (robot.yaml's or
    identified), by name."""


def _deg(value: float, unit: str) -> float:
    return math.degrees(value) if unit == "rad" else value


def _held_because(p: Any, kind: str, fixed: list[str]) -> str:
    if p.name in fixed:
        return "fixed"
    if p.passive_offset:
        return "passive offset (never identified)"
    if p.u_defect and kind == "u-ignored":
        return "u-ignored model (perfect U cross)"
    return "not identifiable from these poses (see 'unidentifiable')"


def _parameter_rows(result: Result) -> list[dict[str, Any]]:
    model, rows = result.model, []
    for p, value in zip(model.catalogue, model.deviation):
        unit = "deg" if p.unit == "rad" else p.unit
        se = result.std_errors.get(p.name)
        status = result.status.get(p.name, "held")
        row = {"name": p.name, "unit": unit, "nominal": _deg(p.nominal, p.unit),
               "deviation": _deg(float(value), p.unit),
               "std_error": None if se is None else _deg(se, p.unit), "status": status}
        if result.prior is not None and p.name in result.data_std_errors:
            row["std_error_data"] = _deg(result.data_std_errors[p.name], p.unit)
        if p.name in result.bias_bound:
            row["bias_bound"] = _deg(result.bias_bound[p.name], p.unit)
        if status == "held":
            row["held_because"] = _held_because(p, result.kind, result.fixed)
        if status == "combination":
            row["combination"] = [{"with": n, "coefficient": c}
                                  for n, c in result.combination[p.name][:COMBINATION_TERMS]
                                  if abs(c) >= COMBINATION_MIN]
        row["meaning"] = p.meaning
        rows.append(row)
    return rows


def environment(table: Columns) -> dict[str, dict[str, float]] | None:
    """Mean and range of a measurement table's ``temperature`` (°C), ``pressure`` (hPa) and
    ``humidity`` (%) columns over all its rows (:func:`~prrucal.measurement.tables.
    measurement_columns`), where it has them (None: none)."""
    from ..measurement.tables import ENVIRONMENT_COLUMNS

    out = {}
    for k in (k for k in ENVIRONMENT_COLUMNS if k in table):
        v = np.asarray(table[k], dtype=float)
        v = v[np.isfinite(v)]
        if v.size:
            out[k] = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
    return out or None


def _probes(result: Result) -> dict[str, Any]:
    """The ``probes`` block of a fit with 6-D probes: each one's mounting R_BP as robot.yaml
    writes it (deg, XYZ), whether it was given, its 1-sigma (mrad) and the fit's orientation
    residuals."""
    if not result.probes:
        return {}
    noise = result.probe_noise
    return {"probes": {
        name: {"orientation": mounting_angles(p["R"]), "given": p["given"],
               "sigma_mrad": None if p["sigma"] is None else [s * 1e3 for s in p["sigma"]],
               "orientations": p["orientations"],
               "residual_rms_mrad": None if p["rms"] is None else p["rms"] * 1e3}
        for name, p in result.probes.items()},
        "probe_noise_mrad": None if noise is None else noise * 1e3}


def _mountings(data: dict[str, Any], robot: Robot, fail: Any) -> dict[str, np.ndarray]:
    """The calibration's 6-D probe mountings R_BP, robot.yaml's where it gives them."""
    out = {n: R for n, R in robot.probes.items() if R is not None}
    block = data.get("probes") or {}
    if not isinstance(block, dict):
        raise fail(("probes",), "probes must be a mapping NAME: {orientation: [rx, ry, rz]}")
    for name, p in block.items():
        if name not in robot.probes:
            raise fail(("probes",), f"probe '{name}' is not a 6-D probe of robot.yaml")
        try:
            angles = np.array(p["orientation"], float).reshape(3)
        except (KeyError, TypeError, ValueError):
            raise fail(("probes",), f"probes.{name}.orientation must be [rx, ry, rz] (deg)"
                       ) from None
        if not (np.all(np.isfinite(angles)) and np.abs(angles).max() <= 360):
            raise fail(("probes",), f"probes.{name}.orientation must be finite angles within "
                       "±360 deg")
        out.setdefault(name, mounting_matrix(angles.tolist()))
    return out
def check_writable(result: Result) -> None:
    """Refuse a result that a reader of calibrations would refuse (:mod:`.limits`): a
    deviation beyond the limit means robot.yaml does not describe the machine measured."""
    for p, value in zip(result.model.catalogue, result.model.deviation):
        unit = "deg" if p.unit == "rad" else p.unit
        if not deviation_ok(_deg(float(value), p.unit), unit):
            raise PrrucalError(f"identify found {p.name} {_deg(float(value), p.unit):+.4g} "
                               f"{unit} from nominal, beyond the {deviation_limit(unit)} a "
                               "calibration may hold: robot.yaml does not describe this "
                               "machine (check its geometry, and the measurement's units)")
    if result.covariance.size and not np.all(np.diag(result.covariance) <= MAX_VARIANCE):
        raise PrrucalError("identify's covariance has a variance beyond the "
                           f"{MAX_VARIANCE:g} a calibration may hold; add poses")


def to_dict(result: Result, robot: Robot, measurements: str = "", sha256: str | None = None,
            subset: str | None = None, predicted: dict[str, Any] | None = None,
            env: dict[str, Any] | None = None, *,
            drift: dict[str, Any] | None = None) -> dict[str, Any]:
    """Plain data for the calibration YAML (refused by :func:`check_writable` when a reader
    would refuse it); ``drift``: the measurement table's drift note (``import``'s check of
    repeated base references), kept as ``measurements.drift``."""
    check_writable(result)
    reg = result.registration
    tol, prior = result.tolerance, result.prior
    out = {
        "format": FORMAT,
        "robot": {"name": robot.name, "file": Path(robot.source).name, "sha256": robot.sha256,
                  "content": canonical(robot)},
        "created": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "measurements": {"file": measurements, "sha256": sha256, "set": subset,
                         "pose_ids": list(result.fitted_poses)},
        "model": result.kind,
        "solver": result.solver,
        "units": {"length": "mm", "angle": "deg"},
        "fit": {
            "converged": result.converged, "stop_reason": result.stop_reason,
            "poses": result.poses, "fitted_poses": len(result.fitted_poses),
            "equations": result.equations,
            "estimated": len(result.estimated), "identified": len(result.identified),
            "rank": result.rank, "condition_number": result.condition,
            "iterations": result.iterations,
            "noise_model": result.noise, "chi2_per_dof": result.chi2_dof,
            "sigma": result.sigma,
            "sigma_base_references": result.base_sigma,
            "tolerance": {"length": tol.length, "angle": math.degrees(tol.angle)},
            "prior": None if prior is None else {"length": prior.length,
                                                 "angle": math.degrees(prior.angle)},
            "held_tolerance": {"length": result.held_tolerance.length,
                               "angle": math.degrees(result.held_tolerance.angle)},
            "fixed": list(result.fixed),
            "rms_before": result.before.rms, "max_before": result.before.max,
            "rms_after": result.after.rms, "max_after": result.after.max,
            "outliers": [{"pose_id": p, "target": t, "residual": e}
                         for p, t, e in result.outliers],
        },
        "predicted_accuracy": predicted,
        "registration": {
            "convention": "p_tracker = R · p_A + t",
            "identified_with_parameters": reg.identified,
            "base_references_as_observations": result.registration_nuisance,
            "R": reg.R.tolist(), "t": reg.t.tolist(),
            "base_reference_residuals": reg.residuals,
        },
        **_probes(result),
        "status_note": STATUS_NOTE,
        "unidentifiable": {name: [{"with": n, "coefficient": c} for n, c in combo]
                           for name, combo in result.unidentifiable.items()},
        "parameters": _parameter_rows(result),
        "correlations": [{"a": a, "b": b, "rho": round(rho, 6)}
                         for a, b, rho in result.correlations],
        "prior_check": _prior_check(result),
        "base_parameters_note": BASE_NOTE,
        "base_parameters": [base_parameter_row(b) for b in result.base_parameters],
        "covariance": {
            "note": COVARIANCE_NOTE, "names": list(result.estimated),
            "matrix": [[float(f"{v:.12g}") for v in row] for row in result.covariance],
            **({} if result.prior_bias is None else {
                "prior_bias": [float(f"{v:.12g}") for v in result.prior_bias]}),
        },
    }
    if env:
        out["measurements"]["environment"] = env
    if isinstance(drift, dict):
        out["measurements"]["drift"] = drift_fields(drift)
    return out


DRIFT_KEYS = ("sets", "displacement", "at", "limit", "max_drift", "test", "passed", "compared")
"""The fields of ``import``'s drift note carried into the calibration (others are dropped)."""


def drift_fields(note: dict[str, Any]) -> dict[str, Any]:
    """The drift note's known fields whose values are plain (finite numbers, short text,
    true/false, null): what a hostile file puts there goes no further."""
    def plain(v: Any) -> bool:
        return (v is None or isinstance(v, bool) or (isinstance(v, str) and len(v) <= 200)
                or (isinstance(v, (int, float)) and math.isfinite(v))
                or (isinstance(v, list) and len(v) <= 2 and all(isinstance(x, str)
                                                                and len(x) <= 200 for x in v)))

    return {k: note[k] for k in DRIFT_KEYS if k in note and plain(note[k])}


def _prior_check(result: Result) -> dict[str, Any] | None:
    """``prior_check: {chi2, expected, beyond_3, warning}`` of a MAP fit, else None."""
    pc = result.prior_check
    if pc is None:
        return None
    return {"chi2": pc.chi2, "expected": pc.expected, "beyond_3": [n for n, _ in pc.beyond_3],
            "pulls": {n: round(z, 3) for n, z in pc.beyond_3}, "warning": pc.warning()}


def base_parameter_row(b: BaseParameter) -> dict[str, Any]:
    """One ``base_parameters`` entry of the calibration YAML."""
    return {"independent": b.independent,
            "terms": [{"name": n, "beta": float(f"{beta:.12g}")} for n, beta in b.terms],
            "value": b.value, "sigma": b.sigma, "bias_bound": b.bias_bound,
            "unlisted": b.unlisted}


def base_parameters(data: dict[str, Any]) -> list[BaseParameter]:
    """A calibration's base parameters (its YAML data, e.g. ``Calibration.data``), for the
    report; [] when it has none (made by an older prrucal). A malformed entry is refused."""
    rows = data.get("base_parameters") or []
    out = []
    for k, row in enumerate(rows if isinstance(rows, list) else [None]):
        try:
            b = BaseParameter(str(row["independent"]),
                              [(str(t["name"]), float(t["beta"])) for t in row["terms"]],
                              float(row["value"]), float(row["sigma"]),
                              float(row["bias_bound"]), int(row.get("unlisted", 0)))
        except (KeyError, TypeError, ValueError, AttributeError):
            raise PrrucalError(f"base_parameters entry {k + 1} is not {{independent, terms: "
                               "[{name, beta}], value, sigma, bias_bound}") from None
        if not np.all(np.isfinite([b.value, b.sigma, b.bias_bound, *(t[1] for t in b.terms)])):
            raise PrrucalError(f"base_parameters entry {k + 1} has a number that is not finite")
        out.append(b)
    return out


BASE_NOTE = (
    "what the data determine, each as one independent parameter plus the sum of beta x "
    "each listed dependent: value = deviation(independent) + sum(beta x deviation(name)), "
    "with the parameter table's deviations (mm, deg; beta in the independent's unit per the "
    "dependent's; held parameters are 0); sigma: its standard error from the data; "
    "bias_bound: the unlisted terms (|beta| < 0.01 per mm or mrad) at the held tolerance, "
    "plus what a prior moved it; the true value lies within value ± 3(sigma + bias_bound) "
    "(docs/parameters.md: base parameters)")
SIGMA_POSTERIOR, SIGMA_DATA = "σ posterior (with the prior)", "σ data only"
"""The two standard errors of a parameter (``std_error``, ``std_error_data``), as printed for
people wherever either appears (identify's table and warnings, the report)."""
COMBINATION_TERMS = 8
COMBINATION_MIN = 0.01
"""The YAML lists a combination's largest terms (at most 8, |coefficient| ≥ 0.01); the
complete one follows from the covariance."""
STATUS_NOTE = (
    "identified: own standard error (std_error_data with a prior) and bias_bound (what the "
    "held parameters, each at fit.held_tolerance, can push into it) within fit.tolerance; "
    "combination: estimated (it improves "
    "the prediction) but known only together with others: the effect of 1 mm or 1 mrad of it "
    "is nearly Σ coefficient × the effect of 1 mm or 1 mrad of the listed unknowns, so its "
    "own value is not to be acted on (listed: its largest terms; the complete combination is "
    "c_k = -C_kj / C_jj over all estimated unknowns, C the covariance); held: at nominal. "
    "'unidentifiable' lists, for each held unknown, the estimated ones that absorb it")
COVARIANCE_NOTE = (
    "covariance of the estimated unknowns in 'names' (parameters, then REG.rx..REG.z), "
    "internal units: mm for lengths, rad for angles (REG.rx..rz rad, REG.x..z mm); "
    "standard error = sqrt of the diagonal (the parameter table shows it in deg); prior_bias "
    "(with a prior): estimate minus the data-only estimate, same names and units, the bias a "
    "too-tight prior leaves (counted as an error only when prior_check has a warning)")


def _prior_failed(result: Result) -> bool:
    return result.prior_check is not None and result.prior_check.warning() is not None


def prior_bias(data: dict[str, Any]) -> np.ndarray | None:
    """A calibration's ``covariance.prior_bias`` (k,) when its prior check failed (the data
    pull parameters beyond what the prior allows: the prior's pull is then an error of the
    prediction), else None (the prior fits the data: the posterior covariance alone states
    the uncertainty)."""
    bias = (data.get("covariance") or {}).get("prior_bias")
    if bias is None or not (data.get("prior_check") or {}).get("warning"):
        return None
    return np.asarray(bias, float)


def predicted_accuracy(result: Result, robot: Robot) -> dict[str, Any]:
    """The calibrated model's 1-sigma 3-D target uncertainty over the robot's limits (mm):
    :func:`prrucal.fit.uncertainty.workspace_accuracy` of the fit's covariance (plus b·bᵀ,
    b the prior's bias, with a prior), in {A} (all
    that the covariance holds, base frame included) and, when REG.* were estimated, as the
    tracker sees it through the calibration's registration."""
    from . import uncertainty as unc

    out: dict[str, Any] = {"note": PREDICTED_NOTE}
    frames = [("base_frame", False)]
    if any(n.startswith("REG.") for n in result.estimated):
        frames.append(("tracker_frame", True))
    bias = result.prior_bias if _prior_failed(result) else None
    cov = result.covariance if bias is None else result.covariance + np.outer(bias, bias)
    J = unc.workspace_jacobian(result.model, result.estimated, robot, registration=True)
    for key, reg in frames:
        rms, p95, points = unc.accuracy(J if reg else unc.in_frame(J, result.estimated), cov)
        out[key] = {"rms": rms, "p95": p95, "points": points}
    return out


PREDICTED_NOTE = (
    "1-sigma 3-D uncertainty of the targets' positions predicted by the calibrated model, "
    "from the covariance, over random poses within the robot's limits (mm): RMS and 95th "
    "percentile. base_frame: in {A}, including the base references' uncertainty; "
    "tracker_frame: through the calibration's registration (the base-frame error largely "
    "cancels). Both include the bias a prior leaves (covariance.prior_bias) when the prior "
    "check failed (prior_check.warning); neither contains "
    "a later measurement's own noise, nor the error of parameters held at nominal")


def dumps(result: Result, robot: Robot, measurements: str = "", sha256: str | None = None,
          subset: str | None = None, predicted: dict[str, Any] | None = None,
          env: dict[str, Any] | None = None, *, drift: dict[str, Any] | None = None) -> str:
    return dump_yaml(to_dict(result, robot, measurements, sha256, subset, predicted, env,
                             drift=drift))


def _shown(value: Any) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_shown(v) for v in value) + "]"
    if value is None:
        return "absent"
    return f"{value:.12g}" if isinstance(value, float) else str(value)


def check_robot(block: Any, robot: Robot, fail: Callable[[tuple, str], PrrucalError]) -> None:
    """Refuse a calibration whose ``robot`` block is not ``robot``; the message names the
    robot and the keys that differ (a calibration from before content identity: its sha256
    is of the robot.yaml text, which must then be unchanged)."""
    sha = block.get("sha256") if isinstance(block, dict) else None
    if not isinstance(sha, str):
        raise fail(("robot",), "not a valid calibration: 'robot.sha256' (the robot.yaml it "
                               "was made for) is missing")
    content = block.get("content")
    if content is not None and (not isinstance(content, dict) or content_sha256(content) != sha):
        raise fail(("robot", "content"), "robot.content does not match robot.sha256 (the "
                                         "calibration was edited?)")
    if sha == robot.sha256:
        return
    name, file = block.get("name", "?"), block.get("file", "robot.yaml")
    here = Path(robot.source).name
    content = block.get("content")
    if not isinstance(content, dict):
        if robot.source and Path(robot.source).is_file() and \
                hashlib.sha256(read_text(robot.source).encode()).hexdigest() == sha:
            return
        raise fail(("robot",), f"made for another robot.yaml, or by an older prrucal that "
                               f"identified robot '{name}' by the text of {file}: {here} is "
                               "not that text (even a comment counts there); run "
                               "'prrucal identify' again to make a calibration that is bound "
                               "to the robot's values only")
    ours = canonical(robot)
    diff = differences(content, ours)
    shown = "; ".join(f"{k} ({_shown(ours.get(k))} in {here}, {_shown(content.get(k))} in the "
                      "calibration)" for k in diff[:4]) + ("; …" if len(diff) > 4 else "")
    raise fail(("robot",), f"made for another robot.yaml: {here} (robot '{robot.name}') "
                           f"differs from the robot '{name}' ({file}) it was calibrated for, "
                           f"in {shown or 'its recorded sha256'}")


def load_calibration(path: str | Path, robot: Robot) -> Calibration:
    """Read a calibration YAML (what ``identify -o`` and :func:`save_calibration` write) made for
    ``robot``; refuses one made for another robot.yaml, naming the keys that differ.

    Example: ``calibration = prrucal.load_calibration("cal.yaml", robot)``.

    :returns: the :class:`Calibration`: ``.model`` (calibrated), ``.registration``,
        ``.covariance``, ``.data`` (the file's content).
    """
    return from_data(*load_yaml(path), path, robot)


def from_data(data: Any, marks: dict, path: str | Path, robot: Robot) -> Calibration:
    """:func:`load_calibration` of the parsed file ``data`` (``marks``: its keys' line and
    column, for the messages)."""

    def fail(key: tuple, message: str) -> PrrucalError:
        line, col = marks.get(key, marks.get(key[:1], (None, None)))
        return PrrucalError(message, path, line, col)

    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise fail(("format",), f"not a prrucal calibration (expected format: {FORMAT})")
    if "units" in data and data["units"] != {"length": "mm", "angle": "deg"}:
        raise fail(("units",), "units must be {length: mm, angle: deg}")
    check_robot(data.get("robot"), robot, fail)
    model = kin.Model.nominal(robot)
    dev, status = _deviations(data.get("parameters"), model, fail)
    reg = data.get("registration") or {}
    try:
        R = np.array(reg["R"], float).reshape(3, 3)
        t = np.array(reg["t"], float).reshape(3)
    except (KeyError, TypeError, ValueError):
        raise fail(("registration",), "registration needs R (3×3) and t (3)") from None
    if not np.all(np.isfinite(R)) or np.abs(R.T @ R - np.eye(3)).max() > 1e-6 \
            or np.linalg.det(R) < 0:
        raise fail(("registration", "R"), "registration R is not a rotation matrix")
    if not (np.all(np.isfinite(t)) and np.abs(t).max() <= MAX_TRANSLATION):
        raise fail(("registration", "t"), f"registration t must be finite, within "
                                          f"±{MAX_TRANSLATION:g} mm")
    registration = Registration(R, t, bool(reg.get("identified_with_parameters", False)),
                                dict(reg.get("base_reference_residuals") or {}))
    cov, names = _covariance(data, {p.name: k for k, p in enumerate(model.catalogue)}, status,
                             fail)
    return Calibration(model.with_deviation(dev), registration, str(data.get("model")),
                       str(path), data, cov, names, _mountings(data, robot, fail))




def _finite(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float)) and \
        math.isfinite(value)


def _deviations(params: Any, model: kin.Model, fail: Callable[[tuple, str], PrrucalError]
                ) -> tuple[np.ndarray, dict[str, Any]]:
    """The deviation vector (internal units) and each parameter's status, each row checked
    against the robot's catalogue: known name once, unit and nominal (when given) the
    robot's, deviation a finite number within :data:`~prrucal.fit.limits.MAX_DEVIATION`,
    zero when held."""
    index = {p.name: k for k, p in enumerate(model.catalogue)}
    if not isinstance(params, list):
        raise fail(("parameters",), "'parameters' must be a list")
    dev, seen, status = np.zeros(len(index)), set(), {}
    for k, row in enumerate(params):
        if not isinstance(row, dict) or row.get("name") not in index:
            raise fail(("parameters", k), f"unknown parameter entry {row!r:.60}")
        name = row["name"]
        if name in seen:
            raise fail(("parameters", k), f"parameter {name} is listed twice")
        seen.add(name)
        p = model.catalogue[index[name]]
        unit = "deg" if p.unit == "rad" else p.unit
        if "unit" in row and row["unit"] != unit:
            raise fail(("parameters", k, "unit"), f"unit of {name} must be {unit}, not "
                                                  f"{row['unit']!r:.20}")
        nominal = math.degrees(p.nominal) if p.unit == "rad" else p.nominal
        if "nominal" in row and not (_finite(row["nominal"]) and abs(row["nominal"] - nominal)
                                     <= 1e-9 * max(1.0, abs(nominal))):
            raise fail(("parameters", k, "nominal"), f"nominal of {name} is {nominal:.12g} "
                                                     f"{unit} in robot.yaml, not "
                                                     f"{row['nominal']!r:.20}")
        value = row.get("deviation")
        if not _finite(value) or not deviation_ok(value, unit):
            raise fail(("parameters", k, "deviation"), f"deviation of parameter {name} must be "
                                                       f"a finite number within "
                                                       f"{deviation_limit(unit)}")
        status[name] = row.get("status")
        if status[name] == "held" and value != 0:
            raise fail(("parameters", k, "deviation"), f"{name} is held at nominal: its "
                                                       f"deviation must be 0, not {value:g}")
        dev[index[name]] = math.radians(value) if p.unit == "rad" else value
    missing = [name for name in index if name not in seen]
    if missing:
        raise fail(("parameters",), f"{len(missing)} parameter(s) missing, e.g. {missing[0]} "
                                    "(a calibration lists all of them; file cut short?)")
    return dev, status




def _covariance(data: dict[str, Any], index: dict[str, int], status: dict[str, Any],
                fail: Callable[..., PrrucalError],
                ) -> tuple[np.ndarray | None, tuple[str, ...]]:
    """The ``covariance`` section: (k,k) matrix and its names; (None, ()) when absent."""
    section = data.get("covariance")
    if section is None:
        return None, ()
    try:
        names = tuple(str(n) for n in section["names"])
        C = np.array(section["matrix"], float)
    except (KeyError, TypeError, ValueError):
        raise fail(("covariance",), "covariance needs 'names' and a square 'matrix'") from None
    k = len(names)
    unknown = [n for n in names if n not in index and n not in REGISTRATION_NAMES]
    if unknown:
        raise fail(("covariance", "names"), f"covariance of an unknown parameter '{unknown[0]}'")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise fail(("covariance", "names"), f"covariance names {twice[0]} twice")
    held = [n for n in names if status.get(n) == "held"]
    if held:
        raise fail(("covariance", "names"), f"covariance of {held[0]}, which is held at "
                                            "nominal")
    absent = [n for n, s in status.items() if s in ("identified", "combination")
              and n not in names]
    if absent:
        raise fail(("covariance", "names"), f"the covariance lacks {absent[0]}, which was "
                                            f"estimated (status {status[absent[0]]})")
    if C.shape != (k, k) or not np.all(np.isfinite(C)) or not np.allclose(
            C, C.T, rtol=1e-9, atol=1e-12 * float(np.abs(np.diag(C)).max(initial=0.0))):
        raise fail(("covariance", "matrix"), f"covariance matrix must be a finite symmetric "
                                             f"{k}×{k} matrix")
    if k and not ((np.diag(C) > 0) & (np.diag(C) <= MAX_VARIANCE)).all():
        j = int(np.argmax((np.diag(C) <= 0) | ~(np.diag(C) <= MAX_VARIANCE)))
        raise fail(("covariance", "matrix"), f"covariance: the variance of {names[j]} must be "
                                             f"in (0, {MAX_VARIANCE:g}], not {C[j, j]:g}")
    scale = 1 / np.sqrt(np.diag(C))
    lowest = float(np.linalg.eigvalsh(C * scale[:, None] * scale[None, :]).min(initial=1.0))
    if not lowest >= -PSD_TOL:
        raise fail(("covariance", "matrix"), f"covariance matrix is not positive "
                                             f"semi-definite (its correlation matrix has the "
                                             f"eigenvalue {lowest:.3g})")
    return C, names


def model_for(robot: Robot, calibration: str | Path | None) -> kin.Model:
    """The nominal model, or the calibrated one when a calibration file is given."""
    if calibration is None:
        return kin.Model.nominal(robot)
    return load_calibration(calibration, robot).model
