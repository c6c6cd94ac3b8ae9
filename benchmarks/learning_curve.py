"""Figure: the shipped arm2 whole-body model's learning curve against wall-clock training minutes.

    ./dev run python benchmarks/learning_curve.py

Reads data/checkpoints/arm2_body/metrics.json (written by `python -m ffksm_lite ship arm2_body`):
the validation MSE (64 validation images, 64 samples per ray) every 2,000 steps against training
minutes (evaluation time excluded, restarts after an all-black start included), with the final
test MSE on the fresh test poses and the levels the issue names (Nearest Neighbour on the same test
set, 0.52 x NN required, 0.45 x NN and 0.0046 targets). Writes benchmarks/results/learning_curve_arm2.png.
"""

from __future__ import annotations

import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ffksm_lite.machine import repository_root  # noqa: E402


def main() -> None:
    m = json.loads((repository_root() / "data" / "checkpoints" / "arm2_body" / "metrics.json").read_text())
    h = m["history"]
    nn = m["mse"]["NN"]["mean"]
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    ax.plot([x["train_s"] / 60 for x in h], [x["val_mse"] for x in h], "o-", label="validation MSE (64 images)")
    ax.plot(
        [h[-1]["train_s"] / 60], [m["mse"]["OM"]["mean"]], "s", color="C2", label=f"test MSE ({m['mse']['OM']['n']} fresh poses)"
    )
    for level, label, style in (
        (nn, "Nearest Neighbour (test)", "k-"),
        (0.52 * nn, "0.52 x NN (required)", "r--"),
        (0.45 * nn, "0.45 x NN (target)", "r:"),
        (0.0046, "0.0046 (paper)", "g:"),
    ):
        ax.axhline(level, ls=style[1:], color=style[0], lw=0.9, label=label)
    ax.axvline(30, color="grey", lw=0.6)
    ax.set(
        xlabel="training minutes on " + m["trained"]["machine"]["cpu"] + f" ({m['trained']['machine']['cores']} cores)",
        ylabel="per-pixel MSE",
        yscale="log",
    )
    ax.legend(fontsize=7)
    fig.tight_layout()
    out = repository_root() / "benchmarks" / "results" / "learning_curve_arm2.png"
    fig.savefig(out, dpi=120)
    print(out)


if __name__ == "__main__":
    main()
