"""Env steps per second: the pymunk reference env vs the batched engine, with per-agent policies.

    python benchmarks/engine.py                 # the README's speed table, on one CPU thread
    python benchmarks/engine.py --device cuda --batch-sizes 1 8 64 256 1024 4096

One env step is one step of one team of 16 agents (preset c3, 50-step episodes, a different layout per
episode). Every agent has its own MLP 20-64-64-64-3 (float32).

* (a) the reference env through the PettingZoo API, the 16 actors called one by one (an ``nn.Module`` call per
  agent per step);
* (b) the engine alone, whole episodes with fixed precomputed actions;
* (c) the engine with the ``B * 16`` actors stacked in a ``PolicyStack`` (``rollout(engine, stack.act_teams)``);
* (d) the memory floor: the same stacked weights streamed once per step through the batched matrix-vector
  products alone (``baddbmm`` per layer, nothing else), as env steps/s; (c)/(d) is the fraction of it reached.

Each number is the median of ``--repeats`` timings of whole episodes. Then: peak resident memory of (c) at the
largest batch (its own process), and (c) with 2 threads and with 2 processes of 1 thread each at B = 8 (weights
in cache), 64 and the largest (weights streamed from memory, whose bandwidth the two cores share).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import time

# Idle OpenMP workers sleep instead of spinning: on a machine whose other core is busy, spinning workers make
# the 2-thread run 10-100x slower than the 1-thread one. It must be set before torch starts OpenMP.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from mining_env import CooperativeMiningEnv  # noqa: E402
from mining_env.config import make_config, sample_layout  # noqa: E402
from mining_env.engine import BatchedMiningEngine, rollout  # noqa: E402
from moiim.policy import PolicyStack, random_vectors, vector_to_actor  # noqa: E402

CONFIG = make_config("c3")
MIN_SECONDS = 0.3
"""Each timing repeats whole episodes until it has run at least this long."""


def _median_rate(run, frames_per_call: int, repeats: int) -> float:
    """Median env steps/s of ``run()``, each timing looping whole calls for at least ``MIN_SECONDS``."""
    run()  # warm up
    rates = []
    for _ in range(repeats):
        calls, start = 0, time.perf_counter()
        while True:
            run()
            calls += 1
            elapsed = time.perf_counter() - start
            if elapsed >= MIN_SECONDS:
                break
        rates.append(calls * frames_per_call / elapsed)
    return statistics.median(rates)


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def reference_rate(repeats: int) -> float:
    """(a): one reference env, 16 actors as modules, one call per agent per step."""
    env = CooperativeMiningEnv(CONFIG)
    vectors = random_vectors(CONFIG.n_agents, torch.Generator().manual_seed(0))
    actors = dict(zip(env.possible_agents, (vector_to_actor(v) for v in vectors)))

    def episode():
        obs, _ = env.reset(seed=0)
        while env.agents:
            with torch.no_grad():
                actions = {a: actors[a](torch.from_numpy(obs[a])).numpy() for a in env.agents}
            obs, *_ = env.step(actions)

    return _median_rate(episode, CONFIG.max_steps, repeats)


def _engine(batch: int, device: torch.device) -> BatchedMiningEngine:
    rng = np.random.default_rng(batch)
    return BatchedMiningEngine(CONFIG, [sample_layout(CONFIG, rng) for _ in range(batch)], device=device)


def _stack(batch: int, device: torch.device) -> PolicyStack:
    vectors = random_vectors(batch * CONFIG.n_agents, torch.Generator().manual_seed(batch))
    return PolicyStack.from_vectors(vectors.to(device))


def engine_rates(batch: int, device: torch.device, repeats: int, which: str = "bcd") -> dict[str, float]:
    """(b), (c) and/or (d) at one batch size, as ``{"b": rate, ...}``."""
    engine, stack = _engine(batch, device), _stack(batch, device)
    actions = torch.rand(batch, CONFIG.n_agents, 3, generator=torch.Generator().manual_seed(0)).to(device) * 2 - 1
    obs = torch.rand(batch * CONFIG.n_agents, 1, 20, device=device)

    def alone():
        rollout(engine, lambda _: actions)
        _sync(device)

    def with_policies():
        rollout(engine, stack.act_teams)
        _sync(device)

    @torch.no_grad()
    def floor():
        for _ in range(CONFIG.max_steps):
            x = obs
            for w, b in zip(stack.weights, stack.biases):
                x = torch.baddbmm(b, x, w)
        _sync(device)

    runs = {"b": alone, "c": with_policies, "d": floor}
    return {key: _median_rate(runs[key], batch * CONFIG.max_steps, repeats) for key in which}


def _resident_mib(field: str) -> float:
    """``VmRSS`` (now) or ``VmHWM`` (peak since the last reset) of this process, from /proc (Linux)."""
    with open("/proc/self/status") as status:
        line = next(x for x in status if x.startswith(field + ":"))
    return int(line.split()[1]) / 1024


def _peak_memory_child(batch: int, device: str) -> None:
    """Print this process's resident MiB before building (c), its peak while building and running one rollout
    of (c), the weights' MiB and the GPU peak."""
    torch.set_num_threads(1)
    before = _resident_mib("VmRSS")
    with open("/proc/self/clear_refs", "w") as refs:
        refs.write("5")  # reset VmHWM to the current resident set
    engine, stack = _engine(batch, torch.device(device)), _stack(batch, torch.device(device))
    rollout(engine, stack.act_teams)
    peak = _resident_mib("VmHWM")
    weights = sum(w.numel() * w.element_size() for w in stack.weights + stack.biases) / 2**20
    gpu = torch.cuda.max_memory_allocated() / 2**20 if device.startswith("cuda") else 0.0
    print(f"{before:.0f} {peak:.0f} {weights:.0f} {gpu:.0f}")


def _process_rate(args: tuple[int, int]) -> float:
    batch, repeats = args
    torch.set_num_threads(1)
    return engine_rates(batch, torch.device("cpu"), repeats, "c")["c"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 8, 64, 256])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--peak-memory-child", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.peak_memory_child:
        _peak_memory_child(args.peak_memory_child, args.device)
        return
    device = torch.device(args.device)
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, device {device}, 1 thread, c3 (S = 16), T = {CONFIG.max_steps}, "
          f"median of {args.repeats}; env steps/s (one team step = one env step); "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    a = reference_rate(args.repeats)
    print(f"(a) reference env, PettingZoo API, 16 actors called one by one: {a:,.0f}")
    print(f"{'B':>6} {'(b) engine':>12} {'(c) +policies':>14} {'(d) floor':>11} {'(c)/(a)':>8} {'(c)/(d)':>8}")
    for batch in args.batch_sizes:
        b, c, d = engine_rates(batch, device, args.repeats).values()
        print(f"{batch:>6} {b:>12,.0f} {c:>14,.0f} {d:>11,.0f} {c / a:>7.1f}x {c / d:>8.2f}", flush=True)

    largest = max(args.batch_sizes)
    out = subprocess.run([sys.executable, __file__, "--device", args.device, "--peak-memory-child", str(largest)],
                         capture_output=True, text=True, check=True).stdout.split()
    before, peak, weights, gpu = (float(x) for x in out)
    print(f"peak memory of (c) at B = {largest}: {peak:.0f} MiB resident, {peak - before:.0f} MiB above the "
          f"{before:.0f} MiB after the imports (the stacked weights: {weights:.0f} MiB)"
          + (f"; GPU peak {gpu:.0f} MiB" if gpu else ""))

    if device.type == "cpu":
        for batch in sorted({8, 64, largest}):
            one = engine_rates(batch, device, args.repeats, "c")["c"]
            torch.set_num_threads(2)
            two = engine_rates(batch, device, args.repeats, "c")["c"]
            torch.set_num_threads(1)
            with mp.get_context("spawn").Pool(2) as pool:
                both = sum(pool.map(_process_rate, [(batch, args.repeats)] * 2))
            print(f"(c) at B = {batch}: 1 thread {one:,.0f}; 2 threads {two:,.0f} ({two / one:.2f}x); "
                  f"2 processes x 1 thread {both:,.0f} ({both / one:.2f}x)")
        print(f"load average at the end {os.getloadavg()[0]:.1f} (scaling needs both cores idle)")


if __name__ == "__main__":
    main()
