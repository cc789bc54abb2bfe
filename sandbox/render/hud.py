"""Text overlay (OpenCV): scene, time, counts, and the stress colour bar."""
from __future__ import annotations

import numpy as np


def draw_hud(image: np.ndarray, lines: list[str], *, stress_range: tuple[float, float] | None = None) -> np.ndarray:
    """Draw `lines` top-left on a translucent panel (and a colour bar when given a Pa range); in place."""
    text_panel(image, lines, (8, 8))
    if stress_range is not None:
        scale, thick = _font(image)
        _colour_bar(image, stress_range, scale, thick)
    return image


def text_panel(image: np.ndarray, lines: list[str], origin=None) -> np.ndarray:
    """`lines` on a translucent panel with its top-left corner at `origin` (pixels; None: centred)."""
    import cv2

    scale, thick = _font(image)
    line_h = int(26 * scale) + 4
    width = max((cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, scale, thick)[0][0] for t in lines), default=0)
    size = (width + 16, line_h * len(lines) + 10)
    if origin is None:
        origin = (max(0, (image.shape[1] - size[0]) // 2), max(0, (image.shape[0] - size[1]) // 2))
    panel = (origin[0], origin[1], origin[0] + size[0], origin[1] + size[1])
    _panel(image, panel)
    for i, text in enumerate(lines):
        org = (panel[0] + 8, panel[1] + 6 + line_h * (i + 1) - 6)
        cv2.putText(image, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, (245, 245, 245), thick, cv2.LINE_AA)
    return image


def _font(image) -> tuple[float, int]:
    h, w = image.shape[:2]
    scale = max(0.35, min(h, w) / 1100.0)
    return scale, 1 if scale < 0.8 else 2


def _panel(image, box, alpha=0.45):
    x0, y0, x1, y1 = box
    x1, y1 = min(x1, image.shape[1]), min(y1, image.shape[0])
    image[y0:y1, x0:x1] = (image[y0:y1, x0:x1] * (1 - alpha)).astype(np.uint8)


def _colour_bar(image, stress_range, scale, thick):
    import cv2
    from matplotlib import colormaps

    h, w = image.shape[:2]
    bar_h, bar_w = int(h * 0.45), max(8, int(w * 0.015))
    x0, y0 = w - bar_w - int(90 * scale) - 10, (h - bar_h) // 2
    _panel(image, (x0 - 8, y0 - 30, w - 4, y0 + bar_h + 30))
    u = np.linspace(1.0, 0.0, bar_h)
    ramp = (colormaps["inferno"](0.08 + 0.9 * u)[:, :3] * 255).astype(np.uint8)
    image[y0:y0 + bar_h, x0:x0 + bar_w] = ramp[:, None, :]
    lo, hi = stress_range
    for value, y in ((hi, y0 + 4), (lo, y0 + bar_h)):
        cv2.putText(image, _pa(value), (x0 + bar_w + 4, y), cv2.FONT_HERSHEY_SIMPLEX, 0.8 * scale,
                    (245, 245, 245), thick, cv2.LINE_AA)
    cv2.putText(image, "von Mises", (x0 - 4, y0 - 10), cv2.FONT_HERSHEY_SIMPLEX, 0.7 * scale, (245, 245, 245),
                thick, cv2.LINE_AA)


def _pa(value: float) -> str:
    for unit, f in (("GPa", 1e9), ("MPa", 1e6), ("kPa", 1e3)):
        if abs(value) >= f:
            return f"{value / f:.3g} {unit}"
    return f"{value:.3g} Pa"
