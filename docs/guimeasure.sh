#!/bin/bash
# How README's "Keeping up with the core" was measured: opens STACK in the window under Xvfb
# with a 768² view (the bench's camera: yaw 20°, pitch −55°, zoom 1), waits until it is
# exact, turns it by a 12-pixel xdotool drag, and writes screenshots whose status bar says
# "exact after … ms" and "frames ≤ … ms".   Usage: docs/guimeasure.sh STACK.tif [SFPVIEW] [OUT_DIR]
set -eu
stack=$1
sfpview=${2:-target/release/sfpview}
out=${3:-/tmp}
export DISPLAY=${DISPLAY_FOR_MEASURE:-:78}
pgrep -f "Xvfb $DISPLAY" >/dev/null || { Xvfb "$DISPLAY" -screen 0 1400x1100x24 >/dev/null 2>&1 & sleep 1; }
scene=$(mktemp --suffix=.json)
echo '{"camera": {"width": 768, "height": 768, "yaw": 20, "pitch": -55, "zoom": 1}}' > "$scene"
"$sfpview" "$stack" --scene "$scene" >/dev/null 2>&1 &
pid=$!
sleep 2
win=$(xdotool search --name sfpview | head -1)
# Tall enough that the 768² picture is shown at its own pixels (the status bar: view 768 × 768).
xdotool windowsize "$win" 1280 840
sleep 6
eval "$(xdotool getwindowgeometry --shell "$win")"
# The root window, cropped to the window (an `xwd -id` of the GL window reads black here).
shot() { xwd -root -silent | convert xwd:- -crop "${WIDTH}x${HEIGHT}+${X}+${Y}" +repage "$1"; }
shot "$out/window_open.png"
cx=$((X + 750)); cy=$((Y + 400))
xdotool mousemove $cx $cy mousedown 1 sleep 0.05 mousemove $((cx + 6)) $cy sleep 0.05 \
    mousemove $((cx + 12)) $cy sleep 0.05 mouseup 1
sleep 6
shot "$out/window_turned.png"
kill $pid
rm -f "$scene"
echo "status bars: $out/window_open.png, $out/window_turned.png (bottom row)"
