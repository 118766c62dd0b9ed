"""Suitcase lying flat: 0 body (lower shell), 1 lid (upper shell), hinged along x at the back.

Families (:data:`FAMILIES`): a hard-shell case (ribs, wheels, trolley housing), a soft-sided
case (fabric, seam piping, front pocket, expansion band), a flat attache case (metal rims,
latches); held out: a steamer trunk (domed lid, battens, corner caps, end handles). Sizes:
42-85 cm long (x), 28-55 cm wide (z), 8-55 cm thick (y). Shells are hollow, so an open lid
shows its lining (the trunk's domed lid shows a lining panel).
"""

from __future__ import annotations

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .parts import METAL_GLOSS
from .shape_rng import METAL, PLASTIC, WOOD, ShapeRng, shade

LININGS = ((0.15, 0.15, 0.2), (0.5, 0.45, 0.4), (0.3, 0.1, 0.1), (0.6, 0.6, 0.62))
FABRIC = ((0.1, 0.1, 0.12), (0.2, 0.22, 0.35), (0.35, 0.1, 0.12), (0.3, 0.32, 0.3), (0.45, 0.4, 0.32))


def _shells(length, width, h_body, h_lid, roundness, wall, color, lining, bevel, bands=(1, 1), band_color=None):
    """(body meshes, lid meshes): two hollow trays meeting at y = h_body, the lid open side down."""
    body = [M.tray((length, h_body, width), "y", wall, None, roundness, (0.0, h_body / 2, 0.0), color,
                   lining, 96, 1.0, bevel, bands[0], band_color)]
    # The lid tray is flipped (open side down) about its own centre: y -> 2 y_c - y, z -> -z.
    lid = [M.tray((length, h_lid, width), "y", wall, None, roundness, (0.0, h_body + h_lid / 2, 0.0), color,
                  lining, 96, 1.0, bevel, bands[1], band_color).transformed(
                      np.diag([1.0, -1.0, -1.0]), (0.0, 2 * h_body + h_lid, 0.0))]
    return body, lid


def _grip(r: ShapeRng, span: float, y: float, face: float, color, along: str = "x", stand_off=None) -> M.Mesh:
    """A carry handle standing out of the face at z = face (along x) or x = face (along z)."""
    stand_off = r.u(0.02, 0.035) if stand_off is None else stand_off
    if along == "x":
        pts = [(-span / 2, y, face - 0.005), (-span / 2, y, face + stand_off), (span / 2, y, face + stand_off),
               (span / 2, y, face - 0.005)]
    else:
        sign = np.sign(face)
        pts = [(face - sign * 0.005, y, -span / 2), (face + sign * stand_off, y, -span / 2),
               (face + sign * stand_off, y, span / 2), (face - sign * 0.005, y, span / 2)]
    return M.tube(M.rounded_polyline(pts, stand_off * 0.6), r.u(0.006, 0.011), color=color, up=(0.0, 1.0, 0.0), k=10)


def _hardshell(instance: int, r: ShapeRng) -> ArticulatedObject:
    length = r.u(0.45, 0.80)
    width = r.u(0.30, 0.52)
    thickness = r.u(0.18, 0.32)
    split = r.u(0.5, 0.68)
    h_body, h_lid = thickness * split, thickness * (1 - split)
    roundness = r.u(4.0, 14.0)
    wall = r.u(0.004, 0.008)
    shell = r.color(PLASTIC)
    lining = r.color(LININGS)
    bevel = min(h_body, h_lid) * r.u(0.1, 0.4)
    ribbed = r.chance(0.5)
    rib_color = shade(shell, r.u(0.8, 0.95))
    body, lid = _shells(length, width, h_body, h_lid, roundness, wall, shell, lining, bevel,
                        (5, 3) if ribbed else (1, 1), rib_color)
    if ribbed:
        n_ribs = r.integer(2, 5)
        rib_h = r.u(0.003, 0.008)
        for i in range(n_ribs):
            z = (i - (n_ribs - 1) / 2) * width * 0.7 / max(n_ribs - 1, 1)
            lid.append(M.prism((length * r.u(0.7, 0.85), rib_h, width * 0.05), "y", 6.0, rib_h * 0.4,
                               (0.0, thickness + rib_h / 2 - 0.001, z), rib_color, 24))

    handle_color = r.color(((0.08, 0.08, 0.08), (0.25, 0.25, 0.27)))
    body.append(_grip(r, r.u(0.10, 0.16), h_body * r.u(0.45, 0.75), width / 2, handle_color))
    if r.chance(0.6):
        wheel_r = r.u(0.02, 0.035)
        wheel_color = (0.05, 0.05, 0.05)
        for sz in (-1, 1):
            body.append(M.cylinder(wheel_r, wheel_r * 0.8, "z",
                                   (-length / 2 - wheel_r * 0.4, wheel_r * 1.1, sz * (width / 2 - wheel_r * 0.6)),
                                   wheel_color, 16))
        body.append(M.box((0.02, h_body * 0.6, width * 0.4), (-length / 2 - 0.004, h_body * 0.45, 0.0),
                          handle_color))

    hinge = ((0.0, h_body, -width / 2), (-1.0, 0.0, 0.0), (0.2, 1.9))
    return finish("suitcase", instance, [body, lid], [hinge])


def _softside(instance: int, r: ShapeRng) -> ArticulatedObject:
    length, width = r.u(0.5, 0.78), r.u(0.32, 0.5)
    h_body, h_lid = r.u(0.14, 0.24), r.u(0.05, 0.1)
    roundness = r.u(6.0, 12.0)
    fabric = r.color(FABRIC)
    lining = r.color(LININGS)
    body, lid = _shells(length, width, h_body, h_lid, roundness, 0.008, fabric, lining, r.u(0.005, 0.015),
                        (3, 1), shade(fabric, 0.75))
    # Piping along the seam of each shell, a hair outside it, and a front pocket on the lid.
    pipe_r = r.u(0.004, 0.007)
    ring = M.superellipse(length / 2 + pipe_r * 0.3, width / 2 + pipe_r * 0.3, roundness, 96)
    piping = shade(fabric, r.u(0.5, 0.8))
    body.append(M.tube(M.place(ring, h_body - pipe_r, "y", (0, 0, 0)), pipe_r, color=piping, closed=True,
                       up=(0.0, 1.0, 0.0), k=8))
    lid.append(M.tube(M.place(ring, h_body + pipe_r, "y", (0, 0, 0)), pipe_r, color=piping, closed=True,
                      up=(0.0, 1.0, 0.0), k=8))
    pocket_t = r.u(0.015, 0.04)
    lid.append(M.prism((length * r.u(0.6, 0.85), pocket_t, width * r.u(0.6, 0.85)), "y", roundness, pocket_t * 0.4,
                       (0.0, h_body + h_lid + pocket_t / 2 - 0.002, width * r.u(-0.05, 0.05)), shade(fabric, 0.9), 64))
    strap = (0.05, 0.05, 0.05)
    body.append(_grip(r, r.u(0.12, 0.18), h_body * 0.6, width / 2, strap))
    body.append(_grip(r, r.u(0.1, 0.14), h_body * 0.6, length / 2, strap, along="z"))
    if r.chance(0.5):
        for sz in (-1, 1):
            body.append(M.cylinder(0.025, 0.02, "z", (-length / 2 - 0.005, 0.03, sz * (width / 2 - 0.03)), strap, 16))
    hinge = ((0.0, h_body, -width / 2), (-1.0, 0.0, 0.0), (0.2, 1.9))
    return finish("suitcase", instance, [body, lid], [hinge])


def _attache(instance: int, r: ShapeRng) -> ArticulatedObject:
    length, width = r.u(0.42, 0.5), r.u(0.3, 0.36)
    h_body, h_lid = r.u(0.04, 0.07), r.u(0.035, 0.06)
    shell = r.color(((0.08, 0.08, 0.08), (0.3, 0.18, 0.1), (0.6, 0.6, 0.62), (0.15, 0.15, 0.25)))
    lining = r.color(LININGS)
    body, lid = _shells(length, width, h_body, h_lid, r.u(20.0, 60.0), 0.004, shell, lining, r.u(0.002, 0.006))
    steel = r.color(METAL)
    rim_h = r.u(0.006, 0.012)
    ring = M.superellipse(length / 2 + 0.002, width / 2 + 0.002, 40.0, 96)
    for y0, part in ((h_body - rim_h, body), (h_body, lid)):
        rim = np.stack([M.place(ring, y0, "y", (0, 0, 0)), M.place(ring, y0 + rim_h, "y", (0, 0, 0))])
        part.append(M.glossy(M.loft(rim, steel), METAL_GLOSS))
    for sx in (-1, 1):  # latches
        x = sx * length * r.u(0.25, 0.35)
        body.append(M.glossy(M.box((0.03, 0.02, 0.008), (x, h_body - 0.006, width / 2 + 0.004), steel), METAL_GLOSS))
        lid.append(M.glossy(M.box((0.02, 0.012, 0.006), (x, h_body + 0.006, width / 2 + 0.003), steel), METAL_GLOSS))
    body.append(_grip(r, r.u(0.1, 0.13), h_body, width / 2 + 0.006, shell, stand_off=r.u(0.025, 0.035)))
    hinge = ((0.0, h_body, -width / 2), (-1.0, 0.0, 0.0), (0.2, 1.9))
    return finish("suitcase", instance, [body, lid], [hinge])


def _trunk(instance: int, r: ShapeRng) -> ArticulatedObject:
    length, width = r.u(0.55, 0.78), r.u(0.38, 0.52)
    h_body, dome = r.u(0.25, 0.4), r.u(0.06, 0.16)
    wood = r.color(WOOD + ((0.15, 0.25, 0.2), (0.2, 0.2, 0.25)))
    lining = r.color(LININGS)
    batten = shade(wood, r.u(0.5, 0.75))
    brass = r.color(((0.6, 0.5, 0.25), (0.3, 0.3, 0.3)))
    body = [M.tray((length, h_body, width), "y", 0.012, None, 60.0, (0.0, h_body / 2, 0.0), wood, lining, 64)]
    # The domed lid: a convex outline in (z, y) (flat underside, arched top) extruded along x.
    ang = np.linspace(0.0, np.pi, 17)
    arch = np.stack([width / 2 * np.cos(ang), h_body + 0.02 + dome * np.sin(ang)], -1)
    outline = np.concatenate([[(-width / 2, h_body)], [(width / 2, h_body)], arch])
    lid = [M.extrude(outline, -length / 2, length / 2, "x", color=wood),
           M.box((length - 0.03, 0.002, width - 0.03), (0.0, h_body - 0.001, 0.0), lining)]
    for x in np.linspace(-length / 2 + 0.06, length / 2 - 0.06, r.integer(2, 4)):
        over = np.stack([np.full(17, x), h_body + 0.02 + (dome + 0.006) * np.sin(ang),
                         (width / 2 + 0.006) * np.cos(ang)], -1)[::-1]  # over the dome, back to front
        path = np.concatenate([[(x, h_body, -width / 2 - 0.006)], over, [(x, h_body, width / 2 + 0.006)]])
        lid.append(M.tube(path, profile=np.array([[-0.003, -0.02], [0.003, -0.02], [0.003, 0.02], [-0.003, 0.02]]),
                          color=batten, up=(1.0, 0.0, 0.0)))
        for sz in (-1, 1):  # on the front and back walls only: the inside stays open
            body.append(M.box((0.04, h_body * 0.9, 0.006), (x, h_body * 0.5, sz * (width / 2 + 0.003)), batten))
    for sx in (-1, 1):
        for sz in (-1, 1):
            body.append(M.glossy(M.box((0.05, 0.05, 0.05), (sx * (length / 2 - 0.02), 0.024, sz * (width / 2 - 0.02)),
                                       brass), METAL_GLOSS * 0.5))
        body.append(_grip(r, width * 0.3, h_body * 0.7, sx * length / 2, (0.1, 0.07, 0.05), along="z"))
    body.append(M.glossy(M.box((0.06, 0.05, 0.01), (0.0, h_body - 0.02, width / 2 + 0.005), brass), METAL_GLOSS))
    hinge = ((0.0, h_body, -width / 2), (-1.0, 0.0, 0.0), (0.2, 1.9))
    return finish("suitcase", instance, [body, lid], [hinge])


FAMILIES = (
    Family("hardshell", _hardshell, "hard-shell case: ribs or plain, rounded corners, wheels and trolley housing"),
    Family("softside", _softside, "soft-sided case: fabric bands, seam piping, front pocket, two handles"),
    Family("attache", _attache, "flat attache case: metal rims at the seam, two latches, front handle"),
    Family("trunk", _trunk, "steamer trunk: domed lid, battens, corner caps, end handles", held_out=True),
)
