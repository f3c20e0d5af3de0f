"""Sightline: perception-based control with guarantees, from Python.

System Level Synthesis over FIR system responses, data-dependent perception-error models and
the certificate of Theorem 4.1 of *Robust Guarantees for Perception-Based Control* (Dean, Matni,
Recht, Ye), with numpy arrays in and out. Every call runs the same library code as the
``sightline`` command line, with the interpreter lock released while it computes.

Conventions (as the command line's ``docs/CONVENTIONS.md``): FIR tap ``Phi(t)`` is the
coefficient of ``z^-t``; a horizon ``T`` means taps at delays ``1..T``; arrays of taps have shape
``(T + 1, rows, cols)`` indexed by delay, tap 0 being zero except ``phi_ue[0] = D`` for a
controller with feedthrough.

Errors are the exception classes of the command line's exit codes: :class:`BadInput` (2),
:class:`Infeasible` (3), :class:`NotSolved` (4), :class:`NotCertified` (5), all subclasses of
:class:`SightlineError`; their ``field`` attribute names the offending argument when there is one.
"""

from __future__ import annotations

import csv
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from . import _sightline
from ._sightline import (
    BadInput,
    Infeasible,
    NotCertified,
    NotSolved,
    SightlineError,
)

__version__ = _sightline.__version__

# Every Sightline exception has `field` (the offending argument or config field, or None) and
# `report_json` (the command's JSON report, when there is one).
SightlineError.field = None
SightlineError.report_json = None


def _bad(message: str) -> BadInput:
    """BadInput for a message of the form ``"field: what is wrong"``."""
    e = BadInput(message)
    e.field = message.split(":", 1)[0]
    return e

__all__ = [
    "BadInput",
    "Controller",
    "Design",
    "ErrorModel",
    "Failure",
    "Infeasible",
    "NotCertified",
    "NotSolved",
    "SightlineError",
    "design",
    "fit_error_model",
    "load",
    "load_map",
    "open_recording",
    "render",
    "reproduce",
    "PerceptionMap",
    "Recording",
    "sweep",
    "sweep_merge",
    "synthesize",
    "synthesize_config",
]

PathLike = Union[str, "os.PathLike[str]"]

#: Candidate radii of ``radius="auto"`` (those of ``reproduce synthetic`` and ``design``).
DEFAULT_RADIUS_CANDIDATES = (0.1, 0.2, 0.3, 0.5, 0.75)


def _array(name: str, value: Any) -> Any:
    """Lists and tuples become float64 arrays; everything else is passed on to be checked."""
    if isinstance(value, (list, tuple)):
        try:
            return np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise _bad(f"{name}: cannot be read as a matrix of numbers ({e})") from None
    return value


# ---- error models ----------------------------------------------------------------------------


@dataclass
class ErrorModel:
    """A perception-error model with the task it is certified for.

    The model of Section 3: ``||e(x)|| <= R0 + S ||x - x_d||`` within ``radius`` of the training
    points ``x_d``; the task is either the waypoint task of Proposition 4.3 (``delta_ref``,
    ``r_ref``) or a nominal closeness ``||xhat - x_d||`` given directly.

    Attributes
    ----------
    slope : float
        Slope bound ``S >= 0``.
    r0 : float
        Training error ``R0 >= 0``.
    radius : float
        Radius ``r > 0`` of the balls where the slope bound holds.
    delta_ref, r_ref : float, optional
        Largest waypoint step and the reference's distance from the training data.
    nominal_closeness : float, optional
        ``||xhat - x_d||``, instead of the waypoint task.
    tracking_states : list of int, optional
        States in which distances are measured (zero-based; default all).
    fit : dict, optional
        How :func:`fit_error_model` chose it (candidates, reason).
    """

    slope: float
    r0: float
    radius: float
    delta_ref: Optional[float] = None
    r_ref: Optional[float] = None
    nominal_closeness: Optional[float] = None
    tracking_states: Optional[List[int]] = None
    fit: Optional[Dict[str, Any]] = field(default=None, repr=False)

    def with_task(
        self,
        delta_ref: Optional[float] = None,
        r_ref: Optional[float] = None,
        nominal_closeness: Optional[float] = None,
    ) -> "ErrorModel":
        """The same model with another task."""
        return ErrorModel(
            self.slope,
            self.r0,
            self.radius,
            delta_ref,
            r_ref,
            nominal_closeness,
            self.tracking_states,
            self.fit,
        )

    def spec(self) -> Dict[str, Any]:
        """The certificate specification (the command line's ``CertificateSpec``)."""
        if self.nominal_closeness is not None:
            if self.delta_ref is not None or self.r_ref is not None:
                raise _bad(
                    "error_model: give either delta_ref and r_ref or nominal_closeness, not both"
                )
            closeness = {"kind": "given", "nominal_closeness": float(self.nominal_closeness)}
        elif self.delta_ref is not None and self.r_ref is not None:
            closeness = {
                "kind": "waypoint",
                "delta_ref": float(self.delta_ref),
                "r_ref": float(self.r_ref),
            }
        else:
            raise _bad(
                "error_model: the task is missing: give delta_ref and r_ref (waypoint tracking, "
                "Prop. 4.3) or nominal_closeness (ErrorModel.with_task)"
            )
        return {
            "slope": float(self.slope),
            "r0": float(self.r0),
            "radius": float(self.radius),
            "closeness": closeness,
            "tracking_states": self.tracking_states,
        }

    def robust_table(self, gamma_max: Optional[float] = None) -> Dict[str, Any]:
        """The ``[robust]`` table of ``synth`` for this model and its waypoint task."""
        if self.delta_ref is None or self.r_ref is None:
            raise _bad(
                "robust: the robust program needs the waypoint task: delta_ref and r_ref"
            )
        t: Dict[str, Any] = {
            "slope": float(self.slope),
            "r0": float(self.r0),
            "radius": float(self.radius),
            "delta_ref": float(self.delta_ref),
            "r_ref": float(self.r_ref),
            "tracking_states": self.tracking_states,
            "gamma_max": gamma_max,
        }
        return t


def _spec_json(error_model: Any) -> Optional[str]:
    if error_model is None:
        return None
    if isinstance(error_model, ErrorModel):
        return json.dumps(error_model.spec())
    if isinstance(error_model, dict):
        d = dict(error_model)
        if "closeness" in d:
            return json.dumps(d)
        known = {"slope", "r0", "radius", "delta_ref", "r_ref", "nominal_closeness", "tracking_states"}
        unknown = set(d) - known
        if unknown:
            raise _bad(f"error_model: unknown keys {sorted(unknown)}; known: {sorted(known)}")
        missing = {"slope", "r0", "radius"} - set(d)
        if missing:
            raise _bad(f"error_model: missing {sorted(missing)}")
        return json.dumps(ErrorModel(**d).spec())
    raise _bad(
        f"error_model: expected an ErrorModel or a dict, got {type(error_model).__name__}"
    )


# ---- controllers -----------------------------------------------------------------------------


class Controller:
    """A controller with its system response and realisation.

    Made by :func:`synthesize`, :func:`design` or :meth:`Controller.load`. An FIR controller
    carries its responses as arrays of shape ``(T + 1, rows, cols)`` indexed by delay;
    a state-space controller (from :meth:`reduce`) carries a dense realisation only.

    Attributes
    ----------
    report : dict
        The synthesis summary: the same object as ``sightline synth --json``.
    """

    def __init__(self, core: "_sightline.Controller", path: Optional[Path] = None) -> None:
        self._core = core
        self._path = path
        self.report: Dict[str, Any] = json.loads(core.report_json) if core.report_json else {}

    def __repr__(self) -> str:
        if self.kind == "fir":
            return (
                f"Controller(kind='fir', horizon={self.horizon}, feedthrough={self.feedthrough}, "
                f"status={self.status!r}, objective={self.objective!r})"
            )
        order = self.realisation()[0].shape[0]
        return f"Controller(kind='state_space', order={order})"

    @property
    def kind(self) -> str:
        """``"fir"`` or ``"state_space"``."""
        return self._core.kind

    @property
    def status(self) -> Optional[str]:
        """The synthesis status (``"optimal"`` for every controller returned by a synthesis)."""
        return self.report.get("status")

    @property
    def objective(self) -> Optional[float]:
        """The optimal objective (L1 norm, or the squared H2 norm)."""
        return self.report.get("objective")

    @property
    def gamma(self) -> Optional[float]:
        """The robust synthesis's chosen ``gamma`` (``None`` for a nominal one)."""
        return self.report.get("gamma")

    @property
    def horizon(self) -> Optional[int]:
        """FIR horizon ``T`` (``None`` for a state-space controller)."""
        return self._core.horizon

    @property
    def feedthrough(self) -> bool:
        """Whether ``u_k`` may use ``y_k``."""
        return self._core.feedthrough

    @property
    def phi_xw(self) -> Optional[np.ndarray]:
        """``Phi_xw`` taps, shape ``(T + 1, n, n)``: ``x = Phi_xw H w + Phi_xe e``."""
        return self._core.phi_xw

    @property
    def phi_xe(self) -> Optional[np.ndarray]:
        """``Phi_xe`` taps, shape ``(T + 1, n, p)``."""
        return self._core.phi_xe

    @property
    def phi_uw(self) -> Optional[np.ndarray]:
        """``Phi_uw`` taps, shape ``(T + 1, m, n)``."""
        return self._core.phi_uw

    @property
    def phi_ue(self) -> Optional[np.ndarray]:
        """``Phi_ue`` taps, shape ``(T + 1, m, p)``; ``phi_ue[0] = D``."""
        return self._core.phi_ue

    # The paper's names (Phi_xx is the response to a state disturbance, here entering as H w).
    phi_xx = phi_xw
    phi_ux = phi_uw

    @property
    def plant(self):
        """The plant ``(A, B, C, H)`` the controller was designed for."""
        return tuple(self._core.plant())

    def realisation(self):
        """The dense realisation ``xi+ = A_K xi + B_K y``, ``u = C_K xi + D_K y``.

        Returns
        -------
        (A_K, B_K, C_K, D_K) : tuple of numpy.ndarray
        """
        return tuple(self._core.realisation())

    def to_control(self):
        """The controller as a python-control ``StateSpace`` (sample time 1: per step).

        Returns
        -------
        control.StateSpace

        Raises
        ------
        ImportError
            When python-control is not installed (``pip install control``).
        """
        import control  # noqa: PLC0415 (optional dependency)

        ak, bk, ck, dk = self.realisation()
        return control.ss(ak, bk, ck, dk, 1.0)

    def save(self, path: PathLike, force: bool = False) -> Path:
        """Save in the command line's formats: the JSON controller file and the ``.npz`` beside it.

        Parameters
        ----------
        path : path-like
            ``controller.json`` (``controller.npz`` is written beside it), or the ``.npz`` path.
        force : bool
            Replace existing files.

        Returns
        -------
        pathlib.Path
            The JSON file (readable by ``sightline certify``, ``audit``, ``reduce``, ``serve``).
        """
        p = Path(path)
        self._core.save(os.fspath(p), force)
        json_path = p.with_suffix(".json") if p.suffix == ".npz" else p
        self._path = json_path
        return json_path

    @classmethod
    def load(cls, path: PathLike) -> "Controller":
        """Read a controller file (FIR or state space), validated completely.

        Raises
        ------
        BadInput
            A malformed file, naming the field and the reason.
        """
        p = Path(path)
        return cls(_sightline.Controller.load(os.fspath(p)), p)

    def certify(self, error_model: Any = None, check: bool = False) -> Dict[str, Any]:
        """Theorem 4.1 for this controller under ``error_model``.

        Parameters
        ----------
        error_model : ErrorModel or dict, optional
            The model and task; default: the specification stored with the controller (robust
            designs store theirs).
        check : bool
            Raise :class:`NotCertified` when the condition fails.

        Returns
        -------
        dict
            ``certified``, ``spec``, ``spec_source``, ``certificate`` (as ``certify --json``).
        """
        out = json.loads(self._core.certify(_spec_json(error_model)))
        if check and not out["certified"]:
            cert = out["certificate"]
            raise NotCertified(f"not certified: {cert.get('verdict')}")
        return out

    def _file(self, tmp: str) -> Path:
        if self._path is not None and self._path.exists():
            return self._path
        p = Path(tmp) / "controller.json"
        self._core.save(os.fspath(p), True)
        return p

    def audit(
        self, error_model: Any = None, steps: Optional[int] = None, seed: int = 0
    ) -> Dict[str, Any]:
        """The adversarial audit of the certificate (``sightline audit --json``).

        Parameters
        ----------
        error_model : ErrorModel or dict, optional
            The model and waypoint task; default: the stored specification.
        steps : int, optional
            Steps per sequence (default ``2 T + 1``).
        seed : int
            Seed of the randomised search.

        Returns
        -------
        dict
            ``certified``, ``bound``, ``worst_found``, ``violation``, ``methods``, ...
        """
        with tempfile.TemporaryDirectory() as tmp:
            path = self._file(tmp)
            return json.loads(
                _sightline.Controller.audit_file(os.fspath(path), _spec_json(error_model), steps, seed)
            )

    def reduce(
        self,
        order: Optional[int] = None,
        tolerance: Optional[float] = None,
        error_model: Any = None,
        out: Optional[PathLike] = None,
        force: bool = False,
    ) -> "Controller":
        """Balanced truncation with its own certificate (``sightline reduce``).

        Parameters
        ----------
        order : int, optional
            Keep this many states.
        tolerance : float, optional
            Or the fewest states with ``2 sum(tail sigma) <= tolerance``.
        error_model : ErrorModel or dict, optional
            Certify against this (default: the stored specification).
        out : path-like, optional
            Where to write the reduced controller file (default: a temporary file).

        Returns
        -------
        Controller
            The reduced (state-space) controller; ``.report`` is ``reduce --json``.

        Raises
        ------
        NotCertified
            When the reduced controller is not certified (``report_json`` on the exception).
        """
        with tempfile.TemporaryDirectory() as tmp:
            src = self._file(tmp)
            dst = Path(out) if out is not None else Path(tmp) / "reduced.json"
            verdict, rep = _sightline.reduce_file(
                os.fspath(src), os.fspath(dst), order, tolerance, _spec_json(error_model), force
            )
            if not dst.exists():
                e = NotCertified(f"reduce wrote no controller ({verdict})")
                e.report_json = rep
                raise e
            reduced = Controller.load(dst)
            reduced.report = json.loads(rep)
            if out is None:
                reduced._path = None
            if verdict != "ok":
                e = NotCertified(f"the reduced controller is not certified ({verdict})")
                e.report_json = rep
                e.controller = reduced
                raise e
            return reduced


def load(path: PathLike) -> Controller:
    """Read a controller file: :meth:`Controller.load`."""
    return Controller.load(path)


# ---- synthesis -------------------------------------------------------------------------------


def synthesize(
    A: Any,
    B: Any,
    C: Any,
    H: Any = None,
    objective: str = "l1",
    horizon: int = 200,
    *,
    Q: Any = None,
    R: Any = None,
    feedthrough: bool = False,
    eps_w: Optional[float] = None,
    eps_e: Optional[float] = None,
    phi_xe_l1_max: Optional[float] = None,
    robust: Any = None,
    gamma_max: Optional[float] = None,
    solver: Optional[Dict[str, Any]] = None,
) -> Controller:
    """FIR System Level Synthesis, as ``sightline synth``.

    Minimises the L1 norm (or the squared H2 norm) of the weighted response
    ``diag(Q^1/2, R^1/2) [Phi_xw Phi_xe; Phi_uw Phi_ue] diag(eps_w H, eps_e I)`` over
    achievable FIR responses of horizon ``T``; with ``robust``, the robust waypoint program of
    Section 4.3 with its search over ``gamma``. The result is verified after the solve
    (residuals and norms recomputed from the response).

    Parameters
    ----------
    A, B, C : numpy.ndarray
        The plant ``x+ = A x + B u + H w``, ``y = C x + e`` (float64, C order, finite).
    H : numpy.ndarray, optional
        Disturbance matrix (identity by default).
    objective : {"l1", "h2", "lqg"}
        L1 norm, or squared H2 norm (robust LQG with ``robust``).
    horizon : int
        FIR horizon ``T``.
    Q, R : numpy.ndarray, optional
        Cost weights (identity by default).
    feedthrough : bool
        Let ``u_k`` use ``y_k``.
    eps_w, eps_e : float, optional
        Noise scales of the nominal problem (default 1).
    phi_xe_l1_max : float, optional
        Bound on ``||Phi_xe||_L1``.
    robust : ErrorModel or dict, optional
        The error model and waypoint task (``slope``, ``r0``, ``radius``, ``delta_ref``,
        ``r_ref``, optional ``tracking_states``).
    gamma_max : float, optional
        Largest ``gamma`` the robust search may consider.
    solver : dict, optional
        The ``[solver]`` table (``max_iter``, ``tolerance``, ``time_limit``, ...).

    Returns
    -------
    Controller

    Raises
    ------
    BadInput
        A bad array (shape, dtype, NaN, not C-contiguous) or value, naming the argument.
    Infeasible
        No controller meets the specification (the message holds the diagnosis).
    NotSolved
        Not solved to tolerance.

    Examples
    --------
    >>> import numpy as np, sightline
    >>> A = np.array([[1.0, 0.1], [0.0, 1.0]]); B = np.array([[0.0], [1.0]])
    >>> K = sightline.synthesize(A, B, np.eye(2), horizon=20)
    >>> K.phi_xe.shape
    (21, 2, 2)
    """
    rob = None
    if robust is not None:
        if isinstance(robust, ErrorModel):
            rob = robust.robust_table(gamma_max)
        elif isinstance(robust, dict):
            rob = dict(robust)
            if gamma_max is not None:
                rob["gamma_max"] = gamma_max
        else:
            raise _bad(f"robust: expected an ErrorModel or a dict, got {type(robust).__name__}")
        if eps_w is not None or eps_e is not None:
            raise _bad(
                "eps_w: with robust the scales are delta_ref on w and the searched gamma on e; "
                "drop eps_w and eps_e"
            )
    options = {
        "objective": objective,
        "horizon": _int("horizon", horizon),
        "feedthrough": bool(feedthrough),
        "eps_w": eps_w,
        "eps_e": eps_e,
        "phi_xe_l1_max": phi_xe_l1_max,
        "robust": rob,
        "solver": solver,
    }
    core = _sightline.synthesize(
        _array("A", A),
        _array("B", B),
        _array("C", C),
        _array("H", H),
        _array("Q", Q),
        _array("R", R),
        json.dumps(options),
    )
    return Controller(core)


def _int(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise _bad(f"{name}: = {v!r}; expected an integer >= 1")
    return int(v)


def synthesize_config(config: PathLike, preset: bool = False) -> Controller:
    """Synthesis from a ``sightline synth`` config file (or ``preset=True`` and a preset name).

    Parameters
    ----------
    config : path-like or str
        ``CONFIG.toml``, or a preset's name (``"paper-waypoint"``, ``"paper-waypoint-robust"``).
    preset : bool
        Read ``config`` as a preset's name.

    Returns
    -------
    Controller
        Its ``report`` equals ``sightline synth CONFIG --json`` (apart from timings).
    """
    return Controller(_sightline.synthesize_config(os.fspath(config), preset))


# ---- error models ----------------------------------------------------------------------------


def _samples(samples: Any):
    if samples is None:
        return None, None, None
    if isinstance(samples, dict):
        try:
            c, s, e = samples["centers"], samples["states"], samples["errors"]
        except KeyError as k:
            raise _bad(f"samples: missing key {k}; give centers, states and errors") from None
    else:
        try:
            c, s, e = samples
        except (TypeError, ValueError):
            raise _bad("samples: give (centers, states, errors) or a dict of them") from None
    c = np.asarray(c)
    if c.ndim != 1 or not np.issubdtype(c.dtype, np.integer):
        raise _bad(
            f"samples.centers: expected a 1-D integer array, got dtype {c.dtype}, shape {c.shape}"
        )
    return [int(v) for v in c], _array("samples.states", s), _array("samples.errors", e)


def fit_error_model(
    states: Any,
    errors: Any,
    samples: Any = None,
    radius: Union[str, float] = "auto",
    *,
    tracking_states: Optional[Sequence[int]] = None,
    candidates: Sequence[float] = DEFAULT_RADIUS_CANDIDATES,
    system: Any = None,
    Q: Any = None,
    R: Any = None,
    delta_ref: Optional[float] = None,
    r_ref: Optional[float] = None,
    objective: str = "l1",
    horizon: int = 200,
    feedthrough: bool = False,
) -> ErrorModel:
    """The data-dependent error model ``(R0, S, r)`` from training points and their errors.

    ``R0 = max_d ||e_d||_inf``; the slope ``S(r)`` is Proposition 3.2's estimate per ball from
    ``samples`` drawn around the training points (or, without samples, from pairs of training
    points within ``r``: much weaker, see the README); the radius is given, or chosen by the
    automatic rule: the candidate whose robust program has the smallest ``gamma_min`` (the
    smallest certifiable error bound), which needs the plant and the task.

    Parameters
    ----------
    states : numpy.ndarray, shape (N, n)
        Training states ``x_d``.
    errors : numpy.ndarray, shape (N, p)
        Perception errors ``e_d = p(z_d) - C x_d``.
    samples : tuple or dict, optional
        ``(centers, states, errors)``: sample ``j`` at ``states[j]`` with error ``errors[j]``
        drawn around training point ``centers[j]``.
    radius : float or "auto"
        The radius, or the automatic rule over ``candidates``.
    tracking_states : sequence of int, optional
        The state coordinates distances are measured on (default all).
    system : tuple (A, B, C, H), optional
        The plant, for ``radius="auto"`` (with ``delta_ref`` and ``r_ref``).
    Q, R, objective, horizon, feedthrough
        The robust program of the automatic rule.

    Returns
    -------
    ErrorModel
        With ``delta_ref``/``r_ref`` when given, and ``fit`` (every candidate, the reason).

    Raises
    ------
    BadInput
        Bad arrays (naming the argument), a centre index out of range, ``radius="auto"``
        without the plant and task.
    """
    c, ss, se = _samples(samples)
    problem = None
    if isinstance(radius, str):
        if radius != "auto":
            raise _bad(f"radius: '{radius}' is not a radius; give a number > 0 or \"auto\"")
        r = None
        if system is not None:
            if delta_ref is None or r_ref is None:
                raise _bad("delta_ref: radius=\"auto\" needs the task: delta_ref and r_ref")
            try:
                A, B, Cm, *rest = system
            except (TypeError, ValueError):
                raise _bad("system: give (A, B, C) or (A, B, C, H)") from None
            Hm = rest[0] if rest else None
            n = np.asarray(A).shape[0]
            m = np.asarray(B).shape[1] if np.asarray(B).ndim == 2 else 1
            problem = {
                "config": {
                    "system": {
                        "a": _rows(A),
                        "b": _rows(B),
                        "c": _rows(Cm),
                        "h": None if Hm is None else _rows(Hm),
                    },
                    "cost": {
                        "q": _rows(np.eye(n) if Q is None else Q),
                        "r": _rows(np.eye(m) if R is None else R),
                    },
                    "noise": None,
                    "synthesis": {
                        "objective": "h2" if objective in ("h2", "lqg") else objective,
                        "horizon": _int("horizon", horizon),
                        "feedthrough": bool(feedthrough),
                        "phi_xe_l1_max": None,
                    },
                    "robust": {
                        # The slope, R0 and radius are set per candidate.
                        "slope": 0.0,
                        "r0": 0.0,
                        "radius": 1.0,
                        "delta_ref": float(delta_ref),
                        "r_ref": float(r_ref),
                        "tracking_states": None if tracking_states is None else list(tracking_states),
                        "gamma_max": None,
                    },
                    "solver": None,
                }
            }
    else:
        r = float(radius)
    options = {"radius": r, "candidates": [float(v) for v in candidates], "problem": problem}
    out = json.loads(
        _sightline.fit_error_model(
            _array("states", states),
            _array("errors", errors),
            c,
            ss,
            se,
            None if tracking_states is None else [int(i) for i in tracking_states],
            json.dumps(options),
        )
    )
    m = out["model"]
    return ErrorModel(
        slope=m["slope"],
        r0=m["r0"],
        radius=m["radius"],
        delta_ref=delta_ref,
        r_ref=r_ref,
        tracking_states=None if tracking_states is None else [int(i) for i in tracking_states],
        fit=out,
    )


def _rows(m: Any) -> List[List[float]]:
    a = np.asarray(m, dtype=np.float64)
    if a.ndim != 2:
        raise _bad(f"system: a matrix has shape {a.shape}; expected 2 dimensions")
    if not np.all(np.isfinite(a)):
        raise _bad("system: a matrix has a non-finite entry")
    return a.tolist()


# ---- design ----------------------------------------------------------------------------------


@dataclass
class Design:
    """The outcome of :func:`design` (the files of ``sightline design --out DIR``).

    Attributes
    ----------
    certified : bool
        Whether a controller was found and certified.
    verdict : str
        ``"ok"``, ``"not_certified"``, ``"infeasible"`` or ``"not_solved"`` (the command line's
        exit codes 0, 5, 3, 4).
    summary : dict
        ``summary.json``.
    error_model : dict
        ``error_model.json``.
    controller : Controller or None
        ``controller.json`` when a controller was found.
    out : pathlib.Path
        The output directory.
    """

    certified: bool
    verdict: str
    summary: Dict[str, Any]
    error_model: Dict[str, Any]
    controller: Optional[Controller]
    out: Path


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not np.isfinite(f):
            raise _bad(f"system: {f} is not a finite number")
        return repr(f)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, np.ndarray):
        return _toml_value(v.tolist())
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise _bad(f"system: cannot write {type(v).__name__} into SYSTEM.toml")


def _write_system(system: Any, path: Path) -> Path:
    if isinstance(system, (str, os.PathLike)):
        return Path(system)
    if not isinstance(system, dict):
        raise _bad("system: give the path of SYSTEM.toml or a dict of its tables")
    lines = []
    for table, body in system.items():
        if not isinstance(body, dict):
            raise _bad(f"system.{table}: expected a table (dict)")
        lines.append(f"[{table}]")
        for k, v in body.items():
            if v is None:
                continue
            lines.append(f"{k} = {_toml_value(v)}")
    path.write_text("\n".join(lines) + "\n")
    return path


def _write_npz(name: str, value: Any, keys: Sequence[str], path: Path) -> Optional[Path]:
    if value is None:
        return None
    if isinstance(value, (str, os.PathLike)):
        return Path(value)
    if not isinstance(value, dict):
        raise _bad(f"{name}: give the path of an .npz file or a dict with {list(keys)}")
    missing = [k for k in keys if k not in value]
    if missing:
        raise _bad(f"{name}: missing {missing}")
    np.savez(path, **{k: np.asarray(value[k]) for k in keys})
    return path


def design(
    system: Any,
    train: Any,
    samples: Any = None,
    reference: Any = None,
    *,
    delta_ref: Optional[float] = None,
    r_ref: Optional[float] = None,
    radius: Union[str, float] = "auto",
    objective: Optional[str] = None,
    horizon: Optional[int] = None,
    out: Optional[PathLike] = None,
    force: bool = False,
) -> Design:
    """Your plant and logged perception data in; the error model, a robust controller and its
    certificate out: ``sightline design``.

    Parameters
    ----------
    system : path-like or dict
        ``SYSTEM.toml``, or its tables as a dict (``{"system": {"a": A, ...}, "cost": {...},
        "design": {...}}``).
    train : path-like or dict
        ``TRAIN.npz``, or ``{"states": (N, n), "measurements": (N, p)}``.
    samples : path-like or dict, optional
        ``SAMPLES.npz``, or ``{"centers", "states", "measurements"}``.
    reference : path-like or numpy.ndarray, optional
        ``REF.csv``, or the waypoints (one row per step, one column per tracked state).
    delta_ref, r_ref : float, optional
        The task directly, instead of ``reference``.
    radius : float or "auto"
        The radius rule.
    objective : {"l1", "lqg"}, optional
    horizon : int, optional
    out : path-like, optional
        The output directory (default: a new temporary directory).
    force : bool
        Replace an existing ``out``.

    Returns
    -------
    Design
        Not certified, infeasible or unsolved outcomes are returned too (``verdict``), with the
        diagnosis in ``summary``.

    Raises
    ------
    BadInput
        Bad input, naming the array or field; nothing is written.
    """
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        sys_path = _write_system(system, t / "SYSTEM.toml")
        train_path = _write_npz("train", train, ("states", "measurements"), t / "TRAIN.npz")
        samples_path = _write_npz(
            "samples", samples, ("centers", "states", "measurements"), t / "SAMPLES.npz"
        )
        ref_path = None
        if reference is not None:
            if isinstance(reference, (str, os.PathLike)):
                ref_path = Path(reference)
            else:
                ref = np.asarray(reference, dtype=np.float64)
                if ref.ndim != 2:
                    raise _bad(f"reference: has shape {ref.shape}; expected (steps, tracked states)")
                ref_path = t / "REF.csv"
                with open(ref_path, "w", newline="") as f:
                    csv.writer(f).writerows([[repr(float(v)) for v in row] for row in ref])
        out_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="sightline-design-"))
        if out is None:
            force = True
        verdict, summary = _sightline.design_files(
            os.fspath(sys_path),
            os.fspath(train_path),
            None if samples_path is None else os.fspath(samples_path),
            None if ref_path is None else os.fspath(ref_path),
            delta_ref,
            r_ref,
            None if radius is None else str(radius),
            objective,
            horizon,
            os.fspath(out_dir),
            force,
        )
    ctl_path = out_dir / "controller.json"
    controller = Controller.load(ctl_path) if ctl_path.exists() else None
    em_path = out_dir / "error_model.json"
    em = json.loads(em_path.read_text()) if em_path.exists() else {}
    return Design(
        certified=verdict == "ok",
        verdict=verdict,
        summary=json.loads(summary) if summary else {},
        error_model=em,
        controller=controller,
        out=out_dir,
    )


# ---- sweeps ----------------------------------------------------------------------------------


def _run_shard(config: str, out: str, index: int, count: int) -> int:
    """One shard ``index/count`` of a sweep into ``out`` (a top-level function, so process
    pools and Dask can send it to their workers)."""
    return _sightline.sweep_run(config, out, (index, count), True)


def sweep(
    config: PathLike,
    out: PathLike,
    executor: Any = None,
    shards: Optional[int] = None,
    force: bool = False,
) -> Dict[str, Any]:
    """A sweep (``sightline sweep``), optionally spread over an executor.

    Parameters
    ----------
    config : path-like
        The sweep file (``base``, ``[set]``, ``[[axes]]``).
    out : path-like
        Output directory (``cells.csv``, ``sweep.json``, heat maps, manifest).
    executor : object with ``submit(fn, *args)``, optional
        A ``concurrent.futures`` executor (process pools with the ``spawn`` or ``forkserver``
        start method), a Dask ``Client``, ...: shard ``I/N`` runs as one
        task (``sweep --shard I/N``), and the shard directories are merged exactly as
        ``sweep merge`` does, into the ``cells.csv`` of a single run. Without one the sweep runs
        here on all cores.
    shards : int, optional
        Number of shards ``N`` (default: one per cell).
    force : bool
        Replace an existing ``out``.

    Returns
    -------
    dict
        ``cells`` (the number of cells), ``shards``, ``out``.
    """
    config = os.fspath(config)
    out = os.fspath(out)
    if executor is None:
        n = _sightline.sweep_run(config, out, None, force)
        return {"cells": n, "shards": 1, "out": Path(out)}
    if not hasattr(executor, "submit"):
        raise _bad("executor: needs a concurrent.futures-style submit(fn, *args) method")
    ctx = getattr(executor, "_mp_context", None)
    if ctx is not None and ctx.get_start_method() == "fork":
        # A forked child inherits the parent's thread pool without its threads.
        raise _bad(
            "executor: a process pool that forks is unsafe once the library's worker threads "
            "exist; use ProcessPoolExecutor(mp_context=multiprocessing.get_context('spawn')) "
            "(or 'forkserver')"
        )
    total = _sightline.sweep_cells(config)
    if not force and os.path.exists(out):
        raise _bad(f"out: {out} exists; pass force=True to replace it")
    count = total if shards is None else _int("shards", shards)
    count = max(1, min(count, total))
    parent = os.path.dirname(os.path.abspath(out))
    with tempfile.TemporaryDirectory(prefix=".sightline-shards-", dir=parent) as tmp:
        dirs = [os.path.join(tmp, f"shard-{i}") for i in range(1, count + 1)]
        futures = [
            executor.submit(_run_shard, config, d, i, count) for i, d in enumerate(dirs, start=1)
        ]
        for f in futures:
            f.result()
        n = _sightline.sweep_merge(dirs, out, force)
    return {"cells": n, "shards": count, "out": Path(out)}


def sweep_merge(dirs: Sequence[PathLike], out: PathLike, force: bool = False) -> int:
    """``sightline sweep merge``: shard directories of one sweep into ``out``.

    Returns
    -------
    int
        The number of cells merged.
    """
    return _sightline.sweep_merge([os.fspath(d) for d in dirs], os.fspath(out), force)


# ---- perception maps and recorded frames -----------------------------------------------------


@dataclass(frozen=True)
class Failure:
    """A frame the visual-odometry map could not localise (a perception failure, not an error:
    the closed loop's ``rollouts.failure_policy`` applies to it).

    Attributes
    ----------
    kind : {"too_few_matches", "too_few_inliers", "degenerate", "no_measurement"}
        The key under which ``results.json`` counts failures.
    message : str
        What failed, with the counts (``"localisation failed: too few inliers (9 < 12)"``).
    """

    kind: str
    message: str

    def __bool__(self) -> bool:
        return False


class PerceptionMap:
    """A run's perception map, applied to numpy images: the convolutional-feature map
    (``cnn_map.json``, ``reproduce dashboard --map cnn``), the visual-odometry database
    (``vo_map.json``, ``reproduce dashboard --map vo``) or the ridge pixel map
    (``perception_map.json``, ``reproduce synthetic`` with ``output.save_map``).

    Attributes
    ----------
    kind : {"cnn", "vo", "linear"}
    image_shape : tuple of int or None
        ``(H, W)`` of the image the convolutional map (greyscale) or the visual-odometry map
        (RGB) takes (``None``: the pixel map takes ``input_len`` pixels in any shape).
    input_len : int
    output_dim : int
        The convolutional map of the dashboard predicts ``[p1, p2, cos(heading), sin(heading)]``,
        the visual-odometry map ``[p1, p2]``.
    metres_per_unit : float or None
        The visual-odometry map's scale: its positions are in state units (metres divided by
        this), as the controller reads them.
    """

    def __init__(self, core: "_sightline.PerceptionMap", path: Path) -> None:
        self._core = core
        self.path = path
        self.kind = core.kind
        self.image_shape = core.image_shape
        self.input_len = core.input_len
        self.output_dim = core.output_dim
        self.metres_per_unit = core.metres_per_unit

    def __repr__(self) -> str:
        return f"PerceptionMap(kind={self.kind!r}, path={str(self.path)!r})"

    def predict(self, image: Any) -> Union[np.ndarray, Failure]:
        """The map's output for one image.

        Parameters
        ----------
        image : numpy.ndarray
            For the visual-odometry map: an ``(H, W, 3)`` uint8 RGB frame of ``image_shape``
            (as :func:`render` and :meth:`Recording.frame` return, or a CARLA camera's image).
            Otherwise float64 pixel values (0-255 for the convolutional map: greyscale as
            Sightline's renderer computes it), ``input_len`` of them (``image_shape`` for the
            convolutional map), C order, finite.

        Returns
        -------
        numpy.ndarray, shape (output_dim,), or Failure
            The visual-odometry map returns a :class:`Failure` for a frame it cannot localise
            (too few matches or inliers, degenerate geometry, a perceptual alias); the other
            maps always return an array.

        Raises
        ------
        BadInput
            An image of the wrong size, dtype or layout, or with a non-finite pixel.
        """
        if self.kind == "vo":
            position, failure = self._core.localise(image)
            if failure is not None:
                return Failure(*failure)
            return np.array(position, dtype=np.float64)
        return self._core.predict(_array("image", image))


def load_map(path: PathLike) -> PerceptionMap:
    """Load the perception map of a run directory (``cnn_map.json``, ``vo_map.json`` or
    ``perception_map.json``, the first present) or a map file.

    Raises
    ------
    BadInput
        No map in the directory, or a map file that does not read or validate.
    """
    p = Path(path)
    if p.is_dir():
        for name in ("cnn_map.json", "vo_map.json", "perception_map.json"):
            if (p / name).exists():
                p = p / name
                break
        else:
            raise _bad(
                f"path: {path} holds none of cnn_map.json, vo_map.json, perception_map.json"
            )
    return PerceptionMap(_sightline.PerceptionMap.load(os.fspath(p)), p)


@dataclass
class Recording:
    """A recorded frame folder (``poses.csv``, ``intrinsics.json``, frames), checked completely
    by the same reader as ``[data] recorded``.

    Attributes
    ----------
    camera : dict
        ``width``, ``height``, ``fx``, ``fy``, ``cx``, ``cy``.
    frame_pattern : str
        The frame-name pattern (``frame_%05d.png`` by default, CARLA's ``%06d.png``).
    poses : numpy.ndarray, shape (N, 4)
        Per frame: frame number, vehicle ``x``, ``y`` (metres) and yaw (radians) in Sightline's
        frame (converted from CARLA's left-handed camera transforms).
    """

    dir: Path
    camera: Dict[str, float]
    frame_pattern: str
    poses: np.ndarray

    def __len__(self) -> int:
        return len(self.poses)

    def frame(self, i: int) -> np.ndarray:
        """Frame ``i`` (row ``i`` of ``poses.csv``) as an ``(H, W, 3)`` uint8 RGB array."""
        return _sightline.recording_frame(os.fspath(self.dir), int(i))


def open_recording(dir: PathLike) -> Recording:
    """Open a recorded frame folder (written by ``tools/carla/record.py`` or
    ``sightline render --trajectory``).

    Raises
    ------
    BadInput
        A malformed pose, a missing frame, an image of the wrong size or format.
    """
    cam, pattern, poses = _sightline.open_recording(os.fspath(dir))
    keys = ("width", "height", "fx", "fy", "cx", "cy")
    return Recording(Path(dir), dict(zip(keys, cam)), pattern, np.array(poses, dtype=np.float64))


# ---- reproduce -------------------------------------------------------------------------------


def reproduce(
    experiment: str = "synthetic",
    out: PathLike = "out/synthetic",
    *,
    config: Optional[PathLike] = None,
    map: Optional[str] = None,
    rollouts: Optional[int] = None,
    seed: Optional[int] = None,
    force: bool = False,
) -> Dict[str, Any]:
    """``sightline reproduce synthetic`` or ``reproduce dashboard``: the whole experiment into
    ``out`` (figures, CSV data, ``summary.md``, ``results.json``, ``manifest.json`` last).

    Parameters
    ----------
    experiment : {"synthetic", "dashboard"}
    out : path-like
        Output directory (complete or absent).
    config : path-like, optional
        The experiment's TOML (default: the built-in defaults).
    map : {"oracle", "vo", "cnn"}, optional
        The dashboard experiment's perception map.
    rollouts, seed : int, optional
        Override ``rollouts.count`` and the seed.
    force : bool
        Replace results already in ``out``.

    Returns
    -------
    dict
        ``results.json``'s contents; ``certificate_violations`` counts rollouts that broke a
        certified bound (the command line exits 1 when it is not zero).
    """
    text, _violations = _sightline.reproduce(
        experiment,
        os.fspath(out),
        None if config is None else os.fspath(config),
        map,
        rollouts,
        seed,
        force,
    )
    return json.loads(text)


def render(
    x: float,
    y: float,
    yaw_degrees: float,
    width: int = 800,
    height: int = 600,
    scene_seed: int = 0,
):
    """A dashboard frame of the built-in town from a vehicle pose (``sightline render --pose``).

    Parameters
    ----------
    x, y : float
        Vehicle position (metres; ``x`` east, ``y`` north).
    yaw_degrees : float
        Heading, counter-clockwise from ``+x``.
    width, height : int
        Image size (90 degrees horizontal field of view).
    scene_seed : int
        Seed of the procedural town.

    Returns
    -------
    rgb : numpy.ndarray, shape (height, width, 3), uint8
    depth : numpy.ndarray, shape (height, width), float32
        Metres along the optical axis, ``inf`` for sky.
    """
    return _sightline.render(float(x), float(y), float(yaw_degrees), int(width), int(height), int(scene_seed))
