"""Issue 22's speed check: the same run stepped from Python (BatchEnv, a numpy turn-and-walk
policy) and from Rust (the same rule as a Rust policy), in one process, one sitting.

    python scripts/python_speed/run.py [--num-envs 64] [--houses 16] [--episodes 8]

Needs the package built in release mode (`cd python && maturin develop --release`). Prints
agent-steps/s of both and the ratio; both runs must give the same sorted episodes.jsonl.
"""

import argparse
import os
import tempfile
import time

import numpy as np

import ferret


def turn_and_walk(obs):
    d = obs["depth"]
    h, w = d.shape[1], d.shape[2]
    c = d[:, h // 2, w // 2, 0]
    return np.where((c > 0) & (c < 0.6), 2, 1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--houses", type=int, default=16)
    ap.add_argument("--episodes", type=int, default=8)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    ferret._native.init_threads(args.threads)
    tmp = tempfile.mkdtemp(prefix="ferret-speed-")
    suite = os.path.join(tmp, "speed.ron")
    with open(suite, "w") as f:
        f.write(
            f'(name: "python_speed", seed: 3, scenes: Generated(count: {args.houses}, seed: 3), '
            f'episodes_per_scene: {args.episodes}, strategies: [(name: "oracle")], sensor: "fast", '
            f"max_live_episodes: {args.num_envs})"
        )
    rows = []
    for k in range(args.repeat):
        steps, secs = ferret._native.rust_baseline(suite, args.num_envs, os.path.join(tmp, f"rust{k}"))
        rows.append(("rust", steps, secs))
        env = ferret.BatchEnv(suite, num_envs=args.num_envs, out=os.path.join(tmp, f"py{k}"))
        obs = env.reset()
        t = time.perf_counter()
        while not env.finished:
            obs, done, info = env.step(turn_and_walk(obs))
        secs = time.perf_counter() - t
        steps = sum(r["num_steps"] for r in env.episodes_done)
        rows.append(("python", steps, secs))
        a = sorted(open(os.path.join(tmp, f"rust{k}", "episodes.jsonl")).read().splitlines())
        b = sorted(open(os.path.join(tmp, f"py{k}", "episodes.jsonl")).read().splitlines())
        assert a == b, "the Python-driven run's results differ from the Rust-driven run's"
    for who, steps, secs in rows:
        print(f"{who:7} {steps:8d} agent-steps in {secs:7.2f} s: {steps / secs:8.0f} agent-steps/s")
    best = {w: max(s / t for who, s, t in rows if who == w) for w in ("rust", "python")}
    print(f"python / rust (best of {args.repeat}): {100 * best['python'] / best['rust']:.1f} %")


if __name__ == "__main__":
    main()
