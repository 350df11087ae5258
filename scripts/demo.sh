#!/usr/bin/env bash
# make demo: the main job on the default input, with the stages that exist.
#
# The renderer (render/) has not landed yet, so the input is a synthetic
# noisy gradient-domain sequence (bench/make_synthetic) with a clean
# reference. The demo reconstructs it with each solver and writes
# out/demo/: the EXRs, one JSON summary and one metrics JSON per solver, and
# a side-by-side MP4.
set -euo pipefail
tgpt=${1:-build/tgpt}
bin=$(dirname "$tgpt")
out=out/demo
rm -rf "$out"
mkdir -p "$out"
echo "demo: writing a synthetic 256x256 sequence of 8 frames to $out/input"
"$bin/bench/make_synthetic" "$out/input" 256 256 8 16
run() {
  local name=$1
  shift
  "$tgpt" reconstruct --in "$out/input/noisy.%04d.exr" --out "$out/$name/rec.%04d.exr" \
    --json "$out/$name.json" "$@"
  python3 - "$out/$name.json" <<'PY'
import json, sys
j = json.load(open(sys.argv[1]))
f = j["windows"][0]["channels"][0]
print(f"demo: {sys.argv[1]}: {len(j['outputs'])} frames in {j['seconds']:.2f} s; frame 0 R: {f['brief_report']}")
PY
}
mkdir -p "$out/dct" "$out/cg" "$out/irls"
run dct --solver dct
run cg --solver cg --weights variance
run irls --solver irls
for name in input/noisy dct/rec cg/rec irls/rec; do
  printf 'demo: metrics of %-12s ' "$name:"
  "$tgpt" metrics --ref "$out/input/ref.%04d.exr" --test "$out/$name.%04d.exr" \
    --json "$out/metrics-$(dirname "$name").json"
done
"$tgpt" video --quiet --side-by-side "$out/input/noisy.%04d.exr,$out/dct/rec.%04d.exr,$out/irls/rec.%04d.exr,$out/input/ref.%04d.exr" \
  --labels "noisy 16 spp,dct,irls,reference" --fps 8 --out "$out/side-by-side.mp4"
echo "demo: wrote $out/side-by-side.mp4 (noisy | dct | irls | reference)"
echo "demo: done; inspect with: $tgpt info $out/irls/rec.0000.exr"
