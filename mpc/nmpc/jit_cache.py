"""On-disk cache of the NMPC's compiled CasADi functions, keyed by their generated C source.

CasADi's own JIT (``jit=True``) compiles into a fresh temporary folder at every
construction, so every new controller (and every new process) paid the compiler again.
Here the C source of the functions a solver calls is generated with CasADi's public
:class:`casadi.CodeGenerator`, hashed together with everything else that decides the
binary (the cache format, the CasADi version, the compiler and its flags), compiled once
with the system's C compiler into ``<key>.so`` and loaded from there by every later
controller of the same problem, in any process (``casadi.nlpsol(name, plugin, "<key>.so")``
and :func:`casadi.external`).

Where the cache lives: :func:`default_cache_dir`, i.e. ``$PNEUMATIC_MPC_NMPC_CACHE`` if set,
else ``$XDG_CACHE_HOME/pneumatic-mpc/nmpc``, else ``~/.cache/pneumatic-mpc/nmpc``; a
controller's ``cache_dir`` argument overrides both. Clearing it is deleting the folder (or
:func:`clear_cache`); nothing else refers to it.

An entry is ``<key>.so`` and its manifest ``<key>.json`` (the key and the SHA-256 of the
library); an index ``<fingerprint>.index.json`` lets a warm construction skip generating
the sources (:meth:`CompiledCache.lookup`). It is used only when the manifest names the key and the library's digest matches:
a truncated or otherwise changed library, a missing or unreadable manifest, is rebuilt.
Two builders of one entry at once (processes or threads) are serialised by an advisory lock
on ``<key>.lock`` (``fcntl.flock`` where available); every file is written under a temporary
name in the cache folder and moved into place with :func:`os.replace`, so a reader never
sees a partial file whatever happens.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import os
import shutil
import signal
import subprocess
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

from ..errors import MPCTypeError, MPCValueError

try:  # POSIX advisory locks; elsewhere only the atomic replace protects the entries
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["CACHE_ENV", "CACHE_FORMAT", "CacheEntry", "CompiledCache", "NMPCCompileError",
           "clear_cache", "default_cache_dir", "function_source", "resolve_cache_dir", "solver_source"]

_log = logging.getLogger(__name__)

CACHE_ENV = "PNEUMATIC_MPC_NMPC_CACHE"
"""Environment variable that sets the cache folder (overridden by a ``cache_dir`` argument)."""

CACHE_FORMAT = 1
"""Version of the entries' layout; part of every key, so a new layout never reads an old entry."""

_THREAD_LOCKS: dict[str, threading.Lock] = {}
_THREAD_LOCKS_GUARD = threading.Lock()


class NMPCCompileError(RuntimeError):
    """The C compiler failed on the NMPC's generated source (the message has its output)."""


@dataclass(frozen=True)
class CacheEntry:
    """One compiled library of the cache.

    Parameters
    ----------
    path : pathlib.Path
        The shared library ``<key>.so``.
    key : str
        SHA-256 (hex) of the source, the cache format, the CasADi version, the compiler and
        its flags.
    built : bool
        Whether this call compiled it (False: found valid in the cache).
    """

    path: Path
    key: str
    built: bool


def default_cache_dir() -> Path:
    """The cache folder when no ``cache_dir`` is given.

    Returns
    -------
    pathlib.Path
        ``$PNEUMATIC_MPC_NMPC_CACHE`` if set and not empty, else
        ``$XDG_CACHE_HOME/pneumatic-mpc/nmpc``, else ``~/.cache/pneumatic-mpc/nmpc``.
    """
    env = os.environ.get(CACHE_ENV, "")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "pneumatic-mpc" / "nmpc"


def resolve_cache_dir(cache_dir: Any = None) -> Path:
    """Check a ``cache_dir`` argument and create the folder.

    Parameters
    ----------
    cache_dir : str, os.PathLike or None
        The folder; None: :func:`default_cache_dir`.

    Returns
    -------
    pathlib.Path
        The folder, absolute, existing and writable.

    Raises
    ------
    MPCTypeError
        ``cache_dir`` is not None, a str or an os.PathLike.
    MPCValueError
        ``cache_dir`` is empty, an existing file, or a folder that cannot be created or
        written to.
    """
    if cache_dir is None:
        path = default_cache_dir()
    elif isinstance(cache_dir, (str, os.PathLike)):
        raw = os.fspath(cache_dir)
        if not isinstance(raw, str) or not raw.strip():
            raise MPCValueError(f"cache_dir must be a non-empty folder path, got {cache_dir!r}")
        path = Path(raw).expanduser()
    else:
        raise MPCTypeError(f"cache_dir must be a str, an os.PathLike or None, got {type(cache_dir).__name__}")
    path = path.absolute()
    if path.exists() and not path.is_dir():
        raise MPCValueError(f"cache_dir must be a folder, got the existing file {str(path)!r}")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MPCValueError(f"cache_dir {str(path)!r} cannot be created: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise MPCValueError(f"cache_dir {str(path)!r} must be a writable folder")
    return path


def clear_cache(cache_dir: Any = None) -> int:
    """Delete every entry of the cache folder (and the files of interrupted builds).

    Parameters
    ----------
    cache_dir : str, os.PathLike or None
        The folder; None: :func:`default_cache_dir`.

    Returns
    -------
    int
        The number of files removed.
    """
    path = resolve_cache_dir(cache_dir)
    removed = 0
    for f in path.iterdir():
        if f.is_file() and (f.suffix in (".so", ".json", ".lock", ".c") or f.name.startswith(".tmp-")):
            with contextlib.suppress(OSError):
                f.unlink()
                removed += 1
    return removed


def solver_source(ca: Any, name: str, solver: Any, nlp: Mapping[str, Any],
                  extra: Sequence[Any] = (), skip: Sequence[str] = ()) -> str:
    """C source of what an ``nlpsol`` evaluates, loadable by ``casadi.nlpsol(name, plugin, lib)``.

    The NLP itself as ``nlp(x, p) -> (f, g)`` and the solver's derivative functions
    (``solver.get_function()``, e.g. ``nlp_jac_fg``), the same set as
    ``Function.generate_dependencies``, generated with :class:`casadi.CodeGenerator` into a
    string (no file in the working directory); ``extra`` functions are added as they are.

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    name : str
        Name of the generated unit (a C identifier).
    solver : casadi.Function
        An ``nlpsol`` built on ``nlp``, interpreted (only its functions are generated).
    nlp : mapping
        The NLP ``{"x", "p", "f", "g"}``.
    extra : sequence of casadi.Function, optional
        Further functions to compile into the same library (load with ``casadi.external``).
    skip : sequence of str, optional
        Solver functions left out (those given to the solver as options, e.g. ``nlp_hess_l``
        of a fixed Gauss-Newton Hessian).

    Returns
    -------
    str
    """
    functions = [ca.Function("nlp", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])]
    functions += [solver.get_function(fname) for fname in solver.get_function() if fname not in skip]
    return function_source(ca, name, functions + list(extra))


def function_source(ca: Any, name: str, functions: Sequence[Any]) -> str:
    """C source of ``functions`` (with what they call) as one unit, loadable by
    ``casadi.external(f.name(), lib)``, generated into a string (no file written).

    Parameters
    ----------
    ca : module
        The ``casadi`` module.
    name : str
        Name of the generated unit (a C identifier).
    functions : sequence of casadi.Function
        The functions.

    Returns
    -------
    str
    """
    cg = ca.CodeGenerator(name)
    for f in functions:
        cg.add(f)
    return cg.dump()


def _thread_lock(key: str) -> threading.Lock:
    with _THREAD_LOCKS_GUARD:
        return _THREAD_LOCKS.setdefault(key, threading.Lock())


@contextlib.contextmanager
def _locked(directory: Path, key: str) -> Iterator[None]:
    """Hold the entry's lock: a thread lock within the process, ``flock`` across processes."""
    with _thread_lock(key):
        if fcntl is None:  # pragma: no cover - Windows
            yield
            return
        with open(directory / f"{key}.lock", "a+b") as fh:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _write_atomic(directory: Path, target: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=target.suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


class CompiledCache:
    """Compile C sources into shared libraries once, keyed by the source and the toolchain.

    Parameters
    ----------
    directory : pathlib.Path
        The cache folder (:func:`resolve_cache_dir`).
    compiler : str, optional
        The C compiler command. Default ``"gcc"``.
    flags : sequence of str, optional
        Compiler flags (part of the key). Default ``("-O2",)``.
    """

    def __init__(self, directory: Path, compiler: str = "gcc", flags: Sequence[str] = ("-O2",)) -> None:
        if isinstance(flags, str) or not all(isinstance(f, str) for f in flags):
            raise MPCTypeError("flags must be a sequence of str compiler flags")
        self.directory = Path(directory)
        self.compiler = compiler
        self.flags = tuple(flags)

    def _toolchain(self) -> dict[str, Any]:
        import casadi as ca

        exe = shutil.which(self.compiler)
        st = os.stat(exe) if exe else None
        return {"format": CACHE_FORMAT, "casadi": ca.__version__, "compiler": self.compiler,
                "compiler_path": os.path.realpath(exe) if exe else None,
                "compiler_stat": [st.st_size, st.st_mtime_ns] if st else None, "flags": list(self.flags)}

    def key(self, source: str) -> str:
        """SHA-256 (hex) of ``source`` and the toolchain (format, CasADi, compiler, flags).

        Parameters
        ----------
        source : str
            The C source.

        Returns
        -------
        str
        """
        h = hashlib.sha256(json.dumps(self._toolchain(), sort_keys=True).encode())
        h.update(b"\0")
        h.update(source.encode())
        return h.hexdigest()

    def path(self, key: str) -> Path:
        """The library of an entry (which may not exist).

        Parameters
        ----------
        key : str
            The entry's key (:meth:`key`).

        Returns
        -------
        pathlib.Path
        """
        return self.directory / f"{key}.so"

    def is_valid(self, key: str) -> bool:
        """Whether the entry exists and its library is the one its manifest describes.

        Parameters
        ----------
        key : str
            The entry's key.

        Returns
        -------
        bool
        """
        lib, manifest = self.path(key), self.directory / f"{key}.json"
        try:
            meta = json.loads(manifest.read_text())
            return bool(meta.get("key") == key and meta.get("sha256") == _sha256_file(lib))
        except (OSError, ValueError, AttributeError):
            return False

    def invalidate(self, key: str) -> None:
        """Remove an entry (e.g. a library that fails to load), so the next use rebuilds it.

        Parameters
        ----------
        key : str
            The entry's key.
        """
        for f in (self.directory / f"{key}.json", self.path(key)):
            with contextlib.suppress(OSError):
                f.unlink()

    def lookup(self, index_key: str) -> dict[str, CacheEntry] | None:
        """The entries an index records, if it exists and every one of them is valid.

        An index ``<index_key>.index.json`` maps a cheap fingerprint of the problem (its
        serialized CasADi functions and options, see :mod:`.compiled`) to the source keys it
        generated last time, so that a construction with the cache warm need not generate
        the sources to hash them. The entries themselves are still found and checked by
        their source key: a stale index (an entry missing or corrupt) returns None.

        Parameters
        ----------
        index_key : str
            :meth:`key` of the fingerprint.

        Returns
        -------
        dict of str to CacheEntry or None
        """
        try:
            keys = json.loads((self.directory / f"{index_key}.index.json").read_text())["entries"]
            if not all(isinstance(k, str) and self.is_valid(k) for k in keys.values()):
                return None
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None
        return {label: CacheEntry(self.path(k), k, False) for label, k in keys.items()}

    def record(self, index_key: str, entries: Mapping[str, CacheEntry]) -> None:
        """Write the index of :meth:`lookup` (atomically).

        Parameters
        ----------
        index_key : str
            :meth:`key` of the fingerprint.
        entries : mapping of str to CacheEntry
            Label -> entry.
        """
        data = {"entries": {label: e.key for label, e in entries.items()}}
        _write_atomic(self.directory, self.directory / f"{index_key}.index.json", json.dumps(data).encode())

    def entries(self, sources: Mapping[str, str]) -> dict[str, CacheEntry]:
        """Valid entries for the sources, compiling those missing or invalid (concurrently).

        Parameters
        ----------
        sources : mapping of str to str
            Label -> C source.

        Returns
        -------
        dict of str to CacheEntry
            Label -> entry.

        Raises
        ------
        NMPCCompileError
            The compiler failed (or is missing) for one of the sources.
        """
        keys = {label: self.key(src) for label, src in sources.items()}
        with contextlib.ExitStack() as stack:
            for key in sorted(set(keys.values())):  # one order for every builder: no deadlock
                stack.enter_context(_locked(self.directory, key))
            todo = {key: sources[label] for label, key in keys.items() if not self.is_valid(key)}
            self._compile_all(todo)
        return {label: CacheEntry(self.path(key), key, key in todo) for label, key in keys.items()}

    def _compile_all(self, todo: Mapping[str, str]) -> None:
        """Compile each (key, source) into its entry, the compilers running in parallel."""
        if not todo:
            return
        exe = shutil.which(self.compiler)
        if exe is None:
            raise NMPCCompileError(f"the C compiler {self.compiler!r} is not found; build with jit=False")
        jobs = []
        try:
            for key, src in todo.items():
                fd, c_file = tempfile.mkstemp(dir=self.directory, prefix=".tmp-", suffix=".c")
                with os.fdopen(fd, "w") as fh:
                    fh.write(src)
                so_file = c_file[:-2] + ".so"
                cmd = [exe, *self.flags, "-fPIC", "-shared", c_file, "-o", so_file, "-lm"]
                _log.info("NMPC: compiling %s into the cache %s", key[:12], self.directory)
                proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
                jobs.append((key, c_file, so_file, proc))
            for key, c_file, so_file, proc in jobs:
                out, _ = proc.communicate()
                if proc.returncode == -signal.SIGINT or proc.returncode == 128 + signal.SIGINT:
                    raise KeyboardInterrupt("the JIT build of the NMPC was interrupted (the compiler got "
                                            "SIGINT)")
                if proc.returncode != 0:
                    raise NMPCCompileError(f"{self.compiler} failed ({proc.returncode}) on the NMPC's "
                                           f"generated source: {out[-2000:]}")
                if not Path(so_file).is_file():
                    raise NMPCCompileError(f"{self.compiler} reported success but wrote no library "
                                           f"({so_file}) for the NMPC's generated source: {out[-2000:]}")
                digest = _sha256_file(Path(so_file))
                os.replace(so_file, self.path(key))
                _write_atomic(self.directory, self.directory / f"{key}.json",
                              json.dumps({"key": key, "sha256": digest, **self._toolchain()}).encode())
        finally:
            for _, c_file, so_file, proc in jobs:
                if proc.poll() is None:
                    proc.kill()
                    proc.wait()
                for f in (c_file, so_file):
                    with contextlib.suppress(OSError):
                        os.remove(f)
