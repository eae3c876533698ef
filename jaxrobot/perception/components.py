"""Connected-components labelling of binary images under jit/vmap (shared by the perception modules).

`label_components` is a parallel union-find in the style of Shiloach-Vishkin: every foreground pixel
holds a pointer (a linear pixel index in its own component, initially itself). One iteration
  1. takes the minimum pointer over the pixel and its foreground neighbours,
  2. hooks: the pixel's current root is lowered to that minimum (scatter-min),
  3. jumps pointers twice (p <- p[p]).
Every pointer always names a pixel of the same component, the minimum-index pixel of a component
never changes, and at the fixed point all pointers of a component are equal, so the fixed point is
"minimum linear index of the component" exactly. With `num_iters=None` the loop runs until nothing
changes (`lax.while_loop`, exact, typically O(log) iterations for compact blobs); with an int it runs
exactly that many iterations (static cost; exact once the count suffices).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
from jax import lax

__all__ = ["label_components", "component_boxes", "component_reduce"]


def _check_mask(mask):
    if mask.ndim != 2:
        raise ValueError(f"label_components: mask must be (H, W), got shape {mask.shape}")


def _neighbour_min(p, fg, big, connectivity: int):
    """min over the 4/8 neighbours' pointers (foreground only; `big` elsewhere). p, fg: (H, W)."""
    pv = jnp.where(fg, p, big)
    padded = jnp.pad(pv, 1, constant_values=big)
    h, w = p.shape
    offs = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    if connectivity == 8:
        offs += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    m = pv
    for dr, dc in offs:
        m = jnp.minimum(m, lax.dynamic_slice(padded, (1 + dr, 1 + dc), (h, w)))
    return m


def _iteration(p, fg, big, connectivity: int):
    h, w = fg.shape
    n = h * w
    m = jnp.where(fg, _neighbour_min(p, fg, big, connectivity), p)  # background keeps p = own index
    flat = p.reshape(n)
    flat = flat.at[flat].min(m.reshape(n))  # hook each pixel's root to the smaller pointer
    flat = jnp.minimum(flat, m.reshape(n))
    flat = flat[flat]
    flat = flat[flat]
    return flat.reshape(h, w)


def label_components(mask, num_iters: int | None = None, connectivity: int = 4) -> jax.Array:
    """Label the connected components of a binary image.

    mask: (H, W) bool (or anything where nonzero = foreground). num_iters: None = iterate to the
    fixed point (exact); an int = exactly that many union-find iterations (static cost, exact once
    large enough; too few leaves some components split). connectivity: 4 or 8.
    Returns (H, W) int32: 0 for background, otherwise 1 + the minimum row-major linear index
    (r * W + c) of the pixel's component. Equal to scipy.ndimage.label up to relabelling.
    Works under jit and vmap (vmap over a batch of masks).
    """
    mask = jnp.asarray(mask)
    _check_mask(mask)
    if connectivity not in (4, 8):
        raise ValueError(f"label_components: connectivity must be 4 or 8, got {connectivity}")
    if num_iters is not None and int(num_iters) < 0:
        raise ValueError(f"label_components: num_iters must be >= 0 or None, got {num_iters}")
    fg = mask != 0
    h, w = fg.shape
    n = h * w
    big = jnp.int32(n)
    p0 = jnp.arange(n, dtype=jnp.int32).reshape(h, w)

    if num_iters is None:
        def cond(c):
            return c[1]

        def body(c):
            p, _ = c
            q = _iteration(p, fg, big, connectivity)
            return q, jnp.any(q != p)

        p, _ = lax.while_loop(cond, body, (p0, jnp.bool_(True)))
    else:
        p = lax.fori_loop(0, int(num_iters), lambda i, p: _iteration(p, fg, big, connectivity), p0)
    return jnp.where(fg, p + 1, 0).astype(jnp.int32)


def _order(labels, max_components: int):
    """(K,) label ids of the largest components (size descending, then label ascending), their sizes
    and a valid mask. Label ids are 1 + linear index, so there are at most H*W of them."""
    h, w = labels.shape
    n = h * w
    flat = labels.reshape(n)
    sizes_all = jax.ops.segment_sum(jnp.ones(n, jnp.int32), flat, num_segments=n + 1)
    sizes_all = sizes_all.at[0].set(0)  # background
    ids = jnp.arange(n + 1, dtype=jnp.int32)
    k = min(max_components, n + 1)
    order = jnp.lexsort((ids, -sizes_all))[:k]
    sizes = sizes_all[order]
    valid = sizes > 0
    if k < max_components:  # more slots than possible labels: pad
        pad = max_components - k
        order = jnp.concatenate([order, jnp.zeros(pad, order.dtype)])
        sizes = jnp.concatenate([sizes, jnp.zeros(pad, sizes.dtype)])
        valid = jnp.concatenate([valid, jnp.zeros(pad, bool)])
    return jnp.where(valid, order, 0).astype(jnp.int32), jnp.where(valid, sizes, 0), valid


def component_boxes(labels, max_components: int, return_ids: bool = False):
    """Bounding boxes of the `max_components` largest labelled components (static K).

    labels: (H, W) int (0 = background, as from `label_components`; any labels in [0, H*W]).
    Returns boxes (K, 4) int32 [r0, c0, r1, c1] in pixels, half-open (r1 = last row + 1, c1 = last
    column + 1); sizes (K,) int32 pixel counts; valid (K,) bool. Ordered by size descending, ties by
    label ascending; unused slots have valid False and zero box and size. With `return_ids` also
    returns ids (K,) int32, the label of each slot (0 where invalid).
    """
    labels = jnp.asarray(labels)
    if labels.ndim != 2:
        raise ValueError(f"component_boxes: labels must be (H, W), got shape {labels.shape}")
    if int(max_components) < 1:
        raise ValueError(f"component_boxes: max_components must be >= 1, got {max_components}")
    h, w = labels.shape
    n = h * w
    ids, sizes, valid = _order(labels, int(max_components))
    flat = labels.reshape(n).astype(jnp.int32)
    rr = jnp.repeat(jnp.arange(h, dtype=jnp.int32), w)
    cc = jnp.tile(jnp.arange(w, dtype=jnp.int32), h)
    r0 = jax.ops.segment_min(rr, flat, num_segments=n + 1)[ids]
    c0 = jax.ops.segment_min(cc, flat, num_segments=n + 1)[ids]
    r1 = jax.ops.segment_max(rr, flat, num_segments=n + 1)[ids] + 1
    c1 = jax.ops.segment_max(cc, flat, num_segments=n + 1)[ids] + 1
    boxes = jnp.stack([r0, c0, r1, c1], -1)
    boxes = jnp.where(valid[:, None], boxes, 0).astype(jnp.int32)
    if return_ids:
        return boxes, sizes.astype(jnp.int32), valid, ids
    return boxes, sizes.astype(jnp.int32), valid


def component_reduce(labels, values, ids, op: str = "min"):
    """Per-component reduction of a per-pixel map.

    labels: (H, W) int (0 = background); values: (H, W) float; ids: (K,) int labels to report (e.g.
    from `component_boxes(..., return_ids=True)`). op: 'min', 'max', 'sum' or 'mean'.
    Returns (K,) float32; for a label with no pixels: +inf (min), -inf (max), 0 (sum), 0 (mean).
    """
    labels = jnp.asarray(labels)
    values = jnp.asarray(values, jnp.float32)
    if labels.shape != values.shape or labels.ndim != 2:
        raise ValueError(f"component_reduce: labels {labels.shape} and values {values.shape} must be equal (H, W)")
    n = labels.size
    flat = labels.reshape(n).astype(jnp.int32)
    v = values.reshape(n)
    if op == "min":
        r = jax.ops.segment_min(v, flat, num_segments=n + 1)
    elif op == "max":
        r = jax.ops.segment_max(v, flat, num_segments=n + 1)
    elif op in ("sum", "mean"):
        r = jax.ops.segment_sum(v, flat, num_segments=n + 1)
        if op == "mean":
            cnt = jax.ops.segment_sum(jnp.ones(n, jnp.float32), flat, num_segments=n + 1)
            r = jnp.where(cnt > 0, r / jnp.maximum(cnt, 1.0), 0.0)
    else:
        raise ValueError(f"component_reduce: op must be 'min', 'max', 'sum' or 'mean', got {op!r}")
    return r[jnp.asarray(ids, jnp.int32)]
