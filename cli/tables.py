"""Human-readable terminal tables."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def prediction_table(results: list[dict]) -> str:
    """One block per scan: what a crop kept, parts (rotation as axis-angle degrees, translation
    m), joints, timing."""
    lines = []
    for r in results:
        lines.append(f"{r['scan']}")
        if "error" in r:
            lines.append(f"  error: {r['error']}")
            continue
        counts = np.bincount(np.asarray(r["segmentation"], dtype=int), minlength=len(r["parts"]))
        lines.append(f"  {r['category']} by {r['method']}, {r['num_input_points']} points")
        if "crop" in r:
            lines.append(f"  crop: {crop_line(r['crop'])}")
        lines.append(f"  {'part':<14}{'points':>8}  {'rotation (rotvec, deg)':<26}{'translation (m)':<24}")
        for p in r["parts"]:
            rv = np.degrees(Rotation.from_matrix(np.asarray(p["rotation"])).as_rotvec())
            t = p["translation"]
            lines.append(
                f"  {p['label']} {p['name']:<12}{counts[p['label']]:>8}  "
                f"{rv[0]:7.1f} {rv[1]:7.1f} {rv[2]:7.1f}    {t[0]:7.3f} {t[1]:7.3f} {t[2]:7.3f}"
            )
        for j in r["joints"]:
            unit = "rad" if j["type"] == "revolute" else "m"
            d, c = j["direction"], j["pivot"]
            lines.append(
                f"  joint {j['parent']}->{j['child']} {j['type']:<9} state {j['state']:7.3f} {unit:<3}"
                f" dir ({d[0]:.3f}, {d[1]:.3f}, {d[2]:.3f}) pivot ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f})"
            )
        timing = ", ".join(f"{k} {v:.1f}" for k, v in r["timing_ms"].items())
        lines.append(f"  timing (ms): {timing}")
    return "\n".join(lines)


def crop_line(crop: dict) -> str:
    """A prediction's ``crop`` report (:meth:`opalign.data.crop.CropResult.summary`) in words."""
    if "skipped" in crop:
        return f"none, {crop['skipped']}"
    kept = f"kept {crop['kept_points']} of {crop['scene_points']} points"
    if crop["cluster"] == "box":
        return f"{kept} inside the box"
    planes = ", ".join(str(n) for n in crop["plane_points"])
    merged = f", {crop['merged']} more merged" if crop["merged"] else ""
    return (f"{kept}; {crop['planes_removed']} planes removed ({planes or 'none'} points); "
            f"cluster chosen: {crop['cluster']} of {crop['clusters']}{merged}")
