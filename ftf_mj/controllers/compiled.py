"""Compiled laws: what a law declares, in its own file, to run inside MuJoCo's step.

A law that runs compiled is a numpy reference (a class with ``initial_state`` and
``__call__``, ``ftf_mj.controllers.base``) plus its numba kernel, declared once with
``register_native_law``::

    MINE = register_native_law(NativeLaw(
        name="mine", domain=AGENTS, reference=MyLaw,
        state=Fields(*ESTIMATOR_STATE, ("theta_hat", (2,))),  # one follower's act block
        signals=Fields(("u_bar", (2,)),),                      # its diagnostic row
        kernel=my_kernel,                                      # numba, signature below
        gains=lambda law: (law.k1, law.k2)),                   # -> the block's law section
        build=lambda scenario, graph: MyLaw(...))              # the controller registry's builder

``register_native_law`` registers the builder under ``name`` in the controller registry
(``make_controller``, the CLI's ``--controller``, ``compare``) and the compiled law beside it:
``ftf_mj.native.scene`` lays the state out in ``act`` and writes ``gains(law)`` as the block's
law section; ``ftf_mj.native.plugin`` compiles the engine plugin of the (domain, law) pair
with the kernel inside. No file outside the law's own changes.

The kernel runs at every integrator stage, after the world (faults, leader) and the
distributed estimator (which has written its derivatives into ``dstate[:, :10]``)::

    kernel(P, t, position, velocity, q, qd, act, dstate, u, signals, ud)

``P`` is the parameter block (``ftf_mj.native.layout``; the law's gains at
``P[int(P[H_LAW]) + k]``, follower i's row at ``P[int(P[H_AGENT]) + i * int(P[H_AGENT_WIDTH])]``,
its state at ``act[int(row[A_ACT]) + offset]``); ``position``, ``velocity`` (N, 2) the followers'
measured outputs, ``q``, ``qd`` (N, 2) their joints; the kernel writes ``u`` (N, 2) (the
actuators' ctrl), the derivatives of its own fields into ``dstate`` (N, S) and its signals
(N, nsignal); ``ud`` is userdata (the status word: ``ftf_mj.native.common.diverge``; the stage's
fault gain g phi and bias g psi of actuator a at ``ud[int(P[H_UD_GAIN]) + a]``,
``ud[int(P[H_UD_BIAS]) + a]``). It must compute what the reference computes, and
``tests/test_native.py`` shows how to check it to 1e-12.

Which controller runs compiled is decided by its exact class (``native_law_of``): a subclass
that overrides something runs from Python unless it is declared again.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ftf_mj.controllers.registry import PAPER, register_controller
from ftf_mj.domains import Domain, domain_of
from ftf_mj.errors import ConfigError
from ftf_mj.native.layout import ESTIMATOR_STATE, Fields


@dataclass(frozen=True, eq=False)
class NativeLaw:
    """A compiled law of one domain (see the module docstring).

    ``parts``: a team of kinds (the mixed team) declares one law per kind, in the order of
    the domain's kinds, instead of ``state``/``signals``/``kernel``/``gains`` of its own: each
    kind's rows run that law's kernel on that kind's sub-block.

    ``reads_estimate`` False: the kernel never reads the estimator's fields it carries (every
    compiled law carries them, the engine integrates them); a run's trajectory then leaves
    them out, so that no metric reports an estimate the law does not use."""

    name: str
    domain: str
    reference: type
    state: Fields | None = None
    signals: Fields | None = None
    kernel: Callable | None = None
    gains: Callable[[object], Sequence[float]] | None = None
    parts: tuple[NativeLaw, ...] = ()
    description: str = ""
    reads_estimate: bool = True

    @property
    def kernels(self) -> tuple[Callable, ...]:
        """The numba kernels the plugin compiles in: the law's, or each part's."""
        return tuple(p.kernel for p in self.parts) if self.parts else (self.kernel,)

    @property
    def sources(self) -> tuple[str, ...]:
        """The files of the kernels (the plugin's compile cache is keyed on their contents)."""
        out = []
        for kernel in self.kernels:
            fn = getattr(kernel, "py_func", kernel)
            try:
                out.append(inspect.getsourcefile(fn) or "")
            except TypeError:
                out.append("")
        return tuple(out)


#: (domain name, law name) -> its compiled law
NATIVE_LAWS: dict[tuple[str, str], NativeLaw] = {}
_BY_CLASS: dict[tuple[str, type], NativeLaw] = {}


def _check(law: NativeLaw) -> None:
    if law.name == PAPER:
        raise ConfigError(f"a compiled law cannot be named {PAPER!r} (the alias)")
    if law.parts:
        return
    missing = [f for f in ("state", "signals", "kernel", "gains") if getattr(law, f) is None]
    if missing:
        raise ConfigError(f"compiled law {law.name!r} declares no {', '.join(missing)}")
    if not isinstance(law.state, Fields) or not isinstance(law.signals, Fields):
        raise ConfigError(f"compiled law {law.name!r}: state and signals must be Fields")
    if law.state.entries[:len(ESTIMATOR_STATE)] != ESTIMATOR_STATE:
        raise ConfigError(f"compiled law {law.name!r}: its state must start with the "
                          f"estimator's fields {[k for k, _ in ESTIMATOR_STATE]} (the engine "
                          f"runs the distributed estimator on them)")
    if not hasattr(law.kernel, "py_func"):
        raise ConfigError(f"compiled law {law.name!r}: the kernel must be a numba.njit "
                          f"function")


def register_native_law(law: NativeLaw, build: Callable | None = None) -> NativeLaw:
    """Register ``law`` (and, with ``build(scenario, graph) -> controller``, its builder in
    the controller registry under ``law.name``). Returns ``law``; ``law.domain`` may be given
    as a Domain, it is stored as its name."""
    domain = law.domain.name if isinstance(law.domain, Domain) else domain_of(law.domain).name
    if domain != law.domain:
        object.__setattr__(law, "domain", domain)
    _check(law)
    key = (domain, law.name)
    if key in NATIVE_LAWS:
        if _same_source(NATIVE_LAWS[key], law):  # one file loaded twice, e.g. as a script
            return NATIVE_LAWS[key]  # and again by name (numba's cache imports it by name)
        raise ConfigError(f"compiled law {law.name!r} is registered twice for {domain}")
    if build is not None:
        register_controller(law.name, domains=(domain,), description=law.description)(build)
    NATIVE_LAWS[key] = law
    _BY_CLASS[(domain, law.reference)] = law
    return law


def _same_source(a: NativeLaw, b: NativeLaw) -> bool:
    """Whether two registrations are one law's file executed twice (same kernel function in
    the same source file)."""
    fa, fb = a.kernel.py_func, b.kernel.py_func
    return (fa.__qualname__ == fb.__qualname__
            and fa.__code__.co_filename == fb.__code__.co_filename)


def native_law_of(domain: Domain | str, controller) -> NativeLaw | None:
    """The compiled law whose reference is exactly ``type(controller)`` on ``domain``."""
    name = domain.name if isinstance(domain, Domain) else domain_of(domain).name
    return _BY_CLASS.get((name, type(controller)))


def native_law_names(domain: Domain | str) -> list[str]:
    """The registry names of the compiled laws of ``domain``, in registration order."""
    name = domain.name if isinstance(domain, Domain) else domain_of(domain).name
    return [law for d, law in NATIVE_LAWS if d == name]


__all__ = ["NATIVE_LAWS", "NativeLaw", "native_law_names", "native_law_of",
           "register_native_law"]
