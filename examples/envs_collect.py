"""The synthetic environments: step a batch of Pong and cart-pole games, record a random walk.

python examples/envs_collect.py       # writes docs/figures/envs_frames.png
"""

from __future__ import annotations

import argparse

import torch

from _common import FIGURES, pyplot
from torch_sfa.envs import CartPole, Pong, RandomWalk, collect


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--figure", default=str(FIGURES / "envs_frames.png"), help="'' for none")
    args = parser.parse_args(argv)

    # --8<-- [start:core]
    # the Gymnasium vector API, batched: one call steps every game
    env = Pong(args.envs, image_size=20)
    gen = torch.Generator().manual_seed(0)
    obs, info = env.reset(seed=0)  # (B, 20, 20) floats in [0, 1]
    total = torch.zeros(args.envs)
    for _ in range(args.steps):
        action = torch.rand(args.envs, generator=gen) * 2 - 1  # (B,) in [-1, 1]: paddle down .. up
        obs, reward, terminated, truncated, info = env.step(action)
        total += reward  # an env that ended is already reset: info["episode_starts"]
    print(f"Pong {tuple(obs.shape)}: mean return of random play {float(total.mean()):+.2f}")
    print("driving force:", env.driving_force_names, tuple(env.driving_force.shape))

    # collect: the random walk the SFA phase fits on, as (B, T, D) tensors
    pong = collect(Pong(args.envs, image_size=20), args.steps, seed=1)
    walk = RandomWalk(retarget_prob=0.1, seed=2)  # any policy(obs, env) -> (B,) actions
    cart = collect(CartPole(args.envs, width=50, height=10), args.steps, walk, seed=1)
    for name, data in [("pong", pong), ("cartpole", cart)]:
        episodes = int(data.episode_starts.sum()) + data.frames.shape[0]
        print(
            f"{name}: frames {tuple(data.frames.shape)}, driving force "
            f"{tuple(data.driving_force.shape)}, {episodes} episodes"
        )
    # --8<-- [end:core]

    plt = pyplot() if args.figure else None
    if plt is not None:
        fig, axes = plt.subplots(2, 6, figsize=(10, 3.2))
        for j in range(6):
            t = 4 * j
            axes[0, j].imshow(
                pong.frames[0, t].reshape(20, 20).numpy(), cmap="gray", vmin=0, vmax=1
            )
            axes[0, j].set_title(f"t={t}", fontsize=8)
            axes[1, j].imshow(
                cart.frames[0, t].reshape(10, 50).numpy(), cmap="gray", vmin=0, vmax=1
            )
        for ax in axes.flat:
            ax.set_xticks([])
            ax.set_yticks([])
        axes[0, 0].set_ylabel("Pong 20x20")
        axes[1, 0].set_ylabel("cart-pole 50x10")
        fig.tight_layout()
        fig.savefig(args.figure, dpi=90)
        plt.close(fig)
        print(f"wrote {args.figure}")
    return {
        "pong_frames": tuple(pong.frames.shape),
        "cart_frames": tuple(cart.frames.shape),
        "min": float(min(pong.frames.min(), cart.frames.min())),
        "max": float(max(pong.frames.max(), cart.frames.max())),
    }


if __name__ == "__main__":
    main()
