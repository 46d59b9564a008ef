"""Benchmark: planning a camera-sized silhouette against a small one.

    python experiments/bench_large_image.py [--sides 512,10000] [--out DIR]

Draws the same silhouette (an ellipse and a bar) at each side length, writes it
as a PNG, then plans each in a fresh process (``mabgrasp.plan``, K = 1000,
10,000 pulls, seed 0; the numba cache warmed first) and prints wall and CPU
seconds of the plan and the process's peak RSS. Target (issue 25): the 10000^2
image within 3 s of the 512^2 one and under 500 MB; images over
``mabgrasp.planar.images.MAX_MASK_SIDE`` (1024) pixels a side are reduced by an
integer factor before binarising and the distance transform.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

_CHILD = """
import json, resource, sys, time
import mabgrasp
mabgrasp.plan("fish", n_grasps=50, max_pulls=100)  # imports and the numba cache
t, c = time.perf_counter(), time.process_time()
r = mabgrasp.plan(sys.argv[1], n_grasps=1000, max_pulls=10000, seed=0)
print(json.dumps({"wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c,
                  "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "best_arm": r.best_arm, "p_f": r.p_f}))
"""


def _draw(side: int, path: str) -> None:
    import cv2
    import numpy as np

    img = np.zeros((side, side), np.uint8)
    cv2.ellipse(img, (side // 2, side // 2), (int(side * 0.35), int(side * 0.2)), 30, 0, 360,
                255, -1)
    cv2.rectangle(img, (int(side * 0.2), int(side * 0.45)), (int(side * 0.5), int(side * 0.55)),
                  255, -1)
    cv2.imwrite(path, img)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", default="512,10000", help="side lengths, comma separated")
    ap.add_argument("--out", default=None, help="folder for the images (default: a temp dir)")
    args = ap.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="mabgrasp-bench-")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    print(f"load {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    for side in (int(s) for s in args.sides.split(",")):
        path = os.path.join(out, f"silhouette-{side}.png")
        _draw(side, path)
        r = subprocess.run([sys.executable, "-c", _CHILD, path], cwd=root, check=True,
                           capture_output=True, text=True, env={**os.environ, "PYTHONPATH": root})
        d = json.loads(r.stdout.strip().splitlines()[-1])
        print(f"{side:6d}^2: {d['wall_s']:.2f} s wall, {d['cpu_s']:.2f} s CPU, "
              f"peak RSS {d['rss_mb']:.0f} MB (best arm {d['best_arm']}, P_F {d['p_f']:.3f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
