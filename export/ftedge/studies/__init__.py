"""Studies built on the evaluation core (ftedge.eval): the ablation, fp32-vs-int8 accuracy,
tracker settings, the paired replicas they share, the presence breakdown, the presence verdict
rules, the re-detection verification probe and ceiling, and the report files they write
(report_files). Nothing outside this package imports them."""
