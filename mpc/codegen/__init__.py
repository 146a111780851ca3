"""Embedded C of the DMC controllers: :func:`generate` writes a folder of C sources that
builds with ``make`` and gcc alone, :class:`CompiledController` builds and loads it with the
same ``step(y, w)`` as the Python controllers.

``DMC`` becomes pure C (eq 21's first row, the recursive free response); ``ConstrainedDMC``
gets this project's C for its step, with its QP solved exactly in bounded work by a dual
active-set method on the fixed matrices, and OSQP's generated solver (fixed matrices,
vectors per step) as a rescue (:mod:`mpc.codegen.generate`). Equivalence with the
Python controllers and the timing are in ``docs/codegen.md``.
"""

from .build import BuildError, CompilerNotFoundError, build
from .compiled import PATHS, CompiledController
from .generate import generate

__all__ = ["BuildError", "CompiledController", "CompilerNotFoundError", "PATHS", "build", "generate"]
