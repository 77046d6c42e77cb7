"""Validation against a known truth (issue 11): three "true" arms drawn around thesis_spiral with
every parameter off by up to +-30 % (seeds 1, 2, 3); the exciting motions (scara-excite, seed 0)
played on each by the CVODE plant and logged as the drives log (16384 counts per motor turn,
10 mV and 5 mA of noise); scara-identify recovers the parameters, and the task replanned on the
identified model, played open loop on the true arm, stays on the path.

Bounds are the issue's: inertial parameters within 1 %, friction within 5 %, R and Kt within
2 %, the replanned table within 0.5 mm of the path while the nominal table is >= 10 mm off.
The figures go to build/test-logs/identify_truth.txt. About 25 s for the three draws."""
import json
import sys

import pytest

from conftest import REPORTS, ROOT

sys.path.insert(0, str(ROOT / "tools" / "identify"))
from scara_identify import validate  # noqa: E402

NOMINAL = ROOT / "tools" / "tasks" / "thesis_spiral.json"
BOUND = {"inertial": 0.01, "friction": 0.05, "motor": 0.02}
DRAWS = (1, 2, 3)


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    lines = []
    res = validate.run(NOMINAL, tmp_path_factory.mktemp("truth"), DRAWS, log=lines.append)
    REPORTS.mkdir(parents=True, exist_ok=True)
    (REPORTS / "identify_truth.txt").write_text("\n".join(lines) + "\n")
    return {r["seed"]: r for r in res["draws"]}


@pytest.mark.parametrize("seed", DRAWS)
def test_identify_recovers_every_parameter_of_a_true_arm(loop, seed):
    rows = loop[seed]["report"]["parameters"]
    checked = 0
    for p in rows:
        group = validate.group_of(p["name"])
        if group is None or p["true"] == 0:
            continue
        assert p["identified"], p
        assert abs(p["error"]) <= BOUND[group], p
        checked += 1
    # ZZ1R ZZ2 l1MX2 l1MY2, Fv Fs per joint, mu fn, R Kt per joint
    assert checked == 4 + 4 + 1 + 4


@pytest.mark.parametrize("seed", DRAWS)
def test_identify_replanned_table_stays_on_the_path_of_the_true_arm(loop, seed):
    r = loop[seed]
    assert r["nominal_max_mm"] >= 10.0
    assert r["identified_max_mm"] <= 0.5


@pytest.mark.parametrize("seed", DRAWS)
def test_identify_reports_a_parameter_whose_truth_is_zero_as_not_identified(loop, seed):
    """Ia2 is 0 on thesis_spiral and on its draws: its estimate is noise, refused with its
    standard deviation, and the nominal 0 is kept in the identified task."""
    ia2 = next(p for p in loop[seed]["report"]["parameters"] if p["name"] == "Ia2")
    assert not ia2["identified"] and ia2["value"] == 0.0
    assert ia2["std"] > 0 and "relative standard deviation" in ia2["note"]


def test_identify_estimates_are_within_a_few_standard_deviations(loop):
    """The reported standard deviations are honest: errors beyond 5 sigma would mean a bias
    the report does not show (over the three draws and every identified parameter)."""
    for r in loop.values():
        for p in r["report"]["parameters"]:
            if p["identified"] and p.get("true") is not None and p["std"] > 0:
                assert abs(p["value"] - p["true"]) <= 5 * p["std"] + 1e-12, (r["seed"], p)
