"""Times loading every key of a DSRL HDF5 file with h5py: prints the median seconds.

Used by `fbsafe bench datasets --python PY` to compare with the Rust loader on the same file.
"""
import argparse
import statistics
import time

import h5py

parser = argparse.ArgumentParser()
parser.add_argument("path")
parser.add_argument("--repeats", type=int, default=5)
args = parser.parse_args()
times = []
for _ in range(args.repeats):
    start = time.perf_counter()
    with h5py.File(args.path, "r") as f:
        arrays = {k: f[k][...] for k in f.keys()}
    times.append(time.perf_counter() - start)
print(statistics.median(times))
