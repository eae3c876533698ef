"""Object box proposals scored by saliency (RL-IAC, Craye, Filliat, Goudou, IROS 2016, Sec. II-B, Fig. 3).

Boxes here are (..., 4) [x0, y0, x1, y1] in pixels, half-open (columns x0 .. x1 - 1, rows
y0 .. y1 - 1), area (x1 - x0) (y1 - y0); SegBoxes of `segment_depth` ([r0, c0, r1, c1]) convert with
`segboxes_xyxy`.

* **SCscore** (Eq. 1): SCscore(B) = 1 / (w_B h_B) * sum_{(i, j) in B} S(i, j), the mean saliency
  inside the box -- "the ratio of salient pixels in the box" for a binary map. The paper writes only
  the inside term; we implement exactly that (no surround term). (The authors' Matlab,
  `get_saliency_score.m`, adds ten times the mean over the central third of the box and divides by
  11; that variant is not the paper's equation and is not used.) Integral images make it O(1) per box.
* **EdgeBoxes** (Zitnick & Dollar 2014), the real algorithm of opencv-contrib
  (`cv2.ximgproc.createEdgeBoxes`), run on our own maps instead of a trained structured-edge
  model (`edgeboxes`): the Sobel edge magnitude of `edge_map`, thinned by non-maximum suppression
  across the edge (`edge_nms`), and the orientation map of Dollar's `edgesNms` convention
  (`edge_orientation`: O = atan(O_yy sign(-O_xy) / (O_xx + 1e-5)) mod pi from the second
  derivatives of the smoothed edge map). EdgeBoxes' defaults (alpha 0.65, beta 0.75, min score 0.01)
  and the paper's 100 boxes; the minimum box area (1000 px at 640 x 480 by default) is scaled to
  the image. Its scores are EdgeBoxes' h_b^in, the scale of the paper's SCscore x h_b^in >= 0.01.
  Host (numpy / OpenCV), once per frame.
* **Edge proposals**, an offline substitute for EdgeBoxes in JAX: a static set of sliding boxes at several
  scales and aspect ratios (`candidate_boxes`), each scored from a Sobel edge-magnitude map
  (`edge_map`, luminance in [0, 1], magnitude / (4 sqrt 2) so it lies in [0, 1], weaker than
  `min_edge` zeroed) with an EdgeBoxes-like objectness (`edge_scores`):

      h(B) = max(0, E(B) - E(B_in) - E(ring(B))) / (2 (w_B + h_B))^kappa,

  E(.) the sum of edge magnitudes, B_in the central box of half the width and height (EdgeBoxes'
  h_b^in removes it too: edges deep inside do not delimit an object), ring(B) the band `ring` pixels
  wide just outside B (edges there belong to contours that straddle the boundary, which EdgeBoxes
  penalises), kappa = 1.5 as in EdgeBoxes. The top boxes after greedy non-maximum suppression
  (IoU 0.75, EdgeBoxes' default beta) are the proposals, all in JAX.
* `rank_proposals`: SegBoxes kept when SCscore >= 0.2, ranked first by SCscore, then edge proposals
  kept when SCscore x h >= 0.01, ranked by that product (the paper's thresholds and ordering).
* `detection_rate`: the fraction of ground-truth boxes matched at IoU >= 0.7 by one of the first n
  proposals, for n = 1 .. P (the curve of Fig. 3).
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["sc_score", "segboxes_xyxy", "edge_map", "candidate_boxes", "edge_scores", "top_proposals",
           "edge_proposals", "edge_orientation", "edge_nms", "edgeboxes", "rank_proposals", "gt_boxes",
           "box_iou_matrix", "detection_rate"]

SEG_THRESHOLD = 0.2  # SCscore threshold for SegBoxes (paper)
EDGE_THRESHOLD = 0.01  # SCscore x edge score threshold for the other proposals (paper)


def _integral(x):
    """(..., H + 1, W + 1) float32 integral image with a zero first row / column."""
    x = jnp.asarray(x, jnp.float32)
    ii = jnp.cumsum(jnp.cumsum(x, -2), -1)
    return jnp.pad(ii, [(0, 0)] * (x.ndim - 2) + [(1, 0), (1, 0)])


def _clip_boxes(boxes, h: int, w: int):
    b = jnp.round(jnp.asarray(boxes, jnp.float32)).astype(jnp.int32)
    x0, x1 = jnp.clip(b[..., 0], 0, w), jnp.clip(b[..., 2], 0, w)
    y0, y1 = jnp.clip(b[..., 1], 0, h), jnp.clip(b[..., 3], 0, h)
    return x0, y0, jnp.maximum(x1, x0), jnp.maximum(y1, y0)


def _box_sum(ii, x0, y0, x1, y1):
    """Sums over boxes of the image behind integral image ii (H + 1, W + 1); coordinates (K,)."""
    return ii[y1, x1] - ii[y0, x1] - ii[y1, x0] + ii[y0, x0]


def _check_map(m, name, fn):
    m = jnp.asarray(m)
    if m.ndim != 2:
        raise ValueError(f"{fn}: {name} must be (H, W), got shape {m.shape} (vmap for batches)")
    return m


def _check_boxes(boxes, fn, name="boxes"):
    boxes = jnp.asarray(boxes)
    if boxes.ndim != 2 or boxes.shape[-1] != 4:
        raise ValueError(f"{fn}: {name} must be (K, 4) [x0, y0, x1, y1], got shape {boxes.shape}")
    return boxes


def sc_score(saliency, boxes, valid=None) -> jax.Array:
    """Saliency consistency score of Eq. 1: the mean saliency inside each box.

    saliency: (H, W) float map (in [0, 1] for the paper's thresholds). boxes: (K, 4) [x0, y0, x1, y1]
    pixels, half-open (rounded to integers, clipped to the image). valid: (K,) bool or None.
    Returns (K,) float32 = sum of S over the clipped box / its clipped area; 0 for invalid or empty
    boxes. O(1) per box (integral image). Unbatched: vmap over frames.
    """
    s = _check_map(saliency, "saliency", "sc_score")
    boxes = _check_boxes(boxes, "sc_score")
    h, w = s.shape
    x0, y0, x1, y1 = _clip_boxes(boxes, h, w)
    area = ((x1 - x0) * (y1 - y0)).astype(jnp.float32)
    tot = _box_sum(_integral(s), x0, y0, x1, y1)
    ok = area > 0
    if valid is not None:
        ok = ok & jnp.asarray(valid, bool)
    return jnp.where(ok, tot / jnp.where(ok, area, 1.0), 0.0)


def segboxes_xyxy(boxes) -> jax.Array:
    """SegBoxes (..., K, 4) [r0, c0, r1, c1] (as `segment_depth` gives them) -> [x0, y0, x1, y1]."""
    boxes = jnp.asarray(boxes)
    if boxes.shape[-1:] != (4,):
        raise ValueError(f"segboxes_xyxy: boxes must be (..., 4), got shape {boxes.shape}")
    return boxes[..., jnp.array([1, 0, 3, 2])]


def edge_map(rgb, min_edge: float = 0.05) -> jax.Array:
    """Sobel edge magnitude of an RGB image: rgb (..., H, W, 3) uint8 -> (..., H, W) float32 in [0, 1].

    Luminance Y = 0.299 R + 0.587 G + 0.114 B in [0, 1]; 3 x 3 Sobel derivatives with replicated
    borders (as cv2.Sobel with BORDER_REPLICATE); magnitude hypot(gx, gy) / (4 sqrt 2); values below
    `min_edge` set to 0 (texture-free surfaces give no edges).
    """
    rgb = jnp.asarray(rgb)
    if rgb.ndim < 3 or rgb.shape[-1] != 3:
        raise ValueError(f"edge_map: image must be (..., H, W, 3), got shape {rgb.shape}")
    x = rgb.astype(jnp.float32) / (255.0 if rgb.dtype == jnp.uint8 else 1.0)
    y = x @ jnp.array([0.299, 0.587, 0.114], jnp.float32)
    nd = y.ndim
    p = jnp.pad(y, [(0, 0)] * (nd - 2) + [(1, 1), (1, 1)], mode="edge")
    hh, ww = y.shape[-2:]
    sl = lambda dr, dc: p[..., 1 + dr:1 + dr + hh, 1 + dc:1 + dc + ww]  # noqa: E731
    gx = (sl(-1, 1) + 2 * sl(0, 1) + sl(1, 1)) - (sl(-1, -1) + 2 * sl(0, -1) + sl(1, -1))
    gy = (sl(1, -1) + 2 * sl(1, 0) + sl(1, 1)) - (sl(-1, -1) + 2 * sl(-1, 0) + sl(-1, 1))
    m = jnp.hypot(gx, gy) / (4.0 * math.sqrt(2.0))
    return jnp.where(m >= min_edge, m, 0.0)


def candidate_boxes(height: int, width: int, scales=(0.12, 0.18, 0.25, 0.35, 0.5, 0.7, 1.0),
                    aspects=(0.5, 1.0, 2.0), step: float = 0.25, min_size: int = 3) -> np.ndarray:
    """Static sliding-window boxes (numpy, at trace time): (N, 4) int32 [x0, y0, x1, y1] pixels.

    For each scale s (a fraction of min(H, W)) and aspect ratio a = w / h: w = round(s m sqrt a),
    h = round(s m / sqrt a) (m = min(H, W)), boxes that fit the image and are >= min_size pixels on
    both sides, placed every max(1, round(step * min(w, h))) pixels (and flush with the far edges).
    Duplicates removed.
    """
    height, width = int(height), int(width)
    if height < 1 or width < 1:
        raise ValueError(f"candidate_boxes: image size must be positive, got {height} x {width}")
    if not 0 < step <= 1:
        raise ValueError(f"candidate_boxes: step must be in (0, 1], got {step}")
    m = min(height, width)
    out = []
    for s in scales:
        for a in aspects:
            bw, bh = int(round(s * m * math.sqrt(a))), int(round(s * m / math.sqrt(a)))
            if bw < min_size or bh < min_size or bw > width or bh > height:
                continue
            st = max(1, int(round(step * min(bw, bh))))
            xs = sorted(set(list(range(0, width - bw + 1, st)) + [width - bw]))
            ys = sorted(set(list(range(0, height - bh + 1, st)) + [height - bh]))
            for y0 in ys:
                for x0 in xs:
                    out.append((x0, y0, x0 + bw, y0 + bh))
    if not out:
        raise ValueError(f"candidate_boxes: no box fits a {height} x {width} image with these scales")
    return np.unique(np.array(out, np.int32), axis=0)


def edge_scores(edges, boxes, kappa: float = 1.5, ring: int = 2) -> jax.Array:
    """EdgeBoxes-like objectness of each box (module docstring): (K,) float32 >= 0.

    edges: (H, W) edge magnitudes (`edge_map`). boxes: (K, 4) [x0, y0, x1, y1] pixels (clipped).
    h = max(0, E(B) - E(B_in) - E(ring)) / (2 (w + h))^kappa with B_in = [x0 + w/4, y0 + h/4,
    x1 - w/4, y1 - h/4] (integer division) and ring the band `ring` px wide around B (clipped to
    the image). O(1) per box.
    """
    e = _check_map(edges, "edges", "edge_scores")
    boxes = _check_boxes(boxes, "edge_scores")
    hh, ww = e.shape
    ii = _integral(e)
    x0, y0, x1, y1 = _clip_boxes(boxes, hh, ww)
    bw, bh = x1 - x0, y1 - y0
    e_in = _box_sum(ii, x0, y0, x1, y1)
    cx0, cy0 = x0 + bw // 4, y0 + bh // 4
    cx1, cy1 = x1 - bw // 4, y1 - bh // 4
    e_c = _box_sum(ii, cx0, cy0, jnp.maximum(cx1, cx0), jnp.maximum(cy1, cy0))
    r = int(ring)
    ox0, oy0 = jnp.clip(x0 - r, 0, ww), jnp.clip(y0 - r, 0, hh)
    ox1, oy1 = jnp.clip(x1 + r, 0, ww), jnp.clip(y1 + r, 0, hh)
    e_ring = _box_sum(ii, ox0, oy0, ox1, oy1) - e_in
    per = (2.0 * (bw + bh)).astype(jnp.float32)
    sc = jnp.maximum(e_in - e_c - e_ring, 0.0) / jnp.maximum(per, 1.0) ** kappa
    return jnp.where((bw > 0) & (bh > 0), sc, 0.0)


def box_iou_matrix(a, b) -> jax.Array:
    """IoU of every pair: a (..., P, 4), b (..., G, 4) [x0, y0, x1, y1] -> (..., P, G) float32
    (0 where the union is empty)."""
    a = jnp.asarray(a, jnp.float32)[..., :, None, :]
    b = jnp.asarray(b, jnp.float32)[..., None, :, :]
    iw = jnp.maximum(jnp.minimum(a[..., 2], b[..., 2]) - jnp.maximum(a[..., 0], b[..., 0]), 0.0)
    ih = jnp.maximum(jnp.minimum(a[..., 3], b[..., 3]) - jnp.maximum(a[..., 1], b[..., 1]), 0.0)
    inter = iw * ih
    area = lambda x: jnp.maximum(x[..., 2] - x[..., 0], 0) * jnp.maximum(x[..., 3] - x[..., 1], 0)  # noqa: E731
    union = area(a) + area(b) - inter
    return jnp.where(union > 0, inter / jnp.where(union > 0, union, 1.0), 0.0)


def top_proposals(boxes, scores, valid=None, k: int = 100, nms_iou: float | None = 0.75):
    """The k best boxes, best first, optionally with greedy non-maximum suppression.

    boxes (N, 4), scores (N,), valid (N,) bool or None. nms_iou: a box whose IoU with an already
    chosen box exceeds it is suppressed (None: plain top-k). Returns (boxes (k, 4) as given dtype,
    scores (k,) float32, valid (k,) bool); slots beyond the available boxes are invalid (score
    -inf, box 0). Unbatched: vmap over frames.
    """
    boxes = _check_boxes(boxes, "top_proposals")
    n = boxes.shape[0]
    k = int(k)
    if k < 1:
        raise ValueError(f"top_proposals: k must be >= 1, got {k}")
    s = jnp.asarray(scores, jnp.float32)
    ok = jnp.isfinite(s) if valid is None else jnp.asarray(valid, bool) & jnp.isfinite(s)
    s = jnp.where(ok, s, -jnp.inf)
    if nms_iou is None:
        kk = min(k, n)
        top, idx = jax.lax.top_k(s, kk)
        v = jnp.isfinite(top)
        out_b = jnp.where(v[:, None], boxes[idx], 0)
        pad = k - kk
        return (jnp.pad(out_b, ((0, pad), (0, 0))), jnp.pad(jnp.where(v, top, -jnp.inf), (0, pad),
                                                             constant_values=-jnp.inf), jnp.pad(v, (0, pad)))
    fb = boxes.astype(jnp.float32)

    def body(i, c):
        alive, ob, os_, ov = c
        cur = jnp.where(alive, s, -jnp.inf)
        j = jnp.argmax(cur)
        good = jnp.isfinite(cur[j])
        iou = box_iou_matrix(fb[j][None], fb)[0]
        alive = alive & ~(good & (iou > nms_iou))
        alive = alive.at[j].set(False)
        ob = ob.at[i].set(jnp.where(good, boxes[j], 0))
        os_ = os_.at[i].set(jnp.where(good, cur[j], -jnp.inf))
        ov = ov.at[i].set(good)
        return alive, ob, os_, ov

    init = (ok, jnp.zeros((k, 4), boxes.dtype), jnp.full((k,), -jnp.inf, jnp.float32), jnp.zeros((k,), bool))
    _, ob, os_, ov = jax.lax.fori_loop(0, k, body, init)
    return ob, os_, ov


def edge_proposals(rgb, k: int = 100, nms_iou: float = 0.75, boxes=None, kappa: float = 1.5, ring: int = 2,
                   min_edge: float = 0.05):
    """The EdgeBoxes substitute: top-k sliding boxes by edge objectness after NMS.

    rgb: (H, W, 3) uint8. boxes: optional static candidates (N, 4) (default `candidate_boxes(H, W)`).
    Returns (boxes (k, 4) int32 [x0, y0, x1, y1] pixels, edge scores h (k,) float32, valid (k,)).
    Unbatched: vmap over frames.
    """
    rgb = jnp.asarray(rgb)
    if rgb.ndim != 3:
        raise ValueError(f"edge_proposals: rgb must be (H, W, 3), got shape {rgb.shape} (vmap for batches)")
    h, w = rgb.shape[:2]
    cand = jnp.asarray(candidate_boxes(h, w) if boxes is None else boxes, jnp.int32)
    e = edge_map(rgb, min_edge)
    sc = edge_scores(e, cand, kappa, ring)
    return top_proposals(cand, sc, sc > 0, k, nms_iou)


def edge_orientation(edges, radius: int = 4) -> np.ndarray:
    """Orientation map of an edge map, Dollar's convention (structured edges' `edgesNms`): edges
    (H, W) float -> (H, W) float32 in [0, pi): O = atan(O_yy sign(-O_xy) / (O_xx + 1e-5)) mod pi,
    sign(0) = +1 here, O_.. the second derivatives (3 x 3 Sobel, replicated borders) of the edge map smoothed by a
    triangle filter of `radius` pixels. A vertical edge (intensity step along x) gives 0, a
    horizontal one pi / 2. Host (numpy / OpenCV)."""
    import cv2

    e = np.asarray(edges, np.float32)
    if e.ndim != 2:
        raise ValueError(f"edge_orientation: edges must be (H, W), got shape {e.shape}")
    r = int(radius)
    tri = np.concatenate([np.arange(1, r + 2), np.arange(r, 0, -1)]).astype(np.float32)
    tri /= tri.sum()
    sm = cv2.sepFilter2D(e, cv2.CV_32F, tri, tri, borderType=cv2.BORDER_REFLECT)
    sob = lambda a, dx, dy: cv2.Sobel(a, cv2.CV_32F, dx, dy, ksize=3, borderType=cv2.BORDER_REPLICATE)  # noqa: E731
    ox, oy = sob(sm, 1, 0), sob(sm, 0, 1)
    oxx, oxy, oyy = sob(ox, 1, 0), sob(ox, 0, 1), sob(oy, 0, 1)
    o = np.arctan(oyy * np.where(oxy > 0, -1.0, 1.0) / (oxx + 1e-5))  # sign(-O_xy), +1 at O_xy = 0
    return np.mod(o, np.pi).astype(np.float32)


def edge_nms(edges, orient) -> np.ndarray:
    """Non-maximum suppression of an edge map across the edge: a pixel is kept when it is >= both
    neighbours at +-(cos O, sin O) (rounded to the 8-neighbourhood; O from `edge_orientation`),
    else set to 0. edges, orient (H, W) -> (H, W) float32. Host (numpy)."""
    e = np.asarray(edges, np.float32)
    o = np.asarray(orient, np.float32)
    if e.shape != o.shape or e.ndim != 2:
        raise ValueError(f"edge_nms: edges and orient must be (H, W) of one shape, got {e.shape}, {o.shape}")
    h, w = e.shape
    dx = np.rint(np.cos(o)).astype(int)
    dy = np.rint(np.sin(o)).astype(int)
    rr, cc = np.mgrid[0:h, 0:w]
    pad = np.pad(e, 1, mode="edge")
    n1 = pad[rr + 1 + dy, cc + 1 + dx]
    n2 = pad[rr + 1 - dy, cc + 1 - dx]
    return np.where((e >= n1) & (e >= n2), e, 0.0).astype(np.float32)


def edgeboxes(rgb, k: int = 100, alpha: float = 0.65, beta: float = 0.75, min_score: float = 0.01,
              min_box_area: float | None = None, min_edge: float = 0.05):
    """EdgeBoxes (opencv-contrib's `cv2.ximgproc.createEdgeBoxes`) on our edge and orientation maps.

    rgb: (H, W, 3) uint8. Edges: `edge_map(rgb, min_edge)` thinned by `edge_nms`; orientation:
    `edge_orientation`. k: boxes kept (the paper's 100); alpha, beta, min_score: EdgeBoxes' step,
    NMS and score thresholds (its defaults); min_box_area: pixels (default 1000 x H W / (640 x 480),
    EdgeBoxes' default scaled to the image). Returns numpy (boxes (k, 4) int32 [x0, y0, x1, y1]
    pixels half-open, best first; scores (k,) float32 h_b^in; valid (k,) bool). Host: loop over
    frames.
    """
    import cv2

    img = np.asarray(rgb)
    if img.ndim != 3 or img.shape[-1] != 3:
        raise ValueError(f"edgeboxes: rgb must be (H, W, 3), got shape {img.shape} (loop for batches)")
    if int(k) < 1:
        raise ValueError(f"edgeboxes: k must be >= 1, got {k}")
    h, w = img.shape[:2]
    area = 1000.0 * h * w / (640 * 480) if min_box_area is None else float(min_box_area)
    e = np.asarray(edge_map(jnp.asarray(img), min_edge), np.float32)
    o = edge_orientation(e)
    e = edge_nms(e, o)
    eb = cv2.ximgproc.createEdgeBoxes(alpha=float(alpha), beta=float(beta), minScore=float(min_score),
                                      maxBoxes=int(k), minBoxArea=area)
    res = eb.getBoundingBoxes(e, o)
    raw_b, raw_s = (res if isinstance(res, tuple) else (res, None))
    bx = np.asarray(raw_b, np.int64).reshape(-1, 4)
    sc = np.ones(len(bx), np.float32) if raw_s is None else np.asarray(raw_s, np.float32).reshape(-1)
    keep = np.isfinite(sc) & (sc >= min_score) & (bx[:, 2] > 0) & (bx[:, 3] > 0) & (bx[:, 2] * bx[:, 3] >= area)
    bx, sc = bx[keep][:k], sc[keep][:k]  # (degenerate boxes of the image corner come with score inf)
    out_b = np.zeros((k, 4), np.int32)
    out_s = np.zeros((k,), np.float32)
    out_v = np.zeros((k,), bool)
    n = len(bx)
    out_b[:n] = np.stack([bx[:, 0], bx[:, 1], bx[:, 0] + bx[:, 2], bx[:, 1] + bx[:, 3]], -1)
    out_s[:n] = sc
    out_v[:n] = True
    return out_b, out_s, out_v


def rank_proposals(saliency, seg_boxes, seg_valid, edge_boxes, edge_score, edge_valid, k: int = 100,
                   seg_threshold: float = SEG_THRESHOLD, edge_threshold: float = EDGE_THRESHOLD):
    """Combine SegBoxes and edge proposals with the SCscore as the paper does (Sec. II-B, IV-A).

    saliency (H, W); seg_boxes (S, 4) [x0, y0, x1, y1] (`segboxes_xyxy` of the SegBoxes), seg_valid
    (S,); edge_boxes (E, 4), edge_score (E,) objectness h, edge_valid (E,). SegBoxes with SCscore >=
    seg_threshold come first (by SCscore), then edge boxes with SCscore x h >= edge_threshold (by
    that product). Pass all-False valid flags to drop a source. Returns (boxes (k, 4) int32, score
    (k,) float32 (SCscore for SegBoxes, SCscore x h for edge boxes), valid (k,) bool, from_seg (k,)
    bool). Unbatched: vmap over frames.
    """
    seg_boxes = _check_boxes(seg_boxes, "rank_proposals", "seg_boxes")
    edge_boxes = _check_boxes(edge_boxes, "rank_proposals", "edge_boxes")
    sc_s = sc_score(saliency, seg_boxes, seg_valid)
    sc_e = sc_score(saliency, edge_boxes, edge_valid) * jnp.asarray(edge_score, jnp.float32)
    ok_s = jnp.asarray(seg_valid, bool) & (sc_s >= seg_threshold)
    ok_e = jnp.asarray(edge_valid, bool) & (sc_e >= edge_threshold)
    boxes = jnp.concatenate([seg_boxes.astype(jnp.int32), edge_boxes.astype(jnp.int32)])
    score = jnp.concatenate([sc_s, sc_e])
    key = jnp.concatenate([jnp.where(ok_s, 1e6 + sc_s, -jnp.inf), jnp.where(ok_e, sc_e, -jnp.inf)])
    src = jnp.concatenate([jnp.ones_like(ok_s), jnp.zeros_like(ok_e)])
    kk = min(int(k), key.shape[0])
    top, idx = jax.lax.top_k(key, kk)
    v = jnp.isfinite(top)
    pad = int(k) - kk
    ob = jnp.pad(jnp.where(v[:, None], boxes[idx], 0), ((0, pad), (0, 0)))
    return (ob, jnp.pad(jnp.where(v, score[idx], 0.0), (0, pad)), jnp.pad(v, (0, pad)),
            jnp.pad(v & src[idx], (0, pad)))


def gt_boxes(label, num_objects: int, min_pixels: int = 1):
    """Ground-truth boxes of the objects seen in a renderer label image.

    label: (H, W) int (2 + k for object k). num_objects: M (static). Returns (boxes (M, 4) int32
    [x0, y0, x1, y1] pixels, half-open; valid (M,) bool: object k covers >= min_pixels pixels).
    Unbatched: vmap over frames.
    """
    lab = _check_map(label, "label", "gt_boxes").astype(jnp.int32)
    m = int(num_objects)
    h, w = lab.shape
    k = jnp.where(lab >= 2, lab - 2, m).reshape(-1)  # m = no object (dropped segment)
    rr, cc = jnp.meshgrid(jnp.arange(h, dtype=jnp.int32), jnp.arange(w, dtype=jnp.int32), indexing="ij")
    rr, cc = rr.reshape(-1), cc.reshape(-1)
    ns = m + 1
    x0 = jax.ops.segment_min(cc, k, ns)[:m]
    y0 = jax.ops.segment_min(rr, k, ns)[:m]
    x1 = jax.ops.segment_max(cc, k, ns)[:m] + 1
    y1 = jax.ops.segment_max(rr, k, ns)[:m] + 1
    cnt = jax.ops.segment_sum(jnp.ones_like(k), k, ns)[:m]
    valid = cnt >= max(int(min_pixels), 1)
    b = jnp.stack([x0, y0, x1, y1], -1)
    return jnp.where(valid[:, None], b, 0).astype(jnp.int32), valid


def detection_rate(proposals, valid, gt, gt_valid, iou: float = 0.7) -> jax.Array:
    """Detection rate against the number of proposals (Fig. 3), pooled over leading dims (frames).

    proposals (..., P, 4) ranked best first, valid (..., P); gt (..., G, 4), gt_valid (..., G).
    A ground-truth box is detected by the first n proposals when one of them (valid) has IoU >= iou
    with it. Returns (P,) float32: entry n - 1 = detected ground-truth boxes / all valid ones over
    every frame; NaN when there is no ground truth at all.
    """
    p = jnp.asarray(proposals)
    g = jnp.asarray(gt)
    if p.shape[-1:] != (4,) or g.shape[-1:] != (4,) or p.shape[:-2] != g.shape[:-2]:
        raise ValueError(f"detection_rate: proposals (..., P, 4) and gt (..., G, 4) with equal leading dims, "
                         f"got {p.shape} and {g.shape}")
    n_p = p.shape[-2]
    hit = (box_iou_matrix(p, g) >= iou) & jnp.asarray(valid, bool)[..., :, None]  # (..., P, G)
    first = jnp.where(jnp.any(hit, -2), jnp.argmax(hit, -2), n_p)  # (..., G): first detecting rank
    gv = jnp.asarray(gt_valid, bool)
    n = jnp.arange(1, n_p + 1)
    det = jnp.sum((first[..., None] < n) & gv[..., None], axis=tuple(range(first.ndim)))
    tot = jnp.sum(gv)
    return jnp.where(tot > 0, det / jnp.maximum(tot, 1), jnp.nan).astype(jnp.float32)
