#!/bin/bash
# How README's "Keeping up with the core" was measured: opens STACK in the window under Xvfb
# with a 768² view (the bench's camera: yaw 20°, pitch −55°, zoom 1) in a 1118×818 window
# (the picture at its own pixels), waits until it is exact, then turns it TURNS times by a
# 25-pixel xdotool drag (one edit of 10°, the bench's turn), 2 s apart, and writes a
# screenshot of the status bar after each ("exact after … ms", "frames ≤ … ms"). It prints
# the CPU time each of the window's threads spent over the turns (Mesa's llvmpipe threads
# are the software GL painting the frames).
# Usage: docs/guimeasure.sh STACK.tif [SFPVIEW] [OUT_DIR] [TURNS]
set -eu
stack=$1
sfpview=${2:-target/release/sfpview}
out=${3:-/tmp}
turns=${4:-5}
export DISPLAY=${DISPLAY_FOR_MEASURE:-:78}
pgrep -f "Xvfb $DISPLAY" >/dev/null || { Xvfb "$DISPLAY" -screen 0 1400x1100x24 >/dev/null 2>&1 & sleep 1; }
scene=$(mktemp --suffix=.json)
echo '{"camera": {"width": 768, "height": 768, "yaw": 20, "pitch": -55, "zoom": 1}}' > "$scene"
"$sfpview" "$stack" --scene "$scene" >/dev/null 2>&1 &
pid=$!
win=
for _ in $(seq 60); do
    win=$(xdotool search --name sfpview 2>/dev/null | head -1) && [ -n "$win" ] && break
    sleep 0.5
done
xdotool windowsize "$win" 1118 818
xdotool windowmove "$win" 0 0
sleep 8
# CPU ticks (1/100 s) of each thread name of the window's process.
ticks() {
    for t in /proc/$pid/task/*; do
        echo "$(cat "$t/comm") $(cut -d')' -f2 "$t/stat" | awk '{print $12 + $13}')"
    done | awk '{c[$1] += $2} END {for (k in c) print k, c[k]}' | sort
}
ticks > "$out/ticks_before"
for k in $(seq "$turns"); do
    xdotool mousemove 500 400 mousedown 1 sleep 0.05 mousemove_relative -- 25 0 sleep 0.05 mouseup 1
    sleep 2
    xwd -id "$win" | convert xwd:- -gravity south -crop 1118x22+0+0 +repage "$out/window_turn_$k.png"
done
ticks > "$out/ticks_after"
echo "CPU ms per turn, by thread:"
join "$out/ticks_before" "$out/ticks_after" |
    awk -v n="$turns" '$3 > $2 {printf "  %-16s %6.0f\n", $1, 10 * ($3 - $2) / n}'
kill $pid
rm -f "$scene"
echo "status bars: $out/window_turn_1.png … $out/window_turn_$turns.png"
