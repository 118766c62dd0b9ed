"""Front-loading washing machines and dryers: 0 body, 1 door; the door turns about y at its left
or right edge (both occur).

Whatever does not move belongs to the body: a second machine's door, the controls, the drawer.
The front plate has a round opening onto a hollow drum, so an open door shows the drum.

Families (:data:`FAMILIES`): a front-loading washer (round door ring with a glass bowl, control
strip, detergent drawer), a tumble dryer (a square-cornered door with a flat round window), a
coin-operated laundromat washer (steel, sloped console, chrome ring); held out: a washer and a
dryer stacked (one door opens, the other belongs to the body). Sizes: 45-70 cm wide, 65-185 cm
tall, 45-70 cm deep, doors 30-50 cm across.
"""

from __future__ import annotations

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .parts import METAL_GLOSS
from .shape_rng import DARK_GLASS, METAL, PAINT, ShapeRng, shade

GLASS_GLOSS = 0.8
WHITE_GOODS = PAINT[:3] + ((0.9, 0.9, 0.92),)


def _machine(r: ShapeRng, y0: float, width: float, height: float, depth: float, color, door_kind: str,
             console: float = 0.0, hinge_sign: float | None = None):
    """One machine standing at y0: (body meshes, door meshes, joint tuple).

    door_kind  "round" (a ring with a glass bowl), "square" (a slab with a flat round window) or
               "chrome" (a thick glossy ring)
    console    metres by which a sloped control console rises above ``height`` at the back
    """
    trim = shade(color, r.u(0.6, 0.9))
    steel = r.color(METAL)
    plate_t = 0.02
    strip = r.u(0.08, 0.13) if console == 0 else 0.03
    front = depth / 2
    panel_top = y0 + height - strip
    door_r = min(width * r.u(0.32, 0.4), (panel_top - y0) * 0.42)
    hole_r = door_r * r.u(0.7, 0.8)
    door_cx = r.u(-0.02, 0.02)
    door_cy = y0 + (panel_top - y0) * r.u(0.42, 0.55)
    door_cy = float(np.clip(door_cy, y0 + door_r + 0.02, panel_top - door_r - 0.01))

    body = []
    for sx in (-1, 1):
        body.append(M.box((0.015, height, depth), (sx * (width / 2 - 0.0075), y0 + height / 2, 0.0), color))
    body.append(M.box((width, 0.015, depth), (0.0, y0 + height - 0.0075, 0.0), color))
    body.append(M.box((width, 0.015, depth), (0.0, y0 + 0.0075, 0.0), color))
    body.append(M.box((width, height, 0.015), (0.0, y0 + height / 2, -depth / 2 + 0.0075), color))
    plate_h = panel_top - y0
    body.append(M.plate_with_hole((width, plate_h, plate_t), hole_r,
                                  (door_cx, door_cy - (y0 + plate_h / 2)), "z", 40.0,
                                  (0.0, y0 + plate_h / 2, front - plate_t / 2), color, trim))
    drum_depth = depth * r.u(0.5, 0.7)
    drum = np.stack([M.place(hole_r * M.ray_directions(48), 0.0, "z", (door_cx, door_cy, front - plate_t)),
                     M.place(hole_r * 0.97 * M.ray_directions(48), 0.0, "z",
                             (door_cx, door_cy, front - plate_t - drum_depth))])
    body.append(M.glossy(M.loft(drum, steel, cap_end=True), METAL_GLOSS * 0.5))
    # The strip stands 4 mm proud of the cabinet so that no two faces of different colour coincide.
    body.append(M.box((width, strip, 0.034), (0.0, panel_top + strip / 2, front - 0.013), trim))
    if console > 0:
        # A sloped console: a wedge across the top, high at the back (outline in (z, y)).
        c_d = depth * r.u(0.3, 0.45)
        wedge = np.array([(-depth / 2, y0 + height), (-depth / 2 + c_d, y0 + height),
                          (-depth / 2 + c_d * 0.8, y0 + height + console), (-depth / 2, y0 + height + console)])
        body.append(M.extrude(wedge, -width / 2, width / 2, "x", color=trim))
        body.append(M.box((0.08, 0.1, 0.03), (width * 0.25, y0 + height - strip - 0.08, front + 0.015), steel))
    else:
        body.append(M.glossy(M.cylinder(strip * 0.3, 0.025, "z", (width * r.u(0.15, 0.3), panel_top + strip / 2,
                                                                  front + 0.0125), steel, 28, 0.004), METAL_GLOSS))
        if r.chance(0.7):
            body.append(M.glossy(M.box((width * 0.18, strip * 0.4, 0.005), (width * r.u(-0.05, 0.05),
                                                                             panel_top + strip / 2, front + 0.0045),
                                       DARK_GLASS), GLASS_GLOSS))
        if r.chance(0.7):
            body.append(M.box((width * 0.3, strip * 0.7, 0.008), (-width * 0.32, panel_top + strip / 2, front + 0.006),
                              shade(color, 0.92)))
        for k in range(r.integer(0, 4)):
            body.append(M.cylinder(0.006, 0.006, "z", (width * (0.35 + 0.04 * k), panel_top + strip / 2, front + 0.006),
                                   (0.2, 0.2, 0.2), 10))

    ring_t = r.u(0.03, 0.07)
    ring_color = steel if door_kind == "chrome" else r.color(((0.85, 0.85, 0.87), (0.2, 0.2, 0.22), (0.6, 0.62, 0.65)))
    ring_gloss = METAL_GLOSS if door_kind == "chrome" else 0.0
    inner_r = door_r * r.u(0.68, 0.8)
    k = 64
    dirs = M.ray_directions(k)
    c = np.array([door_cx, door_cy, front])
    tint = DARK_GLASS if r.chance(0.6) else shade(ring_color, 0.4)
    if door_kind == "square":
        slab_t = r.u(0.02, 0.035)
        slab = M.dished_prism((2 * door_r, 2 * door_r, slab_t), (2 * inner_r, 2 * inner_r), slab_t * 0.5, (0.0, 0.0),
                              "z", r.u(4.0, 8.0), 2.0, slab_t * 0.2, True, (door_cx, door_cy, front + slab_t / 2),
                              ring_color, tint)
        gloss = np.where(np.all(slab.colors == np.asarray(tint, np.float32), axis=1), GLASS_GLOSS, 0.0)
        door = [M.Mesh(slab.vertices, slab.triangles, slab.colors, gloss.astype(np.float32))]
        ring_t = slab_t
    else:
        # The door ring: a loop of rings (outer front, inner front, inner back, outer back).
        if door_kind == "chrome":
            ring_t *= 1.3
        ring = np.stack([M.place(door_r * dirs, ring_t * 0.8, "z", c), M.place(inner_r * dirs, ring_t, "z", c),
                         M.place(inner_r * dirs, 0.004, "z", c), M.place(door_r * 0.96 * dirs, 0.002, "z", c)])
        door = [M.glossy(M.loft(ring, ring_color, closed=True), ring_gloss)]
        bulge = r.u(0.0, 0.04)
        glass_rings = [M.place(inner_r * np.sqrt(max(1 - f * f, 0.0)) * dirs, 0.004 - bulge * f, "z", c)
                       for f in np.linspace(0.0, 0.95, 6)]
        door.append(M.glossy(M.loft(np.stack(glass_rings), tint, cap_end=True), GLASS_GLOSS))
    hinge_sign = (1.0 if r.chance(0.5) else -1.0) if hinge_sign is None else hinge_sign
    handle_x = door_cx - hinge_sign * door_r * 0.92
    door.append(M.box((0.03, door_r * 0.5, ring_t * 0.6), (handle_x, door_cy, front + ring_t * 0.55), trim))
    pivot = (door_cx + hinge_sign * (door_r + 0.012), door_cy, front)
    body.append(M.box((0.03, door_r * 0.6, 0.012), (pivot[0] - hinge_sign * 0.01, door_cy, front + 0.006), trim))
    # The hinge arm joins the door ring to the pivot, in front of the body's hinge block.
    door.append(M.box((0.035, door_r * 0.35, 0.015), (pivot[0] - hinge_sign * 0.0175, door_cy, front + 0.0195),
                      ring_color))
    return body, door, (pivot, (0.0, hinge_sign, 0.0), (0.2, 1.9))


def _feet(width: float, depth: float, height: float) -> list:
    return [M.cylinder(0.02, height, "y", (sx * (width / 2 - 0.05), height / 2, sz * (depth / 2 - 0.05)),
                       (0.1, 0.1, 0.1), 12) for sx in (-1, 1) for sz in (-1, 1)]


def _washer(instance: int, r: ShapeRng) -> ArticulatedObject:
    compact = r.chance(0.3)
    width = r.u(0.45, 0.5) if compact else r.u(0.55, 0.65)
    height = r.u(0.65, 0.72) if compact else r.u(0.8, 0.9)
    depth = r.u(0.45, 0.65)
    feet = r.u(0.01, 0.025)
    body, door, joint = _machine(r, feet, width, height, depth, r.color(WHITE_GOODS), "round")
    return finish("washer", instance, [body + _feet(width, depth, feet), door], [joint])


def _dryer(instance: int, r: ShapeRng) -> ArticulatedObject:
    width, height, depth = r.u(0.55, 0.65), r.u(0.8, 0.9), r.u(0.55, 0.65)
    feet = r.u(0.01, 0.025)
    body, door, joint = _machine(r, feet, width, height, depth, r.color(WHITE_GOODS), "square")
    return finish("washer", instance, [body + _feet(width, depth, feet), door], [joint])


def _laundromat(instance: int, r: ShapeRng) -> ArticulatedObject:
    width, height, depth = r.u(0.6, 0.7), r.u(0.75, 0.85), r.u(0.6, 0.7)
    color = r.color(METAL[:2] + ((0.9, 0.9, 0.92),))
    plinth = r.u(0.05, 0.1)
    body, door, joint = _machine(r, plinth, width, height, depth, color, "chrome", console=r.u(0.08, 0.14))
    body.append(M.box((width - 0.02, plinth, depth - 0.04), (0.0, plinth / 2, -0.02), (0.12, 0.12, 0.12)))
    return finish("washer", instance, [body, door], [joint])


def _stacked(instance: int, r: ShapeRng) -> ArticulatedObject:
    width, depth = r.u(0.55, 0.65), r.u(0.55, 0.65)
    h_low, h_up = r.u(0.8, 0.88), r.u(0.75, 0.85)
    feet = r.u(0.01, 0.025)
    color = r.color(WHITE_GOODS)
    sign = 1.0 if r.chance(0.5) else -1.0
    low = _machine(r, feet, width, h_low, depth, color, "round", hinge_sign=sign)
    # A stacking kit: a thin frame between the two machines.
    kit = M.box((width + 0.004, 0.02, depth), (0.0, feet + h_low + 0.01, 0.0), shade(color, 0.8))
    up = _machine(r, feet + h_low + 0.02, width, h_up, depth, color, r.choice(("round", "square")), hinge_sign=sign)
    moving, still = (low, up) if r.chance(0.5) else (up, low)
    body = moving[0] + still[0] + still[1] + [kit] + _feet(width, depth, feet)
    return finish("washer", instance, [body, moving[1]], [moving[2]])


FAMILIES = (
    Family("washer", _washer, "front-loading washer: round door ring with a glass bowl, control strip, drawer"),
    Family("dryer", _dryer, "tumble dryer: square-cornered door slab with a flat round window"),
    Family("laundromat", _laundromat, "coin-operated washer: steel, sloped console, chrome door ring, plinth"),
    Family("stacked", _stacked, "washer and dryer stacked: one door opens, the other belongs to the body",
           held_out=True),
)
