"""Pictures of map layers (host-side numpy, north up like `topdown`): occupancy probability,
exploration counts, frontiers, SeAM semantic layers and viewpoints, ready for `panels.compose`."""
from __future__ import annotations

import numpy as np

__all__ = ["occupancy_image", "counts_image", "seam_image", "overlay_mask", "draw_points", "upscale"]

UNKNOWN = (150, 150, 160)


def _north_up(img: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(img[::-1])


def occupancy_image(prob) -> np.ndarray:
    """(H, W, 3) uint8 of an occupancy probability grid (H, W): free white, occupied black, the
    unknown 0.5 exactly in blue-grey; in between shades of grey. Row 0 of the image is north."""
    p = np.asarray(prob, np.float32)
    g = np.clip(255.0 * (1.0 - p), 0, 255).astype(np.uint8)
    img = np.repeat(g[..., None], 3, -1)
    img[p == 0.5] = UNKNOWN
    return _north_up(img)


def counts_image(counts) -> np.ndarray:
    """(H, W, 3) uint8 of a uint8 count map (exploration / coverage): 0 dark, 255 bright (inferno)."""
    import cv2

    c = np.asarray(counts).astype(np.float32)
    c = np.clip(c / max(1.0, 255.0 if c.max() <= 255 else float(c.max())), 0, 1)
    img = cv2.applyColorMap((c * 255).astype(np.uint8), cv2.COLORMAP_INFERNO)[..., ::-1]
    return _north_up(img)


def seam_image(layer) -> np.ndarray:
    """(H, W, 3) uint8 of a SeAM layer in the paper's encoding: 0.5 (unknown) grey, higher (seen and
    empty) toward green, lower (attention: possible object) toward red."""
    v = np.asarray(layer, np.float32)
    d = np.clip((v - 0.5) * 2.0, -1, 1)[..., None]
    grey = np.array(UNKNOWN, np.float32)
    red = np.array((220, 30, 30), np.float32)
    green = np.array((60, 200, 90), np.float32)
    img = np.where(d < 0, grey + (-d) * (red - grey), grey + d * (green - grey))
    return _north_up(np.clip(img, 0, 255).astype(np.uint8))


def overlay_mask(img: np.ndarray, mask, color=(0, 160, 255)) -> np.ndarray:
    """`img` (north up, from the functions above) with the cells of a grid mask (H, W) painted."""
    out = img.copy()
    out[_north_up(np.asarray(mask, bool))] = color
    return out


def upscale(img: np.ndarray, factor: int) -> np.ndarray:
    """Nearest-neighbour enlargement by an integer factor (each cell becomes factor × factor px)."""
    return np.ascontiguousarray(np.repeat(np.repeat(img, factor, 0), factor, 1))


def draw_points(img: np.ndarray, xy, resolution: float, factor: int = 1, color=(255, 0, 255),
                headings=None, radius: int = 3) -> np.ndarray:
    """Markers at world points xy (K, 2) metres on a map image (north up, `factor` px per cell),
    with optional heading arrows (K,) radians; non-finite points are skipped."""
    import cv2

    out = np.ascontiguousarray(img.copy())
    h = out.shape[0]
    pts = np.asarray(xy, np.float64).reshape(-1, 2)
    for k, (x, y) in enumerate(pts):
        if not (np.isfinite(x) and np.isfinite(y)):
            continue
        c = (int(round(x / resolution * factor)), int(round(h - y / resolution * factor)))
        cv2.circle(out, c, radius, color, -1, cv2.LINE_AA)
        if headings is not None:
            th = float(np.asarray(headings)[k])
            e = (int(round(c[0] + 4 * radius * np.cos(th))), int(round(c[1] - 4 * radius * np.sin(th))))
            cv2.line(out, c, e, color, 1, cv2.LINE_AA)
    return out
