"""The reference studies committed in studies/reference/ are what their records say: the
report and the POD table rewritten from the committed Parquet records equal the committed
files, words exactly and numbers within the fit's tolerance (a hand edit or a stale report
fails), and the reference POD study covers every
fault kind at both sensor profiles with an a90/95 (or its stated bound) for each."""
import json
import shutil
from pathlib import Path

import pytest
from text_compare import json_differences, text_differences

from rotor_hums.cli.study import write_report
from rotor_hums.study.designs import POD_NOISES
from rotor_sim.faults import FAULT_KINDS

STUDIES = Path(__file__).resolve().parents[1] / "studies" / "reference"
#: relative tolerance on the rewritten numbers: the hit/miss logit is fitted by Newton's
#: method to statsmodels' default step tolerance (1e-8 in the parameters); another BLAS or
#: another order of sums moves the POD figures by 1e-16 to 1e-13 relative, far inside 1e-6
POD_RTOL = 1e-6


@pytest.mark.slow                     # rebuilds a whole study report: 6 s, full suite only
@pytest.mark.parametrize("name", ["pod_quick", "false_alarms"])
def test_committed_report_is_its_records_report(tmp_path, name):
    src = STUDIES / name
    work = tmp_path / name
    shutil.copytree(src, work)
    (work / "report.md").unlink()
    write_report(work)
    diff = text_differences((src / "report.md").read_text(), (work / "report.md").read_text(),
                            POD_RTOL)
    assert not diff, "\n".join(diff[:10])
    if (src / "pod.json").exists():
        diff = json_differences(json.loads((src / "pod.json").read_text()),
                                json.loads((work / "pod.json").read_text()), POD_RTOL)
        assert not diff, "\n".join(diff[:10])


def test_reference_pod_covers_every_kind_at_both_sensor_profiles():
    rows = json.loads((STUDIES / "pod_quick" / "pod.json").read_text())
    have = {(r["kind"], r["noise"]) for r in rows}
    assert have == {(k, n) for k in FAULT_KINDS for n in POD_NOISES}
    for r in rows:
        assert r["isolated_method"] in ("logit", "separated", "all hits"), r
