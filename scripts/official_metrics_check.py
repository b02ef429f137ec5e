#!/usr/bin/env python3
"""Score tests/official_case.py's result files with the official FocusTrack analysis code and
print its figures (the ones tests/test_metrics_official.py asserts), beside ftedge.eval.evaluate's.

  git clone https://github.com/vero1925/FocusTrack /tmp/FocusTrack
  .venv/bin/python scripts/official_metrics_check.py --official /tmp/FocusTrack --work /tmp/official

It copies the few official analysis files it needs, unchanged, into --work (outside the
repository; nothing official enters the project), adds shims there for imports the scoring never
uses (six, tikzplotlib, pandas, lib.train.data.image_loader, an env_settings with two paths),
writes the case in the layouts the official readers expect, and runs:
  toolkit     ExperimentAntiUAV410.report (analys_antiuav.py), once on <seq>.txt files holding
              ftedge's JSON (txt rows where there is none) and once on the txt rows alone
  pytracking  extract_results (extract_results.py) + get_auc_curve / get_prec_curve
              (plot_results.py) on the txt rows
SA: report() prints it only to 0.1, so a wrapper records the per-sequence values its eval()
returns (the mean of which report() prints).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OFFICIAL_FILES = ["lib/test/analysis/analys_antiuav.py", "lib/test/analysis/antiuav410.py",
                  "lib/test/analysis/extract_results.py", "lib/test/analysis/plot_results.py",
                  "lib/test/utils/load_text.py", "lib/test/evaluation/antiuav410dataset.py",
                  "lib/test/evaluation/data.py"]
SHIMS = {
    "shims/six.py": "string_types = (str,)  # antiuav410.py uses six.string_types only\n",
    "shims/tikzplotlib.py": "def save(*args, **kwargs):  # plot_results imports it for .tex plots\n    pass\n",
    "shims/pandas.py": "# load_text imports pandas for its pandas backend; the numpy backend is used\n",
    "code/lib/train/data/image_loader.py": "def imread_indexed(*args, **kwargs):  # data.py imports it\n"
                                           "    raise NotImplementedError\n",
    "code/lib/test/evaluation/environment.py": "import os\n\n\nclass _Settings:  # stands in for local.py\n"
                                               "    result_plot_path = os.environ['OFFICIAL_PLOTS']\n"
                                               "    antiuav410_path = os.environ['OFFICIAL_DATA']\n\n\n"
                                               "def env_settings():\n    return _Settings()\n",
}


def prepare(official: Path, work: Path) -> None:
    missing = [f for f in OFFICIAL_FILES if not (official / f).is_file()]
    if missing:
        sys.exit(f"official_metrics_check: {official} is not a FocusTrack checkout ({missing[0]} missing)")
    shutil.rmtree(work, ignore_errors=True)
    for f in OFFICIAL_FILES:
        (work / "code" / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(official / f, work / "code" / f)
    for pkg in ("lib", "lib/test", "lib/test/analysis", "lib/test/utils", "lib/test/evaluation", "lib/train",
                "lib/train/data"):
        (work / "code" / pkg).mkdir(parents=True, exist_ok=True)
        (work / "code" / pkg / "__init__.py").write_text("")  # empty: the real ones import trackers
    for f, text in SHIMS.items():
        (work / f).parent.mkdir(parents=True, exist_ok=True)
        (work / f).write_text(text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--official", type=Path, required=True, help="a FocusTrack checkout (work tree)")
    parser.add_argument("--work", type=Path, default=Path("/tmp/official"), help="scratch folder (replaced)")
    args = parser.parse_args()
    work = args.work.resolve()
    if REPO in [work, *work.parents]:
        sys.exit("official_metrics_check: --work must be outside the repository")
    prepare(args.official, work)
    os.environ["OFFICIAL_PLOTS"] = str(work / "plots")
    os.environ["OFFICIAL_DATA"] = str(work / "data")
    sys.path[:0] = [str(work / "code"), str(work / "shims"), str(REPO / "tests")]
    import numpy as np
    import torch

    import official_case as case

    case.write_labels(work / "data")
    case.write_results(work / "ftedge")
    for mode in ("json", "txt"):
        tk = work / "toolkit" / mode / "ftedge"
        tk.mkdir(parents=True)
        for name in case.ATTRIBUTES:
            js = work / "ftedge" / f"{name}.json"
            shutil.copy(js if mode == "json" and js.is_file() else work / "ftedge" / f"{name}.txt", tk / f"{name}.txt")
    pt = work / "pytracking" / "antiuav410"
    pt.mkdir(parents=True)
    for name in case.ATTRIBUTES:
        shutil.copy(work / "ftedge" / f"{name}.txt", pt / f"{name}.txt")

    from lib.test.analysis.analys_antiuav import ExperimentAntiUAV410
    from lib.test.analysis.extract_results import extract_results
    from lib.test.analysis.plot_results import get_auc_curve, get_prec_curve
    from lib.test.evaluation.antiuav410dataset import AntiUAV410Dataset

    sa: list[float] = []
    official_eval = ExperimentAntiUAV410.eval

    def recording_eval(self, out_res, label_res):  # records what report() computes, changes nothing
        v = official_eval(self, out_res, label_res)
        sa.append(float(v))
        return v

    ExperimentAntiUAV410.eval = recording_eval
    os.chdir(work / "data")  # report() reads annos/<subset>/att/<seq>.txt from the working directory
    figures: dict[str, dict[str, float]] = {}
    for mode in ("json", "txt"):
        sa.clear()
        exp = ExperimentAntiUAV410(str(work / "data"), "test", result_dir=str(work / "tkres"),
                                   report_dir=str(work / "reports" / mode))
        perf = exp.report([{"name": "ftedge", "path": str(work / "toolkit" / mode / "ftedge"), "mode": 1}],
                          plot_curves=False, plot_attcurves=False)["ftedge"]
        figures[f"toolkit_{mode}"] = {"AUC": perf["overall"]["success_score"], "P": perf["overall"]["precision_score"],
                                      "SA": float(np.mean(sa)), "OV_AUC": perf["OV"]["att_success_score"],
                                      **{f"SA_{n}": v for n, v in zip(exp.dataset.seq_names, sa)}}

    class Tracker:  # the attributes extract_results reads
        name, parameter_name, run_id, display_name = "ftedge", "case", None, "ftedge"
        results_dir = str(work / "pytracking")

    dataset = AntiUAV410Dataset("test").get_sequence_list()
    ed = extract_results([Tracker()], dataset, "antiuav410")
    valid = torch.tensor(ed["valid_sequence"], dtype=torch.bool)
    _, auc = get_auc_curve(torch.tensor(ed["ave_success_rate_plot_overlap"]), valid)
    _, prec = get_prec_curve(torch.tensor(ed["ave_success_rate_plot_center"]), valid)
    _, norm = get_prec_curve(torch.tensor(ed["ave_success_rate_plot_center_norm"]), valid)
    figures["pytracking"] = {"AUC": auc.item() / 100, "P": prec.item() / 100, "Pnorm": norm.item() / 100}

    from ftedge.eval.evaluate import evaluate
    from ftedge.eval.metrics import by_attribute, summarise

    for mode, txt_only in (("json", False), ("txt", True)):
        scores = evaluate(work / "ftedge", case.labels(), txt_only)
        s = summarise(scores)
        figures[f"ftedge_{mode}"] = {"AUC": s.auc, "P": s.p20, "Pnorm": s.pnorm, "SA": s.sa,
                                     "OV_AUC": by_attribute(scores)["OV"].auc}
    print(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
