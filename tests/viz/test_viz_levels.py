import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _viz_scene import tiny_camera, tiny_labels, tiny_scene  # noqa: E402

from relags.render import rasterize  # noqa: E402
from relags.viz.colors import cluster_colors  # noqa: E402
from relags.viz.levels import cluster_map, level_figure, level_images, level_panel, render_view  # noqa: E402


@pytest.fixture(scope="module")
def view():
    return render_view(tiny_scene(), tiny_camera())


def test_level_images_and_panel_have_the_render_size(view):
    imgs = level_images(view, tiny_labels())
    assert view.rgb.shape == (64, 96, 3) and view.rgb.dtype == np.uint8
    assert len(imgs) == 3 and all(i.shape == (64, 96, 3) and i.dtype == np.uint8 for i in imgs)
    assert level_panel(view, tiny_labels(), gap=4).shape == (64, 4 * 96 + 3 * 4, 3)


def test_every_pixel_takes_its_dominant_gaussians_cluster_colour(view):
    dom = rasterize(tiny_scene(), tiny_camera(), dominant=True).dominant_id
    labels = tiny_labels()
    imgs = level_images(view, labels)
    for lab, img in zip(labels, imgs):
        for y in range(0, 64, 3):
            for x in range(0, 96, 3):
                d = int(dom[y, x])
                want = (0, 0, 0) if d < 0 else tuple(cluster_colors(np.array([lab[d]]))[0])
                assert tuple(img[y, x]) == want


def test_different_clusters_get_different_colours_in_a_view(view):
    for lab, img in zip(tiny_labels(), level_images(view, tiny_labels())):
        cmap = cluster_map(view.dominant, lab)
        ids = np.unique(cmap[cmap >= 0])
        assert ids.size == lab.max() + 1  # the planted view shows every cluster
        cols = [np.unique(img[cmap == c], axis=0) for c in ids]
        assert all(len(c) == 1 for c in cols)  # one colour per cluster
        assert len(np.unique(np.concatenate(cols), axis=0)) == ids.size  # distinct across clusters
        assert (img[cmap < 0] == 0).all()  # background black


def test_unlabelled_gaussians_render_as_background(view):
    lab = tiny_labels()[2].copy()
    lab[lab == 1] = -1  # object 1 pruned
    cmap = cluster_map(view.dominant, lab)
    assert 1 not in cmap and (cmap[np.isin(view.dominant, np.flatnonzero(lab < 0))] == -1).all()


def test_cluster_map_rejects_dominant_ids_beyond_the_labels():
    with pytest.raises(ValueError, match="out of range"):
        cluster_map(np.array([[0, 5]]), np.zeros(3, np.int32))


def test_level_figure_has_the_rgb_and_one_titled_panel_per_level(view):
    fig = level_figure(view, tiny_labels())
    titles = [ax.get_title() for ax in fig.axes]
    assert len(fig.axes) == 4 and titles[0].startswith("RGB")
    assert titles[1:] == ["level 1: 12 clusters in view", "level 2: 6 clusters in view", "level 3: 3 clusters in view"]
    assert [ax.images[0].get_array().shape for ax in fig.axes] == [(64, 96, 3)] * 4
