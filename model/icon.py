"""The disk FMUs' icon: a disk seen obliquely, tilted, with its spin axis D and the spin arrow.

The PNG is drawn the same every time (no timestamps or software tags in it), so the FMU archive
stays reproducible; the models give it to OdeModel.icon.
"""

from __future__ import annotations

import functools
import io
import math

ICON_PIXELS = 128
TILT = math.radians(25.0)      # the disk's tilt from horizontal in the drawing


@functools.lru_cache(maxsize=None)
def icon_png() -> bytes:
    """The icon as PNG bytes (ICON_PIXELS square, transparent background)."""
    import matplotlib
    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure
    from matplotlib.patches import Arc, Ellipse, FancyArrowPatch

    fig = Figure(figsize=(1, 1), dpi=ICON_PIXELS)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1, 1)
    ax.set_aspect("equal")
    ax.axis("off")
    # a thin disk of radius 0.8 seen from 20° above, tilted by TILT: an ellipse and its rim
    angle = math.degrees(TILT)
    width, height = 1.6, 1.6 * math.sin(math.radians(20.0)) + 0.25
    ax.add_patch(Ellipse((0, -0.12), width, height, angle=angle, facecolor="#c8102e", edgecolor="#5a0612",
                         linewidth=2.0))
    ax.add_patch(Ellipse((0, -0.05), width, height, angle=angle, facecolor="#f2c14e", edgecolor="#5a0612",
                         linewidth=2.0))
    # the symmetry axis D, normal to the disk, through its centre
    dx, dy = -math.sin(TILT) * 0.85, math.cos(TILT) * 0.85
    ax.add_patch(FancyArrowPatch((0, -0.05), (dx, -0.05 + dy), arrowstyle="-|>", mutation_scale=14,
                                 linewidth=2.5, color="#1b1b1b"))
    # the spin about D: an arc around the axis, parallel to the disk, ending in an arrow head
    cx, cy = dx * 0.62, -0.05 + dy * 0.62
    a, b = 0.55, 0.55 * height / width
    ax.add_patch(Arc((cx, cy), a, b, angle=angle, theta1=200, theta2=520, linewidth=1.8, color="#1b1b1b"))
    end = math.radians(520 - 360)
    ex = cx + a / 2 * math.cos(end) * math.cos(TILT) - b / 2 * math.sin(end) * math.sin(TILT)
    ey = cy + a / 2 * math.cos(end) * math.sin(TILT) + b / 2 * math.sin(end) * math.cos(TILT)
    ax.add_patch(FancyArrowPatch((ex + 0.06, ey + 0.06), (ex, ey), arrowstyle="-|>", mutation_scale=11,
                                 linewidth=0, color="#1b1b1b"))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=ICON_PIXELS, transparent=True, metadata={"Software": None})
    return buf.getvalue()
