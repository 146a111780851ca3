"""The NMPC's solvers loaded from compiled libraries of the on-disk cache (:mod:`.jit_cache`).

A controller with the JIT needs three things compiled: the functions of its per-sample
solver, those of the cold start (the Gauss-Newton SQP step and the exact-Hessian IPOPT,
module docstring of :mod:`.nmpc`) and the warm-start simulation. They come from two
libraries of one problem: ``"rti"`` (the Gauss-Newton step's functions and the simulation)
and ``"ipopt"`` (what IPOPT with the exact Hessian evaluates). The Gauss-Newton step is
either the condensed real-time iteration (:mod:`.condensed_rti`: its library holds the
linearisation ``nlp_jac_fg``, loaded with :func:`casadi.external`) or ``sqpmethod`` with the
fixed Gauss-Newton Hessian (the functions it evaluates, loaded by ``casadi.nlpsol``).
The per-sample solver loads the one that fits its method, the cold-start pair one each.
Generating the sources needs the solvers built interpreted first (the slow part); a
warm construction skips that through the cache's index, keyed by a fingerprint of what the
sources are generated from (the serialized NLP, simulation and options), and checks the
entries by their source keys as ever.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from ..errors import MPCTypeError
from .condensed_rti import linearisation
from .jit_cache import CacheEntry, CompiledCache, function_source, solver_source
from .ocp import OCP

__all__ = ["CompiledSolvers", "build_compiled", "jit_flags", "strip_jit_options"]

_log = logging.getLogger(__name__)

_CASADI_JIT_KEYS = ("jit", "compiler", "jit_options", "jit_name", "jit_cleanup", "jit_temp_suffix",
                    "jit_serialize")
"""Options of CasADi's own JIT: the cache replaces it, so they are not passed to ``nlpsol``."""


@dataclass(frozen=True)
class CompiledSolvers:
    """What :func:`build_compiled` loads.

    Parameters
    ----------
    solver : casadi.Function or None
        The per-sample ``nlpsol`` (None for the condensed real-time iteration, built from ``lin``).
    cold_gauss_newton : casadi.Function or None
        The cold start's one-step Gauss-Newton ``sqpmethod`` (None when condensed).
    cold_ipopt : casadi.Function
        The cold start's exact-Hessian IPOPT.
    sim : casadi.Function
        The warm-start simulation (compiled ``mapaccum`` of the sample map).
    entries : dict of str to CacheEntry
        ``"rti"`` and ``"ipopt"`` libraries, with whether each was compiled now.
    lin : casadi.Function or None
        The compiled linearisation of the condensed real-time iteration (None with ``sqpmethod``).
    """

    solver: Any
    cold_gauss_newton: Any
    cold_ipopt: Any
    sim: Any
    entries: dict
    lin: Any = None


def strip_jit_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` without CasADi's own JIT options (:data:`_CASADI_JIT_KEYS`).

    Parameters
    ----------
    options : mapping
        CasADi ``nlpsol`` options.

    Returns
    -------
    dict
    """
    return {k: v for k, v in options.items() if k not in _CASADI_JIT_KEYS}


def jit_flags(options: Mapping[str, Any] | None, default: Sequence[str]) -> tuple[str, ...]:
    """The compiler flags: ``options["jit_options"]["flags"]`` if given, else ``default``.

    Parameters
    ----------
    options : mapping or None
        The controller's ``solver_options``.
    default : sequence of str
        Flags when none are given.

    Returns
    -------
    tuple of str

    Raises
    ------
    MPCTypeError
        ``jit_options`` is not a mapping or its ``flags`` not a list of str.
    """
    jo = (options or {}).get("jit_options")
    if jo is None:
        return tuple(default)
    if not isinstance(jo, Mapping):
        raise MPCTypeError("solver_options['jit_options'] must be a mapping")
    flags = jo.get("flags", default)
    if isinstance(flags, str):
        flags = [flags]
    if not all(isinstance(f, str) for f in flags):
        raise MPCTypeError("solver_options['jit_options']['flags'] must be a list of str")
    return tuple(flags)


def _plugin(solver: str) -> str:
    return "ipopt" if solver == "ipopt" else "sqpmethod"


_LIN = "nlp_jac_fg"
"""Name of the condensed real-time iteration's linearisation (:func:`.condensed_rti.linearisation`)."""


def _sources(ca: Any, ocp: OCP, sim: Any, gn_opts: Mapping[str, Any], ip_opts: Mapping[str, Any],
             condensed: bool) -> dict[str, str]:
    """The C sources of the two libraries (interpreted solvers built only to generate them)."""
    ip = ca.nlpsol("nmpc", "ipopt", ocp.nlp, dict(ip_opts))
    if condensed:
        rti = function_source(ca, "nmpc_rti", [linearisation(ca, ocp), sim])
    else:
        gn = ca.nlpsol("nmpc", "sqpmethod", ocp.nlp, dict(gn_opts))
        skip = ("nlp_hess_l",) if "hess_lag" in gn_opts else ()
        rti = solver_source(ca, "nmpc_rti", gn, ocp.nlp, extra=[sim], skip=skip)
    return {"rti": rti, "ipopt": solver_source(ca, "nmpc_ipopt", ip, ocp.nlp)}


def _canonical(value: Any) -> Any:
    """Options as JSON-able data, CasADi functions by their serialization."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    if hasattr(value, "serialize"):
        return value.serialize()
    return value if isinstance(value, (str, int, float, bool, type(None))) else repr(value)


def _fingerprint(ca: Any, ocp: OCP, sim: Any, solver: str, gn_opts: Mapping[str, Any],
                 ip_opts: Mapping[str, Any], condensed: bool = False) -> str:
    """A cheap stand-in for the sources: everything they are generated from."""
    nlp = ca.Function("nlp", [ocp.nlp["x"], ocp.nlp["p"]], [ocp.nlp["f"], ocp.nlp["g"]])
    return json.dumps({"index": 1, "nlp": nlp.serialize(), "sim": sim.serialize(), "solver": solver,
                       "gn": _canonical(gn_opts), "ip": _canonical(ip_opts),
                       "rti": "condensed" if condensed else "sqpmethod"}, sort_keys=True)


def _load(ca: Any, entries: Mapping[str, CacheEntry], sim_name: str, per_sample: Mapping[str, Any],
          solver: str, gn_opts: Mapping[str, Any], ip_opts: Mapping[str, Any], condensed: bool) -> CompiledSolvers:
    rti, ipo = str(entries["rti"].path), str(entries["ipopt"].path)
    cold_ipopt = ca.nlpsol("nmpc_cold_ipopt", "ipopt", ipo, dict(ip_opts))
    if condensed:
        return CompiledSolvers(solver=None, cold_gauss_newton=None, cold_ipopt=cold_ipopt,
                               sim=ca.external(sim_name, rti), entries=dict(entries), lin=ca.external(_LIN, rti))
    main = ca.nlpsol("nmpc", _plugin(solver), ipo if solver == "ipopt" else rti, dict(per_sample))
    return CompiledSolvers(solver=main,
                           cold_gauss_newton=ca.nlpsol("nmpc_cold_gn", "sqpmethod", rti, dict(gn_opts)),
                           cold_ipopt=cold_ipopt, sim=ca.external(sim_name, rti), entries=dict(entries))


def build_compiled(ca: Any, cache: CompiledCache, ocp: OCP, sim: Any, per_sample: Mapping[str, Any],
                   solver: str, gn_opts: Mapping[str, Any], ip_opts: Mapping[str, Any],
                   condensed: bool = False) -> CompiledSolvers:
    """Load (compiling on a cache miss) the solvers of one NMPC problem.

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    cache : CompiledCache
        The on-disk cache.
    ocp : OCP
        The problem (MX graph: small sources).
    sim : casadi.Function
        The warm-start simulation, compiled into the ``"rti"`` library under its name.
    per_sample : mapping
        Options of the per-sample solver (without CasADi's JIT options).
    solver : {"rti", "rti-sqp", "ipopt"}
        Its method.
    gn_opts, ip_opts : mapping
        Options of the cold start's Gauss-Newton ``sqpmethod`` (unused when condensed) and IPOPT.
    condensed : bool, optional
        The Gauss-Newton steps are the condensed real-time iteration's (``solver="rti"``): the ``"rti"`` library
        holds its linearisation (``CompiledSolvers.lin``) instead of ``sqpmethod``'s functions.
        Default False.

    Returns
    -------
    CompiledSolvers

    Raises
    ------
    NMPCCompileError
        The compiler failed.
    """
    names = {"rti": _LIN if condensed else "nlp", "ipopt": "nlp"}       # a function each library must hold
    index = cache.key(_fingerprint(ca, ocp, sim, solver, gn_opts, ip_opts, condensed))
    found = cache.lookup(index)
    if found is not None and all(_loads(ca, e, names[label]) for label, e in found.items()):
        return _load(ca, found, sim.name(), per_sample, solver, gn_opts, ip_opts, condensed)
    sources = _sources(ca, ocp, sim, gn_opts, ip_opts, condensed)
    entries = cache.entries(sources)
    cache.record(index, entries)
    broken = [label for label, e in entries.items() if not e.built and not _loads(ca, e, names[label])]
    if broken:  # passed the digest check but does not load (e.g. another machine's binary)
        for label in broken:
            cache.invalidate(entries[label].key)
        entries = cache.entries(sources)
    return _load(ca, entries, sim.name(), per_sample, solver, gn_opts, ip_opts, condensed)


def _loads(ca: Any, entry: CacheEntry, name: str = "nlp") -> bool:
    """Whether the library loads and has the function ``name`` (logged when it does not)."""
    try:
        ca.external(name, str(entry.path))
    except RuntimeError as exc:
        _log.warning("NMPC: the cached library %s failed to load (%s); rebuilding it", entry.path.name,
                     str(exc).strip().splitlines()[-1] if str(exc).strip() else "no message")
        return False
    return True
