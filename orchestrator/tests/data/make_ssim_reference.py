#!/usr/bin/env python3
"""Builds orchestrator/tests/data/ssim_reference.json: fixed small 8-bit images and the SSIM
values scikit-image gives for them, the independent reference for orchestrator::ssim.

    pip install scikit-image
    python3 orchestrator/tests/data/make_ssim_reference.py

Every value is `structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
use_sample_covariance=False, data_range=255)` on uint8 arrays (DESIGN §7). Images are stored
row-major, top row first, as flat lists of `height * width` integers.
"""

import json
import os

import numpy as np
import scipy
import skimage
from skimage.metrics import structural_similarity

UNKNOWN, FREE, OCCUPIED = 205, 254, 0


def ssim(a, b):
    return float(
        structural_similarity(
            a,
            b,
            gaussian_weights=True,
            sigma=1.5,
            use_sample_covariance=False,
            data_range=255,
        )
    )


def map_like(rng, h, w, border):
    """A map_server-style image: unknown border, free interior, walls and a few obstacles."""
    img = np.full((h, w), UNKNOWN, dtype=np.uint8)
    img[border : h - border, border : w - border] = FREE
    img[border, border : w - border] = OCCUPIED
    img[h - border - 1, border : w - border] = OCCUPIED
    img[border : h - border, border] = OCCUPIED
    img[border : h - border, w - border - 1] = OCCUPIED
    for _ in range(4):
        y = rng.integers(border + 2, h - border - 4)
        x = rng.integers(border + 2, w - border - 4)
        img[y : y + 3, x : x + 2] = OCCUPIED
    # a patch of unexplored space inside
    img[h // 2 : h // 2 + 4, w // 2 : w // 2 + 5] = UNKNOWN
    return img


def shifted(img, dy, dx, fill=UNKNOWN):
    out = np.full_like(img, fill)
    h, w = img.shape
    ys = slice(max(dy, 0), h + min(dy, 0))
    xs = slice(max(dx, 0), w + min(dx, 0))
    yd = slice(max(-dy, 0), h + min(-dy, 0))
    xd = slice(max(-dx, 0), w + min(-dx, 0))
    out[ys, xs] = img[yd, xd]
    return out


def known_bbox(truth):
    """(x0, y0, x1, y1), inclusive, of the pixels that are not UNKNOWN."""
    ys, xs = np.nonzero(truth != UNKNOWN)
    return int(xs.min()), int(ys.min()), int(xs.max()), int(ys.max())


def case(name, a, b):
    assert a.shape == b.shape and a.dtype == np.uint8 and b.dtype == np.uint8
    h, w = a.shape
    return {
        "name": name,
        "width": w,
        "height": h,
        "a": a.flatten().tolist(),
        "b": b.flatten().tolist(),
        "ssim": ssim(a, b),
    }


def main():
    rng = np.random.default_rng(20040413)
    cases = []

    a = rng.integers(0, 256, (16, 16), dtype=np.uint8)
    b = rng.integers(0, 256, (16, 16), dtype=np.uint8)
    cases.append(case("noise_16x16_independent", a, b))

    a = rng.integers(0, 256, (23, 31), dtype=np.uint8)
    noise = rng.normal(0.0, 20.0, a.shape)
    b = np.clip(np.round(a.astype(np.float64) + noise), 0, 255).astype(np.uint8)
    cases.append(case("noise_23x31_plus_gaussian_noise", a, b))

    a = rng.integers(0, 256, (40, 40), dtype=np.uint8)
    cases.append(case("noise_40x40_identical", a, a.copy()))

    m = map_like(rng, 40, 40, 3)
    cases.append(case("map_40x40_shifted_2_1", m, shifted(m, 2, 1)))
    cases.append(case("map_40x40_identical", m, m.copy()))
    m2 = m.copy()
    m2[m2 == UNKNOWN] = FREE
    cases.append(case("map_40x40_unknown_vs_free", m, m2))

    m = map_like(rng, 29, 37, 2)
    cases.append(case("map_29x37_shifted_-1_3", m, shifted(m, -1, 3)))

    cases.append(
        case(
            "constant_equal_16x16",
            np.full((16, 16), 128, np.uint8),
            np.full((16, 16), 128, np.uint8),
        )
    )
    cases.append(
        case(
            "constant_black_white_16x16",
            np.full((16, 16), 0, np.uint8),
            np.full((16, 16), 255, np.uint8),
        )
    )
    cases.append(
        case(
            "constant_vs_noise_12x20",
            np.full((12, 20), 205, np.uint8),
            rng.integers(0, 256, (12, 20), dtype=np.uint8),
        )
    )
    a = rng.integers(0, 256, (11, 11), dtype=np.uint8)
    b = rng.integers(0, 256, (11, 11), dtype=np.uint8)
    cases.append(case("noise_11x11_minimum", a, b))
    a = rng.integers(0, 256, (11, 17), dtype=np.uint8)
    cases.append(case("noise_11x17_inverted", a, (255 - a).astype(np.uint8)))

    # map_ssim: crop both images to the ground truth's known bounding box, then SSIM.
    map_cases = []
    truth = np.full((36, 44), UNKNOWN, np.uint8)
    truth[5:30, 7:40] = map_like(rng, 25, 33, 0)
    est = shifted(truth, 1, -1)
    est[10:14, 20:26] = UNKNOWN
    x0, y0, x1, y1 = known_bbox(truth)
    value = ssim(truth[y0 : y1 + 1, x0 : x1 + 1], est[y0 : y1 + 1, x0 : x1 + 1])
    h, w = truth.shape
    map_cases.append(
        {
            "name": "map_36x44_known_box",
            "width": w,
            "height": h,
            "truth": truth.flatten().tolist(),
            "map": est.flatten().tolist(),
            "bbox": [x0, y0, x1, y1],
            "ssim": value,
        }
    )

    out = {
        "generator": "orchestrator/tests/data/make_ssim_reference.py",
        "call": "skimage.metrics.structural_similarity(a, b, gaussian_weights=True, "
        "sigma=1.5, use_sample_covariance=False, data_range=255)",
        "scikit_image_version": skimage.__version__,
        "scipy_version": scipy.__version__,
        "numpy_version": np.__version__,
        "layout": "row-major, top row first, flat lists of height*width uint8",
        "cases": cases,
        "map_cases": map_cases,
    }
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "ssim_reference.json")
    with open(path, "w") as f:
        json.dump(out, f, separators=(",", ":"))
        f.write("\n")
    for c in cases + map_cases:
        print(f"{c['name']:36s} {c['ssim']!r}")


if __name__ == "__main__":
    main()
