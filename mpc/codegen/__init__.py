"""Embedded C of the DMC controllers: :func:`generate` writes a folder of C sources that
builds with ``make`` and gcc alone, :class:`CompiledController` builds and loads it with the
same ``step(y, w)`` as the Python controllers.

``DMC`` becomes pure C (eq 21's first row, the recursive free response); ``ConstrainedDMC``
gets OSQP's generated solver for its QP (fixed matrices, vectors per step) and this
project's C for the rest of the step (:mod:`mpc.codegen.generate`). Equivalence with the
Python controllers and the timing are in ``docs/codegen.md``.
"""

from .build import BuildError, CompilerNotFoundError, build
from .compiled import PATHS, CompiledController
from .generate import generate

__all__ = ["BuildError", "CompiledController", "CompilerNotFoundError", "PATHS", "build", "generate"]
