"""The command line's progress bars: the one place that draws them (tqdm on stderr).

The experiment runners report ``progress(done, total)`` (:mod:`mpc.experiments._progress`)
and never draw; :class:`Progress` turns those calls, or the samples of a plant it wraps,
into a bar that ``--quiet`` disables.
"""

from __future__ import annotations

import inspect
import sys
from typing import Any, Callable

from tqdm import tqdm

from identification import identify_plant

__all__ = ["Progress", "ProgressPlant", "identification_steps"]


def identification_steps(n: int | None = None) -> int:
    """Plant samples of ``identify_plant``'s two experiments (for the progress bar).

    Parameters
    ----------
    n : int or None, optional
        Samples of each experiment; None: ``identify_plant``'s default.
    """
    if n is None:
        n = int(inspect.signature(identify_plant).parameters["n"].default)
    return 2 * n + 2


class Progress:
    """A tqdm bar on stderr counting plant samples or closed loops (disabled by ``--quiet``).

    Parameters
    ----------
    total : int
        Steps of the whole bar (the runner's callback may correct it).
    desc : str
        Text in front of the bar.
    quiet : bool
        No bar at all.
    """

    def __init__(self, total: int, desc: str, quiet: bool) -> None:
        self.bar = tqdm(total=total, desc=desc, unit="step", file=sys.stderr, disable=quiet,
                        leave=False, dynamic_ncols=True, mininterval=0.25)

    def callback(self, done: int, total: int) -> None:
        """``progress(done, total)`` of the experiment runners (:mod:`mpc.experiments._progress`).

        Parameters
        ----------
        done, total : int
            Runs finished, runs in all.
        """
        if self.bar.total != total:
            self.bar.total = total
        self.bar.n = done
        self.bar.refresh()

    def plant(self, plant: Any) -> "ProgressPlant":
        """``plant`` wrapped so that each of its samples ticks the bar.

        Parameters
        ----------
        plant : Plant
            Any object with the plant protocol.
        """
        return ProgressPlant(plant, self.bar)

    def factory(self, make: Callable[[], Any]) -> Callable[[], Any]:
        """A plant factory whose plants tick the bar.

        Parameters
        ----------
        make : callable
            ``make() -> plant``.
        """
        return lambda: self.plant(make())

    def close(self) -> None:
        """Remove the bar."""
        self.bar.close()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class ProgressPlant:
    """Plant protocol proxy: forwards everything to ``plant`` and ticks the bar on ``step``.

    Parameters
    ----------
    plant : Plant
        The wrapped plant.
    bar : tqdm.tqdm
        The bar to tick.
    """

    def __init__(self, plant: Any, bar: Any) -> None:
        self._plant = plant
        self._bar = bar

    def step(self, u: float, Ts: float | None = None) -> float:
        """The wrapped plant's ``step``, one tick: ``step(u)`` (:class:`plant.protocol.Plant`,
        the plant's own period) or, given ``Ts``, ``step(u, Ts)`` (the older protocol).

        Parameters
        ----------
        u : float
            Command, V.
        Ts : float or None, optional
            Sampling period, s; None: the plant's own.
        """
        y = self._plant.step(u) if Ts is None else self._plant.step(u, Ts)
        if self._bar.n == 0:
            # the first sample includes numba's compilation (or cache load): restart the clock
            # so that the rate, and the ETA, come from the samples that follow
            self._bar.reset(total=self._bar.total)
        self._bar.update(1)
        return y

    def __getattr__(self, name: str) -> Any:  # reset, measure, state, params, ...
        return getattr(self._plant, name)
