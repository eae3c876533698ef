"""Box proposals: SCscore (RL-IAC Eq. 1) against brute-force numpy sums on hand-made maps, the
edge map against cv2.Sobel, the edge objectness against a numpy loop, NMS against a greedy numpy
loop, ground-truth boxes against numpy, and the detection-rate curve against a numpy IoU loop."""
from __future__ import annotations

import math

import cv2
import jax
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from _hyp import examples

from jaxrobot.perception.proposals import (box_iou_matrix, candidate_boxes, detection_rate, edge_map,
                                           edge_proposals, edge_scores, gt_boxes, rank_proposals, sc_score,
                                           segboxes_xyxy, top_proposals)

# the library functions under jit: one compile per input shape (op-by-op dispatch is slow on the CPU)
detection_rate = jax.jit(detection_rate)
edge_scores = jax.jit(edge_scores)
top_proposals = jax.jit(top_proposals, static_argnames=("k", "nms_iou"))
rank_proposals = jax.jit(rank_proposals, static_argnames=("k",))


def clip(b, h, w):
    x0, y0, x1, y1 = (int(round(v)) for v in b)
    x0, x1 = min(max(x0, 0), w), min(max(x1, 0), w)
    y0, y1 = min(max(y0, 0), h), min(max(y1, 0), h)
    return x0, y0, max(x1, x0), max(y1, y0)


def sc_ref(s, b):
    h, w = s.shape
    x0, y0, x1, y1 = clip(b, h, w)
    tot, n = 0.0, 0
    for r in range(y0, y1):
        for c in range(x0, x1):
            tot += float(s[r, c])
            n += 1
    return tot / n if n else 0.0


def iou_ref(a, b):
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    u = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / u if u > 0 else 0.0


def test_sc_score_hand_made():
    s = np.zeros((20, 30), np.float32)
    s[5:10, 4:14] = 1.0  # a 10 x 5 salient block
    boxes = np.array([[4, 5, 14, 10],  # exactly the block: 1
                      [4, 5, 24, 10],  # twice as wide: 0.5
                      [0, 0, 30, 20],  # whole image: 50 / 600
                      [20, 12, 28, 18],  # off the block: 0
                      [9, 7, 9, 12],  # empty: 0
                      [-5, -5, 14, 10]])  # clipped to [0, 0, 14, 10]: 50 / 140
    got = np.asarray(sc_score(s, boxes, np.ones(6, bool)))
    np.testing.assert_allclose(got, [1.0, 0.5, 50 / 600, 0.0, 0.0, 50 / 140], atol=1e-6)
    np.testing.assert_allclose(sc_score(s, boxes, np.array([True, False] * 3)), [1.0, 0, 50 / 600, 0, 0, 0], atol=1e-6)


def test_sc_score_random_vs_brute_force():
    rng = np.random.default_rng(0)
    s = rng.random((24, 32)).astype(np.float32)
    xy = rng.integers(-4, 36, (60, 4))
    boxes = np.stack([np.minimum(xy[:, 0], xy[:, 2]), np.minimum(xy[:, 1], xy[:, 3]),
                      np.maximum(xy[:, 0], xy[:, 2]), np.maximum(xy[:, 1], xy[:, 3])], -1)
    got = np.asarray(jax.jit(sc_score)(s, boxes, np.ones(60, bool)))
    np.testing.assert_allclose(got, [sc_ref(s, b) for b in boxes], atol=2e-5)
    # batched over frames with vmap
    s2 = np.stack([s, 1 - s])
    g2 = jax.vmap(sc_score, (0, None, None))(s2, boxes, np.ones(60, bool))
    np.testing.assert_allclose(g2[1], [sc_ref(1 - s, b) for b in boxes], atol=2e-5)


@settings(max_examples=examples(20), deadline=None)
@given(st.integers(0, 15), st.integers(0, 11), st.integers(1, 16), st.integers(1, 12), st.floats(0.1, 3.0))
def test_sc_score_properties(x0, y0, bw, bh, c):
    s = np.random.default_rng(x0 * 100 + y0).random((12, 16)).astype(np.float32)
    b = np.array([[x0, y0, min(x0 + bw, 16), min(y0 + bh, 12)]])
    base = float(sc_score(s, b)[0])
    assert 0.0 <= base <= 1.0 + 1e-6
    assert abs(float(sc_score(c * s, b)[0]) - c * base) < 1e-4 * max(1.0, c)  # linear in the map
    assert abs(base - sc_ref(s, b[0])) < 2e-5


def test_segboxes_convert():
    rc = np.array([[1, 2, 5, 9], [0, 0, 3, 4]])
    np.testing.assert_array_equal(segboxes_xyxy(rc), [[2, 1, 9, 5], [0, 0, 4, 3]])


def test_edge_map_vs_cv2():
    rng = np.random.default_rng(1)
    img = np.zeros((24, 32, 3), np.uint8)
    img[6:18, 8:20] = (200, 60, 30)
    img = np.clip(img.astype(int) + rng.integers(0, 20, img.shape), 0, 255).astype(np.uint8)
    y = (img.astype(np.float64) / 255.0) @ np.array([0.299, 0.587, 0.114])
    gx = cv2.Sobel(y, cv2.CV_64F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(y, cv2.CV_64F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    m = np.hypot(gx, gy) / (4 * math.sqrt(2))
    np.testing.assert_allclose(edge_map(img, min_edge=0.0), m, atol=1e-5)
    want = np.where(m >= 0.05, m, 0.0)
    got = np.asarray(edge_map(img))
    near = np.abs(m - 0.05) < 1e-5  # ties at the threshold may fall either way in float32
    np.testing.assert_allclose(got[~near], want[~near], atol=1e-5)


def edge_ref(e, b, kappa=1.5, ring=2):
    h, w = e.shape
    x0, y0, x1, y1 = clip(b, h, w)
    bw, bh = x1 - x0, y1 - y0
    if bw == 0 or bh == 0:
        return 0.0
    tot = e[y0:y1, x0:x1].sum(dtype=np.float64)
    cen = e[y0 + bh // 4:y1 - bh // 4, x0 + bw // 4:x1 - bw // 4].sum(dtype=np.float64)
    big = e[max(y0 - ring, 0):min(y1 + ring, h), max(x0 - ring, 0):min(x1 + ring, w)].sum(dtype=np.float64)
    return max(0.0, tot - cen - (big - tot)) / (2.0 * (bw + bh)) ** kappa


@pytest.mark.slow
def test_edge_scores_vs_numpy_and_prefers_the_object():
    img = np.full((36, 48, 3), 120, np.uint8)
    img[10:22, 14:30] = (230, 40, 40)  # one object, 16 x 12
    e = np.asarray(edge_map(img))
    cand = candidate_boxes(36, 48, step=0.1)
    assert np.all((cand[:, 0] >= 0) & (cand[:, 2] <= 48) & (cand[:, 1] >= 0) & (cand[:, 3] <= 36))
    assert np.all((cand[:, 2] > cand[:, 0]) & (cand[:, 3] > cand[:, 1])) and len(np.unique(cand, axis=0)) == len(cand)
    sc = np.asarray(edge_scores(e, cand))
    idx = np.random.default_rng(2).choice(len(cand), 80, replace=False)
    np.testing.assert_allclose(sc[idx], [edge_ref(e, cand[i]) for i in idx], rtol=1e-4, atol=1e-6)
    best = cand[np.argmax(sc)]
    assert iou_ref(best, (14, 10, 30, 22)) > 0.5, best
    b, s, v = edge_proposals(img, k=10)
    assert bool(v[0]) and iou_ref(np.asarray(b[0]), (14, 10, 30, 22)) > 0.5
    assert np.all(np.diff(np.asarray(s)[np.asarray(v)]) <= 0)


def nms_ref(boxes, scores, valid, k, thr):
    order = [i for i in np.argsort(-scores, kind="stable") if valid[i]]
    keep = []
    for i in order:
        if all(iou_ref(boxes[i], boxes[j]) <= thr for j in keep):
            keep.append(i)
        if len(keep) == k:
            break
    return keep


def test_top_proposals_nms_vs_greedy_loop():
    rng = np.random.default_rng(3)
    xy = rng.integers(0, 40, (50, 2))
    wh = rng.integers(4, 16, (50, 2))
    boxes = np.concatenate([xy, xy + wh], -1).astype(np.int32)
    scores = rng.random(50).astype(np.float32)
    valid = rng.random(50) < 0.8
    for thr in (0.3, 0.5):
        b, s, v = top_proposals(boxes, scores, valid, k=20, nms_iou=thr)
        keep = nms_ref(boxes, scores, valid, 20, thr)
        assert int(np.sum(v)) == len(keep)
        np.testing.assert_array_equal(np.asarray(b)[:len(keep)], boxes[keep])
        np.testing.assert_allclose(np.asarray(s)[:len(keep)], scores[keep])
        assert not np.any(np.asarray(v)[len(keep):])
    b, s, v = top_proposals(boxes, scores, valid, k=60, nms_iou=None)  # more slots than boxes
    order = [i for i in np.argsort(-scores, kind="stable") if valid[i]]
    assert b.shape == (60, 4) and int(np.sum(v)) == len(order)
    np.testing.assert_allclose(np.asarray(s)[:len(order)], scores[order])


def test_rank_proposals_order_and_thresholds():
    sal = np.zeros((20, 20), np.float32)
    sal[2:8, 2:8] = 1.0
    seg = np.array([[2, 2, 8, 8], [2, 2, 14, 14], [10, 10, 18, 18]])  # SC 1, 0.25, 0
    seg_v = np.array([True, True, True])
    edge = np.array([[2, 2, 8, 8], [0, 0, 20, 20], [3, 3, 7, 7]])  # SC 1, 0.09, 1
    h = np.array([0.5, 0.5, 0.005])  # products 0.5, 0.045, 0.005 (below 0.01)
    b, s, v, fs = rank_proposals(sal, seg, seg_v, edge, h, np.ones(3, bool), k=6)
    b, s, v, fs = (np.asarray(a) for a in (b, s, v, fs))
    assert v.tolist() == [True, True, True, True, False, False]
    np.testing.assert_array_equal(b[:4], [[2, 2, 8, 8], [2, 2, 14, 14], [2, 2, 8, 8], [0, 0, 20, 20]])
    np.testing.assert_allclose(s[:4], [1.0, 1 / 4, 0.5, 0.5 * 36 / 400], atol=1e-6)
    assert fs.tolist() == [True, True, False, False, False, False]


def test_gt_boxes_vs_numpy():
    rng = np.random.default_rng(4)
    lab = rng.integers(-1, 2, (16, 24))
    lab[3:7, 5:9] = 2
    lab[10, 20] = 4
    lab[12:15, 0:3] = 3
    lab[0, 23] = 3
    b, v = gt_boxes(lab, 4)
    for k in range(4):
        rr, cc = np.nonzero(lab == 2 + k)
        if len(rr):
            assert bool(v[k])
            np.testing.assert_array_equal(b[k], [cc.min(), rr.min(), cc.max() + 1, rr.max() + 1])
        else:
            assert not bool(v[k]) and np.all(np.asarray(b[k]) == 0)
    assert not bool(gt_boxes(lab, 4, min_pixels=2)[1][2])  # object 2 has one pixel


@pytest.mark.slow
def test_detection_rate_vs_numpy_loop():
    rng = np.random.default_rng(5)
    f, p, g = 3, 30, 5
    gt = np.concatenate([rng.integers(0, 30, (f, g, 2)), np.zeros((f, g, 2), int)], -1)
    gt[..., 2:] = gt[..., :2] + rng.integers(4, 12, (f, g, 2))
    gv = rng.random((f, g)) < 0.8
    # proposals: jittered copies of the ground truth and random boxes
    props = np.concatenate([rng.integers(0, 30, (f, p, 2)), np.zeros((f, p, 2), int)], -1)
    props[..., 2:] = props[..., :2] + rng.integers(4, 12, (f, p, 2))
    for i in range(f):
        for j in range(g):
            slot = rng.integers(0, p)
            props[i, slot] = gt[i, j] + rng.integers(-1, 2, 4)
    pv = rng.random((f, p)) < 0.9
    got = np.asarray(detection_rate(props, pv, gt, gv, iou=0.7))
    want = []
    for n in range(1, p + 1):
        det = 0
        for i in range(f):
            for j in range(g):
                if gv[i, j] and any(pv[i, q] and iou_ref(props[i, q], gt[i, j]) >= 0.7 for q in range(n)):
                    det += 1
        want.append(det / gv.sum())
    np.testing.assert_allclose(got, want, atol=1e-6)
    assert np.all(np.diff(got) >= 0)
    assert np.isnan(detection_rate(props[0], pv[0], gt[0], np.zeros(g, bool))[0])
    m = np.asarray(box_iou_matrix(props[0], gt[0]))
    np.testing.assert_allclose(m, [[iou_ref(a, b) for b in gt[0]] for a in props[0]], atol=1e-6)


def test_edge_orientation_follows_dollars_convention():
    """O = normal direction of the edge mod pi: a vertical edge line 0, a horizontal one pi / 2,
    the diagonal r = c 3 pi / 4, the anti-diagonal pi / 4 (image rows grow downwards)."""
    from jaxrobot.perception.proposals import edge_orientation
    e = np.zeros((20, 20), np.float32)
    e[:, 10] = 1
    np.testing.assert_allclose(edge_orientation(e)[5:15, 10], 0.0, atol=1e-3)
    np.testing.assert_allclose(edge_orientation(e.T.copy())[10, 5:15], np.pi / 2, atol=1e-3)
    d = np.eye(30, dtype=np.float32)
    np.testing.assert_allclose(edge_orientation(d)[np.arange(8, 22), np.arange(8, 22)], 3 * np.pi / 4, atol=1e-3)
    a = np.fliplr(d).copy()
    np.testing.assert_allclose(edge_orientation(a)[np.arange(8, 22), 29 - np.arange(8, 22)], np.pi / 4, atol=1e-3)


def test_edge_nms_keeps_the_ridge():
    from jaxrobot.perception.proposals import edge_nms
    e = np.tile(np.array([0, 0.2, 0.6, 1.0, 0.6, 0.2, 0], np.float32), (5, 1))  # a vertical ridge at column 3
    out = edge_nms(e, np.zeros_like(e))  # normal along x
    np.testing.assert_array_equal(out[:, 3], 1.0)
    assert (out[:, [1, 2, 4, 5]] == 0).all()


def test_edgeboxes_find_a_bright_rectangle():
    """opencv-contrib's EdgeBoxes on our maps: a 24 x 18 px bright rectangle on a dark 64 x 48 image
    is found by the best box (IoU >= 0.7), scores fall with rank, every box has at least the scaled
    minimum area 1000 * 64 * 48 / (640 * 480) = 10 px, and a blank image gives no box."""
    from jaxrobot.perception.proposals import edgeboxes
    img = np.full((48, 64, 3), 40, np.uint8)
    img[12:30, 20:44] = 200
    b, s, v = edgeboxes(img, k=100)
    assert b.shape == (100, 4) and s.shape == (100,) and v.shape == (100,) and v.sum() >= 10
    iou = np.asarray(box_iou_matrix(b[v][:1], np.array([[20, 12, 44, 30]])))[0, 0]
    assert iou >= 0.7, (b[:3], iou)
    assert np.all(np.diff(s[v]) <= 1e-6) and np.all(s[v] >= 0.01)
    area = (b[v, 2] - b[v, 0]) * (b[v, 3] - b[v, 1])
    assert area.min() >= 10
    assert not edgeboxes(np.full((48, 64, 3), 90, np.uint8))[2].any()
    with pytest.raises(ValueError, match="rgb"):
        edgeboxes(img[..., 0])
