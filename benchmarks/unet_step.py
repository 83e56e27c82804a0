"""Training-step time of the temporal UNet: forward + backward + Adam, batch 32.

Run: ``.venv/bin/python benchmarks/unet_step.py [--horizon 128] [--batch 32] [--repeats 10]
[--threads N]``.
Prints the median and min over ``repeats`` timed steps (after warm-up) for the ``paper``
(dim 32, mults 1-4-8) and ``cpu`` (dim 16, mults 1-2-4) presets at transition_dim 6, and
their ratio. Timings on a shared machine are noisy; compare numbers from one run only.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from hdiff.nets import build_unet, count_parameters


def step_times(preset: str, horizon: int, batch: int, repeats: int, warmup: int) -> list[float]:
    torch.manual_seed(0)
    net = build_unet(preset, transition_dim=6)
    opt = torch.optim.Adam(net.parameters(), lr=2e-4)
    x = torch.randn(batch, horizon, 6)
    t = torch.randint(0, 64, (batch,))
    target = torch.randn_like(x)
    times = []
    for i in range(warmup + repeats):
        start = time.perf_counter()
        loss = (net(x, t) - target).square().mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if i >= warmup:
            times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--horizon", type=int, default=128)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="torch threads (default: all)")
    args = parser.parse_args()
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, "
        f"batch {args.batch}, H {args.horizon}"
    )
    medians = {}
    for preset in ("paper", "cpu"):
        params = count_parameters(build_unet(preset, transition_dim=6))
        times = step_times(preset, args.horizon, args.batch, args.repeats, args.warmup)
        medians[preset] = statistics.median(times)
        print(
            f"{preset:6s} params {params:>9,d}  step median {1e3 * medians[preset]:8.1f} ms"
            f"  min {1e3 * min(times):8.1f} ms  ({args.repeats} steps)"
        )
    print(f"ratio paper/cpu: {medians['paper'] / medians['cpu']:.1f}x")


if __name__ == "__main__":
    main()
