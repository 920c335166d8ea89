"""What is painted over the spheres with Pillow (GGUI draws no text into an
off-screen image, so both backends share this): the status line, the scale
bar, the legend or colour bar, the blade marker."""
from __future__ import annotations

import math

import numpy as np

from bladeseg.viz.camera import Camera, Layout
from bladeseg.viz.colours import MARKER_RGB, TEXT_RGB

__all__ = ["OVERLAY_KEYS", "overlay_text", "draw_overlays", "draw_legend", "font_of_size", "int_box",
           "scale_bar_label"]

OVERLAY_KEYS = ("pass_number", "time", "y_cm_index", "blade_z", "label")

_fonts = {}


def font_of_size(size):
    if size not in _fonts:
        from PIL import ImageFont
        try:
            from matplotlib import font_manager
            path = font_manager.findfont(font_manager.FontProperties(family="DejaVu Sans"),
                                         fallback_to_default=True)
            _fonts[size] = ImageFont.truetype(path, size)
        except Exception:  # no matplotlib font: Pillow's built-in one
            _fonts[size] = ImageFont.load_default(size=size)
    return _fonts[size]


def int_box(box):
    left, top, right, bottom = box
    return (int(math.floor(left)), int(math.floor(top)), int(math.ceil(right)), int(math.ceil(bottom)))


def overlay_text(overlays: dict) -> str:
    """The status line: label, pass number, simulated time, Y_CM."""
    parts = []
    if overlays.get("label"):
        parts.append(str(overlays["label"]))
    if overlays.get("pass_number") is not None:
        parts.append(f"pass {int(overlays['pass_number'])}")
    if overlays.get("time") is not None:
        parts.append(f"t = {float(overlays['time']):.2f} s")
    if overlays.get("y_cm_index") is not None:
        parts.append(f"Y_CM = {float(overlays['y_cm_index']):.3f}")
    return "   ".join(parts)


def scale_bar_label(length):
    mm = length * 1e3
    return f"{mm:g} mm" if mm < 1000 else f"{length:g} m"


def draw_overlays(image, layout: Layout, camera: Camera, bands, text, legend, scale_bar_m,
                   blade_tip):
    """Paint the status text (top left), scale bar (bottom left), legend
    (bottom right) and blade marker (above the bed at the blade) in place."""
    from PIL import Image, ImageDraw
    canvas = Image.fromarray(image)
    draw = ImageDraw.Draw(canvas)
    font = font_of_size(layout.font_px)
    pad, width, height = bands["pad"], layout.width, layout.height
    line_y = bands["top"] // 2                      # text centre line of the top band
    base_y = height - bands["bottom"] // 2          # centre line of the bottom band

    if text:
        draw.text((bands["side"], line_y), text, fill=TEXT_RGB, font=font, anchor="lm")
        layout.text_box = draw.textbbox((bands["side"], line_y), text, font=font, anchor="lm")

    if scale_bar_m:
        length_px = max(1, int(round(camera.length_px(scale_bar_m))))
        thick = max(2, layout.font_px // 6)
        x0 = int(round(max(bands["side"], layout.bed_box[0]))) if camera.orthographic else bands["side"]
        draw.rectangle((x0, base_y - thick // 2, x0 + length_px - 1, base_y + (thick - 1) // 2), fill=(0, 0, 0))
        tick = max(3, layout.font_px // 3)
        for x in (x0, x0 + length_px - 1):
            draw.rectangle((x, base_y - tick, x + thick // 2, base_y + tick), fill=(0, 0, 0))
        label_box = draw.textbbox((x0 + length_px + pad, base_y), scale_bar_label(scale_bar_m),
                                  font=font, anchor="lm")
        draw.text((x0 + length_px + pad, base_y), scale_bar_label(scale_bar_m), fill=TEXT_RGB,
                  font=font, anchor="lm")
        layout.scale_bar_box = (x0, min(base_y - tick, label_box[1]), label_box[2] + 1,
                                max(base_y + tick + 1, label_box[3]))

    if legend:
        layout.legend_box = draw_legend(draw, font, legend, width - bands["side"], base_y,
                                         layout.font_px, pad)

    if blade_tip is not None:
        tip_x, tip_y = blade_tip
        size = bands["marker"]
        if -size <= tip_x <= width + size:
            triangle = [(tip_x - 0.6 * size, tip_y - size), (tip_x + 0.6 * size, tip_y - size),
                        (tip_x, tip_y)]
            draw.polygon(triangle, fill=MARKER_RGB)
            marker = (tip_x - 0.6 * size, tip_y - size, tip_x + 0.6 * size, tip_y + 1)
            if camera.orthographic:
                # A matching tick under the bed: the blade's column, top and bottom.
                bottom = layout.bed_box[3]
                line_w = max(2, size // 3)
                draw.rectangle((tip_x - line_w / 2, bottom + 1, tip_x + line_w / 2, bottom + size),
                               fill=MARKER_RGB)
                marker = (marker[0], marker[1], marker[2], bottom + size + 1)
            layout.blade_marker_box = int_box(marker)
    image[...] = np.asarray(canvas)


def draw_legend(draw, font, legend, right_x, centre_y, font_px, pad):
    """Right-aligned legend ending at right_x; returns its box."""
    if legend["kind"] == "species":
        items = []
        for name, rgb in legend["entries"]:
            items.append((name, tuple(int(round(255 * c)) for c in rgb)))
        # Lay out from the right: [swatch name]  [swatch name] ...
        widths = [font_px + pad // 2 + int(draw.textlength(name, font=font)) for name, _ in items]
        total = sum(widths) + 2 * pad * (len(items) - 1)
        x = right_x - total
        left = x
        for (name, rgb), w in zip(items, widths):
            r = font_px // 2 - 1
            cx = x + font_px // 2
            draw.ellipse((cx - r, centre_y - r, cx + r, centre_y + r), fill=rgb)
            draw.text((x + font_px + pad // 2, centre_y), name, fill=TEXT_RGB, font=font, anchor="lm")
            x += w + 2 * pad
        return int_box((left, centre_y - font_px // 2 - 1, right_x, centre_y + font_px // 2 + 2))
    # Colour bar: "title low [gradient] high".
    bar_w = 6 * font_px
    high_w = int(draw.textlength(legend["high"], font=font))
    low_w = int(draw.textlength(legend["low"], font=font))
    title = legend["title"]
    title_w = int(draw.textlength(title, font=font))
    x_high = right_x - high_w
    x_bar1 = x_high - pad
    x_bar0 = x_bar1 - bar_w
    x_low = x_bar0 - pad - low_w
    x_title = x_low - 2 * pad - title_w
    half_h = max(3, font_px // 2 - 1)
    gradient = legend["cmap"](np.linspace(0.0, 1.0, bar_w))[:, :3]
    for i, rgb in enumerate(gradient):
        draw.line((x_bar0 + i, centre_y - half_h, x_bar0 + i, centre_y + half_h),
                  fill=tuple(int(round(255 * c)) for c in rgb))
    for x, words in ((x_title, title), (x_low, legend["low"]), (x_high, legend["high"])):
        draw.text((x, centre_y), words, fill=TEXT_RGB, font=font, anchor="lm")
    return int_box((x_title, centre_y - font_px // 2 - 1, right_x, centre_y + font_px // 2 + 2))
