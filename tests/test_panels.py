"""Camera panels and frame composition: exact colours, sizes and offsets."""
from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.viz.panels import (LABEL_PALETTE, SEG_COLORS, TITLE_H, camera_panels, compose, depth_panel,
                                 draw_boxes, label_panel, layout, rgb_panel, saliency_panel, segmentation_panel)

PROP = settings(max_examples=examples(25), deadline=None)


def test_depth_panel():
    d = np.array([[0.0, 1.0, 2.0], [4.0, np.nan, 8.0]])
    img = depth_panel(d, max_depth=4.0)
    assert img.shape == (2, 3, 3) and img.dtype == np.uint8
    assert np.all(img[0, 0] == 0) and np.all(img[1, 1] == 0)  # invalid -> black
    turbo = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_TURBO)[:, 0, ::-1]
    np.testing.assert_array_equal(img[0, 1], turbo[64])  # 1 / 4 -> 63.75 -> 64
    np.testing.assert_array_equal(img[0, 2], turbo[128])
    np.testing.assert_array_equal(img[1, 0], turbo[255])
    np.testing.assert_array_equal(img[1, 2], turbo[255])  # beyond max_depth clips
    auto = depth_panel(d)  # max of the image (8 m)
    np.testing.assert_array_equal(auto[1, 2], turbo[255])
    np.testing.assert_array_equal(auto[1, 0], turbo[128])
    with pytest.raises(ValueError, match="max_depth"):
        depth_panel(d, max_depth=0.0)


def test_label_panel():
    lab = np.array([[-1, 0, 1], [2, 3, 2 + 12]])
    img = label_panel(lab)
    np.testing.assert_array_equal(img[0, 0], (0, 0, 0))
    np.testing.assert_array_equal(img[0, 1], LABEL_PALETTE[1])
    np.testing.assert_array_equal(img[0, 2], LABEL_PALETTE[2])
    np.testing.assert_array_equal(img[1, 0], LABEL_PALETTE[3])
    np.testing.assert_array_equal(img[1, 1], LABEL_PALETTE[4])
    np.testing.assert_array_equal(img[1, 2], LABEL_PALETTE[3])  # object 12 wraps to object 0's colour
    assert len({tuple(c) for c in LABEL_PALETTE}) == len(LABEL_PALETTE)  # all distinct
    with pytest.raises(ValueError, match=">= -1"):
        label_panel(np.array([[-2]]))


def test_saliency_and_segmentation_panels():
    s = saliency_panel(np.array([[0.0, 1.0, 2.0, np.inf * 0]]))
    jet = cv2.applyColorMap(np.arange(256, dtype=np.uint8)[:, None], cv2.COLORMAP_JET)[:, 0, ::-1]
    np.testing.assert_array_equal(s[0, 0], jet[0])
    np.testing.assert_array_equal(s[0, 1], jet[255])
    np.testing.assert_array_equal(s[0, 2], jet[255])
    np.testing.assert_array_equal(s[0, 3], (0, 0, 0))  # nan -> black
    cls = np.array([[0, 1], [2, 3]])
    img = segmentation_panel(cls)
    np.testing.assert_array_equal(img.reshape(4, 3), SEG_COLORS[[0, 1, 2, 3]])
    np.testing.assert_array_equal(SEG_COLORS[1], (0, 0, 0))  # not salient: black, salient: white
    np.testing.assert_array_equal(SEG_COLORS[2], (255, 255, 255))
    with pytest.raises(ValueError, match="0..3"):
        segmentation_panel(np.array([[4]]))


def test_draw_boxes_outline():
    img = np.zeros((10, 12, 3), np.uint8)
    out = draw_boxes(img, [[2, 3, 6, 9], [0, 0, 5, 5]], valid=[True, False], color=(1, 2, 3))
    mask = np.all(out == (1, 2, 3), -1)
    want = np.zeros((10, 12), bool)
    want[2, 3:9] = want[5, 3:9] = True
    want[2:6, 3] = want[2:6, 8] = True
    np.testing.assert_array_equal(mask, want)
    assert np.all(img == 0)  # input untouched


def test_compose_layout_exact():
    top = np.full((100, 80, 3), 7, np.uint8)
    panels = {"a": np.full((30, 40, 3), 1, np.uint8), "b": np.full((30, 40, 3), 2, np.uint8),
              "c": np.full((30, 40, 3), 3, np.uint8)}
    out = compose(top, panels, pad=4)
    # 3 panels -> 2 columns, 2 rows; cell height 14 + 30
    assert out.shape == (max(100, 2 * (TITLE_H + 30) + 4), 80 + 4 + 2 * 40 + 4, 3)
    assert np.all(out[:100, :80] == 7)
    offs = [(TITLE_H, 84), (TITLE_H, 84 + 44), (TITLE_H + 30 + 4 + TITLE_H, 84)]
    assert layout((100, 80), (30, 40), 3, pad=4)[2] == offs
    for (r, c), v in zip(offs, (1, 2, 3)):
        assert np.all(out[r:r + 30, c:c + 40] == v)
    # titles are drawn in the bar above each panel only (something dark there)
    assert out[0:TITLE_H, 84:124].min() < 128
    # background elsewhere
    assert np.all(out[100:, :80] == 255)
    assert np.all(out[offs[2][0]:offs[2][0] + 30, 128:168] == 255)  # the empty fourth cell


def test_compose_resize_and_no_titles():
    top = np.zeros((20, 10, 3), np.uint8)
    p = np.zeros((2, 3, 3), np.uint8)
    p[0, 0] = (9, 9, 9)
    out = compose(top, {"x": p}, panel_size=(4, 6), titles=False, pad=0)
    assert out.shape == (20, 16, 3)
    np.testing.assert_array_equal(out[0:2, 10:12], np.full((2, 2, 3), 9))  # nearest-neighbour x2
    assert np.all(out[2:4, 10:16] == 0)
    with pytest.raises(ValueError, match="pass panel_size"):
        compose(top, {"x": p, "y": np.zeros((3, 3, 3), np.uint8)})
    with pytest.raises(ValueError, match="uint8"):
        compose(top, {"x": p.astype(np.float32)})


def test_camera_panels_from_frame_and_segmentation():
    frame = SimpleNamespace(rgb=np.full((4, 5, 3), 50, np.uint8), depth=np.zeros((4, 5)), label=np.zeros((4, 5), int))
    seg = SimpleNamespace(classes=np.full((4, 5), 2), boxes=np.array([[0, 0, 4, 5]]), box_valid=np.array([True]))
    ps = camera_panels(frame, segmentation=seg, saliency=np.zeros((4, 5)))
    assert list(ps) == ["rgb", "depth", "label", "saliency", "segmentation"]
    assert np.all(ps["depth"] == 0)
    assert np.all(ps["label"] == LABEL_PALETTE[1])
    assert np.all(ps["segmentation"][1:3, 1:4] == 255)  # inside the box outline: salient white
    assert np.all(ps["segmentation"][0] == (255, 215, 0))  # the SegBox outline
    np.testing.assert_array_equal(rgb_panel(frame.rgb), frame.rgb)


@PROP
@given(st.integers(1, 7), st.integers(1, 4), st.integers(0, 6), st.integers(5, 120), st.integers(5, 120))
def test_property_layout(n, cols, pad, th, tw):
    """Panels never overlap each other or the top-down image and fit inside the frame."""
    ph, pw = 17, 23
    h, w, offs = layout((th, tw), (ph, pw), n, columns=cols, pad=pad)
    assert len(offs) == n
    rects = [(r, c, r + ph, c + pw) for r, c in offs]
    for i, (r0, c0, r1, c1) in enumerate(rects):
        assert r0 >= TITLE_H and c0 >= tw + pad and r1 <= h and c1 <= w
        for (s0, d0, s1, d1) in rects[i + 1:]:
            assert r1 + TITLE_H <= s0 or s1 + TITLE_H <= r0 or c1 <= d0 or d1 <= c0
    assert h >= th and w == tw + pad + cols * pw + (cols - 1) * pad
