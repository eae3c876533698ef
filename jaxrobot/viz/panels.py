"""Camera panels for the viewer: RGB, depth, label, saliency and segmentation images as uint8 RGB,
composed next to a top-down image into one frame. Host-side numpy (+ opencv for colour maps/text)."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["LABEL_PALETTE", "SEG_COLORS", "rgb_panel", "depth_panel", "label_panel", "saliency_panel",
           "segmentation_panel", "draw_boxes", "camera_panels", "layout", "compose"]

# label image colours: -1 nothing, 0 floor, 1 solid; objects 2 + k cycle through OBJECT_COLORS
NOTHING_COLOR = (0, 0, 0)
FLOOR_LABEL_COLOR = (110, 110, 110)
SOLID_LABEL_COLOR = (200, 200, 200)
OBJECT_COLORS = ((230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48),
                 (145, 30, 180), (70, 240, 240), (240, 50, 230), (210, 245, 60), (250, 190, 212),
                 (0, 128, 128), (170, 110, 40))
LABEL_PALETTE = np.array((NOTHING_COLOR, FLOOR_LABEL_COLOR, SOLID_LABEL_COLOR) + OBJECT_COLORS, np.uint8)
# segmentation classes (jaxrobot.perception.segmentation): INVALID 0, NOT_SALIENT 1, SALIENT 2,
# UNDETERMINED 3, drawn as in the paper: dark grey, black, white, light grey
SEG_COLORS = np.array(((64, 64, 64), (0, 0, 0), (255, 255, 255), (170, 170, 170)), np.uint8)
TITLE_H = 14  # pixels of the title bar above each panel
BACKGROUND = (255, 255, 255)


def _image(name, a, ndim):
    a = np.asarray(a)
    if a.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-d array, got shape {a.shape}")
    return a


def rgb_panel(rgb) -> np.ndarray:
    """(H, W, 3) uint8 RGB image -> a contiguous copy (validated)."""
    rgb = _image("rgb_panel", rgb, 3)
    if rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb_panel: need (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    return np.ascontiguousarray(rgb)


def _colormap(x01, cmap):
    import cv2

    g = np.clip(np.round(x01 * 255), 0, 255).astype(np.uint8)
    return cv2.applyColorMap(g, cmap)[..., ::-1]  # opencv gives BGR


def depth_panel(depth, max_depth: float | None = None) -> np.ndarray:
    """(H, W) depth in metres -> (H, W, 3) uint8 RGB: TURBO colour map from 0 (near) to max_depth
    (default: the largest depth in the image); depth 0 (invalid) and non-finite are black."""
    import cv2

    d = _image("depth_panel", depth, 2).astype(np.float64)
    ok = np.isfinite(d) & (d > 0)
    top = float(max_depth) if max_depth is not None else (float(d[ok].max()) if ok.any() else 1.0)
    if not top > 0:
        raise ValueError(f"depth_panel: max_depth must be > 0 metres, got {max_depth}")
    img = _colormap(np.where(ok, d / top, 0.0), cv2.COLORMAP_TURBO)
    return np.ascontiguousarray(np.where(ok[..., None], img, 0).astype(np.uint8))


def label_panel(label) -> np.ndarray:
    """(H, W) int camera labels (-1 nothing, 0 floor, 1 solid, 2 + k object k) -> (H, W, 3) uint8
    RGB with `LABEL_PALETTE` (object colours cycle after 12)."""
    lab = _image("label_panel", label, 2).astype(np.int64)
    if lab.size and lab.min() < -1:
        raise ValueError(f"label_panel: labels must be >= -1, got {lab.min()}")
    n_obj = len(OBJECT_COLORS)
    idx = np.where(lab < 2, lab + 1, 3 + (lab - 2) % n_obj)
    return LABEL_PALETTE[idx]


def saliency_panel(saliency) -> np.ndarray:
    """(H, W) saliency in [0, 1] (clipped) -> (H, W, 3) uint8 RGB JET heat map (0 blue, 1 red);
    non-finite values are black."""
    import cv2

    s = _image("saliency_panel", saliency, 2).astype(np.float64)
    ok = np.isfinite(s)
    img = _colormap(np.clip(np.where(ok, s, 0.0), 0, 1), cv2.COLORMAP_JET)
    return np.ascontiguousarray(np.where(ok[..., None], img, 0).astype(np.uint8))


def draw_boxes(img, boxes, valid=None, color=(255, 215, 0), thickness: int = 1) -> np.ndarray:
    """Copy of `img` (H, W, 3) uint8 with pixel boxes (K, 4) [r0, c0, r1, c1] (half-open, as
    SegBoxes) outlined; `valid` (K,) bool selects boxes."""
    import cv2

    img = np.ascontiguousarray(np.array(img, np.uint8, copy=True))
    boxes = np.asarray(boxes).reshape(-1, 4)
    valid = np.ones(len(boxes), bool) if valid is None else np.asarray(valid).reshape(-1)
    for (r0, c0, r1, c1), ok in zip(boxes, valid):
        if ok and r1 > r0 and c1 > c0:
            cv2.rectangle(img, (int(c0), int(r0)), (int(c1) - 1, int(r1) - 1), tuple(int(v) for v in color), thickness)
    return img


def segmentation_panel(classes, boxes=None, box_valid=None, box_color=(255, 215, 0)) -> np.ndarray:
    """(H, W) segmentation classes (INVALID 0, NOT_SALIENT 1, SALIENT 2, UNDETERMINED 3) ->
    (H, W, 3) uint8 RGB with `SEG_COLORS` (as the paper: dark grey, black, white, light grey);
    optional SegBoxes (K, 4) [r0, c0, r1, c1] drawn in `box_color`."""
    c = _image("segmentation_panel", classes, 2).astype(np.int64)
    if c.size and (c.min() < 0 or c.max() > 3):
        raise ValueError(f"segmentation_panel: classes must be in 0..3, got {c.min()}..{c.max()}")
    img = SEG_COLORS[c]
    if boxes is not None:
        img = draw_boxes(img, boxes, box_valid, box_color)
    return img


def camera_panels(frame, segmentation=None, saliency=None, max_depth: float | None = None) -> dict:
    """Panels of one camera frame (anything with .rgb (H, W, 3), .depth (H, W), .label (H, W), as
    `jaxrobot.sensors.camera.Frame`, unbatched), optionally a `Segmentation` (classes + SegBoxes)
    and a saliency map (H, W). Returns an ordered dict title -> (H, W, 3) uint8."""
    out = {"rgb": rgb_panel(np.asarray(frame.rgb)),
           "depth": depth_panel(np.asarray(frame.depth), max_depth),
           "label": label_panel(np.asarray(frame.label))}
    if saliency is not None:
        out["saliency"] = saliency_panel(np.asarray(saliency))
    if segmentation is not None:
        out["segmentation"] = segmentation_panel(np.asarray(segmentation.classes), np.asarray(segmentation.boxes),
                                                 np.asarray(segmentation.box_valid))
    return out


def layout(top_shape, panel_shape, n: int, columns: int | None = None, pad: int = 4, titles: bool = True):
    """Where `compose` puts things. top_shape / panel_shape: (h, w) pixels of the top-down image and
    of each (resized) panel; n panels in a grid of `columns` (default ceil(sqrt(n))) to the right
    of the top-down image, `pad` pixels apart, each under a TITLE_H title bar if `titles`.
    Returns (out_h, out_w, offsets) with offsets[i] = (row, col) of panel i's top-left pixel."""
    th, tw = int(top_shape[0]), int(top_shape[1])
    ph, pw = int(panel_shape[0]), int(panel_shape[1])
    if n < 0 or pad < 0 or ph <= 0 or pw <= 0:
        raise ValueError(f"layout: bad sizes (n={n}, pad={pad}, panel={panel_shape})")
    if n == 0:
        return th, tw, []
    cols = max(1, math.ceil(math.sqrt(n))) if columns is None else int(columns)
    if cols < 1:
        raise ValueError(f"layout: columns must be >= 1, got {columns}")
    rows = math.ceil(n / cols)
    bar = TITLE_H if titles else 0
    cell_h = bar + ph
    offs = [(i // cols * (cell_h + pad) + bar, tw + pad + i % cols * (pw + pad)) for i in range(n)]
    out_h = max(th, rows * cell_h + (rows - 1) * pad)
    out_w = tw + pad + cols * pw + (cols - 1) * pad
    return out_h, out_w, offs


def compose(topdown, panels: dict, panel_size: tuple[int, int] | None = None, columns: int | None = None,
            pad: int = 4, titles: bool = True) -> np.ndarray:
    """One viewer frame: the top-down image (h, w, 3) uint8 at the top-left and the panels
    (title -> (H, W, 3) uint8, in dict order) in a grid to its right on a white background (see
    `layout`). panel_size (H', W'): every panel is resized to it (nearest neighbour; default: the
    first panel's size, and then all panels must have that size). Titles are written with
    cv2.putText in the bar above each panel. Returns (h', w', 3) uint8."""
    import cv2

    top = _image("compose", topdown, 3)
    if top.shape[-1] != 3 or top.dtype != np.uint8:
        raise ValueError(f"compose: topdown must be (h, w, 3) uint8, got {top.shape} {top.dtype}")
    items = list(panels.items())
    for name, p in items:
        p = np.asarray(p)
        if p.ndim != 3 or p.shape[-1] != 3 or p.dtype != np.uint8:
            raise ValueError(f"compose: panel {name!r} must be (H, W, 3) uint8, got {p.shape} {p.dtype}")
    if panel_size is None:
        size = tuple(np.asarray(items[0][1]).shape[:2]) if items else (1, 1)
        for name, p in items:
            if np.asarray(p).shape[:2] != size:
                raise ValueError(f"compose: panel {name!r} is {np.asarray(p).shape[:2]}, not {size}; pass panel_size")
    else:
        size = (int(panel_size[0]), int(panel_size[1]))
    out_h, out_w, offs = layout(top.shape[:2], size, len(items), columns, pad, titles)
    out = np.empty((out_h, out_w, 3), np.uint8)
    out[:] = BACKGROUND
    out[:top.shape[0], :top.shape[1]] = top
    ph, pw = size
    for (name, p), (r, c) in zip(items, offs):
        p = np.asarray(p)
        if p.shape[:2] != (ph, pw):
            p = cv2.resize(p, (pw, ph), interpolation=cv2.INTER_NEAREST)
        out[r:r + ph, c:c + pw] = p
        if titles:
            bar = out[r - TITLE_H:r, c:c + pw]
            bar = np.ascontiguousarray(bar)
            cv2.putText(bar, str(name), (2, TITLE_H - 3), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (0, 0, 0), 1, cv2.LINE_AA)
            out[r - TITLE_H:r, c:c + pw] = bar
    return out
