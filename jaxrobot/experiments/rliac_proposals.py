"""Fig. 3 of RL-IAC (Craye et al. 2016, Sec. II-B and IV-A) inside `jaxrobot experiment rliac`:
detection rate against the number of box proposals, at IoU 0.7, against ground-truth object boxes.

What the paper does (Sec. IV-A): a saliency model "learned from the entire training sequences" is
evaluated on the test frames. For each frame: the 100 best EdgeBoxes with their edge score h, each
re-ranked by SCscore x h (Eq. 1) and kept when SCscore x h >= 0.01; the SegBoxes kept when SCscore
>= 0.2, ranked before the EdgeBoxes. Curves: EdgeBoxes alone, EdgeBoxes+SCscore, EB+BMS SCscore (a
bottom-up saliency in place of the learnt one), SegBoxes+SCscore, EB+SegBoxes+SCscore.

Here (the experiment's analogue): the test frames are the experiment's evaluation frames (fixed
frames of the office world from every area, not used for learning); the learnt saliency is that
of the *final* learners of the exploration runs (the model at the end of learning; the main
curves use the RL-IAC runs, pooled over runs; every strategy's final learners give a
EB+SegBoxes+SCscore curve too); EdgeBoxes is opencv-contrib's EdgeBoxes on our own edge and
orientation maps (`jaxrobot.perception.proposals.edgeboxes`, top 100, scores h_b^in, so the
paper's SCscore x h_b^in >= 0.01 applies as written; `edge_method="substitute"`: the JAX sliding-box
substitute `edge_proposals`, whose scores are on another scale); the bottom-up saliency is the
spectral residual of `jaxrobot.perception.saliency` (the BMS slot); ground truth: one box per
object of interest (objects and furniture of 10-150 cm, or the objects alone, as the experiment's
`ground_truth`) seen in the frame (>= `min_gt_px` pixels). Reference curves beside the paper's: all SegBoxes
without the SCscore filter, EdgeBoxes re-ranked by SCscore x h without a threshold, and the
ground-truth object mask as the saliency (the ceiling of SCscore filtering).

`method_proposals` / `proposal_curves` are pure JAX functions of precomputed boxes and saliency
maps (tested on hand-made inputs); `run_proposals` is the host driver called by the experiment.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from ..curiosity import learner_predict
from ..perception.features import rgb_features
from ..perception.proposals import (EDGE_THRESHOLD, SEG_THRESHOLD, detection_rate, edgeboxes, edge_proposals,
                                    gt_boxes, rank_proposals)
from ..perception.saliency import saliency as sr_saliency

__all__ = ["METHODS", "method_proposals", "proposal_curves", "run_proposals", "plot_proposals"]

# name -> (saliency source, use SegBoxes, use edge boxes, filter) ; see method_proposals
METHODS = ("EdgeBoxes", "EdgeBoxes+SCscore", "EdgeBoxes+SCscore (no threshold)", "EB+SR SCscore",
           "SegBoxes (all)", "SegBoxes+SCscore", "EB+SegBoxes+SCscore")


def method_proposals(saliency, bottom_up, seg_boxes, seg_valid, edge_boxes, edge_score, edge_valid, k: int = 100,
                     seg_threshold: float = SEG_THRESHOLD, edge_threshold: float = EDGE_THRESHOLD) -> dict:
    """The ranked proposals of every method in `METHODS` for one frame.

    saliency (H, W) learnt saliency in [0, 1]; bottom_up (H, W) bottom-up saliency in [0, 1];
    seg_boxes (S, 4) SegBoxes as [x0, y0, x1, y1] pixels (half-open), seg_valid (S,) bool;
    edge_boxes (E, 4) [x0, y0, x1, y1] ranked best first by their edge score, edge_score (E,) the
    objectness h (>= 0), edge_valid (E,). Returns {method: (boxes (k, 4) int32, valid (k,) bool)},
    best first:

    * EdgeBoxes: the edge boxes in their given order (first k).
    * EdgeBoxes+SCscore: edge boxes with SCscore x h >= edge_threshold, by SCscore x h.
    * EdgeBoxes+SCscore (no threshold): the same with threshold 0 (a pure re-ranking).
    * EB+SR SCscore: as EdgeBoxes+SCscore with the bottom-up map as S.
    * SegBoxes (all): every valid SegBox, in the given order.
    * SegBoxes+SCscore: SegBoxes with SCscore >= seg_threshold, by SCscore.
    * EB+SegBoxes+SCscore: the SegBoxes+SCscore list, then the EdgeBoxes+SCscore list.
    Unbatched: vmap over frames (and saliency sources).
    """
    k = int(k)
    eb = jnp.asarray(edge_boxes, jnp.int32)
    ev = jnp.asarray(edge_valid, bool)
    sb = jnp.asarray(seg_boxes, jnp.int32)
    sv = jnp.asarray(seg_valid, bool)
    if eb.shape[0] < k:
        eb = jnp.pad(eb, ((0, k - eb.shape[0]), (0, 0)))
        ev = jnp.pad(ev, (0, k - ev.shape[0]))
    if sb.shape[0] < k:
        pad = k - sb.shape[0]
        sb_k, sv_k = jnp.pad(sb, ((0, pad), (0, 0))), jnp.pad(sv, (0, pad))
    else:
        sb_k, sv_k = sb, sv

    evf = jnp.asarray(edge_valid, bool)

    def rank(sal, use_seg, use_edge, thr):
        b, _, v, _ = rank_proposals(sal, sb, sv if use_seg else jnp.zeros_like(sv),
                                    jnp.asarray(edge_boxes, jnp.int32), edge_score,
                                    evf if use_edge else jnp.zeros_like(evf),
                                    k=k, seg_threshold=seg_threshold, edge_threshold=thr)
        return b, v

    # "all SegBoxes": valid ones first, in the given order
    order = jnp.argsort(~sv_k, stable=True)[:k]
    return {
        "EdgeBoxes": (eb[:k], ev[:k]),
        "EdgeBoxes+SCscore": rank(saliency, False, True, edge_threshold),
        "EdgeBoxes+SCscore (no threshold)": rank(saliency, False, True, 0.0),
        "EB+SR SCscore": rank(bottom_up, False, True, edge_threshold),
        "SegBoxes (all)": (sb_k[order], sv_k[order]),
        "SegBoxes+SCscore": rank(saliency, True, False, edge_threshold),
        "EB+SegBoxes+SCscore": rank(saliency, True, True, edge_threshold),
    }


def proposal_curves(saliency, bottom_up, seg_boxes, seg_valid, edge_boxes, edge_score, edge_valid, gt, gt_valid,
                    k: int = 100, iou: float = 0.7, seg_threshold: float = SEG_THRESHOLD,
                    edge_threshold: float = EDGE_THRESHOLD):
    """Detection rate vs number of proposals of every method, pooled over frames and saliency sources.

    saliency (L, N, H, W): L saliency sources (e.g. the final learners of L runs) on N frames;
    bottom_up (N, H, W); seg_boxes (N, S, 4) [x0, y0, x1, y1], seg_valid (N, S); edge_boxes (N, E, 4),
    edge_score (N, E), edge_valid (N, E); gt (N, G, 4) [x0, y0, x1, y1], gt_valid (N, G).
    Returns ({method: (k,) float32 detection rate, entry n - 1 with the first n proposals; every
    (source, frame) pair counts its ground-truth boxes once}, {method: mean number of valid
    proposals per frame}).
    """
    saliency = jnp.asarray(saliency, jnp.float32)
    if saliency.ndim != 4:
        raise ValueError(f"proposal_curves: saliency must be (L, N, H, W), got shape {saliency.shape}")
    n = saliency.shape[1]
    for name, a, nd in (("bottom_up", bottom_up, 3), ("seg_boxes", seg_boxes, 3), ("edge_boxes", edge_boxes, 3),
                        ("gt", gt, 3)):
        if jnp.ndim(a) != nd or jnp.shape(a)[0] != n:
            raise ValueError(f"proposal_curves: {name} must have {nd} dims with N = {n} frames first, got shape "
                             f"{jnp.shape(a)}")
    per_frame = jax.vmap(lambda s, b, sb, sv, eb, es, ev: method_proposals(
        s, b, sb, sv, eb, es, ev, k, seg_threshold, edge_threshold))
    props = jax.vmap(per_frame, in_axes=(0, None, None, None, None, None, None))(
        saliency, jnp.asarray(bottom_up, jnp.float32), seg_boxes, seg_valid, edge_boxes, edge_score, edge_valid)
    L = saliency.shape[0]
    g = jnp.broadcast_to(jnp.asarray(gt), (L,) + jnp.shape(gt))
    gv = jnp.broadcast_to(jnp.asarray(gt_valid, bool), (L,) + jnp.shape(gt_valid))
    curves = {m: detection_rate(b, v, g, gv, iou) for m, (b, v) in props.items()}
    counts = {m: jnp.mean(jnp.sum(v, -1).astype(jnp.float32)) for m, (b, v) in props.items()}
    return curves, counts


def run_proposals(lc, ev: dict, learners, strategies, num_objects: int, k: int = 100, iou: float = 0.7,
                  seg_threshold: float = SEG_THRESHOLD, edge_threshold: float = EDGE_THRESHOLD,
                  min_gt_px: int = 10, edge_method: str = "edgeboxes") -> dict:
    """Host driver: the Fig. 3 entry of results.json.

    ev: the experiment's evaluation set (rgb (N, H, W, 3) uint8, label (N, H, W), seg_boxes (N, S, 4)
    [x0, y0, x1, y1], seg_box_valid (N, S)); learners: the final `LearnerState`s stacked over
    (strategies x runs), strategy-major; strategies: their names. Returns a JSON-able dict: n
    (1..k), curves {method: list} for the RL-IAC learners (or the last strategy's if no RL-IAC),
    the oracle (ground-truth mask as saliency) and untrained-learner curves of EB+SegBoxes+SCscore,
    per-strategy EB+SegBoxes+SCscore curves, proposals per frame, frames and ground-truth box counts.
    """
    rgb = jnp.asarray(ev["rgb"])
    label = jnp.asarray(ev["label"])
    n, h, w = label.shape
    if edge_method == "edgeboxes":  # opencv-contrib's EdgeBoxes on our edge / orientation maps (host)
        eb, es, evv = (jnp.asarray(np.stack(a)) for a in zip(*[edgeboxes(np.asarray(x), k=k) for x in rgb]))
    elif edge_method == "substitute":
        eb, es, evv = jax.jit(jax.vmap(lambda x: edge_proposals(x, k=k)))(rgb)
    else:
        raise ValueError(f"run_proposals: edge_method must be 'edgeboxes' or 'substitute', got {edge_method!r}")
    sr = jax.jit(jax.vmap(lambda x: sr_saliency(x, width=w)))(rgb)
    if sr.shape[1:] != (h, w):  # the spectral residual works on a downsampled map: back to full size
        sr = jax.image.resize(sr, (n, h, w), "linear")
    gt, gtv = jax.jit(jax.vmap(lambda l: gt_boxes(l, num_objects, min_gt_px)))(label)
    feats = rgb_features(rgb, space=lc.space)
    sal = jax.jit(jax.vmap(lambda st, f: learner_predict(lc, st, f), in_axes=(0, None)))(learners, feats)  # (S runs, N, H, W)
    s = len(strategies)
    sal = sal.reshape((s, -1) + sal.shape[1:])
    main_s = strategies.index("RL-IAC") if "RL-IAC" in strategies else s - 1
    args = (jnp.asarray(ev["seg_boxes"]), jnp.asarray(ev["seg_box_valid"]), eb, es, evv, gt, gtv)
    # the frames' arrays are arguments, not closed-over constants (XLA would constant-fold them)
    jitted = jax.jit(functools.partial(proposal_curves, k=k, iou=iou, seg_threshold=seg_threshold,
                                       edge_threshold=edge_threshold))
    curves_fn = lambda sl: jitted(sl, sr, *args)  # noqa: E731
    main, counts = curves_fn(sal[main_s])
    oracle, _ = curves_fn((label >= 2).astype(jnp.float32)[None])
    untrained, _ = curves_fn(jnp.full((1, n, h, w), 0.5, jnp.float32))
    per = {name: np.asarray(curves_fn(sal[i])[0]["EB+SegBoxes+SCscore"]).tolist() for i, name in enumerate(strategies)}
    tolist = lambda d: {m: np.asarray(d[m]).tolist() for m in METHODS}  # noqa: E731  (METHODS order)
    return {"n": list(range(1, k + 1)), "iou": iou, "seg_threshold": seg_threshold, "edge_threshold": edge_threshold,
            "saliency": f"final learners of the {strategies[main_s]} runs", "edge_method": edge_method,
            "frames": int(n), "gt_boxes": int(np.sum(np.asarray(gtv))), "min_gt_px": int(min_gt_px),
            "curves": tolist(main), "proposals_per_frame": {m: float(counts[m]) for m in METHODS},
            "oracle": tolist(oracle), "untrained": tolist(untrained), "per_strategy": per}


def plot_proposals(path: str, res: dict):
    """DIR/proposals.png: (a) every method with the learnt saliency, (b) EB+SegBoxes+SCscore per
    saliency source (each strategy's final learners, untrained, ground-truth mask)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.asarray(res["n"])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    styles = {"EdgeBoxes": ("k", "-"), "EdgeBoxes+SCscore": ("tab:blue", "-"),
              "EdgeBoxes+SCscore (no threshold)": ("tab:blue", ":"), "EB+SR SCscore": ("tab:purple", "--"),
              "SegBoxes (all)": ("tab:olive", ":"), "SegBoxes+SCscore": ("tab:orange", "-"),
              "EB+SegBoxes+SCscore": ("tab:red", "-")}
    for m, y in res["curves"].items():
        c, ls = styles.get(m, ("gray", "-"))
        axes[0].plot(n, y, color=c, ls=ls, label=m)
    axes[0].set_title(f"saliency: {res['saliency']}", fontsize=9)
    colours = {"RND": "tab:blue", "IAC": "tab:orange", "RND+learn": "tab:green", "RL-IAC": "tab:red"}
    for name, y in res["per_strategy"].items():
        axes[1].plot(n, y, color=colours.get(name, "gray"), label=f"{name} (final learners)")
    axes[1].plot(n, res["untrained"]["EB+SegBoxes+SCscore"], color="gray", ls=":", label="untrained (0.5)")
    axes[1].plot(n, res["oracle"]["EB+SegBoxes+SCscore"], color="k", ls="--", label="ground-truth mask")
    axes[1].set_title("EB+SegBoxes+SCscore by saliency source", fontsize=9)
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("number of proposals")
        ax.set_ylim(0, 1)
        ax.legend(fontsize=7, loc="upper left")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"detection rate (IoU {res['iou']})")
    fig.suptitle(f"Fig. 3 analogue: {res['frames']} evaluation frames, {res['gt_boxes']} ground-truth boxes",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
