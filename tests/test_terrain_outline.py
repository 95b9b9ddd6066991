"""Tests of Terrain.outline: the ground between two x as a polyline (viewer and plots)."""

from __future__ import annotations

import numpy as np
import pytest

from biped5.terrain import Terrain


def test_stairs_outline_has_every_tread_and_edge():
    outline = Terrain("stairs:0.05,0.3,3@0.2").outline(-0.5, 1.5)
    np.testing.assert_allclose(outline, [[-0.5, 0.0], [0.2, 0.0], [0.2, 0.05], [0.5, 0.05], [0.5, 0.10],
                                         [0.8, 0.10], [0.8, 0.15], [1.5, 0.15]], atol=1e-12)


@pytest.mark.parametrize("spec", ["flat", "slope:10@0.5", "slope:-5@0", "step:-0.1@1", "stairs:0.05,0.3,3@0.2",
                                  "points:0,0;1,0.1;1,0.2;2,0"])
def test_outline_is_the_height_profile(spec):
    terrain = Terrain(spec)
    outline = terrain.outline(-0.5, 2.5)
    x, h = outline.T
    assert x[0] == -0.5 and x[-1] == 2.5 and np.all(np.diff(x) >= 0)
    # between consecutive points the profile is the straight line through them
    for (x0, h0), (x1, h1) in zip(outline[:-1], outline[1:]):
        if x1 > x0:
            inner = np.linspace(x0, x1, 7)[1:-1]
            np.testing.assert_allclose(terrain.height(inner), h0 + (h1 - h0) * (inner - x0) / (x1 - x0), atol=1e-12)
    # two points at one x are exactly the terrain's edges (before, after)
    pairs = np.flatnonzero(np.diff(x) == 0)
    np.testing.assert_allclose(np.column_stack((x[pairs], h[pairs], h[pairs + 1])), terrain.edges, atol=1e-12)


def test_outline_ends_on_an_edge_take_the_side_inside():
    terrain = Terrain("step:0.1@1")
    np.testing.assert_allclose(terrain.outline(0.0, 1.0), [[0.0, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(terrain.outline(1.0, 2.0), [[1.0, 0.1], [2.0, 0.1]])
    with pytest.raises(ValueError):
        terrain.outline(1.0, 1.0)
