"""Cabinets with drawers: 0 cabinet (carcass, every closed drawer and door), 1 the drawer that slides.

Whatever does not move belongs to the cabinet: the other drawers, doors, worktops, lids. The
carcass is built from panels, so the slot of a pulled-out drawer is an open cavity. The
prismatic joint runs along +z through the moving drawer; its state range is 0..0.8 of that
drawer's depth (front panel to back, handle excluded).

Families (:data:`FAMILIES`): a chest of drawers, a metal filing cabinet, a nightstand on legs
with an open shelf, an apothecary chest of many small drawers; held out: a kitchen base unit
(drawers over doors, plinth, worktop) and a metal tool chest (many shallow drawers, casters).
Sizes: 35-120 cm wide, 25-135 cm tall, 30-70 cm deep.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .parts import Handle, carcass, draw_handle, feet, handle_meshes, plinth
from .shape_rng import METAL, PAINT, WOOD, ShapeRng, shade

TOOL_PAINT = ((0.7, 0.1, 0.08), (0.1, 0.1, 0.11), (0.12, 0.25, 0.55), (0.55, 0.56, 0.58))
FILING_PAINT = ((0.55, 0.56, 0.58), (0.78, 0.76, 0.7), (0.15, 0.15, 0.16), (0.9, 0.9, 0.88))


@dataclass(frozen=True)
class _Look:
    """What every front of one cabinet shares: inset or overlay, thickness, gap, colours, handle."""

    overlay: bool
    front_t: float
    gap: float
    panel: float
    color: np.ndarray
    box_color: np.ndarray
    handle: Handle
    label: bool = False  # a label holder above the handle (filing cabinets)


@dataclass(frozen=True)
class _Cell:
    """An opening of the carcass front: centre (x, y) and inner width / height, metres."""

    x: float
    y: float
    w: float
    h: float


def _front_box(cell: _Cell, zf: float, look: _Look) -> tuple[float, float, float]:
    """(front width, front height, z of the front's outer face) of a front closing ``cell``."""
    if look.overlay:
        return cell.w + look.panel - look.gap, cell.h + look.panel - look.gap, zf + look.front_t
    return cell.w - 2 * look.gap, cell.h - 2 * look.gap, zf


def _drawer(cell: _Cell, zf: float, inner_depth: float, look: _Look) -> tuple[list, float]:
    """The meshes of a drawer in ``cell`` (front, box, handle) and its depth (front to back)."""
    fw, fh, z_front = _front_box(cell, zf, look)
    box_w, box_h = cell.w - 0.01, cell.h * 0.78
    box_d = inner_depth - (0.0 if look.overlay else look.front_t) - 0.01
    z_box_front = z_front - look.front_t
    meshes = [M.box((fw, fh, look.front_t), (cell.x, cell.y, z_front - look.front_t / 2), look.color),
              M.tray((box_w, box_h, box_d), "y", 0.008, 0.008, 60.0,
                     (cell.x, cell.y - cell.h / 2 + box_h / 2 + 0.003, z_box_front - box_d / 2),
                     look.box_color, shade(look.box_color, 0.8), 24)]
    h = look.handle
    y_handle = cell.y + (fh * 0.25 if h.kind == "arc" else 0.0)
    if h.kind == "edge":
        y_handle = cell.y + fh / 2 - h.radius / 2
    meshes += handle_meshes(h, (cell.x, y_handle, z_front), fw, fh)
    if look.label:
        meshes.append(M.box((min(0.08, fw * 0.4), min(0.025, fh * 0.2), 0.003),
                            (cell.x, y_handle + min(0.04, fh * 0.3), z_front + 0.0015), shade(look.color, 1.4)))
    return meshes, look.front_t + box_d


def _door(cell: _Cell, zf: float, look: _Look, hinge_left: bool) -> list:
    """A closed door in ``cell`` (it never moves: it belongs to the cabinet), handle at its free edge."""
    fw, fh, z_front = _front_box(cell, zf, look)
    free = 1.0 if hinge_left else -1.0
    meshes = [M.box((fw, fh, look.front_t), (cell.x, cell.y, z_front - look.front_t / 2), look.color)]
    h = look.handle
    x = cell.x + free * (fw / 2 - max(0.03, h.length if h.kind == "knob" else h.radius * 2 + 0.02))
    y = cell.y + fh * 0.3
    meshes += handle_meshes(h, (x, y, z_front), fw, min(fh * 0.5, 0.3), vertical=True)
    return meshes


def _rows(x0: float, x1: float, y0: float, y1: float, heights, cols, panel: float, depth: float, color):
    """Cells of a front region split into rows (relative ``heights``, top row first) of ``cols[i]``
    columns each, and the divider panels between them, from z = -depth/2 + panel to the front."""
    heights = np.asarray(heights, float)
    inner = y1 - y0 - (len(heights) - 1) * panel
    hs = inner * heights / heights.sum()
    cells, dividers = [], []
    z_div, d_div = panel / 2, depth - panel
    top = y1
    for i, (h, n) in enumerate(zip(hs, cols)):
        if i > 0:
            dividers.append(M.box((x1 - x0, panel, d_div), ((x0 + x1) / 2, top - panel / 2, z_div), color))
            top -= panel
        cw = (x1 - x0 - (n - 1) * panel) / n
        for c in range(n):
            cx = x0 + c * (cw + panel) + cw / 2
            cells.append(_Cell(cx, top - h / 2, cw, h))
            if c > 0:
                dividers.append(M.box((panel, h, d_div), (cx - cw / 2 - panel / 2, top - h / 2, z_div), color))
        top -= h
    return cells, dividers


def _assemble(instance, body, cells, zf, inner_depth, look, moving) -> ArticulatedObject:
    """Put a drawer in every cell; the one at index ``moving`` is part 1, the others join ``body``."""
    drawer, joint = None, None
    for i, cell in enumerate(cells):
        meshes, d = _drawer(cell, zf, inner_depth, look)
        if i == moving:
            drawer = meshes
            z_front = zf + (look.front_t if look.overlay else 0.0)
            joint = ((cell.x, cell.y, z_front - d / 2), (0.0, 0.0, 1.0), (0.0, 0.8 * d))
        else:
            body += meshes
    return finish("drawer", instance, [body, drawer], [joint])


def _look(r: ShapeRng, panel: float, color, box_color, kinds, overlay=None, label=False, handle_color=None) -> _Look:
    return _Look(r.chance(0.4) if overlay is None else overlay, r.u(0.015, 0.025), r.u(0.002, 0.004), panel,
                 color, box_color, draw_handle(r, kinds, color=handle_color), label)


def _chest(instance: int, r: ShapeRng) -> ArticulatedObject:
    width, height, depth = r.u(0.35, 0.95), r.u(0.25, 1.2), r.u(0.30, 0.55)
    panel = r.u(0.012, 0.025)
    base_h = r.u(0.0, 0.1) if r.chance(0.6) else 0.0
    cols = 2 if width > 0.6 and r.chance(0.4) else 1
    usable = height - base_h
    fewest = int(np.ceil(usable / 0.45))  # no drawer taller than 45 cm
    rows = r.integer(fewest, max(fewest, min(6, int(usable / 0.12))))
    wood = r.color(WOOD if r.chance(0.6) else PAINT)
    front = wood if r.chance(0.7) else r.color(PAINT)
    look = _look(r, panel, front, shade(wood, 0.9), ("bar", "bar", "knob", "arc", "none"))
    top_over = r.u(0.0, 0.025) if r.chance(0.5) else 0.0
    top_t = panel * r.u(1.0, 1.8)
    body = carcass(width, height - base_h, depth, panel, base_h, wood, shade(wood, 0.55), top_over, top_t)
    if base_h > 0.03 and r.chance(0.5):
        body += feet(width, depth, base_h, shade(wood, 0.8), r, inset=0.03)
    elif base_h > 0:
        body += plinth(width - 0.01, depth - 0.01, base_h, 0.0, shade(wood, 0.8), -depth / 2 + 0.005)
    cells, dividers = _rows(-width / 2 + panel, width / 2 - panel, base_h + panel, height - top_t,
                            [1.0] * rows, [cols] * rows, panel, depth, wood)
    return _assemble(instance, body + dividers, cells, depth / 2, depth - panel, look, r.integer(0, len(cells) - 1))


def _filing(instance: int, r: ShapeRng) -> ArticulatedObject:
    rows = r.integer(2, 4)
    width, height, depth = r.u(0.38, 0.5), rows * r.u(0.28, 0.34) + 0.05, r.u(0.45, 0.7)
    panel = r.u(0.008, 0.012)
    paint = r.color(FILING_PAINT)
    look = _Look(True, r.u(0.012, 0.018), r.u(0.003, 0.006), panel, paint, shade(paint, 0.85),
                 draw_handle(r, ("recess", "bar", "edge")), True)
    base_h = r.u(0.02, 0.05)
    body = carcass(width, height - base_h, depth, panel, base_h, paint, shade(paint, 0.5))
    body += plinth(width, depth, base_h, r.u(0.01, 0.04), shade(paint, 0.4), -depth / 2)
    # A lock cylinder at the top right of the front.
    body.append(M.glossy(M.cylinder(0.009, 0.012, "z", (width / 2 - 0.04, height - 0.03, depth / 2 + 0.006),
                                    r.color(METAL), 16), 0.6))
    cells, dividers = _rows(-width / 2 + panel, width / 2 - panel, base_h + panel, height - 0.05, [1.0] * rows,
                            [1] * rows, panel, depth, paint)
    body.append(M.box((width - 2 * panel, 0.05 - panel, 0.01), (0.0, height - 0.025 - panel / 2, depth / 2 - 0.005),
                      paint))  # the rail above the top drawer
    return _assemble(instance, body + dividers, cells, depth / 2, depth - panel, look, r.integer(0, rows - 1))


def _nightstand(instance: int, r: ShapeRng) -> ArticulatedObject:
    width, depth = r.u(0.35, 0.55), r.u(0.3, 0.45)
    legs = r.u(0.08, 0.25)
    box_h = r.u(0.25, 0.5)
    height = legs + box_h
    panel = r.u(0.014, 0.022)
    wood = r.color(WOOD if r.chance(0.6) else PAINT)
    look = _look(r, panel, wood if r.chance(0.6) else r.color(PAINT), shade(wood, 0.9), ("knob", "knob", "bar", "arc"))
    top_t = panel * r.u(1.0, 1.5)
    body = carcass(width, box_h, depth, panel, legs, wood, shade(wood, 0.55), r.u(0.0, 0.02), top_t)
    body += feet(width, depth, legs, shade(wood, 0.75), r, inset=0.025)
    n_drawers = r.integer(1, 2)
    open_shelf = box_h > 0.32 and r.chance(0.7)
    heights = [1.0] * n_drawers + ([r.u(0.8, 1.6)] if open_shelf else [])
    cells, dividers = _rows(-width / 2 + panel, width / 2 - panel, legs + panel, height - top_t, heights,
                            [1] * len(heights), panel, depth, wood)
    if open_shelf:
        cells = cells[:-1]  # the bottom compartment stays open: a shelf, seen inside
    return _assemble(instance, body + dividers, cells, depth / 2, depth - panel, look, r.integer(0, n_drawers - 1))


def _apothecary(instance: int, r: ShapeRng) -> ArticulatedObject:
    cols, rows = r.integer(3, 5), r.integer(3, 6)
    cell_w, cell_h = r.u(0.1, 0.24), r.u(0.08, 0.2)
    panel = r.u(0.01, 0.018)
    width = cols * (cell_w + panel) + panel
    base_h = r.u(0.0, 0.08)
    height = rows * (cell_h + panel) + panel + base_h
    depth = r.u(0.3, 0.45)
    wood = r.color(WOOD if r.chance(0.7) else PAINT)
    look = _look(r, panel, wood if r.chance(0.7) else r.color(PAINT), shade(wood, 0.9), ("knob", "knob", "arc", "bar"),
                 overlay=False, label=r.chance(0.4))
    body = carcass(width, height - base_h, depth, panel, base_h, wood, shade(wood, 0.55), r.u(0.0, 0.02))
    if base_h > 0:
        body += feet(width, depth, base_h, shade(wood, 0.7), r, inset=0.03)
    cells, dividers = _rows(-width / 2 + panel, width / 2 - panel, base_h + panel, height - panel, [1.0] * rows,
                            [cols] * rows, panel, depth, wood)
    return _assemble(instance, body + dividers, cells, depth / 2, depth - panel, look, r.integer(0, len(cells) - 1))


def _kitchen_base(instance: int, r: ShapeRng) -> ArticulatedObject:
    width, height, depth = r.u(0.4, 1.2), r.u(0.82, 0.92), r.u(0.55, 0.62)
    panel = r.u(0.016, 0.019)
    kick, recess = r.u(0.08, 0.15), r.u(0.04, 0.08)
    worktop = r.u(0.025, 0.04)
    carcass_d = depth - 0.03
    body_color = r.color(((0.9, 0.9, 0.88), (0.4, 0.4, 0.42)))
    front = r.color(PAINT + WOOD)
    look = _look(r, panel, front, r.color(((0.85, 0.85, 0.85), (0.3, 0.3, 0.32))), ("bar", "bar", "edge", "knob"),
                 overlay=True)
    z0 = -depth / 2 + carcass_d / 2  # the carcass's centre; the worktop overhangs its front
    body = [m.translated((0.0, 0.0, z0)) for m in
            carcass(width, height - worktop - kick, carcass_d, panel, kick, body_color, shade(body_color, 0.6))]
    body += plinth(width, carcass_d, kick, recess, shade(front, 0.5), -depth / 2)
    stone = r.color(((0.2, 0.2, 0.2), (0.85, 0.84, 0.8), (0.5, 0.38, 0.25)))
    body.append(M.glossy(M.box((width + 0.004, worktop, depth), (0.0, height - worktop / 2, 0.0), stone),
                         r.u(0.0, 0.4)))
    cols = 2 if width > 0.7 and r.chance(0.6) else 1
    rows = r.integer(1, 2)
    top = height - worktop
    x0, x1 = -width / 2 + panel, width / 2 - panel
    drawer_h = [r.u(0.12, 0.2) for _ in range(rows)]
    door_h = top - kick - panel * (rows + 1) - sum(drawer_h)
    heights = drawer_h + [door_h]
    cells, dividers = _rows(x0, x1, kick + panel, top - panel, heights, [cols] * rows + [cols], panel, carcass_d,
                            body_color)
    zf = z0 + carcass_d / 2
    dividers = [m.translated((0.0, 0.0, z0)) for m in dividers]
    doors = cells[rows * cols:]
    for i, cell in enumerate(doors):
        body += _door(cell, zf, look, hinge_left=(i == 0) if cols == 2 else r.chance(0.5))
    return _assemble(instance, body + dividers, cells[:rows * cols], zf, carcass_d - panel, look,
                     r.integer(0, rows * cols - 1))


def _tool_chest(instance: int, r: ShapeRng) -> ArticulatedObject:
    width, depth = r.u(0.6, 1.0), r.u(0.3, 0.5)
    rows = r.integer(3, 8)
    wheels = r.chance(0.6)
    wheel_h = r.u(0.08, 0.13) if wheels else r.u(0.01, 0.03)
    heights = sorted(r.u(0.06, 0.2) for _ in range(rows))  # shallow drawers on top, deep ones below
    panel = r.u(0.006, 0.01)
    height = wheel_h + sum(heights) + panel * (rows + 1) + r.u(0.03, 0.08)
    paint = r.color(TOOL_PAINT)
    steel = r.color(METAL)
    look = _Look(True, r.u(0.012, 0.02), r.u(0.003, 0.005), panel, paint, shade(steel, 0.8),
                 draw_handle(r, ("bar", "edge"), scale=2.5, color=steel))
    base = wheel_h
    body = carcass(width, height - base, depth, panel, base, paint, shade(paint, 0.4))
    lid_t = r.u(0.02, 0.05)
    body.append(M.box((width + 0.006, lid_t, depth + 0.006), (0.0, height - lid_t / 2 + 0.002, 0.0), paint))
    if wheels:
        for sx in (-1, 1):
            for sz in (-1, 1):
                x, z = sx * (width / 2 - 0.06), sz * (depth / 2 - 0.06)
                body.append(M.box((0.05, 0.03, 0.05), (x, wheel_h - 0.015, z), steel))
                body.append(M.cylinder((wheel_h - 0.03) / 2, 0.03, "x", (x, (wheel_h - 0.03) / 2, z),
                                       (0.05, 0.05, 0.05), 16))
    else:
        body += feet(width, depth, wheel_h, (0.05, 0.05, 0.05), r, inset=0.03)
    cells, dividers = _rows(-width / 2 + panel, width / 2 - panel, base + panel, height - lid_t, heights,
                            [1] * rows, panel, depth, paint)
    return _assemble(instance, body + dividers, cells, depth / 2, depth - panel, look, r.integer(0, rows - 1))


FAMILIES = (
    Family("chest", _chest, "chest of drawers: 1-6 rows x 1-2 columns, plinth, feet or none, inset or overlay"),
    Family("filing", _filing, "metal filing cabinet: 2-4 deep drawers, label holders, recessed or bar pulls, lock"),
    Family("nightstand", _nightstand, "nightstand on legs: 1-2 drawers over an open shelf"),
    Family("apothecary", _apothecary, "apothecary chest: 3-5 x 3-6 small drawers with knobs, flat to tall"),
    Family("kitchen_base", _kitchen_base, "kitchen base unit: drawers over closed doors, recessed plinth, worktop",
           held_out=True),
    Family("tool_chest", _tool_chest, "metal tool chest: 3-8 shallow-to-deep drawers, wide bars, casters, lid",
           held_out=True),
)
