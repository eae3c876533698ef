"""Map-layer pictures: exact colours of the encodings, north-up orientation, overlays, markers."""
import numpy as np

from jaxrobot.viz import maps as vm


def test_occupancy_image_encoding_and_north_up():
    p = np.full((3, 4), 0.5, np.float32)
    p[0, 0] = 0.0   # free, south-west corner (row 0 = smallest y)
    p[2, 3] = 1.0   # occupied, north-east corner
    img = vm.occupancy_image(p)
    assert img.shape == (3, 4, 3) and img.dtype == np.uint8
    assert tuple(img[2, 0]) == (255, 255, 255)  # south row is the image's last row
    assert tuple(img[0, 3]) == (0, 0, 0)
    assert tuple(img[1, 1]) == vm.UNKNOWN


def test_seam_image_diverges_around_half():
    lay = np.array([[0.0, 0.5, 1.0]], np.float32)
    img = vm.seam_image(lay)
    assert tuple(img[0, 1]) == vm.UNKNOWN
    assert tuple(img[0, 0]) == (220, 30, 30) and tuple(img[0, 2]) == (60, 200, 90)


def test_counts_overlay_upscale_and_points():
    c = np.zeros((2, 2), np.uint8)
    c[0, 1] = 255
    img = vm.counts_image(c)
    assert img[1, 1].sum() > img[0, 0].sum()  # bright cell at row 0 (south) -> image row 1
    m = np.zeros((2, 2), bool)
    m[1, 0] = True
    o = vm.overlay_mask(img, m, (1, 2, 3))
    assert tuple(o[0, 0]) == (1, 2, 3) and (o[1] == img[1]).all()
    u = vm.upscale(o, 3)
    assert u.shape == (6, 6, 3) and (u[:3, :3] == o[0, 0]).all()
    canvas = np.zeros((40, 40, 3), np.uint8)
    d = vm.draw_points(canvas, [[0.5, 0.5], [np.nan, 1.0]], resolution=0.05, factor=2, color=(9, 9, 9), radius=1)
    # (0.5 m, 0.5 m) -> cell (10, 10) -> pixel column 20, row 40 - 20 = 20
    assert tuple(d[20, 20]) == (9, 9, 9) and d.sum() > 0
