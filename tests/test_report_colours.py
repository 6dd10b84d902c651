"""reports.figures: a controller has the same colour in every figure of every report."""

import matplotlib.colors as mcolors
import pandas as pd

from reports.figures import CONTROLLER_COLOURS, Style, controller_colour


def _style(*controllers: str) -> Style:
    return Style(pd.DataFrame({"controller": list(controllers), "backend": ["sim"] * len(controllers)}))


def test_colour_does_not_depend_on_which_controllers_a_report_holds():
    alone = _style("bgs")
    together = _style("hold", "sqp", "bgs", "sqp [controller.n_stages=3]")
    assert alone.colour_of("bgs") == together.colour_of("bgs") == CONTROLLER_COLOURS["bgs"]
    assert together.colour_of("hold") == CONTROLLER_COLOURS["hold"]
    assert len({together.colour_of(c) for c in ("hold", "sqp", "bgs", "sqp [controller.n_stages=3]")}) == 4


def test_other_labels_get_a_stable_colour_outside_the_fixed_ones():
    label = "sqp [controller.n_stages=3]"
    assert controller_colour(label) == controller_colour(label)
    assert controller_colour(label) not in CONTROLLER_COLOURS.values()
    assert all(mcolors.is_color_like(controller_colour(c)) for c in ("sqp", "new_controller", label))
