"""Error metrics of RL-IAC (Craye, Filliat, Goudou, IROS 2016, Eq. 2 and Sec. IV-B).

F1 = 2 tp / (2 tp + fp + fn) over the masked pixels (footnote 1 of the paper). When there is nothing
to find and nothing is predicted (tp = fp = fn = 0, e.g. a corridor frame without objects, or an
empty mask) F1 is defined as 1 (a perfect answer), so Err = 1 - F1 = 0.

* region error (intrinsic, Eq. 2): Err = 1 - F1 of the thresholded saliency against the depth
  segmentation, over the pixels labelled SALIENT (target) or NOT_SALIENT only;
* overall error (extrinsic, Sec. IV-B): 1 - F1 against the ground-truth object mask (renderer label
  >= 2) over all pixels where the renderer saw something (label >= 0), averaged over a fixed
  evaluation set of frames.
A pixel is predicted salient when its saliency is strictly above `threshold` (0.5), so an untrained
learner (0.5 everywhere) predicts nothing.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..perception.segmentation import NOT_SALIENT, SALIENT
from .learners import LearnerConfig, LearnerState, learner_predict
from ..perception.features import rgb_features

__all__ = ["f1", "frame_errors", "overall_error"]


def f1(pred, target, mask) -> jax.Array:
    """F1 score over the last axis: pred, target, mask (..., N) bool (broadcastable).

    F1 = 2 tp / (2 tp + fp + fn) counted over positions where mask holds; 1 where tp + fp + fn = 0.
    Returns (...) float32 in [0, 1].
    """
    pred, target, mask = (jnp.asarray(a, bool) for a in (pred, target, mask))
    pred, target, mask = jnp.broadcast_arrays(pred, target, mask)
    if pred.ndim < 1:
        raise ValueError("f1: inputs must have at least one axis (..., N)")
    tp = jnp.sum(pred & target & mask, -1).astype(jnp.float32)
    fp = jnp.sum(pred & ~target & mask, -1).astype(jnp.float32)
    fn = jnp.sum(~pred & target & mask, -1).astype(jnp.float32)
    den = 2 * tp + fp + fn
    return jnp.where(den > 0, 2 * tp / jnp.where(den > 0, den, 1.0), 1.0)


def frame_errors(cfg: LearnerConfig, state: LearnerState, rgb, seg_classes, label, threshold: float = 0.5,
                 feats=None):
    """(err_seg, err_gt) of one frame: 1 - F1 of the saliency map thresholded at `threshold`.

    rgb: (..., H, W, 3) uint8; seg_classes: (..., H, W) int32 classes of `segment_depth`; label:
    (..., H, W) int32 renderer labels (0 floor, 1 structure, 2 + k object k, -1 nothing).
    feats: optional precomputed (..., H, W, D) features (skips `rgb_features`; rgb may then be None).
    err_seg: against SALIENT over SALIENT | NOT_SALIENT pixels (Eq. 2, the region error);
    err_gt: against label >= 2 over label >= 0 pixels (per frame; its mean over an evaluation set is
    the overall error rate). Both (...) float32 in [0, 1]. Unbatched state (vmap over robots).
    """
    if feats is None:
        feats = rgb_features(jnp.asarray(rgb), space=cfg.space)
    sal = learner_predict(cfg, state, feats)
    seg_classes, label = jnp.asarray(seg_classes), jnp.asarray(label)
    if seg_classes.shape != sal.shape or label.shape != sal.shape:
        raise ValueError(f"frame_errors: seg_classes {seg_classes.shape} and label {label.shape} must match the "
                         f"image's (..., H, W) = {sal.shape}")
    lead = sal.shape[:-2]
    flat = lambda a: a.reshape(lead + (-1,))  # noqa: E731
    pred = flat(sal > threshold)
    err_seg = 1.0 - f1(pred, flat(seg_classes == SALIENT), flat((seg_classes == SALIENT) | (seg_classes == NOT_SALIENT)))
    err_gt = 1.0 - f1(pred, flat(label >= 2), flat(label >= 0))
    return err_seg, err_gt


def overall_error(cfg: LearnerConfig, state: LearnerState, feats, label, threshold: float = 0.5,
                  target=None) -> jax.Array:
    """The overall error rate of Sec. IV-B: mean over an evaluation set of 1 - F1 against the
    ground-truth masks. feats: (N, H, W, D) features of the N evaluation frames (compute them
    once with `rgb_features`); label: (N, H, W) renderer labels (pixels with label >= 0 count);
    target: optional (N, H, W) bool ground truth (default: the objects, label >= 2). Returns a
    float32 scalar."""
    sal = learner_predict(cfg, state, jnp.asarray(feats))
    label = jnp.asarray(label)
    if label.shape != sal.shape or label.ndim != 3:
        raise ValueError(f"overall_error: label must be (N, H, W) matching feats, got {label.shape} vs {sal.shape}")
    tgt = label >= 2 if target is None else jnp.asarray(target, bool)
    if tgt.shape != label.shape:
        raise ValueError(f"overall_error: target must be (N, H, W) = {label.shape}, got {tgt.shape}")
    n = label.shape[0]
    err = 1.0 - f1((sal > threshold).reshape(n, -1), tgt.reshape(n, -1), (label >= 0).reshape(n, -1))
    return jnp.mean(err)
