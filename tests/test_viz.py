"""Figures of learned boundaries and reachable regions (paper Fig. 16–17, 22–25)."""

import warnings

import pytest

import pss_opt as pss
from pss_opt.viz import plot_boundary, plot_regions, save_schema_figures


@pytest.fixture(scope="module")
def case2():
    problem = pss.load_problem("case2")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pss.learn(problem, seed=0, runs=1, progress=False), problem.make_world(seed=0)


def test_schema_figures_are_written(case2, tmp_path):
    schema, world = case2
    paths = save_schema_figures(schema, tmp_path, names=world.observation_names)
    kinds = {p.name.split("_")[0] for p in paths}
    assert kinds == {"boundary", "regions"}
    for path in paths:
        assert path.read_bytes()[:4] == b"\x89PNG" and path.stat().st_size > 5_000


def test_boundary_plot_draws_samples_contour_and_curve(case2):
    import matplotlib.pyplot as plt

    schema, world = case2
    boundary = schema.boundaries[0]
    ax = plot_boundary(boundary, names=world.observation_names)
    labels = [line.get_label() for line in ax.get_lines()]
    assert {"just before contact", "just after", "z(s)"} <= set(labels)
    assert "hand" in ax.get_xlabel()
    plt.close(ax.figure)
    ax = plot_regions(schema.reachable, 0)
    assert len(ax.get_lines()) >= 2 * len(schema.reachable.families[0].ellipsoids)
    plt.close(ax.figure)
