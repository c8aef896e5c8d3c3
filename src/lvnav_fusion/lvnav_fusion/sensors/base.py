"""What a sensor is: the definition each module of :mod:`lvnav_fusion.sensors` fills in.

A :class:`Sensor` holds everything about one sensor (PX4's ``aid_sources/<sensor>/`` in
spirit): its configuration keys (typed parameters built from the schema's keys), the
filter states it brings (Eq. 5.2), its measurement kinds (:class:`Kind`: ``h(x)``, ``H``,
default ``R``, how a record of it is applied by the fusion core), its ROS inputs
(:class:`Input`: message type, the message part read, topic and covariance keys; the
reading itself is ``ros/adapters.py``'s, which owns the message types), its records from
a simulator chunk, and its part of the land-vehicle reference system of the sensitivity
analysis (Section 5.4: error-process blocks, measurement rows, noise sources, outputs).

Nothing here imports rclpy or message packages, nor the estimator modules that use the
registry (``filter_model``, ``fusion``): the model and the core are passed in.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from lvnav_fusion.estimator.records import ACCEPTED, Measurement, PushResult

if TYPE_CHECKING:                       # only for the annotations
    from lvnav_fusion.analysis.reference_context import ReferenceContext
    from lvnav_fusion.estimator.filter_model import FilterModel, NominalTrajectory
    from lvnav_fusion.estimator.fusion import FusionCore
    from lvnav_sim.processes import ErrorProcess

__all__ = ['Input', 'Kind', 'OutputRow', 'Ranks', 'ReferenceBlock', 'ReferenceNoise',
           'Sensor', 'fuse_after_start', 'start_or_fuse']

Config = Mapping[str, Any]


def fuse_after_start(core: FusionCore, meas: Measurement) -> PushResult:
    """The generic record path: accepted (kept by the kind's ``note``) before the filter
    starts, a gated update after."""
    if not core.initialized:
        return ACCEPTED
    return core.fuse(meas)


def start_or_fuse(core: FusionCore, meas: Measurement) -> PushResult:
    """A position record: it starts the filter (with a heading), then it is an update."""
    if not core.initialized:
        return core.try_start(meas)
    return core.fuse(meas)


@dataclass(frozen=True)
class Kind:
    """One measurement kind (a fusion record kind and/or rows of the filter model).

    ``measure(model, x, **kwargs) -> (h, H)`` and ``default_cov(model)`` are the filter
    model's (Table A.3); ``linearized(model)`` says whether :func:`linearize` builds
    rows of it (``linear_kwargs(model, nominal, k, T)``: the arguments at sample ``k``;
    or ``linear_args(model, nominal, T)``: every sample's at once, arrays of length K, for
    a kind whose ``H`` does not read the position: its rows are computed once per
    distinct state-without-position and arguments);
    ``rows(model, x, **kwargs)``, for a kind whose ``h(x)`` is ``H x`` given its
    arguments, is ``measure``'s ``H`` alone (the EKF forms ``h`` in its compiled update);
    ``on_record(core, meas)`` applies a record (``note(core, meas)`` runs first, even
    before the start); ``check(value)`` is a record check beyond finiteness (``''`` or
    the reason). A kind with ``start_cov`` is a position that can start the filter
    (``start_covariance(model, P, R)`` edits the start covariance in place)."""

    name: str
    dim: int
    measure: Callable[..., tuple[np.ndarray, np.ndarray]] | None = None
    default_cov: Callable[[FilterModel], np.ndarray] | None = None
    angular: bool = False            # residual wrapped into [-pi, pi)
    fixed_jacobian: bool = False         # H does not depend on x (the EKF caches it)
    rows: Callable[..., np.ndarray] | None = None   # (model, x, **kwargs) -> H of a kind
    #                                  with h(x) = H x (the EKF forms h in its update)
    record: bool = True              # a fusion input kind (``Measurement.kind``)
    rate_of: str | None = None       # sensor whose ``rate_hz`` bounds it (``too_fast``)
    on_record: Callable[[FusionCore, Measurement], PushResult] = fuse_after_start
    note: Callable[[FusionCore, Measurement], None] | None = None
    check: Callable[[np.ndarray], str] | None = None
    exogenous: bool = False          # the held input rate (set before the prediction)
    start_cov: Callable[[FilterModel], np.ndarray] | None = None   # a position that can
    #                                  start the filter: R of a record without covariance
    start_covariance: Callable[[FilterModel, np.ndarray, np.ndarray], None] | None = None
    linearized: Callable[[FilterModel], bool] | None = None
    linear_kwargs: Callable[[FilterModel, NominalTrajectory, int, float], dict] | None = None
    linear_args: Callable[[FilterModel, NominalTrajectory, float], dict] | None = None


@dataclass(frozen=True)
class Input:
    """One ROS input of a sensor: ``name`` (what :func:`ros.adapters.to_measurement`
    takes), the record ``kind`` it gives, the message type and the ``reader`` of
    ``ros/adapters.py`` that reads its part (``imu_orientation``, ...), the configuration
    keys of its topic and covariance source (``model`` / ``message``), and
    ``selected(cfg)``: whether the configuration uses it. ``convert(reading, cfg)`` turns
    the reader's number into the record value (default: as read); ``field`` is a fixed
    part of the message (the joint name of a JointState), ``field_key`` the configuration
    key of the part read where the reader offers a choice (an Imu axis)."""

    name: str
    kind: str
    msgtype: str
    reader: str
    topic_key: str
    selected: Callable[[Config], bool]
    covariance_key: str | None = None
    field: str | None = None
    field_key: str | None = None
    convert: Callable[[float, Config], float] | None = None


@dataclass
class ReferenceBlock:
    """One reference error process placed in the reference state (Section 5.4), with
    its sources' group; ``proc`` None: a hand-made block (``Phi``, ``Qd``, ``P0``)."""

    names: list[str]
    proc: ErrorProcess | None
    group: str
    label: str
    Phi: np.ndarray | None = None
    Qd: np.ndarray | None = None
    P0: np.ndarray | None = None


@dataclass(frozen=True)
class ReferenceNoise:
    """A white measurement noise of the reference (an ``R`` source of one row)."""

    row: str
    variance: float
    label: str
    group: str


@dataclass(frozen=True)
class OutputRow:
    """An analysis output: reference and filter coefficients by state name."""

    name: str
    unit: str
    factor: float
    reference: Mapping[str, float] = field(default_factory=dict)
    filter: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Ranks:
    """Where a sensor's parts go among the other sensors' (lower first): its filter
    states (Eq. 5.2), reference blocks (Section 5.4) and measurement rows (Eq. 5.24). The
    thesis's orders; everything else follows the registry order."""

    state: int = 100
    reference: int = 100
    row: int = 100


class Sensor:
    """One sensor's definition (module docstring); subclasses override what they have."""

    name: ClassVar[str]
    kinds: ClassVar[tuple[Kind, ...]] = ()
    inputs: ClassVar[tuple[Input, ...]] = ()
    ranks: ClassVar[Ranks] = Ranks()
    #: measurement rows of the reference system (Eq. 5.24), in order
    rows: ClassVar[tuple[str, ...]] = ()
    #: reference states that extend the kinematic block (perturbations, Eq. 5.37-5.42)
    kinematic: ClassVar[tuple[str, ...]] = ()

    def enabled(self, cfg: Config) -> bool:
        """Whether the configuration has this sensor (``<name>.enabled``)."""
        return bool(cfg[f'{self.name}.enabled'])

    # -- the filter (Section 5.3) ---------------------------------------------------------
    def params(self, cfg: Config) -> Any:
        """The filter-side parameters (a frozen dataclass of typed values), or None."""
        return None

    def filter_states(self, cfg: Config) -> list[tuple[list[str], ErrorProcess]]:
        """The filter states this sensor brings and their error process."""
        return []

    # -- the simulator --------------------------------------------------------------------
    def sim_records(self, chunk: Any, cfg: Config) -> list[Measurement]:
        """The records a simulator chunk (``lvnav_sim.simulation.SimChunk``) gives."""
        return []

    # -- the reference system (Section 5.4) -------------------------------------------------
    def reference_blocks(self, ctx: ReferenceContext) -> list[ReferenceBlock]:
        """The reference error-process blocks of this sensor, in state order."""
        return []

    def reference_noise(self, ctx: ReferenceContext) -> list[ReferenceNoise]:
        """The white measurement noises of the reference (``R`` sources)."""
        return []

    def filter_R(self, ctx: ReferenceContext) -> np.ndarray | None:
        """The filter's measurement covariance of :attr:`rows` (None: identity; the
        rows are then never measured)."""
        return None

    def kinematic_F(self, F: np.ndarray, V: float, th: float, i: int) -> None:
        """Rows of the reference's kinematic ``F`` for :attr:`kinematic` (from row ``i``)
        at speed ``V`` and heading ``th``."""

    def reference_step(self, ctx: ReferenceContext, k: int, H_r: np.ndarray, H_f: np.ndarray,
                       measured: np.ndarray, dz: np.ndarray) -> None:
        """Fill this sensor's rows at sample ``k``: ``H_r`` (Eq. 5.62-5.65), ``H_f``,
        whether measured, and ``dz = H_r xbar_r - H_f xbar_f`` where it is not zero."""

    def step_key(self, ctx: ReferenceContext, k: int) -> Hashable | None:
        """What this sensor's :meth:`reference_step` at sample ``k`` depends on, said
        cheaply (its schedule flag, the nominal values and filter rows it reads): two
        samples with equal keys must get equal rows, so the build computes them once per
        distinct key (``reference_system._steps``). None (the default for a sensor with
        rows): no cheap key, the rows are computed at every sample."""
        return () if type(self).reference_step is Sensor.reference_step else None

    def step_codes(self, ctx: ReferenceContext) -> np.ndarray:
        """:meth:`step_key` of every sample at once as numbers, ``(K,)``: equal numbers
        where the keys are equal, ``-1`` where the key is None. A sensor may say them
        with whole-array operations (they must number its keys' partition; the default
        calls :meth:`step_key` at each sample)."""
        K = ctx.t.size
        if (type(self).reference_step is Sensor.reference_step
                and type(self).step_key is Sensor.step_key):
            return np.zeros(K, dtype=np.int64)
        seen: dict[Hashable, int] = {}
        out = np.empty(K, dtype=np.int64)
        for k in range(K):
            key = self.step_key(ctx, k)
            out[k] = -1 if key is None else seen.setdefault(key, len(seen))
        return out

    def outputs(self, ctx: ReferenceContext, k: int) -> list[OutputRow]:
        """The analysis outputs this sensor adds, at sample ``k``."""
        return []

    def substitution(self, ctx: ReferenceContext) -> tuple[int, int] | None:
        """``(filter state, measurement row)`` substituted after each update of the row
        (``sensitivity.Step.substitute``), or None."""
        return None

    def notes(self, ctx: ReferenceContext) -> list[str]:
        """What the budget's notes say about this sensor's models."""
        return []
