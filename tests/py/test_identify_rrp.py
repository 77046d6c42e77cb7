"""thesis_rrp identification (issue 11): the vertical axis's armature is faster than the tick
(L/R = 0.38 ms on draw 1, 0.5 ms nominal, against the 1 ms tick), so within each tick its current
settles and shows L only through the lag of its mean behind the back-EMF's drift. The estimator
fits the armature circuit exactly for the held voltage (estimate.fit_armature) and must either
get L right or report it as not identifiable at this sampling, never a silent bad estimate; the
gravity axis's mass m3 and rotor inertia Ia3, which the tick-mean current depends on through L,
must be right or reported too.

One true arm (seed 1, every parameter off by up to +-30 %), the exciting motions (seed 0) played
in closed loop and logged as the drives log; then the same arm with joint 3's L/R at a two-hundredth
of the tick, whose L no log can show. Figures to build/test-logs/identify_rrp.txt. About 60 s."""
import json
import sys

import pytest

from conftest import REPORTS, ROOT

sys.path.insert(0, str(ROOT / "tools" / "identify"))
from scara_identify import cli, simlog, validate  # noqa: E402

NOMINAL = ROOT / "tools" / "tasks" / "thesis_rrp.json"
SEED = 1
BOUND = {"inertial": 0.01, "friction": 0.05, "motor": 0.02}
# L3's bound: its relative standard deviation is about 3 % with these logs (10 mV, 5 mA of
# noise); 10 % is three of them. (The fixed-point estimator of before gave +302 %.)
L3_BOUND = 0.10
SIGMAS = 5  # an identified estimate further than this from the truth would be a hidden bias
TINY_TAU = 1e-3 / 200  # s: joint 3's L/R on the second arm, a two-hundredth of the tick


def params(report):
    return {p["name"]: p for p in report["parameters"]}


@pytest.fixture(scope="module")
def rrp(tmp_path_factory):
    work = tmp_path_factory.mktemp("rrp")
    lines = []
    res = validate.run(NOMINAL, work, (SEED,), log=lines.append, closed_draws=set())
    draw = res["draws"][0]
    # the same arm, joint 3's L/R a two-hundredth of the tick
    d = work / f"draw{SEED}"
    doc = json.loads((d / "true.json").read_text())
    doc["motors"][2]["L"] = doc["motors"][2]["R"] * TINY_TAU
    tiny = work / "tiny"
    tiny.mkdir()
    (tiny / "true.json").write_text(json.dumps(doc, indent=2))
    logs = []
    for k, r in enumerate(res["excite"]["runs"], start=1):
        logs.append(tiny / f"run{k}.log")
        simlog.simulate_log(tiny / "true.json", work / "excite" / r["task"], work / "excite" / r["plan"] / "table.vtab",
                            logs[-1], 5000 + k)
    assert cli.main_identify([str(p) for p in logs] + ["--task", str(NOMINAL), "-o", str(tiny / "identified.json"),
                                                       "--truth", str(tiny / "true.json"), "--no-plots"]) == 0
    tiny_report = json.loads((tiny / "identified_report.json").read_text())
    L3 = params(tiny_report)["L3"]
    lines.append(f"joint 3 with L/R = {TINY_TAU * 1e3:g} ms: L3 {'identified' if L3['identified'] else 'NOT identified'}"
                 f" ({L3['note']})")
    REPORTS.mkdir(parents=True, exist_ok=True)
    (REPORTS / "identify_rrp.txt").write_text("\n".join(lines) + "\n")
    return {"draw": draw, "tiny": tiny_report, "tiny_task": json.loads((tiny / "identified.json").read_text())}


def test_identify_rrp_gets_the_inductance_of_an_armature_faster_than_the_tick(rrp):
    L3 = params(rrp["draw"]["report"])["L3"]
    assert L3["true"] < params(rrp["draw"]["report"])["R3"]["true"] * 1e-3  # the case: L/R below the tick
    assert L3["identified"], L3
    assert abs(L3["error"]) <= L3_BOUND, L3
    assert abs(L3["value"] - L3["true"]) <= SIGMAS * L3["std"], L3


def test_identify_rrp_gets_the_gravity_axis_right_or_reports_it(rrp):
    p = params(rrp["draw"]["report"])
    assert p["m3"]["identified"] and abs(p["m3"]["error"]) <= BOUND["inertial"], p["m3"]
    for name, bound in (("Fv3", BOUND["friction"]), ("Fs3", BOUND["friction"]), ("R3", BOUND["motor"]),
                        ("Kb3", BOUND["motor"]), ("Kt3", BOUND["motor"])):
        assert p[name]["identified"] and abs(p[name]["error"]) <= bound, p[name]
    ia3 = p["Ia3"]  # its truth is 0: refused (the nominal 0 kept) or within its deviations of 0
    assert ia3["true"] == 0
    if ia3["identified"]:
        assert abs(ia3["value"]) <= SIGMAS * ia3["std"], ia3
    else:
        assert ia3["value"] == 0.0 and "relative standard deviation" in ia3["note"]


def test_identify_rrp_every_identified_parameter_is_right_within_its_deviations(rrp):
    for p in rrp["draw"]["report"]["parameters"]:
        if not p["identified"] or p.get("true") is None:
            continue
        assert abs(p["value"] - p["true"]) <= SIGMAS * p["std"] + 1e-12, p
        group = validate.group_of(p["name"])
        if group is not None and p["true"] != 0:
            assert abs(p["error"]) <= BOUND[group], p


def test_identify_rrp_replanned_table_stays_on_the_path_of_the_true_arm(rrp):
    assert rrp["draw"]["nominal_max_mm"] >= 10.0
    assert rrp["draw"]["identified_max_mm"] <= 0.5


def test_identify_rrp_reports_an_inductance_no_log_can_show_as_not_identifiable(rrp):
    p = params(rrp["tiny"])
    L3 = p["L3"]
    assert not L3["identified"]
    assert "not identifiable at this sampling" in L3["note"] and "L/R" in L3["note"]
    assert L3["value"] == L3["nominal"] == 0.001
    assert rrp["tiny_task"]["motors"][2]["L"] == 0.001  # the identified task keeps the nominal
    # what depends on L through the tick-mean current is still right: the lag it shows is fitted
    assert p["m3"]["identified"] and abs(p["m3"]["error"]) <= BOUND["inertial"], p["m3"]
    for name in ("R3", "Kb3"):
        assert p[name]["identified"] and abs(p[name]["error"]) <= BOUND["motor"], p[name]
    ia3 = p["Ia3"]
    assert not ia3["identified"] or abs(ia3["value"]) <= SIGMAS * ia3["std"], ia3
