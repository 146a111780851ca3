"""The NMPC's solvers loaded from compiled libraries of the on-disk cache (:mod:`.jit_cache`).

A controller with the JIT needs three things compiled: the functions of its per-sample
solver, those of the cold start (the Gauss-Newton SQP step and the exact-Hessian IPOPT,
module docstring of :mod:`.nmpc`) and the warm-start simulation. They come from two
libraries of one problem: ``"rti"`` (what ``sqpmethod`` with the fixed Gauss-Newton Hessian
evaluates, and the simulation) and ``"ipopt"`` (what IPOPT with the exact Hessian evaluates).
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
from .jit_cache import CacheEntry, CompiledCache, solver_source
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
    solver : casadi.Function
        The per-sample ``nlpsol``.
    cold_gauss_newton, cold_ipopt : casadi.Function
        The cold start's one-step Gauss-Newton SQP and exact-Hessian IPOPT.
    sim : casadi.Function
        The warm-start simulation (compiled ``mapaccum`` of the sample map).
    entries : dict of str to CacheEntry
        ``"rti"`` and ``"ipopt"`` libraries, with whether each was compiled now.
    """

    solver: Any
    cold_gauss_newton: Any
    cold_ipopt: Any
    sim: Any
    entries: dict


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


def _sources(ca: Any, ocp: OCP, sim: Any, gn_opts: Mapping[str, Any],
             ip_opts: Mapping[str, Any]) -> dict[str, str]:
    """The C sources of the two libraries (interpreted solvers built only to generate them)."""
    gn = ca.nlpsol("nmpc", "sqpmethod", ocp.nlp, dict(gn_opts))
    ip = ca.nlpsol("nmpc", "ipopt", ocp.nlp, dict(ip_opts))
    skip = ("nlp_hess_l",) if "hess_lag" in gn_opts else ()
    return {"rti": solver_source(ca, "nmpc_rti", gn, ocp.nlp, extra=[sim], skip=skip),
            "ipopt": solver_source(ca, "nmpc_ipopt", ip, ocp.nlp)}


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
                 ip_opts: Mapping[str, Any]) -> str:
    """A cheap stand-in for the sources: everything they are generated from."""
    nlp = ca.Function("nlp", [ocp.nlp["x"], ocp.nlp["p"]], [ocp.nlp["f"], ocp.nlp["g"]])
    return json.dumps({"index": 1, "nlp": nlp.serialize(), "sim": sim.serialize(), "solver": solver,
                       "gn": _canonical(gn_opts), "ip": _canonical(ip_opts)}, sort_keys=True)


def _load(ca: Any, entries: Mapping[str, CacheEntry], sim_name: str, per_sample: Mapping[str, Any],
          solver: str, gn_opts: Mapping[str, Any], ip_opts: Mapping[str, Any]) -> CompiledSolvers:
    rti, ipo = str(entries["rti"].path), str(entries["ipopt"].path)
    main = ca.nlpsol("nmpc", _plugin(solver), ipo if solver == "ipopt" else rti, dict(per_sample))
    return CompiledSolvers(solver=main,
                           cold_gauss_newton=ca.nlpsol("nmpc_cold_gn", "sqpmethod", rti, dict(gn_opts)),
                           cold_ipopt=ca.nlpsol("nmpc_cold_ipopt", "ipopt", ipo, dict(ip_opts)),
                           sim=ca.external(sim_name, rti), entries=dict(entries))


def build_compiled(ca: Any, cache: CompiledCache, ocp: OCP, sim: Any, per_sample: Mapping[str, Any],
                   solver: str, gn_opts: Mapping[str, Any], ip_opts: Mapping[str, Any]) -> CompiledSolvers:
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
    solver : {"rti", "ipopt"}
        Its method.
    gn_opts, ip_opts : mapping
        Options of the cold start's Gauss-Newton step and IPOPT.

    Returns
    -------
    CompiledSolvers

    Raises
    ------
    NMPCCompileError
        The compiler failed.
    """
    index = cache.key(_fingerprint(ca, ocp, sim, solver, gn_opts, ip_opts))
    found = cache.lookup(index)
    if found is not None and all(_loads(ca, e) for e in found.values()):
        return _load(ca, found, sim.name(), per_sample, solver, gn_opts, ip_opts)
    sources = _sources(ca, ocp, sim, gn_opts, ip_opts)
    entries = cache.entries(sources)
    cache.record(index, entries)
    broken = [label for label, e in entries.items() if not e.built and not _loads(ca, e)]
    if broken:  # passed the digest check but does not load (e.g. another machine's binary)
        for label in broken:
            cache.invalidate(entries[label].key)
        entries = cache.entries(sources)
    return _load(ca, entries, sim.name(), per_sample, solver, gn_opts, ip_opts)


def _loads(ca: Any, entry: CacheEntry, name: str = "nlp") -> bool:
    """Whether the library loads and has the function ``name`` (logged when it does not)."""
    try:
        ca.external(name, str(entry.path))
    except RuntimeError as exc:
        _log.warning("NMPC: the cached library %s failed to load (%s); rebuilding it", entry.path.name,
                     str(exc).strip().splitlines()[-1] if str(exc).strip() else "no message")
        return False
    return True
