#!/usr/bin/env bash
# The acceptance numbers of docs/reconstruction.md: scripts/demo.sh on every
# shipped scene with a 512-spp reference (REF_SPP to change it), then one
# table of the results.
# About 4 minutes per scene on 2 cores; results in $ACCEPT_OUT/<scene>/
# (default out/accept). GPT_ARGS passes more flags to the gpt render, e.g.
# GPT_ARGS="--dt replay" ACCEPT_OUT=out/accept-replay.
set -euo pipefail
tgpt=${1:-build/tgpt}
scenes=${SCENES:-cornell mirror_glass_pan thin_bars indirect_room}
accept_out=${ACCEPT_OUT:-out/accept}
mkdir -p "$accept_out"
for scene in $scenes; do
  # REF_FROM_ROOT: an earlier acceptance folder whose references to reuse.
  ref_from=${REF_FROM_ROOT:+$REF_FROM_ROOT/$scene/ref}
  SCENE=data/scenes/$scene.json OUT=$accept_out/$scene REF_SPP=${REF_SPP:-512} REF_FROM=$ref_from \
    bash scripts/demo.sh "$tgpt" \
    > "$accept_out/$scene.log" 2>&1
done
python3 - "$accept_out" $scenes <<'PY'
import json, sys
print("| scene | pt spp at equal time | relMSE: pt / G-PT irls / T-GPT irls "
      "| flicker (temporal relMSE): pt / G-PT irls / T-GPT irls | flicker ratio G-PT / T-GPT | relMSE change |")
print("|---|---|---|---|---|---|")
for scene in sys.argv[2:]:
    out = f"{sys.argv[1]}/{scene}"
    s = json.load(open(f"{out}/metrics.json"))
    m = s["metrics"]
    spp = json.load(open(f"{out}/render-pt.json"))["spp"]
    rel = " / ".join(f"{m[n]['relMSE']:.4g}" for n in ["pt", "gpt-irls", "tgpt-irls"])
    flk = " / ".join(f"{m[n]['temporal_relMSE']:.4g}" for n in ["pt", "gpt-irls", "tgpt-irls"])
    print(f"| {scene} | {spp} | {rel} | {flk} | **{s['flicker_ratio_per_frame_over_temporal']:.2f}×** "
          f"| {100 * s['relMSE_change_temporal_vs_per_frame']:+.0f}% |")
PY
