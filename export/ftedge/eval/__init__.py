"""Evaluation: run the reference tracker over benchmark sequences and score it (official
AntiUAV410 and pytracking conventions), the ablation, fp32-vs-int8 accuracy, tracker settings,
result files and rendered pictures."""
