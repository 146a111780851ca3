from matplotlib.figure import Figure

from ident_helpers import A_INT, B_INC, LinearPlant
from identification import identify_plant
from identification.plotting import plot_io, plot_residuals, plot_step_response, plot_validation


def test_plots_return_figures_with_the_expected_panels():
    res = identify_plant(LinearPlant(A_INT, B_INC, out_noise=0.05), order=2, n=800)
    f3 = plot_io(res.data.estimation)
    f4 = plot_validation(res.model, res.data.validation)
    f5 = plot_step_response(res.step_response)
    fr = plot_residuals(res.residuals)
    for fig, n_axes in ((f3, 2), (f4, 1), (f5, 2), (fr, 2)):
        assert isinstance(fig, Figure) and len(fig.axes) == n_axes
    assert len(f4.axes[0].lines) == 2 and "fit" in f4.axes[0].get_legend().get_texts()[1].get_text()
    assert isinstance(plot_step_response(res.model, N=30), Figure)
    # issue 18: the axes carry the units of the controller boundary (mm per V, seconds)
    assert f5.axes[0].get_ylabel() == "g [mm/V]"
    assert f5.axes[1].get_ylabel() == "h = Δg [mm/V per sample]"
    assert f5.axes[1].get_xlabel() == "t [s]"
