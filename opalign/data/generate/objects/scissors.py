"""Scissors lying flat: 0 blade A (upper, with the screw), 1 blade B; revolute about z at the screw.

Canonical: the blades point to +y, the screw axis is z, blade A lies on the +z side of blade B;
the scissors rest on the table with +z up. A positive state swings blade B's handle (+x) away
from blade A's (-x).

Families (:data:`FAMILIES`): office scissors (plastic loops swept as tubes), kitchen or
children's scissors (thick moulded handles, one long finger loop, often round tips), embroidery
or surgical scissors (all steel, thin round rings, long fine blades, a finger rest); held out:
tailor's shears (long, handles bent up off the blade plane, one long finger loop). Sizes:
12-27 cm long, blades 40-65 % of it. Within a family: blade width, taper, back curve, tip, loop
sizes and thickness, colours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import meshes as M
from .base import ArticulatedObject, finish
from .families import Family
from .parts import METAL_GLOSS
from .shape_rng import METAL, PLASTIC, ShapeRng


def _blade_outline(length: float, width: float, tip: float, curve: float, tail: float, m: int = 20) -> np.ndarray:
    """(K, 2) convex outline of a blade pointing to +y from the screw at the origin, its cutting
    edge on the -x side: a straight edge, a curved back and a round tail around the screw."""
    ys = np.linspace(0.0, length, m)
    back = np.stack([tip / 2 + (width / 2 - tip / 2) * (1 - (ys / length) ** curve), ys], -1)
    cut = np.stack([-(tip / 2 + (width / 2 - tip / 2) * (1 - ys / length)), ys], -1)[::-1]
    ang = np.linspace(np.pi, 2 * np.pi, m)[1:-1]
    tail_pts = np.stack([width / 2 * np.cos(ang), tail * np.sin(ang)], -1)
    return np.concatenate([back, cut, tail_pts])[::-1]




@dataclass(frozen=True)
class _Loop:
    """A handle: loop centre (side * x, -y) from the screw, radii rx, ry, band width and
    thickness, how it is made ("tube": swept, "moulded": a flat ring, "ring": a round wire) and
    how far it rises above the blade plane (``lift``, metres)."""

    x: float
    y: float
    rx: float
    ry: float
    band: float
    thick: float
    kind: str
    lift: float = 0.0


def _piece(side: float, blade_len, blade_w, tip, curve, z0, z1, loop: _Loop, steel, handle_color, round_tip=False):
    """One half of the scissors; ``side`` = -1 puts the handle at -x (blade A), +1 at +x (blade B),
    and mirrors the blade so that the two cutting edges face each other."""
    outline = _blade_outline(blade_len, blade_w, max(tip, blade_w * 0.5) if round_tip else tip, curve,
                             blade_w * 0.7)
    if side > 0:
        outline = outline[::-1] * np.array([-1.0, 1.0])
    meshes = [M.glossy(M.extrude(outline, z0, z1, "z", color=steel), METAL_GLOSS)]
    if round_tip:
        meshes.append(M.glossy(M.cylinder(blade_w * 0.28, z1 - z0, "z", (0.0, blade_len, (z0 + z1) / 2), steel, 16),
                               METAL_GLOSS))
    zc = (z0 + z1) / 2
    zl = zc + loop.lift
    shank = [(0.0, -blade_w * 0.4, zc), (side * loop.x * 0.35, -loop.y * 0.55, zc + loop.lift * 0.8),
             (side * (loop.x - loop.rx * 0.3), -loop.y + loop.ry * 0.95, zl)]
    band, thick = loop.band, loop.thick
    profile = np.array([[-band / 2, -thick / 2], [band / 2, -thick / 2], [band / 2, thick / 2], [-band / 2, thick / 2]])
    gloss = METAL_GLOSS if loop.kind == "ring" else 0.0
    meshes.append(M.glossy(M.tube(M.rounded_polyline(shank, loop.y * 0.2), profile=profile, color=handle_color,
                                  up=(0.0, 0.0, 1.0)), gloss))
    centre = (side * loop.x, -loop.y, zl)
    if loop.kind == "moulded":
        # A flat plastic ring: outer and inner outlines joined at both faces.
        outer = M.superellipse(loop.rx + band, loop.ry + band, 3.0, 40)
        inner = M.superellipse(loop.rx, loop.ry, 3.0, 40)
        rings = np.stack([M.place(outer, thick / 2, "z", centre), M.place(inner, thick / 2, "z", centre),
                          M.place(inner, -thick / 2, "z", centre), M.place(outer, -thick / 2, "z", centre)])
        meshes.append(M.loft(rings, handle_color, closed=True))
    else:
        ring = M.arc(centre, loop.rx, loop.ry, 0.0, 2 * np.pi, "z", 40)[:-1]
        cross = M.superellipse(band / 2, thick / 2, 4.0, 12) if loop.kind == "tube" else \
            (thick / 2) * M.ray_directions(8)
        meshes.append(M.glossy(M.tube(ring, profile=cross, color=handle_color, closed=True, up=(0.0, 0.0, 1.0)), gloss))
    return meshes


def _assemble(instance, r: ShapeRng, blade_len, blade_w, tip, curve, t, loops, steel, handle_color,
              round_tip=False, rest=None) -> ArticulatedObject:
    blade_a = _piece(-1.0, blade_len, blade_w, tip, curve, 0.0002, 0.0002 + t, loops[0], steel, handle_color, round_tip)
    blade_a.append(M.glossy(M.cylinder(blade_w * r.u(0.15, 0.25), 2 * t + 0.002, "z", (0.0, 0.0, 0.0),
                                       r.color(METAL), 16), METAL_GLOSS))
    blade_b = _piece(1.0, blade_len, blade_w, tip, curve, -0.0002 - t, -0.0002, loops[1], steel, handle_color,
                     round_tip)
    if rest is not None:  # a finger rest hooked below blade B's ring
        blade_b.append(M.glossy(M.tube(rest, loops[1].thick / 2, color=handle_color, up=(0.0, 0.0, 1.0), k=8),
                                METAL_GLOSS))
    screw = ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.05, 1.2))
    return finish("scissors", instance, [blade_a, blade_b], [screw],
                  up_canon=np.array([0.0, 0.0, 1.0]), front_canon=np.array([0.0, 1.0, 0.0]),
                  view=(180.0, 35.0, 85.0))


def _loop(r: ShapeRng, handle_len, blade_w, larger: bool, kind: str, band, thick, lift=0.0, long=1.0) -> _Loop:
    rx = handle_len * r.u(0.18, 0.26) * (r.u(1.15, 1.5) if larger else 1.0)
    ry = min(rx * r.u(0.75, 1.5) * long, 0.45 * handle_len)  # the loop stays below the screw
    return _Loop(max(rx * r.u(0.7, 1.1), blade_w * 0.6), handle_len - ry, rx, ry, band, thick, kind, lift)


def _office(instance: int, r: ShapeRng) -> ArticulatedObject:
    total = r.u(0.13, 0.26)
    blade_len = total * r.u(0.42, 0.6)
    blade_w = r.u(0.011, 0.022)
    tip, curve, t = blade_w * r.u(0.05, 0.35), r.u(1.2, 2.8), r.u(0.0015, 0.003)
    steel, plastic = r.color(METAL[:2]), r.color(PLASTIC)
    big = r.chance(0.6)

    def loop(larger):
        band = r.u(0.004, 0.008)
        return _loop(r, total - blade_len, blade_w, larger, "tube", band, r.u(max(0.004, 2 * t), 0.008))

    return _assemble(instance, r, blade_len, blade_w, tip, curve, t, (loop(False), loop(big)), steel, plastic)


def _moulded(instance: int, r: ShapeRng) -> ArticulatedObject:
    total = r.u(0.13, 0.22)
    blade_len = total * r.u(0.4, 0.52)
    blade_w = r.u(0.014, 0.024)
    tip, curve, t = blade_w * r.u(0.1, 0.4), r.u(1.0, 2.0), r.u(0.0015, 0.0025)
    steel, plastic = r.color(METAL[:2]), r.color(PLASTIC)
    handle_len = total - blade_len
    thick = r.u(0.006, 0.01)
    loops = (_loop(r, handle_len, blade_w, False, "moulded", r.u(0.006, 0.01), thick),
             _loop(r, handle_len, blade_w, True, "moulded", r.u(0.006, 0.01), thick, long=r.u(1.2, 1.6)))
    return _assemble(instance, r, blade_len, blade_w, tip, curve, t, loops, steel, plastic, round_tip=r.chance(0.5))


def _fine(instance: int, r: ShapeRng) -> ArticulatedObject:
    total = r.u(0.12, 0.18)
    blade_len = total * r.u(0.45, 0.65)
    blade_w = r.u(0.008, 0.013)
    tip, curve, t = blade_w * r.u(0.02, 0.15), r.u(1.0, 1.8), r.u(0.0012, 0.002)
    steel = r.color(METAL[:2])
    handle_len = total - blade_len
    wire = r.u(0.0025, 0.004)
    loops = tuple(_Loop(rx * r.u(0.9, 1.2), handle_len - rx, rx, rx, wire, wire, "ring")
                  for rx in (handle_len * r.u(0.2, 0.28), handle_len * r.u(0.2, 0.28)))
    rest = None
    if r.chance(0.6):
        lp = loops[1]
        start = np.array([lp.x, -lp.y - lp.ry, -0.0002 - t / 2])
        rest = M.rounded_polyline([start, start + [0.0, -lp.ry * 0.6, 0.0], start + [-lp.rx * 0.6, -lp.ry * 0.9, 0.0]],
                                  lp.ry * 0.3)
    return _assemble(instance, r, blade_len, blade_w, tip, curve, t, loops, steel, steel, rest=rest)


def _tailor(instance: int, r: ShapeRng) -> ArticulatedObject:
    total = r.u(0.2, 0.27)
    blade_len = total * r.u(0.5, 0.6)
    blade_w = r.u(0.016, 0.026)
    tip, curve, t = blade_w * r.u(0.05, 0.25), r.u(1.2, 2.2), r.u(0.0025, 0.004)
    steel = r.color(METAL[:2])
    enamel = r.color(((0.05, 0.05, 0.05), (0.12, 0.12, 0.14), (0.55, 0.1, 0.1)))
    handle_len = total - blade_len
    lift = r.u(0.012, 0.025)
    thick = r.u(0.006, 0.009)
    loops = (_loop(r, handle_len, blade_w, False, "tube", r.u(0.006, 0.009), thick, lift),
             _loop(r, handle_len, blade_w, True, "tube", r.u(0.006, 0.009), thick, lift, long=r.u(1.4, 1.9)))
    return _assemble(instance, r, blade_len, blade_w, tip, curve, t, loops, steel, enamel)


FAMILIES = (
    Family("office", _office, "office scissors: plastic loops swept as tubes, often one larger"),
    Family("moulded", _moulded, "kitchen or children's scissors: thick moulded flat rings, a long finger loop"),
    Family("fine", _fine, "embroidery or surgical scissors: all steel, thin round rings, fine blades, finger rest"),
    Family("tailor", _tailor, "tailor's shears: long, handles bent up off the blade plane, long finger loop",
           held_out=True),
)
