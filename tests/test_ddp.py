"""Training under torchrun: 2 CPU processes (gloo) really train and end with identical weights."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from train_helpers import train_args

WORKER = textwrap.dedent("""
    import json, sys
    from pathlib import Path
    import torch
    from torch import nn
    from gesture_robot.model.train_loop import StageSettings, TensorSource, fit, setup_distributed, shutdown_distributed

    out = Path(sys.argv[1])
    context = setup_distributed("cpu")
    generator = torch.Generator().manual_seed(0)     # the same data on every rank
    inputs = torch.randn(512, 4, generator=generator)
    targets = torch.tanh(inputs @ torch.tensor([[1.0], [-2.0], [0.5], [3.0]]))
    train, val = TensorSource(inputs[:384], targets[:384]), TensorSource(inputs[384:], targets[384:])
    torch.manual_seed(100 + context.rank)             # different initial weights: DDP must sync them
    network = nn.Sequential(nn.Linear(4, 32), nn.BatchNorm1d(32), nn.Tanh(), nn.Dropout(0.1), nn.Linear(32, 1))
    initial = {k: v.clone() for k, v in network.state_dict().items()}
    loss = lambda net, batch, training: nn.functional.mse_loss(net(batch[0]), batch[1])
    state = fit(network, loss, train, val, StageSettings("toy", epochs=6, batch_size=64, learning_rate=1e-2),
                context, state_path=out / "toy.state")
    torch.save({"final": network.state_dict(), "initial": initial}, out / f"rank{context.rank}.pt")
    (out / f"rank{context.rank}.json").write_text(json.dumps(
        {"world_size": context.world_size, "val": [r.val_loss for r in state.history],
         "train": [r.train_loss for r in state.history]}))
    shutdown_distributed(context)
""")


def _torchrun_two_processes(*program: str, timeout_s: float) -> subprocess.CompletedProcess[str]:
    """`python -m torch.distributed.run --standalone --nproc_per_node 2 PROGRAM...`, one BLAS thread
    a process (two ranks share the two cores); its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", *program],
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


@pytest.mark.slow
def test_two_gloo_processes_train_and_agree(tmp_path: Path) -> None:
    worker = tmp_path / "worker.py"
    worker.write_text(WORKER)
    result = _torchrun_two_processes(str(worker), str(tmp_path), timeout_s=120)
    assert result.returncode == 0, result.stderr[-3000:]
    reports = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert [r["world_size"] for r in reports] == [2, 2]
    # Both ranks saw the same (all-reduced) training loss and the same validation loss every epoch.
    assert reports[0]["train"] == pytest.approx(reports[1]["train"], rel=1e-9)
    assert reports[0]["val"] == pytest.approx(reports[1]["val"], rel=1e-9)
    assert min(reports[0]["val"]) < 0.5 * reports[0]["val"][0]  # it really learned
    weights = [torch.load(tmp_path / f"rank{r}.pt") for r in (0, 1)]
    assert not torch.equal(weights[0]["initial"]["0.weight"], weights[1]["initial"]["0.weight"])
    for name, value in weights[0]["final"].items():
        assert torch.allclose(value.float(), weights[1]["final"][name].float(), atol=1e-6), name
    assert not torch.allclose(weights[0]["final"]["0.weight"], weights[0]["initial"]["0.weight"])
    assert (tmp_path / "toy.state").exists()  # written by rank 0


@pytest.mark.slow
def test_gesture_robot_train_runs_under_torchrun_with_two_processes(tmp_path: Path) -> None:
    from gesture_robot.model.gesture_model import GestureModel
    from gesture_robot.model.train_loop import load_state, state_path_for
    from gesture_robot.motion.synth_corpus import write_corpus

    corpus = tmp_path / "corpus"
    write_corpus(corpus, takes=4, seconds=8, seed=1, voice="synthetic", progress=False)  # no TTS: any speech trains
    output = tmp_path / "ddp.pt"
    sizes = dict(bottleneck=8, frame_widths=(16,), gru_units=8, dae_epochs=2, speech_epochs=2, speech_batch=64)
    options = dict(recipe="mfcc", past_frames=3, future_frames=2, **sizes, split=(2, 1, 1), progress=False)
    result = _torchrun_two_processes("-m", "gesture_robot", *train_args(corpus, output, **options), timeout_s=150)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "rank 1 of 2 joined the gloo process group" in result.stderr
    model = GestureModel.load(output)
    assert model.kind == "speech_e+motion_d" and model.n_joints == 46
    assert [r.epoch for r in load_state(state_path_for(output, "speech")).history] == [1, 2]
