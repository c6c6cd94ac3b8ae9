"""Re-derive every saved record's rows, tables and headline (``benchmarks/results_format.py``)
from its raw figures, without measuring again: after a change to how a benchmark presents them.

    ./dev run python benchmarks/present.py
"""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path

from ffksm_lite.files import atomic_write_json
from ffksm_lite.paths import measurements_dir

#: a record's benchmark -> the script whose present() it takes
SCRIPTS = {
    "volume_query": "volume_query",
    "collision_check": "collision_check",
    "viewer_update": "viewer_update",
    "collect_speed": "collect_speed",
    "train_step": "train_step",
    "recipe_ablation": "recipe_ablation",
    "silhouette_share": "recipe_ablation",
    "ci_time": "ci_time",
    "book_time_book": "book_time",
    "book_time_ci": "book_time",
    "book_time_paper": "book_time",
}


def main() -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    for path in sorted(measurements_dir().glob("*.json")):
        record = json.loads(path.read_text())
        name = record.get("benchmark", path.stem)
        if name not in SCRIPTS:
            continue
        present = importlib.import_module(SCRIPTS[name]).present
        raw = {k: v for k, v in record.items() if k not in ("rows", "tables", "headline")}
        atomic_write_json(path, {**raw, "benchmark": name, **present(raw)})
        print(f"{path.name}: rows, tables and headline derived again")


if __name__ == "__main__":
    main()
