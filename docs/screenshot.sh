#!/usr/bin/env bash
# Refreshes docs/report.png: the Rerun report of `fit logs/run.mcap`, rendered headless by Rerun's
# web viewer in Chromium with software rendering (SwiftShader; no GPU or display needed).
# Needs: the viewer of the crate's version (pip install rerun-sdk==0.36.3) and Chromium
# (apt-get install chromium). Run from the repository's top folder.
set -euo pipefail
out="$(mktemp -d)"
cargo run --release -- fit logs/run.mcap -o "$out/fit" > /dev/null
# The viewer in a process group of its own: `rerun` may be a wrapper (pip's entry point) that
# starts the viewer as its child, and both must end with this script (a viewer left running
# would keep the port, and the next run would show its old report).
setsid rerun --serve-web "$out/fit/report.rrd" --web-viewer-port 9090 > "$out/rerun.log" 2>&1 &
viewer=$!
trap 'kill -- -$viewer 2>/dev/null || true; rm -rf "$out"' EXIT
for _ in $(seq 50); do curl -sf -o /dev/null http://127.0.0.1:9090/ && break; sleep 0.2; done

# The viewer is sometimes not ready within the budget (a "Loading" page, or plots still empty:
# a smaller file than the full render): try again.
for attempt in 1 2 3 4 5; do
  chromium --headless=new --no-sandbox --disable-gpu-sandbox --disable-background-networking \
    --disable-component-update --disable-sync --no-first-run --disable-quic \
    --user-data-dir="$out/chromium" --use-angle=swiftshader --enable-unsafe-swiftshader \
    --window-size=1600,1000 --virtual-time-budget=90000 --screenshot="$out/shot.png" \
    "http://127.0.0.1:9090/?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9876%2Fproxy&renderer=webgl" \
    > /dev/null 2>&1 || true
  if [ "$(stat -c %s "$out/shot.png" 2>/dev/null || echo 0)" -gt 250000 ]; then
    cp "$out/shot.png" docs/report.png
    echo "wrote docs/report.png (attempt $attempt)"
    exit 0
  fi
done
echo "the viewer did not render within five attempts" >&2
exit 1
