#!/usr/bin/env python3
"""Time tifffile on the files `cargo bench --bench read` writes, for comparison.

    SFPVIEW_BENCH_DIR=/tmp/sfpbench cargo bench --bench read
    /work/venv-tifffile/bin/python benches/tifffile_read.py /tmp/sfpbench

Prints, per file, the best and median of N reads (`tifffile.imread`, all pages, default
threads) in MB/s of decoded data (1 MB = 10^6 bytes, as criterion reports), and checks that the
array is the expected 64 x 2 x 512 x 512 uint16.
"""
import statistics
import sys
import time
from pathlib import Path

import tifffile

N = 10


def main():
    d = Path(sys.argv[1] if len(sys.argv) > 1 else "/tmp/sfpbench")
    files = sorted(d.glob("stack_512x512x64x2_u16_*.tif"))
    if not files:
        sys.exit(f"no bench files in {d}; run SFPVIEW_BENCH_DIR={d} cargo bench --bench read")
    print(f"tifffile {tifffile.__version__}")
    for f in files:
        a = tifffile.imread(f)  # warm the page cache
        assert a.dtype.name == "uint16" and a.size == 512 * 512 * 64 * 2, (a.shape, a.dtype)
        times = []
        for _ in range(N):
            t0 = time.perf_counter()
            a = tifffile.imread(f)
            times.append(time.perf_counter() - t0)
        mb = a.nbytes / 1e6
        print(f"{f.name}: shape {a.shape}, best {mb / min(times):.0f} MB/s, "
              f"median {mb / statistics.median(times):.0f} MB/s")


if __name__ == "__main__":
    main()
