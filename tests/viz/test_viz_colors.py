import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from reference.viz import cluster_color_loop  # noqa: E402

from relags.viz.colors import BACKGROUND, cluster_colors, colorize  # noqa: E402


def test_same_id_gets_same_colour_whatever_other_ids_are_present():
    a = cluster_colors(np.array([5, 17, 300]))
    b = cluster_colors(np.array([300, 2, 9, 17, 5]))
    assert (a[0] == b[4]).all() and (a[1] == b[3]).all() and (a[2] == b[0]).all()


@pytest.mark.parametrize("salt", [0, 1, 2, 3])
def test_the_first_2000_ids_get_pairwise_distinct_colours(salt):
    c = cluster_colors(np.arange(2000), salt)
    assert len(np.unique(c, axis=0)) == 2000


def test_negative_ids_get_the_background_and_clusters_never_do():
    c = cluster_colors(np.array([-1, -7, 0, 1, 2]))
    assert c[:2].tolist() == [list(BACKGROUND)] * 2
    bright = cluster_colors(np.arange(5000)).max(axis=1)
    assert bright.min() >= 150  # value >= 0.6: far from the black background


def test_palette_matches_the_colorsys_loop_reference():
    ids = np.concatenate([np.arange(-3, 1500), [123456, 2**31 - 1]])
    for salt in (0, 5):
        want = np.array([cluster_color_loop(int(i), salt) for i in ids], np.uint8)
        np.testing.assert_array_equal(cluster_colors(ids, salt), want)


def test_colorize_paints_every_pixel_with_its_ids_colour():
    m = np.array([[0, 1, -1], [1, 1, 4]])
    img = colorize(m)
    assert img.shape == (2, 3, 3) and img.dtype == np.uint8
    for y in range(2):
        for x in range(3):
            assert (img[y, x] == cluster_colors(np.array([m[y, x]]))[0]).all()
