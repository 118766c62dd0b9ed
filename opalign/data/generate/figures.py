"""Pictures of generated instances for the documentation (matplotlib, Agg backend).

Each panel is what the generator's camera sees (its colour image, cropped to the object), from
a fixed three-quarter view with every joint at the middle of its range, beside the same view
with the object's points coloured by ground-truth part.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...categories import get_category
from . import render
from .dataset import _raycast_view, sample_view, world_from_canon
from .objects import HELD_OUT_FIRST_INSTANCE, build_object, category_families, family_pool

PART_COLORS = np.array([[0.12, 0.47, 0.71], [1.0, 0.5, 0.05], [0.17, 0.63, 0.17]])

# Where in each joint's range the pictures pose the object (0 = range start, 1 = range end).
FIGURE_STATE_FRACTIONS = {"oven": (0.8,), "basket": (0.7, 0.25), "eyeglasses": (0.1, 0.6), "safe": (0.35,),
                          "washer": (0.45,)}


def instance_images(category: str, instance: int, azimuth: float = 30.0, elevation: float = 28.0,
                    states=None, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(colour (h, w, 3) uint8, part labels (h, w) int, -1 off the object), cropped to the object.

    states  (J,) joint states; by default FIGURE_STATE_FRACTIONS of each range (else the middle)
    """
    obj = build_object(category, instance)
    if states is None:
        fractions = FIGURE_STATE_FRACTIONS.get(category, (0.5,) * len(obj.joints))
        states = np.array([lo + f * (hi - lo) for f, (lo, hi) in zip(fractions, (j.state_range for j in obj.joints))])
    rng = np.random.default_rng(seed)
    verts = np.concatenate([m.vertices for m in obj.posed_meshes(states)]) @ world_from_canon(obj).T
    view = sample_view(obj, verts, rng, azimuth, elevation, 0.6)
    hits, seg, meshes_cam, _, _ = _raycast_view(obj, states, view, 0)
    color = render.shade_colors(hits, [m.colors for m in meshes_cam], view.plane_color, view.background, rng)
    labels = seg.astype(np.int64) - 1
    img, lab = color.reshape(render.H, render.W, 3), labels.reshape(render.H, render.W)
    rows, cols = np.nonzero(lab >= 0)
    pad = 12
    r0, r1 = max(rows.min() - pad, 0), min(rows.max() + pad + 1, render.H)
    c0, c1 = max(cols.min() - pad, 0), min(cols.max() + pad + 1, render.W)
    return img[r0:r1, c0:c1], lab[r0:r1, c0:c1]


def family_instances(category: str) -> tuple[int, ...]:
    """The first instance id of each shape family of ``category``: training families, then held-out."""
    families = category_families(category)
    return (*range(len(family_pool(families, False))),
            *(HELD_OUT_FIRST_INSTANCE + i for i in range(len(family_pool(families, True)))))


def category_figure(category: str, path, instances=None, dpi: int = 80) -> Path:
    """Write a PNG of several instances of ``category`` (colour row, part-label row) to ``path``;
    by default one of each shape family (:func:`family_instances`)."""
    instances = family_instances(category) if instances is None else instances
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cat = get_category(category)
    n = len(instances)
    fig, axes = plt.subplots(2, n, figsize=(3.2 * n, 5.4), squeeze=False)
    for k, inst in enumerate(instances):
        obj = build_object(category, inst)
        # Doors hinged about y: look from the hinge side so that an open door shows its face.
        side = np.sign(obj.joints[0].pivot[0]) if category in ("safe", "washer") else 1.0
        img, lab = instance_images(category, inst, azimuth=30.0 * (side or 1.0))
        parts = np.where(lab[..., None] >= 0, PART_COLORS[np.clip(lab, 0, 2)] * 255, img * 0.35 + 160)
        axes[0, k].imshow(img)
        axes[1, k].imshow(parts.astype(np.uint8))
        held = " (held out)" if inst >= HELD_OUT_FIRST_INSTANCE else ""
        axes[0, k].set_title(f"{obj.family}{held}", fontsize=10)
        for ax in axes[:, k]:
            ax.set_axis_off()
    names = ", ".join(f"{i} {name}" for i, name in enumerate(cat.parts))
    fig.suptitle(f"{category}: parts {names}", fontsize=11)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def scan_figure(record: dict, path, dpi: int = 80) -> Path:
    """Write a PNG of one generated scan (a record of :func:`generate_scan`): colour image,
    depth, ground-truth parts, and the detector's mask with the leaked background points."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    H, W = (int(x) for x in record["hw"])
    color = record["color"].reshape(H, W, 3)
    depth = record["pc"][:, 2].reshape(H, W)
    seg = record["segmentation"].reshape(H, W).astype(int)
    det = record["detection"].reshape(H, W) != 0
    valid = depth > 0
    parts = np.full((H, W, 3), 0.92)
    parts[seg > 0] = PART_COLORS[np.clip(seg[seg > 0] - 1, 0, 2)]
    mask = np.full((H, W, 3), 0.92)
    mask[det & valid] = (0.55, 0.55, 0.55)
    mask[det & valid & (seg == 0)] = (0.85, 0.1, 0.1)
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.4))
    panels = [(color, "colour"), (np.where(valid, depth, np.nan), "depth z (m); white = no return"),
              (parts, "segmentation (GT parts)"), (mask, "detection: object points, red = outliers")]
    for ax, (img, title) in zip(axes, panels):
        im = ax.imshow(img, cmap="viridis" if img.ndim == 2 else None)
        if img.ndim == 2:
            fig.colorbar(im, ax=ax, fraction=0.035)
        ax.set_title(title, fontsize=10)
        ax.set_axis_off()
    fig.suptitle(f"{record['category']} instance {int(record['instance'])}, joint states "
                 f"{', '.join(f'{s:.2f}' for s in record['joint_state'])}", fontsize=11)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
