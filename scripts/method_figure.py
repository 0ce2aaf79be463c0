"""Draws docs/images/method.png: sample trajectories in (x, u) and (x, t), and how one
reconstruction location gathers.

    target/python-venv/bin/python scripts/method_figure.py   # needs numpy and matplotlib

A one-dimensional slice of a scene: a background that the lens blurs (positive circle of
confusion) and a nearer object, blurred the other way (negative CoC) in the (x, u) panel and
moving to the right in the (x, t) panel. Each sample is a dot at the (x, u) or (x, t) where
it was taken; its line is where the same surface point appears from every other lens point
or time. A location gathers the samples whose lines pass within the radius R of it and keeps
the front-most surface among them.
"""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "docs" / "images" / "method.png"
BACK, FRONT = "#3b75af", "#e07b39"
RADIUS = 0.9


def visible_surface(x, slope_front, slope_back, coordinate, front_span):
    """For samples at (x, coordinate): whether they see the object and where its point is.

    A sample sees the front object when the object's point it would see, its pinhole (or
    mid-shutter) position ``x - slope * coordinate``, lies on the object.
    """
    front_origin = x - slope_front * coordinate
    sees_front = (front_origin >= front_span[0]) & (front_origin <= front_span[1])
    origin = np.where(sees_front, front_origin, x - slope_back * coordinate)
    return sees_front, origin


def panel(ax, rng, slope_front, slope_back, coordinate_range, label, query, title):
    n = 26
    x = rng.uniform(0.0, 20.0, n)
    c = rng.uniform(*coordinate_range, n)
    centre = 0.5 * (coordinate_range[0] + coordinate_range[1])
    front, origin = visible_surface(x, slope_front, slope_back, c - centre, (8.0, 12.5))
    lines = np.linspace(*coordinate_range, 2)
    qx, qc = query
    for xi, ci, fi, oi in zip(x, c, front, origin):
        slope = slope_front if fi else slope_back
        at_query = oi + slope * (qc - centre)
        near = abs(at_query - qx) <= RADIUS
        colour = FRONT if fi else BACK
        ax.plot(oi + slope * (lines - centre), lines, color=colour, lw=2.2 if near else 0.8,
                alpha=1.0 if near else 0.35, zorder=2)
        ax.plot(xi, ci, "o", color=colour, ms=5, zorder=3, mec="white", mew=0.6)
    ax.plot([qx - RADIUS, qx + RADIUS], [qc, qc], color="black", lw=3, solid_capstyle="butt",
            zorder=4)
    ax.plot(qx, qc, marker="*", color="black", ms=15, zorder=5, mec="white", mew=0.8)
    ax.annotate("a location gathers the samples\nwhose lines pass within R of it\n"
                "and keeps the front-most surface", xy=(qx, qc), xycoords="data",
                xytext=(0.97, 0.04), textcoords="axes fraction", ha="right", va="bottom",
                fontsize=9, bbox={"boxstyle": "round", "fc": "white", "ec": "0.7"},
                arrowprops={"arrowstyle": "->", "lw": 0.8}, zorder=6)
    ax.set_xlim(0, 20)
    ax.set_ylim(*coordinate_range)
    ax.set_xlabel("pixel x", fontsize=10)
    ax.set_ylabel(label, fontsize=10)
    ax.set_title(title, fontsize=10)
    ax.tick_params(labelsize=9)


def main():
    rng = np.random.default_rng(4)
    fig, (left, right) = plt.subplots(1, 2, figsize=(10.0, 4.0), dpi=110)
    panel(left, rng, -3.0, 2.0, (-1.0, 1.0), "lens u", (10.4, 0.55),
          "depth of field: x = x0 + coc(w) u")
    panel(right, rng, 6.0, 0.0, (0.0, 1.0), "time t", (12.2, 0.8),
          "motion: x = x0 + m (t - 1/2)")
    handles = [plt.Line2D([], [], color=FRONT, marker="o", label="samples of the near object"),
               plt.Line2D([], [], color=BACK, marker="o", label="samples of the background"),
               plt.Line2D([], [], color="black", lw=3, label="gather radius R")]
    fig.legend(handles=handles, loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
