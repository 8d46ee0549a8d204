"""SCNet forward in PyTorch (CPU), the baseline of `aim bench policy`.

The same five 3x3 convolutions as aim-policy's ScNet (5->16 s2, 16->C s2,
C->C s2, C->C s1, C->C s1, padding 1, ReLU between). Prints one JSON line:
{"side": [p50_ms, p99_ms], ...}.
"""
import json
import sys
import time

import torch


def scnet(c):
    spec = [(5, 16, 2), (16, c, 2), (c, c, 2), (c, c, 1), (c, c, 1)]
    layers = []
    for i, (cin, cout, s) in enumerate(spec):
        layers.append(torch.nn.Conv2d(cin, cout, 3, stride=s, padding=1))
        if i + 1 < len(spec):
            layers.append(torch.nn.ReLU())
    return torch.nn.Sequential(*layers).eval()


def main():
    threads, runs, channels = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    sides = [int(s) for s in sys.argv[4:]]
    torch.set_num_threads(threads)
    net = scnet(channels)
    out = {}
    with torch.inference_mode():
        for side in sides:
            x = (torch.rand(1, 5, side, side) < 0.3).float()
            for _ in range(5):
                net(x)
            times = []
            for _ in range(runs):
                t = time.perf_counter()
                net(x)
                times.append((time.perf_counter() - t) * 1e3)
            times.sort()
            out[str(side)] = [times[len(times) // 2], times[min(len(times) - 1, int(0.99 * len(times)))]]
    print(json.dumps({"torch": torch.__version__, "threads": threads, "ms": out}))


if __name__ == "__main__":
    main()
