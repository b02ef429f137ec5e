"""ftedge.eval.evaluate against figures the official FocusTrack analysis code printed on the same files.

The files are tests/official_case.py's (four sequences: always present; ten absent frames, half
answered empty; a tiny txt-only target with zero-size boxes; never present), <seq>.json beside
<seq>.txt rows that hold the tracker's box on every frame, as ftedge.eval.track writes them. On 2026-12-16 they
were scored by unchanged copies of vero1925/FocusTrack @ 47792496d079a4be12e1ecc5b03e1142e479b21c
lib/test/analysis/{analys_antiuav.py, antiuav410.py, extract_results.py, plot_results.py},
lib/test/utils/load_text.py and lib/test/evaluation/{antiuav410dataset.py, data.py}, copied to a
scratch folder outside the repository and run with the project's .venv python, with shims only
for imports the scoring never uses (six.string_types, tikzplotlib, pandas, imread_indexed, an
env_settings with two paths):
  toolkit     ExperimentAntiUAV410(root, "test").report([{"name", "path", "mode": 1}],
              plot_curves=False, plot_attcurves=False), twice: on <seq>.txt files holding the
              JSON (the txt rows for the txt-only sequence), and on the txt rows alone
              (ftedge.eval.evaluate --txt-only); AUC = overall success_score,
              P = precision_score, SA = mean of the per-sequence eval() values report() computes
              (it prints SA only to 0.1, so a wrapper recorded them), OV = the OV attribute entry
  pytracking  extract_results([tracker], AntiUAV410Dataset("test").get_sequence_list(),
              "antiuav410") on the <seq>.txt rows, then plot_results.get_auc_curve /
              get_prec_curve as print_results calls them; Pnorm = the norm_prec score
Re-run it: .venv/bin/python scripts/official_metrics_check.py --official <FocusTrack checkout>
(the procedure in full is in docs/metrics.md).
"""

from __future__ import annotations

from pathlib import Path

import pytest

import official_case
from ftedge.eval.evaluate import evaluate, run
from ftedge.eval.metrics import by_attribute, summarise

# Printed by the official code (fractions; pytracking keeps its curves in float32).
# toolkit fed the JSON (where ftedge wrote one; "tiny" is txt-only):
TOOLKIT = {"AUC": 0.2729166666666667, "P": 0.9625, "SA": 0.4265907369363508}
TOOLKIT_OV = {"AUC": 0.18809523809523812, "P": 0.975}
TOOLKIT_SA = {"always": 0.39281925047876204, "absent10": 0.5027252709126513, "tiny": 0.3108184263539899, "gone": 0.5}
TOOLKIT_AUC = {"always": 0.40595238095238106, "absent10": 0.37619047619047624, "tiny": 0.3095238095238096, "gone": 0.0}
# toolkit fed the txt rows only (the official pipeline's kind of results: a box every frame):
TOOLKIT_TXT = {"AUC": 0.27946428571428567, "P": 0.975, "SA": 0.27707150616712}
TOOLKIT_TXT_OV = {"AUC": 0.20119047619047623, "P": 1.0}
TOOLKIT_TXT_SA = {"always": 0.39281925047876204, "absent10": 0.4046483478357281, "tiny": 0.3108184263539899, "gone": 0.0}
# pytracking (reads the txt rows in both cases):
PYTRACKING_PNORM = 0.48125
PYTRACKING_PNORM_SEQ = {"always": 0.15000000596046448, "absent10": 0.42500001192092896, "tiny": 0.3499999940395355,
                        "gone": 1.0}


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    official_case.write_results(tmp_path / "case")
    return tmp_path / "case"


def test_scores_equal_the_official_codes_on_the_same_files(folder: Path) -> None:
    scores = evaluate(folder, official_case.labels())
    total = summarise(scores)
    assert total.auc == pytest.approx(TOOLKIT["AUC"], abs=1e-9)
    assert total.p20 == pytest.approx(TOOLKIT["P"], abs=1e-9)
    assert total.sa == pytest.approx(TOOLKIT["SA"], abs=1e-9)
    assert total.pnorm == pytest.approx(PYTRACKING_PNORM, abs=1e-6)
    for s in scores:
        assert s.sa == pytest.approx(TOOLKIT_SA[s.name], abs=1e-9), s.name
        assert s.auc == pytest.approx(TOOLKIT_AUC[s.name], abs=1e-9), s.name
        assert s.pnorm == pytest.approx(PYTRACKING_PNORM_SEQ[s.name], abs=1e-6), s.name
    ov = by_attribute(scores)["OV"]
    assert (ov.auc, ov.p20) == (pytest.approx(TOOLKIT_OV["AUC"], abs=1e-9), pytest.approx(TOOLKIT_OV["P"], abs=1e-9))


def test_report_carries_the_official_figures(folder: Path, tmp_path: Path) -> None:
    report = run([folder], official_case.labels(), tmp_path / "eval")["case"]["overall"]
    assert report == {"AUC": pytest.approx(100 * TOOLKIT["AUC"]), "P": pytest.approx(100 * TOOLKIT["P"]),
                      "Pnorm": pytest.approx(100 * PYTRACKING_PNORM), "SA": pytest.approx(100 * TOOLKIT["SA"])}
    assert "AntiUAV410 toolkit conventions" in (tmp_path / "eval" / "report.md").read_text()


def test_txt_only_scores_equal_the_toolkit_on_the_txt_rows(folder: Path) -> None:
    scores = evaluate(folder, official_case.labels(), txt_only=True)
    total = summarise(scores)
    assert total.auc == pytest.approx(TOOLKIT_TXT["AUC"], abs=1e-9)
    assert total.p20 == pytest.approx(TOOLKIT_TXT["P"], abs=1e-9)
    assert total.sa == pytest.approx(TOOLKIT_TXT["SA"], abs=1e-9)
    assert total.pnorm == pytest.approx(PYTRACKING_PNORM, abs=1e-6)
    for s in scores:
        assert s.sa == pytest.approx(TOOLKIT_TXT_SA[s.name], abs=1e-9), s.name
    ov = by_attribute(scores)["OV"]
    assert (ov.auc, ov.p20) == (pytest.approx(TOOLKIT_TXT_OV["AUC"], abs=1e-9), pytest.approx(TOOLKIT_TXT_OV["P"]))
