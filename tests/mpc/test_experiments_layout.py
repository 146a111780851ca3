"""Names moved between the experiment modules (issue 27) keep working from their old place."""

from __future__ import annotations

import pytest

import mpc.experiments as experiments
import mpc.experiments.comparison as comparison
import mpc.experiments.estimation as estimation
import mpc.experiments.solver_benchmark as solver_benchmark
import mpc.experiments.solver_benchmark_result as solver_benchmark_result


@pytest.mark.parametrize("name", ["EKFConvergence", "ekf_convergence"])
def test_the_ekf_run_moved_to_estimation_and_its_old_name_warns(name):
    with pytest.warns(DeprecationWarning, match=f"moved to mpc.experiments.estimation.{name}"):
        old = getattr(comparison, name)
    assert old is getattr(estimation, name) is getattr(experiments, name)


def test_an_unknown_name_of_the_comparison_module_is_still_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'nosuch'"):
        comparison.nosuch  # noqa: B018


@pytest.mark.parametrize("name", ["BenchmarkRow", "SolverBenchmarkResult", "TargetCheck", "iteration_histogram"])
def test_the_benchmark_result_types_are_the_same_from_both_modules(name):
    assert getattr(solver_benchmark, name) is getattr(solver_benchmark_result, name)


@pytest.mark.parametrize("name", ["new_figure", "save_figure", "slug", "step_response_table", "model_name",
                                  "identification_summary", "write_identification_figures"])
def test_the_shared_report_pieces_are_the_same_from_the_demo_module(name):
    import mpc.experiments.demo as demo
    import mpc.experiments.report_pieces as pieces

    assert getattr(demo, name) is getattr(pieces, name) and name in demo.__all__
