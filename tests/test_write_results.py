"""scripts/write_results.py: a run without --ablation keeps the earlier Table 4, marked as carried over."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("write_results", ROOT / "scripts" / "write_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


PREVIOUS = """# Results

## opalign

table

## Ablation (the paper's Table 4) on laptop

Each row trains 800 steps.

| laptop | opalign full | 4.36 |

## Commands

```
opalign generate --category laptop --num 200
opalign evaluate --model m.pt --data d --method opalign --out /tmp/x/eval/ablation/laptop/full
opalign train --category laptop --iterations 800 --out /tmp/x/ablation/laptop/no_regS.pt
```
"""


def test_the_ablation_is_carried_over_once_with_its_commands():
    script = _script()
    section = script.carried_section(PREVIOUS, "## Ablation", lambda line: "/ablation/" in line)
    assert section[0] == "## Ablation (the paper's Table 4) on laptop"
    assert section.count(script.CARRIED) == 1 and "| laptop | opalign full | 4.36 |" in section
    assert [line for line in section if line.startswith("opalign ")] == PREVIOUS.splitlines()[-3:-1]
    assert not any(line.startswith("## Commands") or "generate" in line for line in section)
    # Carried again, it is not marked twice nor its commands listed twice.
    start, end = PREVIOUS.index("## Ablation"), PREVIOUS.index("## Commands")
    again = PREVIOUS[:start] + "\n".join(section) + "\n" + PREVIOUS[end:]
    assert script.carried_section(again, "## Ablation", lambda line: "/ablation/" in line) == section


def test_no_ablation_section_carries_nothing():
    assert _script().carried_section("# Results\n\n## opalign\n\ntable\n", "## Ablation", bool) == []


def test_the_state_correction_table_gives_each_joint_in_its_own_units(monkeypatch):
    script = _script()
    records = [("laptop", {"use": [True], "slope": [1.1], "offset": [-0.2], "cross_validated": [[4.26, 3.86]]}),
               ("drawer", {"use": [False], "slope": [1.2], "offset": [-0.025], "cross_validated": [[0.0964, 0.097]]})]
    monkeypatch.setattr(script, "_shipped_records", lambda key: iter(records))
    lines = script.states_table()
    assert lines[2] == "| laptop | used, 1.100, -11.5 deg, 4.26 / 3.86 |"
    assert lines[3] == "| drawer | not used, 1.200, -25.0 mm, 96.40 / 97.00 |"


def test_the_root_faces_table_says_where_each_model_searches_again(monkeypatch):
    script = _script()
    records = {"calibration_root_faces": [("safe", {"used": True, "cross_validated": [15.34, 12.1]}),
                                          ("drawer", {"used": False, "cross_validated": [7.0, 7.4]})]}
    monkeypatch.setattr(script, "_shipped_records", lambda key: iter(records[key]))
    later = {"safe": {"calibration_root_shifts": {"used": True, "cross_validated": [12.1, 10.0]},
                      "calibration_stretches": {"used": False, "cross_validated": [10.0, 9.8]}}}
    monkeypatch.setattr(script, "_record", lambda category: later.get(category, {}))
    lines = script.root_faces_table()
    assert lines[2:] == ["| safe | yes | 15.34 / 12.10 | yes | 12.10 / 10.00 | no | 10.00 / 9.80 |",
                         "| drawer | no | 7.00 / 7.40 |  |  |  |  |"]


def test_the_strays_table_gives_the_choice_and_its_validation_figures(monkeypatch):
    script = _script()
    records = {"strays_chosen": [("oven", {"drop_strays": False, "rotation_deg_clean_and_stray":
                                           {"off": [8.5, 9.8], "on": [11.2, 9.1]}}),
                                 ("scissors", {"drop_strays": True, "rotation_deg_clean_and_stray":
                                               {"off": [4.4, 62.05], "on": [4.4, 4.59]}})]}
    monkeypatch.setattr(script, "_shipped_records", lambda key: iter(records[key]))
    lines = script.strays_table()
    assert lines[2:] == ["| oven | no | 8.50 / 9.80 | 11.20 / 9.10 |", "| scissors | yes | 4.40 / 62.05 | 4.40 / 4.59 |"]


def test_the_consensus_table_gives_the_rule_and_each_rules_validation_figures(monkeypatch):
    script = _script()
    records = {"consensus_chosen": [("safe", {"consensus": "cost", "rotation_deg_clean_and_stray":
                                              {"one": [19.7, 20.6], "medoid": [18.0, 19.1], "cost": [14.2, 15.0]}}),
                                    ("laptop", {"consensus": "one", "rotation_deg_clean_and_stray":
                                                {"one": [4.5, 4.3], "medoid": [4.4, 4.3], "cost": [4.45, 4.2]}})]}
    monkeypatch.setattr(script, "_shipped_records", lambda key: iter(records[key]))
    lines = script.consensus_table()
    assert lines[0] == ("| category | keeps | one, clean / 3 % stray (deg) | medoid, clean / 3 % stray (deg) "
                        "| cost, clean / 3 % stray (deg) |")
    assert lines[2:] == ["| safe | cost | 19.70 / 20.60 | 18.00 / 19.10 | 14.20 / 15.00 |",
                         "| laptop | one | 4.50 / 4.30 | 4.40 / 4.30 | 4.45 / 4.20 |"]
