"""Benchmark: where a training step's time goes, against this machine's floor for its matrix products.

The book's training chapters are most of its time (``benchmarks/book_time.py``), so whether the
book can get faster in code, or only on a faster machine, comes down to one question: how close is
a training step to the time its matrix products alone take here? This script measures, for the
book's recipe (``TrainConfig()``'s batch: 32 images x 64 rays x 24 samples) and model
(``ModelConfig()``):

* ``gemm_floor``: every matrix product of one step's forward and backward pass through the
  per-point layers (the weight gradients, and the input gradients of all but the first layer),
  each timed alone on the same shapes and summed: no step can be faster than this here;
* ``model``: the model's forward and backward pass and Adam's update on those points (synthetic
  points in the ball, as the renderer feeds them), and candidate rewrites of its forward pass that
  compute the same numbers (checked against the book's to 1e-4 relative, values and gradients):

  - ``fused_bias``: the kinematic bias added inside the product that forms the predictive module's
    first layer (``torch.baddbmm``), not after it;
  - ``inplace_relu``: the ReLUs overwrite their inputs (no new activation tensor);
  - ``both``: the two together;

* ``bf16``: the book's model step under bfloat16 autocast, as :mod:`ffksm_lite.selfmodel.precision`'s
  ``"on"`` policy trains (other numbers by design: its loss's relative difference from float32 is
  reported, not checked);
* ``train``: with ``--dataset``, the whole step of :func:`ffksm_lite.selfmodel.train.train` (rays drawn,
  points placed and moved to X', rendered, loss, backward, Adam), timed per step by its callback
  after a warm-up, evaluation excluded, in float32 and in bfloat16 (``bf16="off"`` and ``"on"``).

The floor and the variants are timed in rounds, each round running each of them once, starting
with another one each round. This machine is shared and its speed drifts (the same product ran at
15 and at 29 GFLOP/s on one thread within half an hour), so a ratio is the median over the rounds
of two times measured in the same round (the model's step over the floor, a variant over the
book's model), with the range of the first; times are medians over the rounds. The whole
training step (its median over ``--train-steps`` steps) is compared with the mean of two floors
measured just before and just after it. Only figures from one run, compared as ratios, mean
anything. A variant here is a measurement, not the package's code: one that pays is a change for
``ffksm_lite.selfmodel.model``, to be made where a fresh book run follows (every chapter's figures depend
on that module). Results: ``benchmarks/results/train_step.json``, with the machine
(:func:`ffksm_lite.book.hardware.speed_probe`).

    ./dev run python benchmarks/train_step.py [--dataset runs/book/datasets/arm2_n3000_s0_w2] [--rounds 7]
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import torch
from results_format import fmt, where, write
from torch import nn

from ffksm_lite.book.hardware import speed_probe
from ffksm_lite.files import utc_timestamp
from ffksm_lite.provenance import code_version, machine_info
from ffksm_lite.selfmodel.model import FFKSM, ModelConfig, occupancy_from_heads, positional_encoding
from ffksm_lite.selfmodel.train_config import TrainConfig


def per_point_layers(model: FFKSM) -> list[tuple[int, int]]:
    """(in, out) of every layer the model runs once per point, in order: the coordinate encoder,
    the coordinate half of the predictive module's first layer, the heads."""
    cw = model.config.coord_width
    coord = [(m.in_features, m.out_features) for m in model.coord_encoder if isinstance(m, nn.Linear)]
    head = [(m.in_features, m.out_features) for m in model.head_rest if isinstance(m, nn.Linear)]
    return [*coord, (cw, model.head_in.out_features), *head]


def gemm_floor_ms(model: FFKSM, n_points: int, repeats: int) -> float:
    """The summed best times (ms) of one step's per-point matrix products, each alone."""
    total = 0.0
    for k, (d_in, d_out) in enumerate(per_point_layers(model)):
        x, w, g = torch.randn(n_points, d_in), torch.randn(d_out, d_in), torch.randn(n_points, d_out)
        products = [lambda x=x, w=w: x @ w.T, lambda g=g, x=x: g.T @ x]  # forward, weight gradient
        if k > 0:  # the first layer's input (the encoded coordinates) needs no gradient
            products.append(lambda g=g, w=w: g @ w)
        for f in products:
            f()
            total += min(_seconds(f) for _ in range(repeats)) * 1000
    return total


def _seconds(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


def points_variant(model: FFKSM, X_virtual: torch.Tensor, image_bias: torch.Tensor, fused_bias: bool) -> tuple:
    """``FFKSM.points`` itself (fused_bias=False), or its rewrite with the kinematic bias added
    inside the product that forms the predictive module's first layer: the same numbers."""
    if not fused_bias:
        return model.points(X_virtual, image_bias)
    cfg = model.config
    c = model.coord_encoder(positional_encoding(X_virtual / cfg.reach_m, cfg.n_frequencies))
    W_c = model.head_in.weight[:, : cfg.coord_width]
    return model.heads(torch.baddbmm(image_bias[:, None, :], c, W_c.T.expand(len(c), -1, -1)))


def _set_inplace(model: FFKSM, inplace: bool) -> None:
    for m in model.modules():
        if isinstance(m, nn.ReLU):
            m.inplace = inplace


VARIANTS = {"book": (False, False), "fused_bias": (True, False), "inplace_relu": (False, True), "both": (True, True)}


def model_step_factory(cfg: TrainConfig, seed: int = 0):
    """One model per variant, from the same initial weights, and a function running one step of it."""
    torch.manual_seed(seed)
    base = FFKSM(ModelConfig(reach_m=0.36))
    B, P = cfg.images_per_batch, cfg.rays_per_image * cfg.samples_per_ray
    g = torch.Generator().manual_seed(seed)
    X = (torch.rand(B, P, 3, generator=g) * 2 - 1) * 0.3  # points in the ball, in metres
    angles = (torch.rand(B, 2, generator=g) * 2 - 1) * 1.5
    target = torch.rand(B, P, generator=g)

    def make(fused: bool, inplace: bool, bf16: bool = False):
        model = FFKSM(base.config)
        model.load_state_dict(base.state_dict())
        _set_inplace(model, inplace)
        opt = torch.optim.Adam(model.parameters(), cfg.lr)

        def forward():
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                vis, raw = points_variant(model, X, model.image_bias(angles), fused)
                occ = occupancy_from_heads(vis, raw)
            return torch.mean((occ.float() - target) ** 2)

        def step():
            loss = forward()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        return model, forward, step

    return make


def check_same_numbers(make) -> float:
    """The largest relative difference of loss and gradients between each variant and the book's."""
    worst = 0.0
    ref_model, ref_forward, _ = make(False, False)
    ref_loss = ref_forward()
    ref_grads = torch.autograd.grad(ref_loss, list(ref_model.parameters()))
    for fused, inplace in VARIANTS.values():
        model, forward, _ = make(fused, inplace)
        loss = forward()
        grads = torch.autograd.grad(loss, list(model.parameters()))
        worst = max(worst, abs(float(loss - ref_loss)) / abs(float(ref_loss)))
        for a, b in zip(grads, ref_grads, strict=True):
            worst = max(worst, float((a - b).abs().max() / b.abs().max().clamp_min(1e-12)))
    return worst


def train_step_ms(dataset: str, cfg: TrainConfig, steps: int, warmup: int) -> float:
    """The median ms per step of :func:`train` on ``dataset``, after ``warmup`` steps."""
    from ffksm_lite.collection.dataset import load_dataset
    from ffksm_lite.selfmodel.train import train

    ds = load_dataset(dataset)
    ticks: list[float] = []

    class Enough(Exception):
        pass

    def tick(step: int, loss: float) -> None:
        ticks.append(time.perf_counter())
        if len(ticks) > warmup + steps:
            raise Enough

    folder = Path(tempfile.mkdtemp(prefix="train_step_"))
    try:
        train(ds, folder / "run", cfg, progress=False, callback=tick)
    except Enough:
        pass
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    gaps = [b - a for a, b in zip(ticks[warmup:], ticks[warmup + 1 :], strict=False)]
    return statistics.median(gaps) * 1000


def present(result: dict) -> dict:
    """Its table on the measurements page (:mod:`results_format`)."""
    rows = [["the training step's matrix products alone (the floor)", fmt(result["gemm_floor_ms"]), "1"]]
    rows += [
        [
            f"the model's step, {name}",
            fmt(ms),
            fmt(result["variant_over_book"][name] * result["model_step_ms"]["book"] / result["gemm_floor_ms"]),
        ]
        for name, ms in result["model_step_ms"].items()
        if name != "floor"
    ]
    if "train_step_ms" in result:
        rows.append(
            [
                "the whole training step (rays drawn, rendered, Adam), float32",
                fmt(result["train_step_ms"]),
                fmt(result["train_over_floor"]),
            ]
        )
        rows.append(["the same in bfloat16", fmt(result["train_step_bf16_ms"]), ""])
    return {
        "tables": [
            {
                "title": f"A training step ({result['points_per_step']} points, {result['threads']} threads), {where(result)}",
                "header": ["what", "ms per step", "times the floor"],
                "rows": rows,
                "note": f"medians of {result['rounds']} rounds of {result['steps_per_round']} steps, the variants interleaved",
            }
        ]
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", help="a dataset folder: also time the whole training step on it")
    ap.add_argument("--rounds", type=int, default=7, help="rounds of the floor and the model variants")
    ap.add_argument("--steps", type=int, default=5, help="steps per variant per round")
    ap.add_argument("--train-steps", type=int, default=40, help="steps of the whole training step timed (after 10 of warm-up)")
    args = ap.parse_args()
    if args.rounds < 1 or args.steps < 1 or args.train_steps < 2:
        ap.error("--rounds and --steps must be at least 1, --train-steps at least 2")
    t0 = time.perf_counter()
    speed = speed_probe()
    cfg = TrainConfig(eval_every=10**9, checkpoint_every=10**9, crop_steps=0, restart_check_step=0)
    n_points = cfg.images_per_batch * cfg.rays_per_image * cfg.samples_per_ray
    make = model_step_factory(cfg)
    worst = check_same_numbers(make)
    if worst > 1e-4:
        raise SystemExit(f"a variant computes other numbers than the book's model (relative difference {worst:.2g})")
    steps = {name: make(*flags)[2] for name, flags in VARIANTS.items()}
    steps["bf16"] = make(False, False, bf16=True)[2]
    bf16_loss_difference = abs(float(make(False, False, True)[1]() / make(False, False)[1]() - 1))
    for f in steps.values():
        f()  # warm-up

    shapes_of = FFKSM(ModelConfig(reach_m=0.36))

    def floor_ms() -> float:
        return gemm_floor_ms(shapes_of, n_points, repeats=3)

    times: dict[str, list[float]] = {name: [] for name in ("floor", *steps)}
    for r in range(args.rounds):
        order = list(times)
        for name in order[r % len(order) :] + order[: r % len(order)]:  # each round starts elsewhere
            if name == "floor":
                times["floor"].append(floor_ms())
                continue
            t = time.perf_counter()
            for _ in range(args.steps):
                steps[name]()
            times[name].append((time.perf_counter() - t) / args.steps * 1000)

    def paired(name: str, over: str) -> float:
        return statistics.median(a / b for a, b in zip(times[name], times[over], strict=True))

    floor = statistics.median(times["floor"])
    ratios = [a / b for a, b in zip(times["book"], times["floor"], strict=True)]
    model_ms = {name: round(statistics.median(times[name]), 1) for name in steps}
    result = {
        "benchmark": "train_step",
        "points_per_step": n_points,
        "threads": torch.get_num_threads(),
        "gemm_floor_ms": round(floor, 1),
        "model_step_ms": model_ms,
        "ms_by_round": {name: [round(t, 1) for t in v] for name, v in times.items()},
        "model_over_floor": round(statistics.median(ratios), 2),
        "model_over_floor_range": [round(min(ratios), 2), round(max(ratios), 2)],
        "variant_over_book": {name: round(paired(name, "book"), 3) for name in steps},
        "variants_max_relative_difference": worst,
        "bf16_loss_relative_difference": bf16_loss_difference,
        "rounds": args.rounds,
        "steps_per_round": args.steps,
    }
    if args.dataset:
        before = floor_ms()
        train_ms = train_step_ms(args.dataset, replace(cfg, bf16="off"), args.train_steps, warmup=10)
        after = floor_ms()
        train_bf16_ms = train_step_ms(args.dataset, replace(cfg, bf16="on"), args.train_steps, warmup=10)
        result.update(
            dataset=args.dataset,
            train_step_ms=round(train_ms, 1),
            train_floor_ms_before_after=[round(before, 1), round(after, 1)],
            train_over_floor=round(train_ms / ((before + after) / 2), 2),
            train_step_bf16_ms=round(train_bf16_ms, 1),
            train_bf16_over_float32=round(train_bf16_ms / train_ms, 2),
        )
    result.update(
        speed=speed,
        machine=machine_info(),
        code=code_version(),
        date_utc=utc_timestamp(),
        benchmark_s=round(time.perf_counter() - t0, 1),
    )
    print(json.dumps({k: v for k, v in result.items() if k not in ("code", "machine")}, indent=1))
    print(
        f"matrix-product floor {floor:.0f} ms/step at {result['threads']} threads; the model's step {model_ms['book']:.0f} ms "
        f"({result['model_over_floor']:.2f} x the floor)"
        + (
            f"; the whole training step {result['train_step_ms']:.0f} ms ({result['train_over_floor']:.2f} x), "
            f"{result['train_step_bf16_ms']:.0f} ms in bfloat16"
            if args.dataset
            else ""
        )
        + "; variants / book: "
        + ", ".join(f"{k} {v:.3f}" for k, v in result["variant_over_book"].items() if k != "book")
    )
    write(None, result, present)


if __name__ == "__main__":
    main()
