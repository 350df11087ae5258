#!/usr/bin/env bash
# make demo: the main job on the default scene (data/scenes/cornell.json).
#
# 1. Render 12 frames in gpt mode at 4 spp, a pt render at equal time, and a
#    128-spp pt reference.
# 2. Reconstruct the gpt frames per frame (irls), with temporal terms
#    (irls --temporal, windows of 10 frames every 5), and with the default
#    configuration (no solver flags: irls --temporal --features).
# 3. Score everything against the reference (tgpt metrics) and write a
#    side-by-side video: PT | G-PT per frame | T-GPT | tgpt default | reference.
# Everything lands in out/demo/.
set -euo pipefail
tgpt=${1:-build/tgpt}
scene=${SCENE:-data/scenes/cornell.json}
frames=${FRAMES:-0-11}
gpt_spp=${GPT_SPP:-4}
ref_spp=${REF_SPP:-128}
# GPT_ARGS: more render flags for the gpt frames, e.g. "--dt replay".
read -r -a gpt_args <<< "${GPT_ARGS:-}"
out=${OUT:-out/demo}
# REF_DIR: the out/<run>/ folder of an earlier run of the same scene and
# frames whose ref/ (and render-ref.json) to reuse instead of rendering the
# reference again; checked before anything is removed or rendered.
ref_dir=
if [[ -n "${REF_DIR:-}" ]]; then
  ref_dir=$(realpath -e "$REF_DIR" 2> /dev/null) || { echo "demo: REF_DIR $REF_DIR: no such folder" >&2; exit 1; }
  if ! compgen -G "$ref_dir/ref/f.*.exr" > /dev/null; then
    echo "demo: REF_DIR $REF_DIR: no ref/f.*.exr frames" >&2
    exit 1
  fi
  case "$ref_dir/" in
    "$(realpath -m "$out")"/*)
      echo "demo: REF_DIR $REF_DIR is inside OUT $out, which this run clears" >&2
      exit 1
      ;;
  esac
fi
rm -rf "$out"
mkdir -p "$out"
seconds() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['render_seconds'])" "$1"; }

echo "demo: rendering $scene frames $frames in gpt mode at $gpt_spp spp"
mkdir -p "$out/gpt"
"$tgpt" render "$scene" --frames "$frames" --mode gpt --spp "$gpt_spp" --seed 1 --out "$out/gpt/f.%04d.exr" \
  ${gpt_args[@]+"${gpt_args[@]}"} --json "$out/render-gpt.json"
# Equal time: time pt at 5x the gpt spp on the first two frames (the fixed
# per-frame costs make a small-spp probe misleading), then scale the spp so
# the pt render costs what the gpt render cost on those frames.
mkdir -p "$out/pt-probe" "$out/pt"
probe_frames=$(python3 -c "import json,sys; f=[x['frame'] for x in json.load(open(sys.argv[1]))['frames']][:2]; print(','.join(map(str,f)))" "$out/render-gpt.json")
probe_spp=$((5 * gpt_spp))
"$tgpt" render "$scene" --frames "$probe_frames" --spp "$probe_spp" --seed 2 --out "$out/pt-probe/f.%04d.exr" \
  --json "$out/render-pt-probe.json" --quiet
pt_spp=$(python3 - "$out/render-gpt.json" "$out/render-pt-probe.json" "$probe_spp" <<'PY'
import json, sys
gpt = sum(f["seconds"] for f in json.load(open(sys.argv[1]))["frames"][:2])
probe = json.load(open(sys.argv[2]))["render_seconds"]
print(max(1, round(int(sys.argv[3]) * gpt / probe)))
PY
)
rm -rf "$out/pt-probe"
echo "demo: pt at equal time: $pt_spp spp"
"$tgpt" render "$scene" --frames "$frames" --spp "$pt_spp" --seed 3 --out "$out/pt/f.%04d.exr" --json "$out/render-pt.json"
if [[ -n "$ref_dir" ]]; then
  echo "demo: reference: $ref_dir/ref"
  ln -s "$ref_dir/ref" "$out/ref"
  if [[ -e "$ref_dir/render-ref.json" ]]; then
    ln -s "$ref_dir/render-ref.json" "$out/render-ref.json"
  fi
else
  echo "demo: reference: pt at $ref_spp spp"
  mkdir -p "$out/ref"
  "$tgpt" render "$scene" --frames "$frames" --spp "$ref_spp" --seed 4 --out "$out/ref/f.%04d.exr" --json "$out/render-ref.json"
fi

echo "demo: reconstructing per frame (irls) and with temporal terms (irls --temporal)"
mkdir -p "$out/gpt-irls" "$out/tgpt-irls"
"$tgpt" reconstruct --in "$out/gpt/f.%04d.exr" --out "$out/gpt-irls/f.%04d.exr" --solver irls --json "$out/reconstruct-gpt-irls.json"
"$tgpt" reconstruct --in "$out/gpt/f.%04d.exr" --out "$out/tgpt-irls/f.%04d.exr" --solver irls --temporal \
  --json "$out/reconstruct-tgpt-irls.json"
echo "demo: reconstructing with the default configuration (no solver flags)"
mkdir -p "$out/default"
"$tgpt" reconstruct --in "$out/gpt/f.%04d.exr" --out "$out/default/f.%04d.exr" --json "$out/reconstruct-default.json"

for name in pt gpt-irls tgpt-irls default; do
  printf 'demo: %-10s ' "$name"
  "$tgpt" metrics --ref "$out/ref/f.%04d.exr" --test "$out/$name/f.%04d.exr" --json "$out/metrics-$name.json" --quiet
done
python3 - "$out" <<'PY'
import json, sys
out = sys.argv[1]
m = {n: json.load(open(f"{out}/metrics-{n}.json"))["mean"] for n in ["pt", "gpt-irls", "tgpt-irls", "default"]}
summary = {
    "metrics": m,
    "flicker_ratio_per_frame_over_temporal": m["gpt-irls"]["temporal_relMSE"] / m["tgpt-irls"]["temporal_relMSE"],
    "relMSE_change_temporal_vs_per_frame": m["tgpt-irls"]["relMSE"] / m["gpt-irls"]["relMSE"] - 1,
    "relMSE_ratio_temporal_over_default": m["tgpt-irls"]["relMSE"] / m["default"]["relMSE"],
}
json.dump(summary, open(f"{out}/metrics.json", "w"), indent=2)
print(f"demo: flicker (temporal relMSE) is {summary['flicker_ratio_per_frame_over_temporal']:.2f}x lower with temporal terms; "
      f"relMSE changes by {100 * summary['relMSE_change_temporal_vs_per_frame']:+.1f}%; "
      f"the default (--features) has {summary['relMSE_ratio_temporal_over_default']:.2f}x lower relMSE than T-GPT")
PY
"$tgpt" video --side-by-side "$out/pt/f.%04d.exr,$out/gpt-irls/f.%04d.exr,$out/tgpt-irls/f.%04d.exr,$out/default/f.%04d.exr,$out/ref/f.%04d.exr" \
  --labels "PT (equal render time),G-PT per frame,T-GPT,tgpt default,reference" --fps 12 --out "$out/side-by-side.mp4" --quiet
echo "demo: done: $out/side-by-side.mp4 and $out/metrics.json"
