"""Every public argument is documented as a numpydoc entry (in the manner of python-control).

For each name in ``__all__`` of the public packages:

- a class's constructor parameters (dataclass fields included) must appear as entries of
  the class docstring's ``Parameters`` section (``Attributes`` is accepted for frozen
  dataclasses, whose fields are their attributes), and every public method's parameters
  as entries of the method docstring's ``Parameters`` section;
- a function's parameters must appear as entries of its ``Parameters`` section.

An *entry* is a line at the section's indentation that starts with the name, e.g.
``lam : float`` or ``na, nb : int``; a mention elsewhere in the text does not count.
"""

from __future__ import annotations

import dataclasses
import importlib
import inspect
import re

import pytest

PACKAGES = (
    "plant",
    "identification",
    "mpc",
    "mpc.experiments",
    "mpc.qp",
    "mpc.nmpc",
    "mpc.report",
    "mpc.experiments.report_pieces",
    "mpc.experiments.demo",
    "plant.checks",
    # hardware in the loop: modules not re-exported by their package
    "plant.hil_protocol",
    "plant.hil_server",
    "plant.hil_proxy",
    "mpc.experiments.hil",
    "mpc.experiments.hil_process",
    # the OPC UA link (issue 29)
    "link",
    "link.opcua",
    "mpc.experiments.opcua",
    "mpc.cli.opcua",
    # the command line's shared pieces (issue 27)
    "mpc.cli",
    "mpc.cli.common",
    "mpc.cli.progress",
    "mpc.cli.link_run",
    "mpc.cli.options",
)

_PROJECT_ROOTS = ("plant", "identification", "link", "mpc")
_ENTRY_SECTIONS_FUNC = ("Parameters", "Other Parameters")
_ENTRY_SECTIONS_FROZEN = ("Parameters", "Other Parameters", "Attributes")


def _is_project(module: str | None) -> bool:
    if module is None:
        return False
    return any(module == r or module.startswith(r + ".") for r in _PROJECT_ROOTS)


def _sections(doc: str) -> dict[str, list[str]]:
    """Split a cleaned docstring into numpydoc sections (header underlined with dashes)."""
    lines = doc.splitlines()
    sections: dict[str, list[str]] = {}
    current: str | None = None
    i = 0
    while i < len(lines):
        line = lines[i]
        nxt = lines[i + 1] if i + 1 < len(lines) else ""
        if line.strip() and re.fullmatch(r"\s*-{3,}\s*", nxt) and len(nxt.strip()) >= 3:
            current = line.strip()
            sections.setdefault(current, [])
            i += 2
            continue
        if current is not None:
            sections[current].append(line)
        i += 1
    return sections


def _entry_names(body: list[str]) -> set[str]:
    """Names of the entries of one section: lines at the section's base indentation."""
    nonblank = [ln for ln in body if ln.strip()]
    if not nonblank:
        return set()
    base = min(len(ln) - len(ln.lstrip()) for ln in nonblank)
    names: set[str] = set()
    for ln in nonblank:
        if len(ln) - len(ln.lstrip()) != base:
            continue
        head = ln.strip().split(" : ")[0].rstrip(":").strip()
        for part in head.split(","):
            name = part.strip()
            if re.fullmatch(r"\*{0,2}[A-Za-z_][A-Za-z0-9_]*", name):
                names.add(name.lstrip("*"))
    return names


def _documented(doc: str | None, sections: tuple[str, ...]) -> set[str]:
    if not doc:
        return set()
    found: set[str] = set()
    parsed = _sections(inspect.cleandoc(doc))
    for sec in sections:
        found |= _entry_names(parsed.get(sec, []))
    return found


def _params(func) -> list[str]:
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # builtins without a signature
        return []
    return [p for p in sig.parameters if p not in ("self", "cls")]


def _own_init(cls):
    """The constructor whose parameters the class documents, or None if it is inherited
    from outside the project (exceptions, plain object, a typing.Protocol's placeholder)."""
    if getattr(cls, "_is_protocol", False):
        return None
    for klass in cls.__mro__:
        if "__init__" in vars(klass):
            init = vars(klass)["__init__"]
            if dataclasses.is_dataclass(klass) or _is_project(klass.__module__):
                return init
            return None
    return None


def _is_frozen(cls) -> bool:
    params = getattr(cls, "__dataclass_params__", None)
    return bool(params is not None and params.frozen)


def _public_methods(cls):
    for name, attr in inspect.getmembers(cls):
        if name.startswith("_"):
            continue
        raw = inspect.getattr_static(cls, name)
        if isinstance(raw, property):
            continue
        func = raw.__func__ if isinstance(raw, (classmethod, staticmethod)) else raw
        if not inspect.isfunction(func):
            continue
        if not _is_project(func.__module__):
            continue
        yield name, attr


def _public_objects():
    seen: set[int] = set()
    for pkg in PACKAGES:
        mod = importlib.import_module(pkg)
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if not (inspect.isclass(obj) or inspect.isfunction(obj)):
                continue  # constants (FIT_MODES, PAPER_BEST, ...)
            if id(obj) in seen:
                continue
            seen.add(id(obj))
            yield f"{pkg}.{name}", obj


def _gaps() -> list[str]:
    gaps: list[str] = []
    for qualname, obj in _public_objects():
        if inspect.isfunction(obj):
            documented = _documented(obj.__doc__, _ENTRY_SECTIONS_FUNC)
            gaps += [f"{qualname}({p})" for p in _params(obj) if p not in documented]
            continue
        init = _own_init(obj)
        if init is not None:
            secs = _ENTRY_SECTIONS_FROZEN if _is_frozen(obj) else _ENTRY_SECTIONS_FUNC
            documented = _documented(obj.__doc__, secs)
            gaps += [f"{qualname}({p})" for p in _params(init) if p not in documented]
        for mname, meth in _public_methods(obj):
            documented = _documented(meth.__doc__, _ENTRY_SECTIONS_FUNC)
            gaps += [f"{qualname}.{mname}({p})" for p in _params(meth) if p not in documented]
    return gaps


def test_entry_parser_reads_numpydoc_entries_only():
    doc = """Summary mentioning ghost.

    Parameters
    ----------
    na, nb : int
        Orders; the text names ghost too.
    lam : float, default 80.0
        Move weight.
    **kwargs
        Passed on.

    Returns
    -------
    out : float
    """
    assert _documented(doc, ("Parameters",)) == {"na", "nb", "lam", "kwargs"}


def test_public_objects_cover_every_package():
    names = {q for q, _ in _public_objects()}
    for pkg in PACKAGES:
        mod = importlib.import_module(pkg)
        assert any(q.startswith(pkg + ".") for q in names) or not getattr(mod, "__all__", ())


def test_every_public_argument_is_documented():
    gaps = _gaps()
    assert not gaps, "undocumented arguments (numpydoc entry missing):\n" + "\n".join(gaps)


if __name__ == "__main__":  # pragma: no cover - helper for listing the gaps
    for gap in _gaps():
        print(gap)
    pytest.main([__file__, "-q"])
