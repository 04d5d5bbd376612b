"""The LangSplat layout writer: stems, the 1080 px cap, painting order, offsets, and the synthetic files bit for bit."""

import numpy as np
import pytest

from relags.io.language import load_view
from relags.preprocess.layout import assemble_view, capped_size, image_stem, write_view


def test_stems_drop_everything_after_the_first_dot():
    assert image_stem("frame-000000.color.jpg") == "frame-000000"
    assert image_stem("frame_00002.jpg") == "frame_00002"
    assert image_stem("/x/y/DSC01.JPG") == "DSC01"


@pytest.mark.parametrize(
    "hw, res, want",
    [((700, 1000), -1, (700, 1000)), ((1080, 1920), -1, (1080, 1920)), ((1440, 1920), -1, (1080, 1440)),
     ((2160, 3840), -1, (1080, 1920)), ((1200, 1601), -1, (1080, 1440)), ((1000, 1600), 800, (500, 800))],
)  # fmt: skip
def test_size_cap_is_langsplats(hw, res, want):
    assert capped_size(*hw, resolution=res) == want


def test_later_masks_paint_over_earlier_ones_and_levels_are_offset(tmp_path):
    h, w = 6, 8
    a = np.zeros((2, h, w), bool)
    a[0, :, :4] = True
    a[1, :3, :6] = True  # overlaps mask 0: wins where both
    b = np.zeros((1, h, w), bool)
    b[0, 4:, 4:] = True
    empty = np.zeros((0, h, w), bool)
    rows = [np.eye(4, dtype=np.float32)[:2], np.zeros((0, 4), np.float32), np.ones((1, 4), np.float32), np.zeros((0, 4), np.float32)]  # 4-d: 3-d rows read as the autoencoder's
    view = assemble_view([a, empty, b, empty], rows, "v")
    assert view.seg.shape == (4, h, w) and view.features.shape == (3, 4)
    assert view.seg[0, 0, 0] == 1 and view.seg[0, 5, 0] == 0 and view.seg[0, 5, 7] == -1
    assert (view.seg[1] == -1).all() and (view.seg[3] == -1).all()
    assert set(np.unique(view.seg[2]).tolist()) == {-1, 2}  # offset by the 2 default masks
    sp, fp = write_view(tmp_path, view)
    s, f = np.load(sp), np.load(fp)
    assert s.dtype == np.float32 and f.dtype == np.float32 and int(s.max()) + 1 == len(f)
    back = load_view(tmp_path, "v")
    np.testing.assert_array_equal(back.seg, view.seg)


def test_mismatched_levels_are_refused():
    m = np.zeros((2, 4, 4), bool)
    with pytest.raises(ValueError, match="2 masks but 1 feature rows"):
        assemble_view([m, m[:0], m[:0], m[:0]], [np.zeros((1, 3))] + [np.zeros((0, 3))] * 3, "v")


def _check_views(seen, folder, tmp_path):
    for name, maps, counts, feats in seen:
        masks = [np.stack([lab == k for k in range(n)]) if n else np.zeros((0, *lab.shape), bool) for lab, n in zip(maps, counts)]
        rows = np.split(feats, np.cumsum(counts)[:-1])
        sp, fp = write_view(tmp_path / "mine", assemble_view(masks, rows, image_stem(f"{name}.png")))
        assert sp.read_bytes() == (folder / f"{name}_s.npy").read_bytes()
        assert fp.read_bytes() == (folder / f"{name}_f.npy").read_bytes()


def test_writer_reproduces_the_synthetic_generators_files_bit_for_bit(tmp_path):
    """The generator's own steps (make_masks, features, write_language_features) on planted id maps."""
    from relags.synth.masks import MaskDefects, features, make_masks
    from relags.io.language import write_language_features

    rng = np.random.default_rng(11)
    h, w = 60, 80
    ids = np.full((3, h, w), -1, np.int64)
    names = {"object": {}, "part": {}, "subpart": {}, "part_object": {}, "subpart_part": {}}
    for o in range(4):  # objects of 2 parts of 2 subparts each
        y0, x0 = 5 + 25 * (o // 2), 5 + 38 * (o % 2)
        ids[0, y0 : y0 + 22, x0 : x0 + 34] = o + 1
        names["object"][o + 1] = f"obj{o}"
        for p in range(2):
            pid = 2 * o + p
            ids[1, y0 : y0 + 22, x0 + 17 * p : x0 + 17 * p + 17] = pid
            names["part"][pid], names["part_object"][pid] = f"part{pid}", o + 1
            for q in range(2):
                sid = 2 * pid + q
                ids[2, y0 + 11 * q : y0 + 11 * q + 11, x0 + 17 * p : x0 + 17 * p + 17] = sid
                names["subpart"][sid], names["subpart_part"][sid] = f"sub{sid}", pid
    texts = [*names["object"].values(), *names["part"].values(), *names["subpart"].values(), "object"]
    table = {t: v / np.linalg.norm(v) for t, v in zip(texts, rng.normal(size=(len(texts), 16)).astype(np.float32))}
    seen = []
    for v in range(3):
        vm = make_masks(ids, names, rng, MaskDefects(split_prob=0.3, merge_prob=0.2))
        view = features(table, 16, vm.texts, vm.maps, vm.counts, rng, 0.35, f"view{v}")
        write_language_features(tmp_path / "synth", view)
        seen.append((f"view{v}", vm.maps, list(vm.counts), view.features))
    assert all(c[0] > 0 and c[3] > 0 for _, _, c, _ in seen)
    _check_views(seen, tmp_path / "synth", tmp_path)


@pytest.mark.slow
def test_writer_reproduces_a_generated_synthetic_scenes_files_bit_for_bit(tmp_path, monkeypatch):
    """Given the generator's per-level masks and feature rows, as if SAM and CLIP had made them."""
    from relags.synth import synthetic

    seen = []
    original = synthetic.features

    def spy(table, dim, texts, maps, counts, rng, noise, name):
        view = original(table, dim, texts, maps, counts, rng, noise, name)
        seen.append((name, [m.copy() for m in maps], list(counts), view.features.copy()))
        return view

    monkeypatch.setattr(synthetic, "features", spy)
    scene = synthetic.generate_scene(tmp_path / "syn", "s0", 3, 0, synthetic.SynthConfig(size="tiny"))
    assert len(seen) >= 4
    _check_views(seen, scene / "source" / "language_features", tmp_path)
