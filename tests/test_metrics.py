"""explorer.metrics on hand-made arrays whose answers are worked out by hand."""
import math

import numpy as np
import pytest

from explorer.metrics import (NEITHER, ONLY_A, ONLY_B, compare_depth, compare_images,
                              error_heatmap, heat_colors, to_levels)


def test_to_levels_rounds_half_up_and_clamps():
    f = np.array([[[0.0, 1.0, 0.5 / 255], [1.5 / 255, 2.0, -1.0]]])
    assert to_levels(f).tolist() == [[[0, 255, 1], [2, 255, 0]]]
    assert to_levels(np.full((1, 1, 3), np.nan)).tolist() == [[[0, 0, 0]]]
    u = np.array([[[7, 8, 9, 255]]], dtype=np.uint8)  # alpha dropped
    assert to_levels(u).tolist() == [[[7, 8, 9]]]
    with pytest.raises(ValueError):
        to_levels(np.zeros((2, 2)))
    with pytest.raises(ValueError):
        to_levels(np.zeros((1, 1, 3), dtype=np.int32))


def test_equal_images():
    a = np.random.default_rng(0).integers(0, 256, (4, 5, 3), dtype=np.uint8)
    m = compare_images(a, a.copy())
    assert (m.max_abs, m.mean_abs, m.psnr, m.share_over_2) == (0, 0.0, math.inf, 0.0)
    assert (m.compared, m.coverage_mismatch, m.worst_pixel) == (20, 0, None)
    assert "PSNR inf dB" in m.summary()


def test_exact_values_without_masks():
    a = np.zeros((2, 3, 3), dtype=np.uint8)
    b = a.copy()
    b[0, 1] = [3, 0, 1]    # pixel (x=1, y=0): errors 3, 0, 1
    b[1, 2, 0] = 1         # pixel (x=2, y=1): error 1
    m = compare_images(a, b)
    assert m.shape == (2, 3)
    assert m.compared == 6 and m.coverage_mismatch == 0
    assert m.max_abs == 3
    assert m.mean_abs == pytest.approx(5 / 18)                  # (3 + 1 + 1) / 18 channels
    assert m.psnr == pytest.approx(10 * math.log10(255 ** 2 / (11 / 18)))  # (9 + 1 + 1) / 18
    assert m.share_over_2 == pytest.approx(1 / 6)               # only (1, 0) exceeds 2
    assert m.worst_pixel == (1, 0)
    # float input in [0, 1] means the same thing: 3/255 etc.
    m2 = compare_images(a / 255.0, b.astype(np.float64) / 255.0)
    assert (m2.max_abs, m2.mean_abs) == (m.max_abs, m.mean_abs)


def test_masks_split_coverage_from_colour():
    a = np.zeros((2, 2, 3), dtype=np.uint8)
    b = np.zeros((2, 2, 3), dtype=np.uint8)
    b[0, 0] = 255          # covered only in a: must NOT count as a 255-level colour error
    b[1, 1] = [0, 4, 0]    # covered in both: a 4-level error
    ma = np.array([[True, True], [False, True]])
    mb = np.array([[False, True], [True, True]])
    m = compare_images(a, b, ma, mb)
    assert (m.covered_a, m.covered_b, m.covered_either) == (3, 3, 4)
    assert m.coverage_mismatch == 2 and m.coverage_mismatch_share == pytest.approx(0.5)
    assert m.compared == 2                       # (1, 0) and (1, 1)
    assert m.max_abs == 4 and m.worst_pixel == (1, 1)
    assert m.mean_abs == pytest.approx(4 / 6)
    assert m.share_over_2 == pytest.approx(0.5)
    assert "coverage mismatch 2 of 4 px (50.000%)" in m.summary()
    # one mask given: used for both images
    m1 = compare_images(a, b, mask_a=ma)
    assert m1.coverage_mismatch == 0 and m1.compared == 3 and m1.max_abs == 255


def test_nothing_compared():
    a = np.zeros((2, 2, 3), dtype=np.uint8)
    none = np.zeros((2, 2), dtype=bool)
    m = compare_images(a, a, none, none)
    assert m.compared == 0 and m.max_abs == 0 and math.isnan(m.mean_abs)
    assert m.coverage_mismatch_share == 0.0
    assert "no pixel covered in both" in m.summary()


def test_shape_errors():
    with pytest.raises(ValueError, match="shape"):
        compare_images(np.zeros((2, 2, 3)), np.zeros((2, 3, 3)))
    with pytest.raises(ValueError, match="mask_a"):
        compare_images(np.zeros((2, 2, 3)), np.zeros((2, 2, 3)), mask_a=np.ones((3, 3), bool))


def test_heat_scale_documented_points():
    # amplify 8: t = e * 8 / 255; red at t = 1/3, yellow at 2/3, white from t = 1.
    c = heat_colors(np.array([0, 1, 255 / 24, 255 / 12, 255 / 8, 200]), amplify=8)
    assert c.dtype == np.uint8 and c.shape == (6, 3)
    assert c.tolist() == [[0, 0, 0], [24, 0, 0], [255, 0, 0], [255, 255, 0],
                          [255, 255, 255], [255, 255, 255]]
    with pytest.raises(ValueError):
        heat_colors([1], amplify=0)


def test_error_heatmap_colours_and_masks():
    a = np.zeros((2, 2, 3), dtype=np.uint8)
    b = a.copy()
    b[1, 1] = [0, 0, 32]   # 32 levels * 8 / 255 > 1 -> white
    h = error_heatmap(a, b)
    assert h.shape == (2, 2, 3) and h.dtype == np.uint8
    assert h[1, 1].tolist() == [255, 255, 255] and h[0, 0].tolist() == [0, 0, 0]
    ma = np.array([[True, False], [False, True]])
    mb = np.array([[False, True], [False, True]])
    h = error_heatmap(a, b, amplify=1, mask_a=ma, mask_b=mb)
    assert h[0, 0].tolist() == list(ONLY_A)
    assert h[0, 1].tolist() == list(ONLY_B)
    assert h[1, 0].tolist() == list(NEITHER)
    assert h[1, 1].tolist() == heat_colors(32, amplify=1).tolist()


def test_compare_depth():
    da = np.array([[0.5, 1.0], [0.25, 0.75]])
    db = np.array([[0.5 + 1e-6, 0.3], [0.25 - 3e-6, 0.75]])
    d = compare_depth(da, db)           # default: covered in both -> (0,0), (1,0), (1,1)
    assert d.compared == 3
    assert d.max_abs == pytest.approx(3e-6)
    assert d.median_abs == pytest.approx(1e-6)
    assert d.mean_abs == pytest.approx(4e-6 / 3)
    assert compare_depth(da, db, mask=np.zeros((2, 2), bool)).compared == 0
