"""Oven: 0 body, 1 door; the door drops open about x at its bottom front edge.

Whatever does not move belongs to the body: a second oven's door, drawers, cooktop, controls.
The cavity behind each door is hollow, with wire racks seen through an open door.

Families (:data:`FAMILIES`): a free-standing range (cooktop burners, back guard, storage-drawer
strip), a built-in wall oven, a countertop (toaster) oven with its controls beside the door and
feet; held out: a double wall oven (two cavities stacked, one door opens, the other belongs to
the body). Sizes from 35 cm to 90 cm wide, 25 cm to 110 cm tall. Within a family: proportions,
window size and roundness, handle bar or none, knobs and display, racks, colours.
"""

from __future__ import annotations

from functools import partial

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .parts import METAL_GLOSS, rack
from .shape_rng import DARK_GLASS, METAL, PAINT, ShapeRng, shade

GLASS_GLOSS = 0.8


def _bar_handle(r: ShapeRng, x, y, z, length, color):
    stand_off = r.u(0.025, 0.045)
    pts = [(x - length / 2, y, z - 0.002), (x - length / 2, y, z + stand_off),
           (x + length / 2, y, z + stand_off), (x + length / 2, y, z - 0.002)]
    tube = M.tube(M.rounded_polyline(pts, stand_off * 0.5), r.u(0.007, 0.012), color=color, up=(0.0, 1.0, 0.0), k=10)
    return M.glossy(tube, METAL_GLOSS)


def _door(r: ShapeRng, cav_x, door_w, y_bottom, door_h, door_t, front, color, steel, window) -> list:
    """A door closing a cavity from y_bottom up; window = (share of width, share of height, roundness)."""
    win_w, win_h, roundness = window
    door = M.dished_prism((door_w, door_h - 0.004, door_t), (door_w * win_w, door_h * win_h), r.u(0.003, 0.008),
                          (0.0, -door_h * r.u(0.0, 0.08)), "z", r.u(20.0, 60.0), roundness,
                          door_t * r.u(0.0, 0.25), True, (cav_x, y_bottom + door_h / 2, front + door_t / 2), color,
                          DARK_GLASS)
    gloss = np.where(np.all(door.colors == np.asarray(DARK_GLASS, np.float32), axis=1), GLASS_GLOSS, 0.0)
    meshes = [M.Mesh(door.vertices, door.triangles, door.colors, gloss.astype(np.float32))]
    if r.chance(0.85):
        meshes.append(_bar_handle(r, cav_x, y_bottom + door_h * r.u(0.84, 0.92), front + door_t, door_w * r.u(0.6, 0.9),
                                  steel))
    return meshes


def _oven(instance: int, r: ShapeRng, kind: str) -> ArticulatedObject:
    door_t = r.u(0.025, 0.05) if kind != "countertop" else r.u(0.015, 0.03)
    cavities = 2 if kind == "double" else 1
    mid = 0.0
    if kind == "range":
        width, depth = r.u(0.5, 0.9), r.u(0.55, 0.65)
        bottom, door_h, top = r.u(max(0.08, door_t + 0.01), 0.16), r.u(0.45, 0.6), r.u(0.07, 0.14)
    elif kind == "wall":
        width, depth = r.u(0.55, 0.62), r.u(0.5, 0.56)
        bottom, door_h, top = door_t + r.u(0.01, 0.04), r.u(0.4, 0.5), r.u(0.06, 0.12)
    elif kind == "double":
        width, depth = r.u(0.55, 0.62), r.u(0.5, 0.56)
        bottom, door_h, top = door_t + r.u(0.01, 0.03), r.u(0.32, 0.42), r.u(0.06, 0.12)
        mid = r.u(0.03, 0.07)
    else:
        width, depth = r.u(0.35, 0.55), r.u(0.3, 0.45)
        bottom, door_h, top = door_t + r.u(0.005, 0.015), r.u(0.18, 0.28), r.u(0.01, 0.03)
    side = width * r.u(0.22, 0.3) if kind == "countertop" else 0.0
    height = bottom + cavities * door_h + mid + top
    finish_color = r.color(METAL[:2] + PAINT[:2])
    trim = shade(finish_color, r.u(0.5, 0.8)) if r.chance(0.6) else finish_color
    cavity = r.color(((0.12, 0.12, 0.13), (0.25, 0.22, 0.2)))
    steel = r.color(METAL)
    wall = 0.02
    front = depth / 2
    window = (r.u(0.55, 0.8), r.u(0.35, 0.6), r.u(6.0, 40.0))

    body = []
    cav_w = width - side - 2 * wall
    cav_x = -side / 2
    y_cavities = [bottom + c * (door_h + mid) for c in range(cavities)]
    for y_cav in y_cavities:
        # Each cavity box is open at the front, behind its door; solid blocks fill the rest.
        body.append(M.tray((cav_w + 2 * wall, door_h, depth), "z", wall, wall, 60.0,
                           (cav_x, y_cav + door_h / 2, 0.0), finish_color, cavity, 32))
        for k in range(r.integer(1, 2)):
            body += rack(cav_w - 0.01, depth - wall - 0.04, y_cav + door_h * (0.3 + 0.3 * k), wall / 2 - 0.01,
                         shade(steel, 0.8), r.integer(6, 12))
    if mid > 0:
        body.append(M.box((width, mid, depth), (0.0, bottom + door_h + mid / 2, 0.0), trim))
    body.append(M.box((width, bottom, depth), (0.0, bottom / 2, 0.0), trim))
    if top > 0.03:
        body.append(M.box((width, top, depth), (0.0, height - top / 2, 0.0), trim))
        knobs = r.integer(2, 6) if kind != "countertop" else 0
        for k in range(knobs):
            x = -width / 2 + width * (k + 0.5) / knobs * 0.8 + width * 0.1
            knob = M.cylinder(top * 0.22, 0.02, "z", (x, height - top / 2, front + 0.01), steel, 20, 0.003)
            body.append(M.glossy(knob, METAL_GLOSS))
        if r.chance(0.6):
            body.append(M.glossy(M.box((width * 0.15, top * 0.4, 0.004), (0.0, height - top / 2, front + 0.002),
                                       DARK_GLASS), GLASS_GLOSS))
    else:
        body.append(M.box((width, top, depth), (0.0, height - top / 2, 0.0), trim))
    if side > 0:
        panel_x = width / 2 - side / 2
        body.append(M.box((side, door_h, depth), (panel_x, bottom + door_h / 2, 0.0), trim))
        for k in range(r.integer(2, 3)):
            body.append(M.cylinder(side * 0.2, 0.015, "z", (panel_x, bottom + door_h * (0.75 - 0.3 * k), front + 0.0075),
                                   steel, 20, 0.003))
        for sx in (-1, 1):
            for sz in (-1, 1):
                body.append(M.box((0.03, 0.012, 0.03), (sx * (width / 2 - 0.04), -0.006, sz * (depth / 2 - 0.04)),
                                  (0.05, 0.05, 0.05)))
    if kind == "range":
        for sx in (-1, 1):
            for sz in (-1, 1):
                rad = width * r.u(0.07, 0.11)
                body.append(M.cylinder(rad, 0.01, "y", (sx * width * 0.24, height + 0.005, sz * depth * 0.22),
                                       (0.08, 0.08, 0.08), 24))
        if r.chance(0.7):
            guard = r.u(0.05, 0.15)
            body.append(M.box((width, guard, 0.03), (0.0, height + guard / 2, -depth / 2 + 0.015), trim))
        if r.chance(0.5):
            body.append(M.box((width * 0.4, 0.012, 0.008), (0.0, bottom * 0.7, front + 0.004), steel))

    door_w = cav_w + 2 * wall - 0.006
    moving = r.integer(0, cavities - 1)
    for c, y_cav in enumerate(y_cavities):
        meshes = _door(r, cav_x, door_w, y_cav, door_h, door_t, front, finish_color, steel, window)
        if c == moving:
            door, hinge = meshes, ((cav_x, y_cav, front), (1.0, 0.0, 0.0), (0.2, 1.57))
        else:
            body += meshes
    return finish("oven", instance, [body, door], [hinge])


FAMILIES = (
    Family("range", partial(_oven, kind="range"), "free-standing range: cooktop burners, back guard, drawer strip"),
    Family("wall", partial(_oven, kind="wall"), "built-in wall oven: knobs and display over the door"),
    Family("countertop", partial(_oven, kind="countertop"), "countertop oven: controls beside the door, feet"),
    Family("double", partial(_oven, kind="double"), "double wall oven: two cavities stacked, one door opens",
           held_out=True),
)
