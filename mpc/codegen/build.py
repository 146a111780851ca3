"""Building a generated folder with the system's ``make`` and ``gcc``."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

__all__ = ["BuildError", "CompilerNotFoundError", "build", "compiler_missing"]


class CompilerNotFoundError(RuntimeError):
    """``gcc`` or ``make`` is not on the PATH."""


class BuildError(RuntimeError):
    """``make`` failed in a generated folder (the message ends with its output)."""


def compiler_missing() -> str | None:
    """Why the folder cannot be built here (the missing tools), or None if it can."""
    missing = [t for t in ("gcc", "make") if shutil.which(t) is None]
    return f"{' and '.join(missing)} not found on PATH" if missing else None


def build(folder: str | Path, target: str = "all") -> Path:
    """Run ``make target`` in a generated folder.

    Parameters
    ----------
    folder : str or pathlib.Path
        A folder written by :func:`mpc.codegen.generate`.
    target : str, optional
        ``"all"`` (default), ``"libpmpc.so"``, ``"libpmpc.a"`` or ``"replay"``.

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    CompilerNotFoundError
        ``gcc`` or ``make`` missing.
    BuildError
        The build failed.
    """
    why = compiler_missing()
    if why:
        raise CompilerNotFoundError(f"cannot build {folder}: {why}")
    folder = Path(folder)
    if not (folder / "Makefile").is_file():
        raise BuildError(f"{folder} has no Makefile: is it a folder written by mpc.codegen.generate?")
    run = subprocess.run(["make", "-s", "-C", str(folder), target], capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise BuildError(f"make {target} failed in {folder} (exit {run.returncode}):\n{run.stderr[-4000:]}")
    return folder
