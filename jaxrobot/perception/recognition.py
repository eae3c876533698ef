"""Recognition stand-in: the expensive classifier that runs at a viewpoint (Ziegler et al. 2010,
Sec. 2.1 "Classification"; there an SVM with a pyramid-matching kernel on SURF features).

The stand-in decides from what the camera sees. For every object m in the label image it measures
  n_m   pixels with label == object_ids[m]
  d_m   mean z-depth of those pixels (metres)
  a_m   viewing angle: off-axis angle between the optical axis and the ray through the pixels'
        column centroid, atan(|c_mean + 0.5 - W / 2| / f), f = (W / 2) / tan(hfov / 2) (radians)
and a recognition probability (0 when n_m < min_pixels)
  p_m = p_max * (1 - exp(-n_m / n_scale)) * sigmoid((d_half - d_m) / d_width) * cos(a_m) ** angle_power * v_m
(rising with pixel count, falling with distance and with the grazing angle). v_m is the
characteristic-view factor (Meger et al. IV-D: training images show objects from a few
characteristic views, "a shoe is normally photographed from the side"): object m has K
characteristic viewing directions c_mk (world radians; the bearing from the object to a camera that
sees that view), and with theta_m the bearing from the object to the camera,
  v_m = max_k exp(view_kappa * (cos(theta_m - c_mk) - 1))
(1 seen from a characteristic view, exp(-2 view_kappa) from the opposite direction); an object
without valid characteristic views, or a call without view geometry, has v_m = 1. A target class t is
truly recognised with probability P_t = 1 - prod_m (1 - [target_mask[t, m]] p_m). Distractors that
look like class t (similar colour, `similar_mask[t, m]`) make the classifier claim t with
  q_m = fp_rate * (1 - exp(-n_m / n_scale))   (n_m >= min_pixels, else 0)
  Q_t = 1 - (1 - fp_base) * prod_m (1 - [similar_mask[t, m]] q_m)
(fp_base: a view-independent false alarm rate per class and classification). Draws are
independent uniform numbers from `key` (deterministic given the key): true_t = u_t < P_t,
claim_t = v_t < Q_t, present_t = true_t | claim_t; a false positive is a claim without the truth.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple, TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

__all__ = ["RecognitionConfig", "Recognition", "classify", "object_stats", "recognition_probability",
           "view_factor", "characteristic_views", "class_probabilities"]


@struct.dataclass
class RecognitionConfig:
    """Parameters of the stand-in (a pytree: every field may be traced / vmapped for sweeps)."""
    if TYPE_CHECKING:  # flax's struct.dataclass adds `replace` at runtime
        def replace(self, **changes: Any) -> RecognitionConfig: ...

    hfov: float = math.radians(60.0)  # camera horizontal field of view, radians
    p_max: float = 0.95  # best-case recognition probability
    n_scale: float = 25.0  # pixels: pixel factor 1 - exp(-n / n_scale)
    min_pixels: float = 4.0  # fewer object pixels than this: never recognised (nor confused)
    d_half: float = 2.5  # metres: distance at which the distance factor is 0.5
    d_width: float = 0.4  # metres: width of the logistic distance fall-off
    angle_power: float = 2.0  # exponent of cos(viewing angle)
    fp_rate: float = 0.3  # per similar-colour distractor in clear view: probability of a false claim
    fp_base: float = 0.01  # per class and classification: view-independent false claim probability
    view_kappa: float = 2.0  # concentration of the characteristic-view factor (0: view-independent)


class Recognition(NamedTuple):
    """Result of one classification (T target classes)."""

    present: jax.Array  # (T,) bool: the classifier reports class t in view
    false_positive: jax.Array  # () bool: some report is not backed by the real object
    correct: jax.Array  # (T,) bool: class t reported and really recognised (true positive)
    false_classes: jax.Array  # (T,) bool: class t reported without the real object being recognised
    p_target: jax.Array  # (T,) float32 probability P_t of a true recognition
    p_false: jax.Array  # (T,) float32 probability Q_t of a false claim
    p_object: jax.Array  # (M,) float32 recognition probability p_m of each object
    q_object: jax.Array  # (M,) float32 false-claim probability q_m of each object (look-alikes only count)
    pixels: jax.Array  # (M,) float32 pixel count n_m of each object in the frame


def object_stats(label, depth, object_ids, hfov):
    """Per-object image statistics.

    label: (H, W) int32 label image (object k has label 2 + k); depth: (H, W) float32 z-depth metres;
    object_ids: (M,) int32 labels to measure; hfov: radians. Returns (n (M,) float32 pixel counts,
    d (M,) float32 mean depth in metres (0 without pixels), a (M,) float32 viewing angle in radians
    (off-axis angle of the column centroid; 0 without pixels))."""
    label = jnp.asarray(label)
    depth = jnp.asarray(depth, jnp.float32)
    if label.ndim != 2 or depth.shape != label.shape:
        raise ValueError(f"classify: label and depth must be one (H, W) shape, got {label.shape} and {depth.shape}")
    h, w = label.shape
    ids = jnp.asarray(object_ids, jnp.int32)
    hit = (label.reshape(-1)[None, :] == ids[:, None]).astype(jnp.float32)  # (M, H*W)
    n = hit.sum(-1)
    safe = jnp.maximum(n, 1.0)
    d = hit @ depth.reshape(-1) / safe
    cols = jnp.tile(jnp.arange(w, dtype=jnp.float32), h)
    cm = hit @ cols / safe
    f = (w / 2) / jnp.tan(jnp.asarray(hfov, jnp.float32) / 2)
    a = jnp.arctan(jnp.abs(cm + 0.5 - w / 2) / f)
    has = n > 0
    return n, jnp.where(has, d, 0.0), jnp.where(has, a, 0.0)


def view_factor(theta, view_dirs, view_valid, kappa) -> jax.Array:
    """Characteristic-view factor v_m (see the module docstring).

    theta: (M,) bearing from each object to the camera, radians; view_dirs: (M, K) characteristic
    viewing directions, radians; view_valid: (M, K) bool; kappa: concentration (>= 0). Returns (M,)
    float32 in (0, 1]: max over the valid k of exp(kappa (cos(theta - c_mk) - 1)), 1 without any."""
    theta = jnp.asarray(theta, jnp.float32)
    view_dirs = jnp.asarray(view_dirs, jnp.float32)
    view_valid = jnp.asarray(view_valid, bool)
    if view_dirs.ndim != 2 or view_dirs.shape[0] != theta.shape[0] or view_valid.shape != view_dirs.shape:
        raise ValueError(f"view_factor: view_dirs and view_valid must be ({theta.shape[0]}, K), got "
                         f"{view_dirs.shape} and {view_valid.shape}")
    if view_dirs.shape[1] == 0:
        return jnp.ones_like(theta)
    v = jnp.exp(kappa * (jnp.cos(theta[:, None] - view_dirs) - 1.0))
    best = jnp.max(jnp.where(view_valid, v, 0.0), axis=1)
    return jnp.where(jnp.any(view_valid, axis=1), best, 1.0).astype(jnp.float32)


def characteristic_views(rng, num_objects: int, views: int):
    """Host (numpy): characteristic viewing directions of `num_objects` objects, `views` each, spread
    evenly around a uniformly drawn orientation phi_m: c_mk = phi_m + 2 pi k / views (views = 2: the
    two sides of the object). rng: numpy Generator. Returns (num_objects, views) float32 radians in
    [0, 2 pi)."""
    if int(views) < 0 or int(num_objects) < 0:
        raise ValueError(f"characteristic_views: num_objects and views must be >= 0, got {num_objects}, {views}")
    phi = rng.uniform(0.0, 2.0 * math.pi, (int(num_objects), 1))
    k = 2.0 * math.pi * np.arange(int(views))[None, :] / max(int(views), 1)
    return np.mod(phi + k, 2.0 * math.pi).astype(np.float32)


def recognition_probability(n, d, a, cfg: RecognitionConfig, view=1.0):
    """p_m (see the module docstring) for pixel counts n, mean depths d (metres), angles a (radians)
    and characteristic-view factors `view` (`view_factor`; 1 = view-independent)."""
    pix = 1.0 - jnp.exp(-n / cfg.n_scale)
    dist = jax.nn.sigmoid((cfg.d_half - d) / cfg.d_width)
    ang = jnp.cos(a) ** cfg.angle_power
    return jnp.where(n >= cfg.min_pixels, cfg.p_max * pix * dist * ang * view, 0.0)


def class_probabilities(n, d, a, view, target_mask, similar_mask, cfg: RecognitionConfig):
    """(P_t (T,), Q_t (T,), p_m (M,), q_m (M,)) of one frame from its object statistics (see the module
    docstring): n, d, a, view (M,) pixel counts, mean depths (metres), off-axis angles (radians) and
    view factors; target_mask / similar_mask (T, M) bool."""
    p = recognition_probability(n, d, a, cfg, view)  # (M,)
    p_t = 1.0 - jnp.prod(jnp.where(target_mask, 1.0 - p[None, :], 1.0), axis=-1)
    q = jnp.where(n >= cfg.min_pixels, cfg.fp_rate * (1.0 - jnp.exp(-n / cfg.n_scale)), 0.0)
    q_t = 1.0 - (1.0 - cfg.fp_base) * jnp.prod(jnp.where(similar_mask, 1.0 - q[None, :], 1.0), axis=-1)
    return p_t, q_t, p, q


def classify(label, depth, object_ids, target_mask, similar_mask, cfg: RecognitionConfig, key, *,
             views=None) -> Recognition:
    """Classify one camera frame.

    label: (H, W) int32 label image, depth: (H, W) float32 z-depth metres (a `Frame`'s); object_ids:
    (M,) int32 labels of the world's objects (2 + k; padding may use -2); target_mask: (T, M) bool,
    object m is an instance of target class t; similar_mask: (T, M) bool, object m is a distractor
    that looks like class t; cfg: `RecognitionConfig`; key: PRNG key; views: None (view-independent)
    or (cam_xy (2,) metres, obj_xy (M, 2) metres, view_dirs (M, K) radians, view_valid (M, K) bool)
    for the characteristic-view factor (`view_factor` with cfg.view_kappa). Returns `Recognition`
    (present (T,), false_positive (), correct (T,), false_classes (T,), p_target (T,), p_false (T,),
    p_object, q_object, pixels (M,))."""
    target_mask = jnp.asarray(target_mask, bool)
    similar_mask = jnp.asarray(similar_mask, bool)
    m = jnp.asarray(object_ids).shape[0]
    if target_mask.ndim != 2 or target_mask.shape[1] != m or similar_mask.shape != target_mask.shape:
        raise ValueError(f"classify: target_mask and similar_mask must be (T, {m}), got "
                         f"{target_mask.shape} and {similar_mask.shape}")
    n, d, a = object_stats(label, depth, object_ids, cfg.hfov)
    v: jax.Array | float = 1.0
    if views is not None:
        cam_xy, obj_xy, vdirs, vvalid = views
        dxy = jnp.asarray(cam_xy, jnp.float32)[None, :2] - jnp.asarray(obj_xy, jnp.float32)
        if dxy.shape != (m, 2):
            raise ValueError(f"classify: views' obj_xy must be ({m}, 2), got {jnp.shape(obj_xy)}")
        v = view_factor(jnp.arctan2(dxy[:, 1], dxy[:, 0]), vdirs, vvalid, cfg.view_kappa)
    p_t, q_t, p, q = class_probabilities(n, d, a, v, target_mask, similar_mask, cfg)
    t = target_mask.shape[0]
    ku, kv = jax.random.split(key)
    true = jax.random.uniform(ku, (t,)) < p_t
    claim = jax.random.uniform(kv, (t,)) < q_t
    false = claim & ~true
    return Recognition(present=true | claim, false_positive=jnp.any(false), correct=true, false_classes=false,
                       p_target=p_t.astype(jnp.float32), p_false=q_t.astype(jnp.float32),
                       p_object=p.astype(jnp.float32), q_object=q.astype(jnp.float32), pixels=n)
