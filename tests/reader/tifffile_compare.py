#!/usr/bin/env python3
"""Compare `sfpview info --json` with tifffile on every TIFF under some folders.

    python3 -m venv /work/venv-tifffile
    /work/venv-tifffile/bin/pip install tifffile numpy imagecodecs
    /work/venv-tifffile/bin/python tests/reader/tifffile_compare.py \\
        target/release/sfpview /work/peer-tiff/tests [more folders or files…] [--verbose]

For each file, tifffile reads the first series (`TiffFile.series[0].asarray()`, the stored
values: palette indices, not colours; MinIsWhite as stored; packed bit depths unpacked); its
first time point is what sfpview loads (SPEC §1). The array is reshaped to sfpview's layout:
`C` and `S` axes are the channels, `Y` and `X` the plane, every other axis (Z, pages, …)
counts as slices. Then width, height, depth, channels and each channel's min, max (relative
1e-6) and mean (relative 1e-4; NaN skipped) must agree with what `sfpview info --json` prints.
Lossy codecs (JPEG, WebP) are decoded by different libraries on each side: their files agree
when the means are within 1 % of the value range and min/max within 3 % of it (decoders may
round IDCT and chroma upsampling differently).

Every sfpview run must end with exit status 0 and one JSON object, or a non-zero status and
one `error:` line on stderr: a signal, a panic or any other output is a crash.

Prints one line per file (only the disagreements and refusals unless --verbose) and a
summary; exit status 1 when anything crashed, disagreed, or more than --max-refused files
that tifffile reads were refused.
"""
import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import tifffile

LOSSY = {6, 7, 34892, 50001}  # old JPEG, JPEG, lossy JPEG (DNG), WebP


def tifffile_view(path):
    """(dims, per-channel (min, max, mean), lossy) as sfpview should see the file, or an error."""
    with tifffile.TiffFile(path) as tf:
        series = tf.series[0]
        arr = series.asarray()
        axes = series.axes
        lossy = any(p.compression in LOSSY for p in series.pages if p is not None)
    if arr.dtype == bool:
        arr = arr.astype(np.uint8)
    if 'T' in axes:
        arr = np.take(arr, 0, axis=axes.index('T'))
        axes = axes.replace('T', '')
    if 'Y' not in axes or 'X' not in axes:
        raise ValueError(f'series axes {axes} have no Y and X')
    chan = [i for i, a in enumerate(axes) if a in 'CS']
    yx = [axes.index('Y'), axes.index('X')]
    rest = [i for i in range(len(axes)) if i not in chan and i not in yx]
    arr = np.transpose(arr, rest + chan + yx)
    nz = int(np.prod([arr.shape[i] for i in range(len(rest))])) if rest else 1
    nc = int(np.prod([arr.shape[len(rest) + i] for i in range(len(chan))])) if chan else 1
    ny, nx = arr.shape[-2], arr.shape[-1]
    arr = arr.reshape(nz, nc, ny, nx)
    stats = []
    for c in range(nc):
        v = arr[:, c]
        if v.dtype.kind == 'f':
            v = v.astype(np.float64)
            v = v[~np.isnan(v)]
            if v.size == 0:
                stats.append((None, None, None))
                continue
            stats.append((float(v.min()), float(v.max()), float(np.mean(v))))
        else:
            stats.append((int(v.min()), int(v.max()), float(v.astype(np.float64).mean())))
    return (nx, ny, nz, nc), stats, lossy


def sfpview_view(exe, path):
    """('ok', info dict) | ('refused', message) | ('crash', description)."""
    try:
        p = subprocess.run([exe, 'info', '--json', str(path)], capture_output=True, timeout=120)
    except subprocess.TimeoutExpired:
        return 'crash', 'timeout after 120 s'
    out = p.stdout.decode('utf-8', 'replace')
    err = p.stderr.decode('utf-8', 'replace')
    if p.returncode < 0:
        return 'crash', f'signal {-p.returncode}: {err.strip()[:200]}'
    if p.returncode == 0:
        try:
            return 'ok', json.loads(out)
        except ValueError:
            return 'crash', f'exit 0 but stdout is not JSON: {out[:200]!r}'
    lines = err.strip().split('\n')
    if len(lines) != 1 or not lines[0].startswith('error: ') or out or 'panick' in err:
        return 'crash', f'exit {p.returncode}, stderr {err[:300]!r}'
    return 'refused', lines[0]


def close(a, b, tol, scale=None):
    if a is None or b is None:
        return a is None and b is None
    if scale is not None:
        return abs(a - b) <= tol * scale
    return abs(a - b) <= tol * max(abs(b), 1e-300) or (a == b)


def compare(info, dims, stats, lossy):
    errs = []
    got = (info.get('width'), info.get('height'), info.get('depth'), info.get('channels'))
    if got != dims:
        return [f'dims (w, h, d, c) {got} != tifffile {dims}']
    cs = info.get('channel_stats') or []
    for c, (s, (mn, mx, mean)) in enumerate(zip(cs, stats)):
        if lossy:
            scale = max(float(mx - mn) if mn is not None else 1.0, 1.0)
            checks = [('min', mn, 0.03, scale), ('max', mx, 0.03, scale),
                      ('mean', mean, 0.01, scale)]
        else:
            checks = [('min', mn, 1e-6, None), ('max', mx, 1e-6, None),
                      ('mean', mean, 1e-4, None)]
        for k, want, tol, sc in checks:
            if not close(s.get(k), want, tol, sc):
                errs.append(f'channel {c} {k} {s.get(k)} != tifffile {want}')
    return errs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('sfpview')
    ap.add_argument('paths', nargs='+')
    ap.add_argument('--verbose', action='store_true')
    ap.add_argument('--max-refused', type=int, default=2)
    a = ap.parse_args()
    files = []
    for p in map(Path, a.paths):
        if p.is_dir():
            files += sorted(f for f in p.rglob('*') if f.is_file()
                            and f.suffix.lower() in ('.tif', '.tiff'))
        else:
            files.append(p)
    counts = {'agree': 0, 'disagree': 0, 'refused': 0, 'crash': 0, 'only_sfpview': 0,
              'both_fail': 0}
    print(f'tifffile {tifffile.__version__}, {len(files)} files')
    for f in files:
        try:
            dims, stats, lossy = tifffile_view(f)
            tf_err = None
        except Exception as ex:  # noqa: BLE001 — any failure means tifffile does not read it
            tf_err = f'{type(ex).__name__}: {ex}'[:160]
        kind, res = sfpview_view(a.sfpview, f)
        if kind == 'crash':
            counts['crash'] += 1
            print(f'CRASH     {f}: {res}')
        elif tf_err is not None:
            key = 'only_sfpview' if kind == 'ok' else 'both_fail'
            counts[key] += 1
            if a.verbose:
                what = 'sfpview reads' if kind == 'ok' else res
                print(f'NO-TF     {f}: tifffile {tf_err}; {what}')
        elif kind == 'refused':
            counts['refused'] += 1
            print(f'REFUSED   {f}: {res}')
        else:
            errs = compare(res, dims, stats, lossy)
            if errs:
                counts['disagree'] += 1
                print(f'DISAGREE  {f}: {"; ".join(errs)}')
            else:
                counts['agree'] += 1
                if a.verbose:
                    print(f'AGREE     {f}{" (lossy tolerance)" if lossy else ""}')
    print(' '.join(f'{k} {v}' for k, v in counts.items()))
    bad = counts['crash'] or counts['disagree'] or counts['refused'] > a.max_refused
    sys.exit(1 if bad else 0)


if __name__ == '__main__':
    main()
