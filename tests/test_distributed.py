"""``train`` under torchrun: two gloo processes follow the one-process run."""

import json
import subprocess
import sys

import torch

from ffksm_lite.selfmodel.model import FFKSM, ModelConfig


def _train(cmd_prefix, dataset, out):
    args = [
        "-m",
        "ffksm_lite",
        "train",
        "--dataset",
        str(dataset),
        "--out",
        str(out),
        "--steps",
        "12",
        "--images-per-batch",
        "4",
        "--rays-per-image",
        "16",
        "--samples-per-ray",
        "8",
        "--eval-every",
        "12",
        "--bf16",
        "off",
        "--device",
        "cpu",
        "--restart-check-step",
        "0",
        "--warmup-steps",
        "0",
        "--no-progress",
    ]
    subprocess.run([*cmd_prefix, *args], check=True, capture_output=True, text=True, timeout=300)
    return torch.load(out / "checkpoint.pt", weights_only=False)


def test_two_gloo_processes_follow_one_process(tmp_path, small_dataset):
    one = _train([sys.executable], small_dataset.path, tmp_path / "one")
    two = _train(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2"],
        small_dataset.path,
        tmp_path / "two",
    )
    assert two["step"] == one["step"] == 12
    torch.manual_seed(0)
    start = FFKSM(ModelConfig(reach_m=0.36)).state_dict()  # what seed 0 starts from
    moved = 0.0
    for name, w1 in one["model"].items():
        # float32, same batches: only the order of the gradient sums differs
        torch.testing.assert_close(two["model"][name], w1, rtol=1e-4, atol=1e-5, msg=name)
        moved = max(moved, float((w1 - start[name]).abs().max()))
    assert moved > 1e-3  # training moved the weights far more than the tolerance

    assert json.loads((tmp_path / "two" / "config.json").read_text())["processes"] == 2
