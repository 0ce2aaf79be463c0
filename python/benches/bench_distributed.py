"""Speed-up of tlfr.distributed from one to two single-threaded workers, and its overhead per
task.

    target/python-venv/bin/python python/benches/bench_distributed.py [--out DIR] [--repeats N]

Renders (once, into DIR) four 320x180 frames of `chairs` at 8 spp with seeds 0 to 3 and one
640x360 frame, as `tlfr render chairs --spp 8 --width W --height H --seed S -o F.tlfr` does;
then times `reconstruct_frames` on the four frames and `reconstruct_tiled` on the large one
on a local cluster of one single-threaded worker and on one of two, alternately (the machine
may be shared), and a task that does nothing. Prints one line per run (with the share of the
workers' time spent inside tasks, and the share of that on a CPU) and the speed-ups.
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
    parser.add_argument("--kinds", default="frames,tiled",
                        help="what to time, of frames and tiled")
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    frames = [rendered(args.out, f"frame{s}", 320, 180, s) for s in range(4)]
    large = rendered(args.out, "large", 640, 360, 7)
    outputs = [os.path.join(args.out, f"frame{s}.exr") for s in range(4)]
    clusters = {n: LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                dashboard_address=":0") for n in (1, 2)}
    clients = {n: Client(cluster, set_as_default=False) for n, cluster in clusters.items()}
    times = {(kind, n): [] for kind in ("frames", "tiled") for n in (1, 2)}
    busiest = {key: [] for key in times}
    runs = {
        "frames": lambda n: td.reconstruct_frames(frames, outputs, clients[n], rps=args.rps),
        "tiled": lambda n: td.reconstruct_tiled(large, os.path.join(args.out, "large.exr"),
                                                clients[n], tile=args.tile, rps=args.rps),
    }
    runs = {kind: run for kind, run in runs.items() if kind in args.kinds.split(",")}
    for repeat in range(args.repeats):
        for kind, run in runs.items():
            for n in (1, 2) if repeat % 2 == 0 else (2, 1):
                wall, records = timed(lambda: run(n))
                times[(kind, n)].append(wall)
                inside = sum(r["seconds"] for r in records)
                cpu = sum(r["cpu_seconds"] for r in records)
                per_worker = {}
                for r in records:
                    per_worker[r["worker"]] = per_worker.get(r["worker"], 0) + r["cpu_seconds"]
                busiest[(kind, n)].append(max(per_worker.values()))
                print(f"{kind:6} {n} worker(s): {wall:7.2f} s wall, {inside:7.2f} s inside "
                      f"{len(records)} tasks ({inside / (wall * n):.0%} of the workers' time), "
                      f"{cpu / inside:.0%} of it on a CPU; {cpu:.2f} CPU s, the busiest "
                      f"worker's {busiest[(kind, n)][-1]:.2f}", flush=True)
                if kind == "tiled":
                    tiles = [r["seconds"] for r in records if r["task"] == "tile"]
                    print(f"       plan {records[0]['seconds']:.2f} s, tiles {min(tiles):.2f} to "
                          f"{max(tiles):.2f} s, assembly {records[-1]['seconds']:.2f} s",
                          flush=True)
    for kind in runs:
        ratios = [one / two for one, two in zip(times[(kind, 1)], times[(kind, 2)])]
        one, two = (statistics.median(times[(kind, n)]) for n in (1, 2))
        print(f"{kind}: median {one:.2f} s on 1 worker, {two:.2f} s on 2: speed-up "
              f"{one / two:.2f}x (pairs: {', '.join(f'{r:.2f}' for r in ratios)})")
        # Each worker's CPU seconds is its wall time on a core of its own: the speed-up on
        # idle cores, but for the waits between tasks (measured above as the share of the
        # workers' time spent outside tasks).
        cpu_one, cpu_two = (statistics.median(busiest[(kind, n)]) for n in (1, 2))
        print(f"{kind}: busiest worker's CPU seconds {cpu_one:.2f} on 1 worker, {cpu_two:.2f} "
              f"on 2: speed-up in CPU time {cpu_one / cpu_two:.2f}x")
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
