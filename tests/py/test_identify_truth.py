"""Validation against a known truth (issue 11): three "true" arms drawn around thesis_spiral with
every parameter off by up to +-30 % (seeds 1, 2, 3); the exciting motions (scara-excite, seed 0)
played on each by the CVODE plant in closed loop through the drive cores (10 Hz excitation
loop) and logged as the drives log (16384 counts per motor turn, 10 mV and 5 mA of noise);
scara-identify recovers the parameters, and the task replanned on the identified model, played
open loop on the true arm, stays on the path.

Bounds are the issue's: inertial parameters within 1 %, friction within 5 %, R and Kt within
2 %, the replanned table within 0.5 mm of the path while the nominal table is >= 10 mm off.

Closed loop (issue 11's "the closed-loop table's headroom use falls accordingly", on the same
three draws): on the true arm the loop's correction of
the nominal table's model error takes the whole voltage headroom, the replanned table's a few
per cent of it; replanned with the headroom the loop was seen to use, the table is faster and
the closed loop stays within U_max and I_max.

The figures go to build/test-logs/identify_truth.txt. About 60 s on a quiet machine."""
import json
import sys

import pytest

from conftest import REPORTS, ROOT

sys.path.insert(0, str(ROOT / "tools" / "identify"))
from scara_identify import validate  # noqa: E402

NOMINAL = ROOT / "tools" / "tasks" / "thesis_spiral.json"
BOUND = {"inertial": 0.01, "friction": 0.05, "motor": 0.02}
DRAWS = (1, 2, 3)
# scara-sim's peaks are judged as the planner judges its own: within 0.1 % of a limit is on it
LIMIT_TOL = 1e-3


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    lines = []
    res = validate.run(NOMINAL, tmp_path_factory.mktemp("truth"), DRAWS, log=lines.append, closed_draws=None)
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


@pytest.mark.parametrize("seed", DRAWS)
def test_identify_closed_loop_correction_of_the_model_error_falls_with_the_identified_model(loop, seed):
    """The loop's correction below 10 Hz (the model error's share; the encoder's quantisation
    dither above it is the same for any model): the nominal table on the true arm takes at
    least half of the voltage headroom (measured 101 / 187 / 143 %), the replanned table under
    a tenth of what the nominal one takes (measured 1.4 / 0.7 / 4.2 %), and stays on the path
    closed loop as the nominal model does on the nominal arm (README: 0.0017 mm; 0.01 mm
    bound)."""
    c = loop[seed]["closed"]
    assert c["nominal"]["du_low_share"] >= 0.5
    assert c["identified"]["du_low_share"] <= 0.1 * c["nominal"]["du_low_share"]
    assert c["identified"]["du_share"] < c["nominal"]["du_share"]
    assert c["identified"]["path_mm"] <= 0.01 and c["identified"]["drives_ok"]


@pytest.mark.parametrize("seed", DRAWS)
def test_identify_replan_with_the_headroom_the_loop_used_is_faster_and_within_the_limits(loop, seed):
    c = loop[seed]["closed"]
    lo, ident = c["low_headroom"], c["identified"]
    assert lo["headroom"][0] <= ident["headroom"][0] and lo["headroom"][1] < ident["headroom"][1]
    assert lo["tf"] < ident["tf"]
    assert lo["U"] <= 1 + LIMIT_TOL and lo["I"] <= 1 + LIMIT_TOL
    assert lo["sat_s"] == 0 and lo["drives_ok"]
    assert lo["path_mm"] <= 0.01
