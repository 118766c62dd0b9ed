"""scripts/write_results.py: its tables from summaries, and the sections it carries over."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("write_results", ROOT / "scripts" / "write_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def summary(category, iou, rotation, direction):
    return {"category": category, "miou_pct": iou, "rot_err_deg": rotation, "dir_err_deg": direction}


def test_the_compact_table_has_a_row_per_category_and_the_means():
    script = _script()
    rows = {"paper": [summary("laptop", 70.0, 20.0, 3.0), summary("safe", 50.0, 40.0, 9.0)],
            "default": [summary("laptop", 80.0, 10.0, 2.0), summary("safe", 60.0, 30.0, 7.0)]}
    lines = script.compact_table(rows)
    assert lines[0].startswith("| category | paper: IoU % | paper: rotation deg")
    assert lines[2] == "| laptop | 70.0 | 20.00 | 3.00 | 80.0 | 10.00 | 2.00 |"
    assert lines[-1] == "| **mean** | **60.0** | **30.00** | **6.00** | **70.0** | **20.00** | **4.50** |"


def test_the_carried_sections_are_kept_verbatim_and_others_dropped(tmp_path):
    script = _script()
    page = tmp_path / "results.md"
    page.write_text("# Results\n\n## opalign, as shipped\n\nold\n\n## icp\n\nthe icp table\n\n"
                    "## Supervised: release 0.1\n\nold supervised\n\n## Commands\n\n```\nx\n```\n")
    # The icp section is measured again; release 0.1's supervised figures are carried.
    assert script.carried_sections(page) == ["## Supervised: release 0.1\n\nold supervised"]
    assert script.carried_sections(tmp_path / "absent.md") == []


def test_family_rows_group_the_per_scan_errors_by_the_instance_s_family(tmp_path):
    script = _script()
    rows = ["scan,miou,part_iou,rot_err_deg,trans_err_m,dir_err_deg,pivot_err_m,permutation,predict_ms"]
    for instance, iou, rotations, direction in ((3000000, 0.8, "10 20", "4"), (3000001, 0.6, "30 50", "8"),
                                                (3000002, 0.7, "20 40", "6")):
        rows.append(f"/d/drawer_output/test-families/{instance}/0/input_2/000000.npz,{iou},x,{rotations},x,{direction},"
                    f",0 1,5")
    rows.append("/d/drawer_output/test-families/3000003/0/input_2/000001.npz,,,,,,,,")  # a failed scan
    (tmp_path / "per_scan.csv").write_text("\n".join(rows) + "\n")
    out = script.family_rows("drawer", tmp_path)
    assert [(family, n) for family, n, *_ in out] == [("kitchen_base", 2), ("tool_chest", 1)]
    family, n, iou, rotation, direction = out[0]
    assert (iou, rotation, direction) == (75.0, 22.5, 5.0)
    table = script.family_table(["drawer"], {"test-families": [out]})
    assert table[2] == "| drawer | test-families | kitchen_base | 2 | 75.0 | 22.50 | 5.00 |"
