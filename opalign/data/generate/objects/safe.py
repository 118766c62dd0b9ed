"""Boxes with a side-hinged door: 0 box, 1 door; the door turns about y at its left OR right
vertical edge (the object's front; both occur). Whatever does not move belongs to the box:
other doors, drawers, shelves, controls.

Families (:data:`FAMILIES`): a safe (thick walls, dial or keypad, lever or spoke wheel), a
microwave (flat box, window door hinged at the left, control panel, turntable), a cupboard
(one of one or two doors, inner shelves, plinth or feet, low sideboard to tall wardrobe), a row
of 1-3 metal lockers (vent slots, one door opens); held out: a fridge (thick insulated door with
bins, glass shelves, crisper drawer, sometimes a freezer door above or below). Sizes: 30-120 cm
wide, 25-190 cm tall, 28-70 cm deep.
"""

from __future__ import annotations

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .parts import METAL_GLOSS, carcass, draw_handle, feet, handle_meshes, plinth
from .shape_rng import DARK_GLASS, METAL, PAINT, WOOD, ShapeRng, shade

GLASS_GLOSS = 0.8


def _hinge(pivot_x: float, cy: float, pivot_z: float, sign: float):
    """The joint tuple of a door hinged at x = pivot_x (sign +1 at +x, -1 at -x)."""
    return (pivot_x, cy, pivot_z), (0.0, sign, 0.0), (0.2, 2.0)


def _safe(instance: int, r: ShapeRng) -> ArticulatedObject:
    width = r.u(0.30, 0.60)
    height = r.u(0.25, 0.70)
    depth = r.u(0.28, 0.55)
    wall = r.u(0.02, 0.05)
    door_t = r.u(0.03, 0.07)
    paint = r.color(PAINT)
    inside = r.color(((0.25, 0.25, 0.27), (0.5, 0.1, 0.1), (0.55, 0.55, 0.5)))
    steel = r.color(METAL)
    right_hinge = r.chance(0.5)
    hinge_sign = 1.0 if right_hinge else -1.0
    feet = r.u(0.01, 0.03) if r.chance(0.4) else 0.0
    y0 = feet

    box = [M.tray((width, height, depth), "z", wall, wall, r.u(30.0, 80.0), (0.0, y0 + height / 2, 0.0), paint,
                  inside, 64, 1.0, wall * r.u(0.0, 0.4))]
    if r.chance(0.5):
        box.append(M.box((width - 2 * wall, 0.008, depth - 2 * wall),
                         (0.0, y0 + height * r.u(0.4, 0.6), 0.0), shade(inside, 0.8)))
    if feet > 0:
        for sx in (-1, 1):
            for sz in (-1, 1):
                box.append(M.cylinder(0.015, feet, "y", (sx * (width / 2 - 0.03), feet / 2, sz * (depth / 2 - 0.03)),
                                      (0.08, 0.08, 0.08), 12))

    overlay = r.chance(0.5)
    if overlay:
        dw, dh = width - 0.004, height - 0.004
        z_back = depth / 2
        pivot_x = hinge_sign * width / 2
    else:
        dw, dh = width - 2 * wall - 0.004, height - 2 * wall - 0.004
        z_back = depth / 2 - door_t
        pivot_x = hinge_sign * (width / 2 - wall)
    z_front = z_back + door_t
    pivot_z = z_back if overlay else z_front
    cy = y0 + height / 2
    door = [M.prism((dw, dh, door_t), "z", r.u(30.0, 80.0), door_t * r.u(0.0, 0.3),
                    (pivot_x - hinge_sign * (0.002 + dw / 2), cy, z_back + door_t / 2), paint)]
    cx = pivot_x - hinge_sign * (0.002 + dw / 2)
    # Controls sit towards the free edge of the door.
    ctrl_x = cx - hinge_sign * dw * r.u(0.1, 0.25)
    if r.chance(0.5):
        dial_r = min(dw, dh) * r.u(0.08, 0.13)
        door.append(M.cylinder(dial_r, 0.015, "z", (ctrl_x, cy + dh * 0.15, z_front + 0.0075), steel, 32, 0.004))
    else:
        kw, kh = min(dw, dh) * 0.25, min(dw, dh) * 0.3
        door.append(M.box((kw, kh, 0.012), (ctrl_x, cy + dh * 0.18, z_front + 0.006), (0.1, 0.1, 0.11)))
        for i in range(3):
            for j in range(4):
                door.append(M.box((kw * 0.2, kh * 0.13, 0.004),
                                  (ctrl_x + (i - 1) * kw * 0.28, cy + dh * 0.18 + (j - 1.5) * kh * 0.2, z_front + 0.013),
                                  (0.75, 0.75, 0.75)))
    if r.chance(0.5):
        hub = min(dw, dh) * 0.05
        y_h = cy - dh * 0.12
        door.append(M.cylinder(hub, 0.03, "z", (ctrl_x, y_h, z_front + 0.015), steel, 20))
        spokes = r.integer(3, 5)
        arm = min(dw, dh) * r.u(0.12, 0.18)
        for k in range(spokes):
            a = 2 * np.pi * k / spokes + r.u(0, 0.5)
            end = (ctrl_x + arm * np.cos(a), y_h + arm * np.sin(a), z_front + 0.03)
            door.append(M.tube(np.array([(ctrl_x, y_h, z_front + 0.03), end]), 0.005, color=steel, k=8))
            door.append(M.cylinder(0.009, 0.02, "z", end, steel, 12))
    else:
        lever = min(dw, dh) * r.u(0.15, 0.25)
        y_h = cy - dh * 0.1
        door.append(M.cylinder(0.012, 0.03, "z", (ctrl_x, y_h, z_front + 0.015), steel, 16))
        door.append(M.prism((lever, 0.018, 0.015), "x", 6.0, 0.003, (ctrl_x + hinge_sign * lever / 2, y_h, z_front + 0.035),
                            steel, 16))
    if r.chance(0.6):
        for k in range(r.integer(2, 3)):
            y = y0 + height * (0.2 + 0.6 * k / 2)
            box.append(M.cylinder(0.01, height * 0.12, "y", (pivot_x + hinge_sign * 0.006, y, pivot_z), steel, 12))

    return finish("safe", instance, [box, door], [_hinge(pivot_x, cy, pivot_z, hinge_sign)])


def _microwave(instance: int, r: ShapeRng) -> ArticulatedObject:
    width, height, depth = r.u(0.44, 0.6), r.u(0.26, 0.36), r.u(0.33, 0.45)
    panel_w = width * r.u(0.2, 0.3)
    color = r.color(((0.9, 0.9, 0.9), (0.1, 0.1, 0.1), (0.6, 0.6, 0.62)))
    inside = r.color(((0.85, 0.85, 0.8), (0.55, 0.55, 0.55)))
    feet_h = r.u(0.008, 0.02)
    cav_w = width - panel_w
    wall = 0.012
    box = [M.tray((width, height, depth), "z", wall, wall, 60.0, (0.0, feet_h + height / 2, 0.0), color, inside, 48)]
    # The control panel fills the cavity's right side, flush with the door's front.
    door_t = r.u(0.03, 0.05)
    front = depth / 2
    px = width / 2 - panel_w / 2
    box.append(M.box((panel_w - 0.004, height - 0.004, door_t), (px, feet_h + height / 2, front + door_t / 2), color))
    z_panel = front + door_t + 0.0015
    box.append(M.glossy(M.box((panel_w * 0.7, height * 0.12, 0.003), (px, feet_h + height * 0.82, z_panel), DARK_GLASS),
                        GLASS_GLOSS))
    for i in range(r.integer(2, 4)):
        for j in range(3):
            box.append(M.box((panel_w * 0.18, height * 0.06, 0.003),
                             (px + (j - 1) * panel_w * 0.25, feet_h + height * (0.65 - 0.1 * i), z_panel),
                             shade(color, 0.7)))
    if r.chance(0.5):
        box.append(M.cylinder(panel_w * 0.18, 0.015, "z", (px, feet_h + height * 0.25, front + door_t + 0.0075),
                              shade(color, 0.6), 24))
    box.append(M.glossy(M.cylinder(min(cav_w, depth) * 0.38, 0.006, "y", (-width / 2 + cav_w / 2, feet_h + wall + 0.01,
                                                                           0.0), (0.3, 0.32, 0.3)), GLASS_GLOSS))
    box += feet(width, depth, feet_h, (0.05, 0.05, 0.05), r, inset=0.04)
    # The door: a frame around a window, hinged at the left (-x) edge.
    dw, dh = cav_w - 0.004, height - 0.004
    pivot_x = -width / 2
    cx, cy = pivot_x + 0.002 + dw / 2, feet_h + height / 2
    door = M.dished_prism((dw, dh, door_t), (dw * r.u(0.6, 0.75), dh * r.u(0.6, 0.75)), door_t * 0.3,
                          (-dw * 0.05, 0.0), "z", 40.0, 20.0, 0.0, True, (cx, cy, front + door_t / 2), color,
                          DARK_GLASS)
    gloss = np.where(np.all(door.colors == np.asarray(DARK_GLASS, np.float32), axis=1), GLASS_GLOSS, 0.0)
    door = [M.Mesh(door.vertices, door.triangles, door.colors, gloss.astype(np.float32))]
    handle = draw_handle(r, ("bar", "recess", "edge"), color=shade(color, 0.8))
    door += handle_meshes(handle, (cx + dw / 2 - 0.03, cy, front + door_t), dw, dh * 0.6, vertical=True)
    return finish("safe", instance, [box, door], [_hinge(pivot_x, cy, front, -1.0)])


def _cupboard(instance: int, r: ShapeRng) -> ArticulatedObject:
    tall = r.chance(0.5)
    width = r.u(0.4, 0.9) if tall else r.u(0.6, 1.2)
    height = r.u(1.2, 1.9) if tall else r.u(0.5, 0.9)
    depth = r.u(0.35, 0.6)
    panel = r.u(0.016, 0.022)
    wood = r.color(WOOD if r.chance(0.6) else PAINT)
    front = wood if r.chance(0.6) else r.color(PAINT)
    inside = shade(wood, 0.6)
    base_h = r.u(0.0, 0.12)
    top_t = panel * r.u(1.0, 2.0)
    box = carcass(width, height - base_h, depth, panel, base_h, wood, inside, r.u(0.0, 0.03), top_t)
    if base_h > 0.04 and r.chance(0.5):
        box += feet(width, depth, base_h, shade(wood, 0.7), r, inset=0.03)
    elif base_h > 0:
        box += plinth(width, depth, base_h, r.u(0.0, 0.05), shade(wood, 0.7), -depth / 2)
    y_in0, y_in1 = base_h + panel, height - top_t
    for k in range(r.integer(1, 4)):  # shelves, seen through the open door
        y = y_in0 + (y_in1 - y_in0) * (k + 1) / (k + 2 + r.u(0.0, 1.0))
        box.append(M.box((width - 2 * panel, panel, depth - panel * 1.2), (0.0, y, panel * 0.3), wood))
    doors = 2 if width > 0.55 and r.chance(0.7) else 1
    overlay = r.chance(0.6)
    door_t, gap = r.u(0.016, 0.024), r.u(0.002, 0.004)
    handle = draw_handle(r, ("bar", "knob", "edge", "arc"))
    inner_w = width - 2 * panel
    if overlay:
        dw, dh, z_back = width / doors - gap, height - base_h - gap, depth / 2
    else:
        dw, dh, z_back = inner_w / doors - gap, y_in1 - y_in0 - 2 * gap, depth / 2 - door_t
    cy = (y_in0 + y_in1) / 2 if not overlay else base_h + (height - base_h) / 2
    moving = r.integer(0, doors - 1)
    door = None
    for d in range(doors):
        # One door: hinged at its own side; two doors: at the outer sides, meeting in the middle.
        sign = (1.0 if r.chance(0.5) else -1.0) if doors == 1 else (-1.0 if d == 0 else 1.0)
        edge = sign * (width / 2 if overlay else inner_w / 2)
        cx = edge - sign * (gap / 2 + dw / 2)
        meshes = [M.box((dw, dh, door_t), (cx, cy, z_back + door_t / 2), front)]
        if r.chance(0.3):  # a raised panel
            meshes.append(M.prism((dw * 0.75, dh * 0.8, 0.006), "z", 30.0, 0.003, (cx, cy, z_back + door_t + 0.003),
                                  shade(front, 0.95), 32))
        grip = (cx - sign * (dw / 2 - 0.04), cy + dh * (0.0 if tall else 0.2), z_back + door_t)
        meshes += handle_meshes(handle, grip, dw, min(dh * 0.4, 0.3), vertical=True)
        if d == moving:
            door, pivot = meshes, (edge, sign)
        else:
            box += meshes
    pivot_z = z_back if overlay else z_back + door_t
    return finish("safe", instance, [box, door], [_hinge(pivot[0], cy, pivot_z, pivot[1])])


def _lockers(instance: int, r: ShapeRng) -> ArticulatedObject:
    n = r.integer(1, 3)
    unit_w, height, depth = r.u(0.3, 0.4), r.u(1.2, 1.85), r.u(0.4, 0.5)
    width = n * unit_w
    paint = r.color(((0.55, 0.56, 0.58), (0.2, 0.3, 0.45), (0.3, 0.4, 0.3), (0.8, 0.5, 0.1), (0.85, 0.85, 0.82)))
    panel = 0.012
    base_h = r.u(0.0, 0.1)
    box = carcass(width, height - base_h, depth, panel, base_h, paint, shade(paint, 0.6))
    if base_h > 0:
        box += plinth(width, depth, base_h, 0.0, shade(paint, 0.5), -depth / 2)
    for k in range(1, n):
        box.append(M.box((panel, height - base_h - 2 * panel, depth - panel),
                         (-width / 2 + k * unit_w, base_h + (height - base_h) / 2, panel / 2), paint))
    shelf_y = height - r.u(0.2, 0.35)
    box.append(M.box((width - 2 * panel, panel, depth - panel), (0.0, shelf_y, panel / 2), paint))
    door_t, gap = 0.015, 0.003
    handle = draw_handle(r, ("recess", "edge", "bar"))
    sign = 1.0 if r.chance(0.5) else -1.0  # lockers of a row hinge on the same side
    moving = r.integer(0, n - 1)
    dw, dh = unit_w - 2 * gap - panel, height - base_h - 2 * panel - 2 * gap
    cy = base_h + (height - base_h) / 2
    door = None
    for k in range(n):
        cx = -width / 2 + (k + 0.5) * unit_w
        edge = cx + sign * (dw / 2 + gap)
        meshes = [M.box((dw, dh, door_t), (cx, cy, depth / 2 - door_t / 2), paint)]
        for y in (cy + dh * 0.35, cy - dh * 0.35):  # vent slots
            for s_ in range(r.integer(3, 6)):
                meshes.append(M.box((dw * 0.5, 0.006, 0.002), (cx, y + (s_ - 2) * 0.02, depth / 2 + 0.001),
                                    (0.05, 0.05, 0.05)))
        meshes += handle_meshes(handle, (cx - sign * (dw / 2 - 0.04), cy + dh * 0.05, depth / 2), dw, 0.25,
                                vertical=True)
        if k == moving:
            door, pivot_x = meshes, edge
        else:
            box += meshes
    return finish("safe", instance, [box, door], [_hinge(pivot_x, cy, depth / 2, sign)])


def _fridge(instance: int, r: ShapeRng) -> ArticulatedObject:
    mini = r.chance(0.3)
    width = r.u(0.45, 0.55) if mini else r.u(0.55, 0.75)
    height = r.u(0.8, 0.9) if mini else r.u(1.4, 1.85)
    depth = r.u(0.5, 0.6) if mini else r.u(0.6, 0.7)
    color = r.color(((0.92, 0.92, 0.9), (0.6, 0.61, 0.63), (0.12, 0.12, 0.13), (0.7, 0.1, 0.1)))
    liner = r.color(((0.92, 0.92, 0.9), (0.8, 0.82, 0.85)))
    steel = r.chance(0.4)
    gloss = METAL_GLOSS * 0.5 if steel else 0.0
    feet_h = r.u(0.01, 0.03)
    wall = r.u(0.035, 0.05)
    door_t = r.u(0.05, 0.07)
    body_d = depth - door_t
    z0 = -depth / 2 + body_d / 2
    front = z0 + body_d / 2
    freezer = None if mini else r.choice(("top", "bottom", "none"))
    split = height * (r.u(0.25, 0.32) if freezer == "top" else r.u(0.3, 0.4))
    y0, y1 = feet_h, feet_h + height
    if freezer == "top":
        fresh = (y0, y1 - split)
    elif freezer == "bottom":
        fresh = (y0 + split, y1)
    else:
        fresh = (y0, y1)
    box = [M.tray((width, height, body_d), "z", wall, wall, 60.0, (0.0, feet_h + height / 2, z0), color, liner, 48)]
    if freezer in ("top", "bottom"):
        y_mid = fresh[0] if freezer == "bottom" else fresh[1]
        box.append(M.box((width - 2 * wall, wall, body_d - wall), (0.0, y_mid, z0 + wall / 2), liner))
    lo, hi = fresh[0] + wall, fresh[1] - wall
    bins_d = r.u(0.08, 0.12)
    shelf_d = body_d - wall - bins_d - 0.02
    for k in range(r.integer(2, 4)):
        y = lo + (hi - lo) * (k + 1) / 5.0 + 0.1 * (hi - lo) * r.u(0.0, 0.5)
        box.append(M.glossy(M.box((width - 2 * wall, 0.006, shelf_d), (0.0, y, -depth / 2 + wall + shelf_d / 2),
                                  (0.55, 0.6, 0.6)), GLASS_GLOSS))
    crisper_h = (hi - lo) * 0.18
    box.append(M.tray((width - 2 * wall - 0.01, crisper_h, shelf_d), "y", 0.004, 0.004, 40.0,
                      (0.0, lo + crisper_h / 2, -depth / 2 + wall + shelf_d / 2), (0.75, 0.8, 0.8),
                      (0.7, 0.75, 0.75), 24))
    box += feet(width, body_d, feet_h, (0.1, 0.1, 0.1), r, inset=0.05, z_centre=z0)
    sign = 1.0 if r.chance(0.5) else -1.0
    handle = draw_handle(r, ("bar", "edge", "recess"), scale=2.0, color=r.color(METAL) if steel else shade(color, 0.8))

    def door_meshes(ylo, yhi, bins: bool, toward: float):
        """A full-width door from ylo to yhi; its handle sits towards the other door (``toward``
        +1 up, -1 down, 0 centred)."""
        dh = yhi - ylo - 0.006
        cy = (ylo + yhi) / 2
        out = [M.glossy(M.prism((width - 0.004, dh, door_t), "z", 40.0, door_t * r.u(0.05, 0.2),
                                (0.0, cy, front + door_t / 2), color, 48), gloss)]
        # The gasket, and the bins on the inner face, inside the opening when the door is shut.
        out.append(M.box((width - 2 * wall + 0.02, dh - 0.02, 0.008), (0.0, cy, front - 0.004), (0.3, 0.3, 0.3)))
        if bins:
            for k in range(r.integer(2, 4)):
                y = ylo + (yhi - ylo) * (0.15 + 0.22 * k)
                out.append(M.tray((width - 2 * wall - 0.03, 0.07, bins_d - 0.01), "y", 0.003, 0.003, 40.0,
                                  (0.0, y, front - 0.008 - bins_d / 2), liner, shade(liner, 0.85), 24))
        out += handle_meshes(handle, (-sign * (width / 2 - 0.05), cy + toward * dh * 0.3, front + door_t), width,
                             min(dh * 0.6, 0.45), vertical=True)
        return out, cy

    toward = {"top": 1.0, "bottom": -1.0, "none": 0.0, None: 0.0}[freezer]
    door, cy = door_meshes(fresh[0], fresh[1], True, toward)
    if freezer == "top":
        box += door_meshes(fresh[1], y1, False, -1.0)[0]
    elif freezer == "bottom":
        box += door_meshes(y0, fresh[0], False, 1.0)[0]
    return finish("safe", instance, [box, door], [_hinge(sign * width / 2, cy, front, sign)])


FAMILIES = (
    Family("safe", _safe, "safe: thick walls, inset or overlay door, dial or keypad, lever or spoke wheel"),
    Family("microwave", _microwave, "microwave: flat box, window door hinged at the left, control panel, turntable"),
    Family("cupboard", _cupboard, "cupboard: one of 1-2 doors moves, inner shelves, plinth or feet, low to tall"),
    Family("lockers", _lockers, "row of 1-3 metal lockers: vent slots, a hat shelf, one door opens"),
    Family("fridge", _fridge, "fridge: thick door with bins, glass shelves, crisper, freezer door above or below",
           held_out=True),
)
