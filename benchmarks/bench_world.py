"""Time per world step, each paper setting: median over 10,000 steps of joint-space babbling.

Run ``python benchmarks/bench_world.py``. Reports the median, the 90 % quantile and the
mean, with resets every 100 steps (as in the paper's exploration).
"""

from __future__ import annotations

import time

import numpy as np

import pss_opt as pss


def run(steps: int = 10_000) -> list[dict]:
    rows = []
    for name in pss.problem_names():
        world = pss.load_problem(name).make_world(seed=0)
        rng = np.random.default_rng(0)
        times = np.empty(steps)
        contact = 0
        for k in range(steps):
            if k % 100 == 0:
                world.reset()
            if k % 20 == 0:
                target = rng.uniform(world.arm.lower, world.arm.upper)
            before = world.true_observation()
            start = time.perf_counter()
            world.step(target - world.theta)
            times[k] = time.perf_counter() - start
            moved = world.true_observation() != before
            contact += bool(np.any(moved[[i for i, n in enumerate(world.observation_names)
                                          if not n.startswith("hand.")]]))
        rows.append({"problem": name, "median_us": 1e6 * np.median(times),
                     "p90_us": 1e6 * np.quantile(times, 0.9), "mean_us": 1e6 * times.mean(),
                     "object_moving_steps": contact})
    return rows


if __name__ == "__main__":
    print(f"{'problem':<8} {'median µs':>10} {'p90 µs':>8} {'mean µs':>8} "
          f"{'steps moving an object':>24}")
    for r in run():
        print(f"{r['problem']:<8} {r['median_us']:>10.1f} {r['p90_us']:>8.1f} {r['mean_us']:>8.1f} "
              f"{r['object_moving_steps']:>24}")
