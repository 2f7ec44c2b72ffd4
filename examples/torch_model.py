"""A fitted SFA stack inside an ordinary torch model: frozen slow features, a trained head.

The stack is fitted once in closed form; then it is just an nn.Module. Gradients flow
through it to its input (so it can sit after a trainable encoder, too), its fitted state is
in buffers (state_dict, .to(device), .double()), and it runs under torch.inference_mode()
and torch.compile.

    python examples/torch_model.py
"""

from __future__ import annotations

import argparse
import io

import torch
from torch import nn

import torch_sfa
from torch_sfa.envs import Pong, collect


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--epochs", type=int, default=300)
    parser.add_argument("--compile", action="store_true", help="also run torch.compile")
    args = parser.parse_args(argv)

    # --8<-- [start:core]
    train = collect(Pong(args.envs, image_size=10), args.steps, seed=0)
    test = collect(Pong(args.envs, image_size=10), args.steps, seed=1)
    stack = torch_sfa.stacks.sfa_stack(layers=3, out_features=16, seed=0)
    torch_sfa.fit(stack, train.frames, episode_starts=train.episode_starts)  # eval mode after

    # a linear head on the frozen slow features regresses the game state (5 numbers)
    model = nn.Sequential(stack, nn.Linear(16, train.driving_force.shape[-1]))
    print("trainable parameters:", sum(p.numel() for p in model.parameters()))  # the head only
    mean, std = train.driving_force.mean((0, 1)), train.driving_force.std((0, 1))
    target = (train.driving_force - mean) / std  # each component in units of its spread
    with torch.no_grad():
        slow = stack(train.frames)  # the stack is fixed: compute its features once
    opt = torch.optim.Adam(model[1].parameters(), lr=0.1)
    for _ in range(args.epochs):
        opt.zero_grad()
        loss = (model[1](slow) - target).square().mean()
        loss.backward()
        opt.step()

    with torch.inference_mode():  # serving: no autograd bookkeeping at all
        pred = model(test.frames)
    mse = float((pred - (test.driving_force - mean) / std).square().mean())
    print(f"held-out MSE {mse:.3f} (predicting the mean: about 1)")

    # gradients reach the input through the fitted layers (e.g. a trainable encoder before it)
    frames = test.frames[:2, :50].clone().requires_grad_(True)
    model(frames).sum().backward()
    print("input gradient norm:", float(frames.grad.norm()))

    # the fitted state is in buffers: save, load into a fresh stack of the same shape
    buffer = io.BytesIO()
    torch.save(stack.state_dict(), buffer)
    buffer.seek(0)
    copy = torch_sfa.stacks.sfa_stack(layers=3, out_features=16, seed=0)
    copy.load_state_dict(torch.load(buffer, weights_only=True))
    copy.eval()
    same = bool(torch.equal(copy(test.frames), stack(test.frames)))
    print("reloaded stack gives the same features:", same)
    # --8<-- [end:core]
    # stack.to("cuda"), stack.double() move or cast the buffers like any module's

    compiled_gap = float("nan")
    if args.compile:
        fast = torch.compile(stack)
        compiled_gap = float((fast(test.frames) - stack(test.frames)).abs().max())
        print(f"torch.compile: largest difference {compiled_gap:.2e}")
    grad_norm = float(frames.grad.norm())
    return {"mse": mse, "same": same, "compiled_gap": compiled_gap, "grad_norm": grad_norm}


if __name__ == "__main__":
    main()
