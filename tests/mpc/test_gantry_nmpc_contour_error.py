"""The contour weight's move below the controllers and the NMPC (``mpc.contour_error``): the old
module path still imports, warns and gives the same objects."""

import importlib
import sys

import pytest

import mpc.contour_error as new
import mpc.controllers.multivariable as mv
import mpc.nmpc.gantry as gantry


def test_the_old_contour_module_warns_and_is_the_new_one():
    sys.modules.pop("mpc.controllers.multivariable.contour", None)
    with pytest.warns(DeprecationWarning, match="mpc.contour_error"):
        old = importlib.import_module("mpc.controllers.multivariable.contour")
    assert old is new
    assert old.contour_weights is new.contour_weights and old.path_tangents is new.path_tangents


def test_the_dmc_and_the_gantry_nmpc_use_the_one_definition():
    assert mv.contour_weights is new.contour_weights is gantry.contour_weights
    assert mv.path_tangents is new.path_tangents
