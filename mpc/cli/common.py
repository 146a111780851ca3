"""What the subcommands share: the default bench, the paper's reference scaled to a run, the
output folder checked before any work, the identification and the NMPC's JIT choice."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from identification import identify_plant
from plant import CylinderParams, PneumaticCylinder

from ..reference import PAPER_LEVELS_MM, paper_reference
from ..report import writable_folder
from .progress import Progress

__all__ = ["PROG", "bench", "reference", "out_dir", "identify_bench", "use_jit"]

#: Name of the command in messages.
PROG = "pneumatic-mpc"


def bench(x0: float = 0.1) -> PneumaticCylinder:
    """A fresh default bench with the piston at ``x0`` (m).

    Parameters
    ----------
    x0 : float, optional
        Initial position, m. Default 0.1.
    """
    return PneumaticCylinder(CylinderParams(), x0=x0)


def reference(duration: float | None) -> Any:
    """The paper's reference (Fig 6 shape); ``duration`` rescales its plateaus.

    Parameters
    ----------
    duration : float or None
        Length of the whole reference, s; None: the paper's.
    """
    if duration is None:
        return paper_reference()
    return paper_reference(plateau=duration / len(PAPER_LEVELS_MM))


def out_dir(path: str) -> Path:
    """The output folder, created and checked for writing before any work.

    Parameters
    ----------
    path : str
        The folder.
    """
    return writable_folder(path)


def identify_bench(seed: int, Ts: float, order: int | None = None, n: int | None = None,
             method: str | None = None, progress: Progress | None = None) -> Any:
    """``identify_plant`` on a fresh default bench; unset options keep the library's defaults.

    Parameters
    ----------
    seed : int
        Seed of the excitation.
    Ts : float
        Sampling period, s.
    order, n : int or None, optional
        Model order and samples of each experiment.
    method : str or None, optional
        ``"arx"`` or ``"oe"``.
    progress : Progress or None, optional
        Bar ticked by the bench's samples.
    """
    kw: dict[str, Any] = {}
    for key, value in (("order", order), ("n", n), ("method", method)):
        if value is not None:
            kw[key] = value
    plant: Any = bench(0.25)
    if progress is not None:
        plant = progress.plant(plant)
    return identify_plant(plant, Ts=Ts, seed=seed, **kw)


def use_jit(requested: bool | None) -> bool:
    """``--jit``/``--no-jit`` as given, else JIT whenever CasADi's shell compiler (gcc) is found.

    Parameters
    ----------
    requested : bool or None
        The flag; None: not given.
    """
    if requested is not None:
        return requested
    return shutil.which("gcc") is not None
