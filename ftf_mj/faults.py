"""Actuator faults u_a = phi(t) u + psi(t) times an unknown control coefficient g(x, t).

Eqs. (Fault), (FaultManipulator) and Section V. The numpy reference of what the scene's
engine plugin evaluates at every integrator stage (``ftf_mj.native.kernels.fault_gains``):
for each input k of follower i, the gain g_i(x_i, t) phi_k(t) and the bias g_i(x_i, t)
psi_k(t), so that the input's force is g phi ctrl + g psi with ctrl = u (the designed input).

Symbols
-------
phi    loss of effectiveness (paper: 0 < phi <= 1; here any real, so benchmarks can break it)
psi    float (bias) fault, in input units
g      control coefficient of follower i: p_i cos(|x_{i,1}|^2 + |x_{i,2}|^2) (Example A), or
       p_i (cos t + 1.2) (Example B), p_i = (-1)^i 0.1 i; its sign is unknown to the controller

Fault kinds (``FaultSpec.kind``), each restricted to ``actuators`` and to start <= t < end:

=============  ===========================================================================
paper          the paper's piecewise profile (both examples): healthy for t < 3;
               phi = 0.2 sin t + 0.4, psi = (2, 2 cos t) on 3 <= t < 6;
               phi = 0.3 cos t + 0.6, psi = (sin 0.1 t, 3) for t >= 6
constant       phi *= gain, psi += bias
step           the same, meant with ``start`` = t* (abrupt onset)
ramp           phi *= 1 + (gain - 1) r, psi += bias r, r = (t - start)/(end - start) in [0, 1],
               held at r = 1 after ``end``
sinusoid       phi *= gain + amplitude sin(2 pi frequency t + phase), psi += bias
sign_reversal  phi *= -1, psi *= -1 (the control direction flips at t = start)
stuck          phi = 0, psi = bias (actuator frozen at output ``bias``)
dead           phi = 0, psi = 0
intermittent   as ``constant`` during the first ``duty`` fraction of every ``period`` after start
=============  ===========================================================================

Specs compose in the order given. Coefficient kinds (``CoefficientSpec.kind``): ``none`` (g = 1),
``constant`` (g = p_i), ``paper_agents`` (Example A as printed: p_i cos(|x1|^2 + |x2|^2), crosses
zero), ``shifted_agents`` (p_i (cos(|x1|^2 + |x2|^2) + offset), sign fixed), ``paper_arms``
(p_i (cos t + offset), Example B).

A kind of one's own is one ``register_fault_kind`` call (its numpy reference and its numba
kernel, from any file: ``tests/test_recipes.py`` registers one); the engine plugin of a scene
that uses it is compiled with its kernel (``ftf_mj.native.plugin``).
"""

from __future__ import annotations

import bisect
import math
import types
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ftf_mj.errors import ConfigError
from ftf_mj.native.layout import FAULT_KINDS as _BUILTIN_CODES
from ftf_mj.native.layout import K_REGISTERED

COEFFICIENT_KINDS = ("none", "constant", "paper_agents", "shifted_agents", "paper_arms")


@dataclass(frozen=True)
class FaultKind:
    """A fault kind: its name, its code in the compiled block (``ftf_mj.native.layout``) and,
    for a kind registered from outside the package, its numpy ``reference(spec, t, phi, psi)
    -> (phi, psi)`` (arrays: the active inputs of one simulation) and its numba ``kernel(P,
    r, t, phi, psi) -> (phi, psi)`` (scalars; the spec's fields at ``P[r + S_*]``). The
    package's own kinds are the table above (``_Slot.apply``, ``kernels.profile``)."""

    name: str
    code: int
    reference: Callable | None = None
    kernel: Callable | None = None
    description: str = ""


#: Every fault kind by name: the table above, then the registered ones.
FAULT_KINDS: dict[str, FaultKind] = {name: FaultKind(name, code)
                                     for name, code in _BUILTIN_CODES.items()}


def register_fault_kind(name: str, reference: Callable, kernel: Callable,
                        description: str = "") -> FaultKind:
    """Register a fault kind (see ``FaultKind``); its code is derived from its name, so a
    block written in one process means the same in another. Registering the same kernel's
    file again (a module run as a script, then imported) returns the first one."""
    if not isinstance(name, str) or not name.isidentifier():
        raise ConfigError(f"a fault kind's name must be an identifier, got {name!r}")
    fn = getattr(kernel, "py_func", None)
    if fn is None:
        raise ConfigError(f"fault kind {name!r}: the kernel must be a numba.njit function")
    old = FAULT_KINDS.get(name)
    if old is not None:
        same = old.kernel is not None and (old.kernel.py_func.__qualname__, old.kernel.py_func
                                           .__code__.co_filename) == (fn.__qualname__,
                                                                      fn.__code__.co_filename)
        if same:
            return old
        raise ConfigError(f"fault kind {name!r} is registered twice")
    code = K_REGISTERED + zlib.crc32(name.encode()) % 1_000_000
    if any(k.code == code for k in FAULT_KINDS.values()):  # pragma: no cover - crc32 clash
        raise ConfigError(f"fault kind {name!r}: its code clashes with another's; rename it")
    kind = FaultKind(name, code, reference, kernel, description)
    FAULT_KINDS[name] = kind
    return kind


def fault_code(kind: str) -> int:
    """The code of fault kind ``kind`` in the compiled block."""
    return FAULT_KINDS[kind].code


def registered_kinds(specs: Sequence[FaultSpec]) -> tuple[FaultKind, ...]:
    """The registered (not built-in) kinds ``specs`` use, sorted by name: the kernels a
    scene's engine plugin is compiled with."""
    names = sorted({s.kind for s in specs if FAULT_KINDS[s.kind].kernel is not None})
    return tuple(FAULT_KINDS[n] for n in names)


def paper_p(n_followers: int) -> tuple[float, ...]:
    """p_i = (-1)^i 0.1 i, i = 1..N (Section V): -0.1, 0.2, -0.3, 0.4, -0.5, 0.6."""
    return tuple((-1) ** i * 0.1 * i for i in range(1, n_followers + 1))


@dataclass(frozen=True)
class FaultSpec:
    """One fault, declared as data (see the module docstring for the kinds)."""

    kind: str = "paper"
    actuators: tuple[str, ...] = ("all",)  # "all", an agent prefix ("arm3"), or "arm3/tau1"
    start: float = 0.0
    end: float = math.inf
    gain: float = 1.0
    bias: float = 0.0
    amplitude: float = 0.0
    frequency: float = 1.0
    phase: float = 0.0
    period: float = 1.0
    duty: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ConfigError(f"unknown fault kind {self.kind!r}; valid kinds: "
                              f"{', '.join(FAULT_KINDS)}")
        actuators = (self.actuators,) if isinstance(self.actuators, str) else self.actuators
        if (not isinstance(actuators, (tuple, list)) or not actuators
                or not all(isinstance(a, str) and a for a in actuators)):
            raise ConfigError(f"FaultSpec.actuators must be a non-empty list of actuator names "
                              f"(\"all\", \"agent1\", \"arm3/tau1\"), got {self.actuators!r}")
        object.__setattr__(self, "actuators", tuple(actuators))
        for name in _NUMBERS:
            _set_number(self, name)
        for name in ("start", "gain", "bias", "amplitude", "frequency", "phase"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"FaultSpec.{name} must be finite, got {getattr(self, name)!r}")
        if self.start < 0:
            raise ConfigError(f"FaultSpec.start must be >= 0 (the fault's onset, s), got "
                              f"{self.start!r}")
        if math.isnan(self.end) or self.end <= self.start:
            raise ConfigError(f"FaultSpec.end ({self.end}) must be after start ({self.start})")
        if self.kind == "ramp" and not math.isfinite(self.end):
            raise ConfigError("FaultSpec.end must be finite for a ramp (the ramp's end time)")
        if not (self.period > 0 and math.isfinite(self.period)):
            raise ConfigError(f"FaultSpec.period must be positive, got {self.period!r}")
        if not 0.0 <= self.duty <= 1.0:
            raise ConfigError(f"FaultSpec.duty must lie in [0, 1], got {self.duty!r}")


_NUMBERS = ("start", "end", "gain", "bias", "amplitude", "frequency", "phase", "period", "duty")


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_))


def _set_number(obj, name: str) -> None:
    """Store field ``name`` of a frozen spec as a float; ConfigError unless it is a number."""
    value = getattr(obj, name)
    if not _is_real(value):
        raise ConfigError(f"{type(obj).__name__}.{name} must be a number, got {value!r}")
    object.__setattr__(obj, name, float(value))


@dataclass(frozen=True)
class CoefficientSpec:
    """The unknown control coefficient g_i(x, t) of each follower (shared by its actuators)."""

    kind: str = "none"
    p: tuple[float, ...] = ()  # per follower; empty = the paper's (-1)^i 0.1 i
    offset: float = 1.2

    def __post_init__(self) -> None:
        if self.kind not in COEFFICIENT_KINDS:
            raise ConfigError(f"unknown coefficient kind {self.kind!r}; valid kinds: "
                              f"{', '.join(COEFFICIENT_KINDS)}")
        if not isinstance(self.p, (tuple, list)) or not all(_is_real(v) for v in self.p):
            raise ConfigError(f"CoefficientSpec.p must be a list of numbers (one per follower), "
                              f"got {self.p!r}")
        object.__setattr__(self, "p", tuple(float(v) for v in self.p))
        _set_number(self, "offset")
        if not all(math.isfinite(v) for v in self.p) or not math.isfinite(self.offset):
            raise ConfigError(f"CoefficientSpec.p and offset must be finite, got {self.p!r}, "
                              f"{self.offset!r}")


@dataclass(frozen=True)
class FaultConfig:
    """Faults of a scenario: ``enabled=False`` keeps g(x, t) but sets phi = 1, psi = 0."""

    enabled: bool = True
    coefficient: CoefficientSpec = field(default_factory=CoefficientSpec)
    faults: tuple[FaultSpec, ...] = (FaultSpec(kind="paper"),)

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, (bool, np.bool_)):
            raise ConfigError(f"FaultConfig.enabled must be true or false, got {self.enabled!r}")
        object.__setattr__(self, "enabled", bool(self.enabled))
        if not isinstance(self.coefficient, CoefficientSpec):
            raise ConfigError(f"FaultConfig.coefficient must be a CoefficientSpec, got "
                              f"{self.coefficient!r}")
        if not isinstance(self.faults, (tuple, list)) or not all(
                isinstance(s, FaultSpec) for s in self.faults):
            raise ConfigError(f"FaultConfig.faults must be a list of FaultSpec (tables of fault "
                              f"fields), got {self.faults!r}")
        object.__setattr__(self, "faults", tuple(self.faults))


def _paper_phi_psi(t: float, dim: np.ndarray) -> tuple[float, np.ndarray | float]:
    """The paper's piecewise fault, Eqs. (gfunction)/(ggfunction); ``dim`` = 0/1 per actuator."""
    if t < 3.0:
        return 1.0, 0.0
    if t < 6.0:
        return 0.2 * math.sin(t) + 0.4, np.array([2.0, 2.0 * math.cos(t)])[dim]
    return 0.3 * math.cos(t) + 0.6, np.array([math.sin(0.1 * t), 3.0])[dim]


def _radius2(position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """|x_{i,1}|^2 + |x_{i,2}|^2, bitwise ``(p * p).sum(-1) + (v * v).sum(-1)``."""
    pp, vv = position * position, velocity * velocity
    if pp.shape[-1] == 2:  # planar: the same additions, cheaper than numpy's reduction
        return (pp[..., 0] + pp[..., 1]) + (vv[..., 0] + vv[..., 1])
    return pp.sum(axis=-1) + vv.sum(axis=-1)


def coefficient(kind: str, p: np.ndarray, offset: np.ndarray | float, t: float,
                position: np.ndarray, velocity: np.ndarray,
                agent: np.ndarray | None = None) -> np.ndarray:
    """g_i(x_i, t) of one coefficient kind for follower states (..., N, n).

    ``p`` (..., N) per follower, or (..., nu) per actuator with ``agent`` (nu,) the follower
    of each actuator.
    """
    if kind == "none":
        return np.ones(p.shape)
    if kind == "constant":
        return p.copy()
    if kind == "paper_arms":
        return p * (math.cos(t) + offset)
    r2 = _radius2(position, velocity)
    if agent is not None:
        r2 = r2.take(agent, axis=-1)
    if kind == "paper_agents":
        return p * np.cos(r2)
    return p * (np.cos(r2) + offset)  # shifted_agents


_NEUTRAL = types.MappingProxyType({"start": 0.0, "end": 1.0, "gain": 1.0, "bias": 0.0})


class _Slot:
    """The k-th fault spec of every member that has one of kind ``kind``, as (B, ...) arrays.

    Rows of other members are neutral (never active). Whether a spec is active (start <= t <
    end, or t >= start for a ramp) only changes at the specs' start/end times, so the active
    mask is kept for the segment between two of them (a cache of a function of t alone).
    """

    def __init__(self, kind: str, entries: list[tuple[int, FaultSpec, np.ndarray]],
                 n_members: int, nu: int):
        self.kind = kind
        self.specs: list[FaultSpec | None] = [None] * n_members
        self.mask = np.zeros((n_members, nu), dtype=bool)  # the actuators each spec acts on
        member = np.zeros((n_members, 1), dtype=bool)
        params = {name: np.full((n_members, 1), v) for name, v in _NEUTRAL.items()}
        for b, spec, actuators in entries:
            self.specs[b] = spec
            self.mask[b, actuators] = True
            member[b] = True
            for name, values in params.items():
                values[b] = getattr(spec, name)
        self.member = member
        self.start, self.end = params["start"], params["end"]
        self.gain, self.bias = params["gain"], params["bias"]
        self.breaks = sorted({s.start for _, s, _ in entries} | {s.end for _, s, _ in entries})
        self._segment = (math.inf, -math.inf)  # empty: recomputed on the first call
        self._in_window: np.ndarray | bool | None = None

    def _window(self, t: float) -> np.ndarray | bool | None:
        """(B, nu) mask of the actuators whose spec is in its [start, end) window at t
        (True: all of them, None: none), recomputed when t leaves the cached segment."""
        k = bisect.bisect_right(self.breaks, t)
        self._segment = (self.breaks[k - 1] if k else -math.inf,
                         self.breaks[k] if k < len(self.breaks) else math.inf)
        if self.kind == "ramp":  # held at r = 1 after its end
            active = self.member & (self.start <= t)
        else:
            active = self.member & (self.start <= t) & (t < self.end)
        window = self.mask & active
        # True (no mask needed) when the slot acts on every actuator of every member
        self._in_window = None if not window.any() else (True if window.all() else window)
        return self._in_window

    def _intermittent(self, t: float, window: np.ndarray | bool) -> np.ndarray | None:
        """The window restricted to the "on" part of each member's period."""
        # Python float % (floor modulo), per member, as the scalar law
        on = np.array([[s is not None and ((t - s.start) % s.period) < s.duty * s.period]
                       for s in self.specs])
        m = window & on
        return m if m.any() else None

    def apply(self, t: float, phi: np.ndarray, psi: np.ndarray, dim: np.ndarray) -> None:
        """Update phi, psi (B, nu) in place on the active actuators (the kinds' table)."""
        lo, hi = self._segment
        m = self._in_window if lo <= t < hi else self._window(t)
        k = self.kind
        if m is not None and k == "intermittent":
            m = self._intermittent(t, m)
        if m is None:
            return
        where = {} if m is True else {"where": m}  # no mask when it covers everything
        if k == "paper":
            f, b = _paper_phi_psi(t, dim)
            np.multiply(phi, f, out=phi, **where)
            np.add(psi, b, out=psi, **where)
        elif k in ("constant", "step", "intermittent"):
            np.multiply(phi, self.gain, out=phi, **where)
            np.add(psi, self.bias, out=psi, **where)
        elif k == "ramp":
            r = np.minimum(1.0, (t - self.start) / (self.end - self.start))
            np.multiply(phi, 1.0 + (self.gain - 1.0) * r, out=phi, **where)
            np.add(psi, self.bias * r, out=psi, **where)
        elif k == "sinusoid":  # math.sin per member: one scalar sine per spec
            factor = np.array([[1.0 if s is None else s.gain + s.amplitude * math.sin(
                2 * math.pi * s.frequency * t + s.phase)] for s in self.specs])
            np.multiply(phi, factor, out=phi, **where)
            np.add(psi, self.bias, out=psi, **where)
        elif k == "sign_reversal":
            np.multiply(phi, -1.0, out=phi, **where)
            np.multiply(psi, -1.0, out=psi, **where)
        elif k == "stuck":
            np.copyto(phi, 0.0, where=m)
            np.copyto(psi, self.bias, where=m)
        elif k == "dead":
            np.copyto(phi, 0.0, where=m)
            np.copyto(psi, 0.0, where=m)
        else:  # a registered kind: its numpy reference, member by member
            reference = FAULT_KINDS[k].reference
            for b, spec in enumerate(self.specs):
                rows = slice(None) if m is True else m[b]
                if spec is None or (m is not True and not rows.any()):
                    continue
                phi[b, rows], psi[b, rows] = reference(spec, t, phi[b, rows], psi[b, rows])


class BatchFaults:
    """g(x, t), phi(t), psi(t) of B members at once: (gain, bias, g), each (B, nu).

    The one implementation of the fault kinds; ``FaultInjector.evaluate`` is its B = 1 case.
    Every member keeps its own ``FaultInjector`` (which validates its config and selects the
    actuators); the specs are applied slot by slot (the k-th spec of every member), grouped by
    kind, so that each member sees its specs in the order given.
    """

    def __init__(self, injectors: Sequence[FaultInjector]):
        self.injectors = list(injectors)
        first = self.injectors[0]
        self.nu = len(first.names)
        self.agent = first.agent
        self.dim = first.dim
        self.n = first.n_followers
        b_count = len(self.injectors)
        # control coefficient g_i(x, t): one call per kind present
        self._p = np.array([inj._p for inj in self.injectors])  # (B, N)
        self._p_actuator = self._p[:, self.agent]  # (B, nu)
        self._healthy = (np.ones((b_count, self.nu)), np.zeros((b_count, self.nu)))
        offsets = [inj.config.coefficient.offset for inj in self.injectors]
        one = len(set(offsets)) == 1  # a 0-d array: cheaper for numpy than a float
        self._offset = np.array(offsets[0]) if one else np.array(offsets)[:, None]
        kinds: dict[str, list[int]] = {}
        for b, inj in enumerate(self.injectors):
            kinds.setdefault(inj.config.coefficient.kind, []).append(b)
        self._coef_groups = [(kind, np.asarray(rows)) for kind, rows in kinds.items()]
        # fault specs: slot k holds the k-th spec of each member, one _Slot per kind
        specs = [list(inj.config.faults) if inj.config.enabled else [] for inj in self.injectors]
        self._slots: list[_Slot] = []
        for k in range(max((len(s) for s in specs), default=0)):
            by_kind: dict[str, list] = {}
            for b, member_specs in enumerate(specs):
                if k < len(member_specs):
                    spec = member_specs[k]
                    by_kind.setdefault(spec.kind, []).append(
                        (b, spec, self.injectors[b].select(spec)))
            self._slots += [_Slot(kind, entries, b_count, self.nu)
                            for kind, entries in by_kind.items()]

    def coefficient(self, t: float, position: np.ndarray, velocity: np.ndarray,
                    per_actuator: bool = False) -> np.ndarray:
        """g_i(x_i, t), (B, N), for positions/velocities (B, N, n); (B, nu), each actuator's
        follower's, with ``per_actuator``. B = 1 also takes one simulation's (N, n) states
        (and then gives (N,) or (nu,))."""
        p, agent = (self._p_actuator, self.agent) if per_actuator else (self._p, None)
        if position.ndim == 2:
            p = p[0]
        if len(self._coef_groups) == 1:
            return coefficient(self._coef_groups[0][0], p, self._offset, t, position, velocity,
                               agent)
        out = np.empty(p.shape)
        offset = np.broadcast_to(self._offset, (len(p), 1))
        for kind, rows in self._coef_groups:
            out[rows] = coefficient(kind, p[rows], offset[rows], t, position[rows],
                                    velocity[rows], agent)
        return out

    def profiles(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """phi, psi (B, nu) at time t."""
        phi, psi = self._healthy[0].copy(), self._healthy[1].copy()  # phi = 1, psi = 0
        for slot in self._slots:
            slot.apply(t, phi, psi, self.dim)
        return phi, psi

    def evaluate(self, t: float, position: np.ndarray, velocity: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(gain, bias, g) per member and actuator, (B, nu) each, for states (B, N, n).

        B = 1 also takes one simulation's (N, n) states and then gives (nu,) arrays
        (``FaultInjector.evaluate``)."""
        phi, psi = self.profiles(t)
        if position.ndim == 2:
            phi, psi = phi[0], psi[0]
        g = self.coefficient(t, position, velocity, per_actuator=True)
        return g * phi, g * psi, g


class FaultInjector:
    """Evaluates g, phi, psi per actuator for one simulation (``BatchFaults`` with B = 1).

    Args:
        actuator_names: names of the nu actuators in ctrl order (e.g. "arm1/tau1").
        agent_of_actuator: (nu,) 0-based follower index of each actuator.
        dim_of_actuator: (nu,) which component (0 = first input, 1 = second) each actuator drives.
        config: the scenario's FaultConfig.
    """

    def __init__(self, actuator_names: list[str], agent_of_actuator: np.ndarray,
                 dim_of_actuator: np.ndarray, config: FaultConfig):
        self.names = list(actuator_names)
        self.agent = np.asarray(agent_of_actuator, dtype=int)
        self.dim = np.asarray(dim_of_actuator, dtype=int)
        self.config = config
        self.n_followers = int(self.agent.max()) + 1
        coef = config.coefficient
        p = coef.p or paper_p(self.n_followers)
        if len(p) != self.n_followers:
            raise ConfigError(f"faults.coefficient.p has {len(p)} entries but the scene has "
                              f"{self.n_followers} followers")
        self._p = np.asarray(p, dtype=float)
        if config.enabled:
            for spec in config.faults:
                self.select(spec)  # unknown actuators fail here
        self._batch = BatchFaults([self])

    def select(self, spec: FaultSpec) -> np.ndarray:
        """The actuators (indices in ctrl order) that ``spec`` acts on."""
        chosen = np.zeros(len(self.names), dtype=bool)
        for sel in spec.actuators:
            if sel == "all":
                chosen[:] = True
                continue
            hits = [k for k, n in enumerate(self.names) if n == sel or n.startswith(sel + "/")]
            if not hits:
                raise ConfigError(f"fault on actuator {sel!r}, which does not exist; actuators: "
                                  f"{', '.join(self.names)}")
            chosen[hits] = True
        return np.flatnonzero(chosen)

    def coefficient(self, t: float, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """g_i(x_i, t) per follower, shape (N,)."""
        return self._batch.coefficient(t, position, velocity)

    def evaluate(self, t: float, position: np.ndarray, velocity: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (gain, bias, g) per actuator at time t for follower states (N, n)."""
        return self._batch.evaluate(t, position, velocity)

    def is_faulty(self, t: float) -> np.ndarray:
        """(nu,) True where some fault spec is active at t (for highlighting in viewers)."""
        phi, psi = self._batch.profiles(t)
        return (phi[0] != 1.0) | (psi[0] != 0.0)
