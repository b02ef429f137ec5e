"""The module names of the flat layout before 2026-12-17 (docs/layout.md), kept working.

`python -m ftedge.evaluate` and `import ftedge.evaluate` resolve to the module's new place
through an import finder, so the package's folders show only the pipeline steps. `-m` prints
one line naming the new command on stderr; an import gives a DeprecationWarning.
"""

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings
from collections.abc import Sequence

# old name -> new name; the ones with a main() were commands (`python -m <old name>`).
MOVED: dict[str, str] = {
    "ftedge.verify": "ftedge.export.verify",
    "ftedge.graphs": "ftedge.model.graphs",
    "ftedge.onnx_export": "ftedge.export.onnx_export",
    "ftedge.checkpoint": "ftedge.model.checkpoint",
    "ftedge.presets": "ftedge.model.presets",
    "ftedge.sample_crops": "ftedge.export.sample_crops",
    "ftedge.agc": "ftedge.tracker.agc",
    "ftedge.track": "ftedge.eval.track",
    "ftedge.evaluate": "ftedge.eval.evaluate",
    "ftedge.metrics": "ftedge.eval.metrics",
    "ftedge.results_io": "ftedge.eval.results_io",
    "ftedge.ablation": "ftedge.eval.ablation",
    "ftedge.int8_accuracy": "ftedge.eval.int8_accuracy",
    "ftedge.render": "ftedge.eval.render",
    "ftedge.settings_accuracy": "ftedge.eval.tracker_settings",
    "ftedge.compare_plots": "ftedge.compare.plots",
}


class _MovedLoader(importlib.abc.Loader):
    def __init__(self, old: str, new: str) -> None:
        self.old, self.new = old, new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> None:
        return None

    def exec_module(self, module: types.ModuleType) -> None:
        warnings.warn(f"{self.old} moved to {self.new}", DeprecationWarning, stacklevel=2)
        # The import system returns whatever sys.modules holds after exec_module, so the
        # old name becomes the same module object as the new one (one copy of its state).
        sys.modules[self.old] = importlib.import_module(self.new)

    def get_code(self, fullname: str) -> types.CodeType:
        """What runpy runs for `python -m <old name>`: the new module's main()."""
        source = (
            "import sys\n"
            f"print('{self.old} moved to {self.new}; running it', file=sys.stderr)\n"
            f"from {self.new} import main\n"
            "raise SystemExit(main())\n"
        )
        return compile(source, f"<{self.old}>", "exec")


class MovedFinder(importlib.abc.MetaPathFinder):
    """Last on sys.meta_path: it answers only for names no real file provides."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: types.ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _MovedLoader(fullname, new))


def install() -> None:
    if not any(isinstance(finder, MovedFinder) for finder in sys.meta_path):
        sys.meta_path.append(MovedFinder())
