"""Figure: the shipped arm2 whole-body model's learning curve against training minutes, beside the paper-OM recipe's.

    ./dev run python benchmarks/learning_curve.py

Reads data/checkpoints/arm2_body/metrics.json (written by `python -m ffksm_lite ship arm2_body`)
and benchmarks/results/arm2_body_paper_om_metrics.json (the metrics of the model shipped before
the book's recipe, trained with the paper's OM renderer, kept when it was replaced): for each,
the validation MSE (64 validation images, 64 samples per ray, segmented masks) every 2,000 steps
against training minutes (evaluation time excluded, restarts after an all-black start included),
and its final test MSE on the 2,000 fresh off-grid test poses against the segmented and the exact
masks, with the levels the issues name (Nearest Neighbour on the same test set, 0.0046 the
paper's figure, 0.0040 required, 0.0023 the 1-degree target). Writes
benchmarks/results/learning_curve_arm2.png.
"""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ffksm_lite.provenance import repository_root  # noqa: E402


def main() -> None:
    root = repository_root()
    runs = [
        (
            "book recipe (shipped)",
            json.loads((root / "data/checkpoints/arm2_body/metrics.json").read_text()),
            json.loads((root / "data/checkpoints/arm2_body/config.json").read_text()),
            "C0",
        ),
        (
            "paper's OM (shipped before)",
            json.loads((root / "benchmarks/results/arm2_body_paper_om_metrics.json").read_text()),
            json.loads((root / "benchmarks/results/arm2_body_paper_om_config.json").read_text()),
            "C1",
        ),
    ]
    fig, ax = plt.subplots(figsize=(10, 4))
    for label, m, config, color in runs:
        h = m["history"]
        minutes = h[-1]["train_s"] / 60
        renderer = config["train"]["train_config"].get("renderer", "om")
        ax.plot(
            [x["train_s"] / 60 for x in h], [x["val_mse"] for x in h], "o-", color=color, ms=3, label=f"{label}: {renderer}, val"
        )
        ax.plot([minutes], [m["mse"]["OM"]["mean"]], "s", color=color, label=f"{label}: test, segmented ({m['mse']['OM']['n']})")
        ax.plot([minutes], [m["mse"]["exact"]["OM"]["mean"]], "^", color=color, label=f"{label}: test, exact masks")
    nn = runs[0][1]["mse"]["NN"]["mean"]
    for level, label, style in (
        (nn, "Nearest Neighbour (test)", "k-"),
        (0.0046, "0.0046 (paper)", "g:"),
        (0.0040, "0.0040 (required)", "r--"),
        (0.0023, "0.0023 (1-degree target)", "r:"),
    ):
        ax.axhline(level, ls=style[1:], color=style[0], lw=0.9, label=label)
    machine = runs[0][1]["trained"]["machine"]
    ax.set(xlabel=f"training minutes on {machine['cpu']} ({machine['cores']} cores)", ylabel="per-pixel MSE", yscale="log")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    out = root / "benchmarks" / "results" / "learning_curve_arm2.png"
    fig.savefig(out, dpi=120)
    print(out)


if __name__ == "__main__":
    main()
