"""Fig. 3 of RL-IAC (`jaxrobot.experiments.rliac_proposals`): the detection-rate curves of every
proposal method on a hand-made frame whose curves are worked out by hand (SCscore of Eq. 1 as the
mean saliency in a box, SCscore x h for edge boxes, the paper's thresholds 0.2 / 0.01, SegBoxes
ranked first, IoU 0.7)."""
from __future__ import annotations

import jax
import numpy as np
import pytest

from jaxrobot.experiments.rliac_proposals import METHODS, proposal_curves

_proposal_curves = jax.jit(proposal_curves, static_argnames="k")  # one compile per input shape

H, W = 30, 40
G1 = [2, 2, 12, 12]  # [x0, y0, x1, y1]
G2 = [20, 10, 30, 20]


def frame():
    sal = np.zeros((H, W), np.float32)
    sal[2:12, 2:12] = 1.0  # object 1 fully salient
    sal[10:20, 20:30] = 0.5  # object 2 half
    bu = np.zeros((H, W), np.float32)
    bu[10:20, 20:30] = 1.0  # the bottom-up map sees object 2 only
    seg = np.array([G1, [30, 0, 40, 10], [0, 0, 0, 0]], np.int32)  # exact box of object 1, a background box
    seg_v = np.array([True, True, False])
    # edge boxes ranked by h: background, object 1 one row too tall (IoU 100/110), object 2 exact,
    # inside object 2 (IoU 64/100 < 0.7)
    edge = np.array([[0, 20, 10, 30], [2, 2, 12, 13], G2, [21, 11, 29, 19]], np.int32)
    h = np.array([0.5, 0.4, 0.3, 0.2], np.float32)
    gt = np.array([G1, G2, [0, 0, 0, 0]], np.int32)
    gt_v = np.array([True, True, False])
    return sal, bu, seg, seg_v, edge, h, gt, gt_v


def curves(sal_sources, **kw):
    sal, bu, seg, seg_v, edge, h, gt, gt_v = frame()
    c, n = _proposal_curves(np.asarray(sal_sources)[:, None], bu[None], seg[None], seg_v[None], edge[None], h[None],
                           np.ones((1, 4), bool), gt[None], gt_v[None], k=4, **kw)
    return {m: np.asarray(v) for m, v in c.items()}, {m: float(v) for m, v in n.items()}


def test_curves_by_hand():
    sal = frame()[0]
    c, n = curves([sal])
    assert set(c) == set(METHODS)
    # SCscore x h: e0 0 x 0.5 = 0 (dropped at 0.01), e1 (100/110) x 0.4 = 0.364, e2 0.5 x 0.3 = 0.15,
    # e3 0.5 x 0.2 = 0.1 -> order e1, e2, e3
    expect = {
        "EdgeBoxes": [0, .5, 1, 1],  # e0 misses, e1 finds G1, e2 finds G2
        "EdgeBoxes+SCscore": [.5, 1, 1, 1],
        "EdgeBoxes+SCscore (no threshold)": [.5, 1, 1, 1],  # e1, e2, e3, then e0 (score 0 kept)
        "EB+SR SCscore": [.5, .5, .5, .5],  # bottom-up: e2 (0.3), e3 (0.2); e1, e0 score 0
        "SegBoxes (all)": [.5, .5, .5, .5],  # G1's box + the background box
        "SegBoxes+SCscore": [.5, .5, .5, .5],  # background box SCscore 0 < 0.2 dropped
        "EB+SegBoxes+SCscore": [.5, .5, 1, 1],  # seg G1, then e1 (G1 again), e2 (G2), e3
    }
    for m, e in expect.items():
        np.testing.assert_allclose(c[m], e, atol=1e-6, err_msg=m)
    assert n["EdgeBoxes"] == 4 and n["EdgeBoxes+SCscore"] == 3 and n["EdgeBoxes+SCscore (no threshold)"] == 4
    assert n["SegBoxes (all)"] == 2 and n["SegBoxes+SCscore"] == 1 and n["EB+SegBoxes+SCscore"] == 4
    assert n["EB+SR SCscore"] == 2


@pytest.mark.slow
def test_thresholds_and_pooling_over_sources():
    sal = frame()[0]
    # edge threshold 0.2: only e1 (0.364) survives; SegBox threshold 1.01: none
    c, _ = curves([sal], edge_threshold=0.2, seg_threshold=1.01)
    np.testing.assert_allclose(c["EdgeBoxes+SCscore"], [.5] * 4)
    np.testing.assert_allclose(c["SegBoxes+SCscore"], [0] * 4)
    np.testing.assert_allclose(c["EB+SegBoxes+SCscore"], [.5] * 4)
    # two sources: the learnt map and an all-zero map (nothing passes); pooled over 2 x 2 gt boxes
    c, _ = curves([sal, np.zeros_like(sal)])
    np.testing.assert_allclose(c["EB+SegBoxes+SCscore"], [.25, .25, .5, .5])
    np.testing.assert_allclose(c["SegBoxes+SCscore"], [.25] * 4)
    np.testing.assert_allclose(c["EdgeBoxes"], [0, .5, 1, 1])  # saliency-free
    np.testing.assert_allclose(c["SegBoxes (all)"], [.5] * 4)


def test_shape_errors():
    sal, bu, seg, seg_v, edge, h, gt, gt_v = frame()
    with pytest.raises(ValueError, match="saliency"):
        proposal_curves(sal[None], bu[None], seg[None], seg_v[None], edge[None], h[None], np.ones((1, 4), bool),
                        gt[None], gt_v[None], k=4)
    with pytest.raises(ValueError, match="gt"):
        proposal_curves(sal[None, None], bu[None], seg[None], seg_v[None], edge[None], h[None],
                        np.ones((1, 4), bool), gt, gt_v[None], k=4)
