"""Speed-up of tlfr.distributed from one to two single-threaded workers, and its overhead per
task.

    target/python-venv/bin/python python/benches/distributed.py [--out DIR] [--repeats N]

Renders (once, into DIR) four 320x180 frames of `chairs` at 8 spp with seeds 0 to 3 and one
640x360 frame, as `tlfr render chairs --spp 8 --width W --height H --seed S -o F.tlfr` does;
then times `reconstruct_frames` on the four frames and `reconstruct_tiled` on the large one
on a local cluster of one worker and on one of two, alternately (the machine may be shared),
and a task that does nothing. Prints one line per run and the ratios of the medians.
"""

import argparse
import os
import statistics
import sys
import time

from distributed import Client, LocalCluster

import tlfr
from tlfr import distributed as td


def rendered(folder, name, width, height, seed):
    path = os.path.join(folder, f"{name}.tlfr")
    if not os.path.exists(path):
        buffer = tlfr.render("chairs", spp=8, width=width, height=height, seed=seed)
        buffer.save(path, index_tile=64)
    return path


def nothing():
    return None


def timed(run):
    start = time.perf_counter()
    records = run()
    return time.perf_counter() - start, records


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="target/bench-distributed")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--rps", type=int, default=128)
    parser.add_argument("--tile", type=int, default=128)
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    frames = [rendered(args.out, f"frame{s}", 320, 180, s) for s in range(4)]
    large = rendered(args.out, "large", 640, 360, 7)
    outputs = [os.path.join(args.out, f"frame{s}.exr") for s in range(4)]
    clusters = {n: LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                dashboard_address=None) for n in (1, 2)}
    clients = {n: Client(cluster, set_as_default=False) for n, cluster in clusters.items()}
    times = {(kind, n): [] for kind in ("frames", "tiled") for n in (1, 2)}
    inside = {}
    for repeat in range(args.repeats):
        for n in (1, 2):
            wall, records = timed(lambda: td.reconstruct_frames(
                frames, outputs, clients[n], rps=args.rps))
            times[("frames", n)].append(wall)
            inside[("frames", n)] = sum(r["seconds"] for r in records)
            print(f"frames  {n} worker(s): {wall:7.2f} s wall, "
                  f"{inside[('frames', n)]:7.2f} s inside {len(records)} tasks", flush=True)
            wall, records = timed(lambda: td.reconstruct_tiled(
                large, os.path.join(args.out, "large.exr"), clients[n], tile=args.tile,
                rps=args.rps))
            times[("tiled", n)].append(wall)
            inside[("tiled", n)] = sum(r["seconds"] for r in records)
            tiles = [r for r in records if r["task"] == "tile"]
            print(f"tiled   {n} worker(s): {wall:7.2f} s wall, "
                  f"{inside[('tiled', n)]:7.2f} s inside {len(records)} tasks "
                  f"(plan {records[0]['seconds']:.2f} s, tiles "
                  f"{min(r['seconds'] for r in tiles):.2f}-{max(r['seconds'] for r in tiles):.2f}"
                  f" s, assembly {records[-1]['seconds']:.2f} s)", flush=True)
    for kind in ("frames", "tiled"):
        one, two = (statistics.median(times[(kind, n)]) for n in (1, 2))
        print(f"{kind}: median {one:.2f} s on 1 worker, {two:.2f} s on 2: speed-up {one / two:.2f}x")
    client = clients[2]
    client.submit(nothing, pure=False).result()
    count = 200
    start = time.perf_counter()
    for _ in range(count):
        client.submit(nothing, pure=False).result()
    serial_trip = (time.perf_counter() - start) / count
    start = time.perf_counter()
    client.gather([client.submit(nothing, pure=False) for _ in range(count)])
    batched = (time.perf_counter() - start) / count
    print(f"a task that does nothing: {serial_trip * 1e3:.2f} ms one at a time, "
          f"{batched * 1e3:.2f} ms each in a batch of {count}")
    for client in clients.values():
        client.close()
    for cluster in clusters.values():
        cluster.close()


if __name__ == "__main__":
    sys.exit(main())
