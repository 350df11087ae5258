#!/usr/bin/env bash
# The acceptance numbers of docs/reconstruction.md: scripts/demo.sh on every
# shipped scene with a 512-spp reference (REF_SPP to change it), then one
# table of the results.
# About 4 minutes per scene on 2 cores; results in $ACCEPT_OUT/<scene>/
# (default out/accept). GPT_ARGS passes more flags to the gpt render, e.g.
# GPT_ARGS="--dt replay" ACCEPT_OUT=out/accept-replay; REF_FROM names an
# earlier run's results folder whose references to reuse (REF_FROM=
# out/accept), so that two runs are scored against the same references.
set -euo pipefail
tgpt=${1:-build/tgpt}
scenes=${SCENES:-cornell mirror_glass_pan thin_bars indirect_room}
accept_out=${ACCEPT_OUT:-out/accept}
mkdir -p "$accept_out"
for scene in $scenes; do
  ref_dir=${REF_FROM:+$REF_FROM/$scene}
  SCENE=data/scenes/$scene.json OUT=$accept_out/$scene REF_SPP=${REF_SPP:-512} REF_DIR=$ref_dir \
    bash scripts/demo.sh "$tgpt" \
    > "$accept_out/$scene.log" 2>&1
done
python3 - "$accept_out" $scenes <<'PY'
import json, sys
print("| scene | pt spp at equal time | gpt s | relMSE: pt / G-PT irls / T-GPT irls "
      "| flicker (temporal relMSE): pt / G-PT irls / T-GPT irls | flicker ratio G-PT / T-GPT | relMSE change "
      "| reference floor: relMSE / flicker | floor-corrected ratio | default: relMSE / flicker |")
print("|---|---|---|---|---|---|---|---|---|---|")
for scene in sys.argv[2:]:
    out = f"{sys.argv[1]}/{scene}"
    s = json.load(open(f"{out}/metrics.json"))
    m = s["metrics"]
    spp = json.load(open(f"{out}/render-pt.json"))["spp"]
    gpt_seconds = json.load(open(f"{out}/render-gpt.json"))["render_seconds"]
    rel = " / ".join(f"{m[n]['relMSE']:.4g}" for n in ["pt", "gpt-irls", "tgpt-irls"])
    flk = " / ".join(f"{m[n]['temporal_relMSE']:.4g}" for n in ["pt", "gpt-irls", "tgpt-irls"])
    floor_rel = m["pt"]["relMSE_reference_floor"]
    floor_flk = m["pt"]["temporal_relMSE_reference_floor"]
    # First-order: what each would score against a noiseless reference.
    corrected = (m["gpt-irls"]["temporal_relMSE"] - floor_flk) / (m["tgpt-irls"]["temporal_relMSE"] - floor_flk)
    print(f"| {scene} | {spp} | {gpt_seconds:.2f} | {rel} | {flk} | **{s['flicker_ratio_per_frame_over_temporal']:.2f}×** "
          f"| {100 * s['relMSE_change_temporal_vs_per_frame']:+.0f}% | {floor_rel:.3g} / {floor_flk:.3g} "
          f"| {corrected:.2f}× | {m['default']['relMSE']:.4g} / {m['default']['temporal_relMSE']:.4g} |")
PY
