#!/usr/bin/env python3
"""Writes a synthetic tracks CSV in the public repository's layout (bounding_box and
future_bounding_box as Python list literals), for streaming and memory checks."""
import argparse
import random


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("out")
    p.add_argument("--tracks", type=int, default=200_000)
    p.add_argument("--observe", type=int, default=8)
    p.add_argument("--future", type=int, default=12)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    if a.tracks < 1 or a.observe < 2 or a.future < 1:
        p.error("--tracks, --future >= 1 and --observe >= 2")
    rng = random.Random(a.seed)
    with open(a.out, "w") as f:
        f.write(",bounding_box,future_bounding_box\n")
        for i in range(a.tracks):
            x, z = rng.uniform(-20, 20), rng.uniform(5, 40)
            vx, vz = rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2)
            w, h, d = rng.uniform(0.4, 0.8), rng.uniform(1.5, 1.9), rng.uniform(0.3, 0.7)
            boxes = [[round(x + vx * t, 4), 1.0, round(z + vz * t, 4), w, h, d]
                     for t in range(a.observe + a.future)]
            f.write(f'{i},"{boxes[:a.observe]}","{boxes[a.observe:]}"\n')


if __name__ == "__main__":
    main()
