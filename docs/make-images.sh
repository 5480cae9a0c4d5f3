#!/usr/bin/env bash
# Remake the README's pictures (docs/img/beam_*) from the real beam in ../shared/data:
#   bash docs/make-images.sh        (or `make docs-images`; about 6 minutes on lavapipe)
# Needs a built phasemag (target/release/phasemag, or PHASEMAG=path) and ffmpeg.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${PHASEMAG:-target/release/phasemag}
DATA=${PHASEMAG_DATA:-../shared/data}
BEAM=$DATA/data_showcase.cih
ROI=300,4,200,24
BAND=15,21
ALPHA=20
[ -x "$BIN" ] || cargo build --release
[ -f "$BEAM" ] || { echo "make-images: $BEAM not found (../shared/data beside the project)" >&2; exit 1; }
command -v ffmpeg >/dev/null || { echo "make-images: ffmpeg not found (apt-get install ffmpeg)" >&2; exit 1; }
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir -p docs/img

# The motion-vs-α figure of the study (make demo-real's command).
"$BIN" sweep "$BEAM" -o "$work/sweep" --roi $ROI --axis y --band $BAND --max-iter 30
cp "$work/sweep/p2p_vs_alpha.png" docs/img/beam_p2p_vs_alpha.png

# The modes spectrum (first singular value, averaged density, the mode marked) and mode 1.
"$BIN" modes "$BEAM" -o "$work/modes" --roi $ROI --no-gifs
cp "$work/modes/svd.png" docs/img/beam_modes_svd.png
cp "$work/modes/mode_1.png" docs/img/beam_mode_1.png

# The original beside the magnified recording: the frame where the magnified motion is largest
# (phase tracker on the ROI) once the hammer that strikes the beam has left the picture (frame
# 12 on), the magnified one above the original, the beam's middle columns, ×3.
"$BIN" convert "$BEAM" -o "$work/original"
"$BIN" magnify "$BEAM" -o "$work/magnified" --alpha $ALPHA --band $BAND --magnification lagrangian
"$BIN" track "$work/magnified" --method phase --roi $ROI -o "$work/track.csv"
peak=$(awk -F, 'NR > 13 { d = $4 < 0 ? -$4 : $4; if (d > best) { best = d; f = $1 } } END { print f }' "$work/track.csv")
orig=$(ls "$work/original" | grep -E '\.png$' | sort | sed -n "$((peak + 1))p")
mag=$(printf 'frame_%06d.png' "$peak")
ffmpeg -loglevel error -y -i "$work/magnified/$mag" -i "$work/original/$orig" -filter_complex \
  "[0]crop=260:40:270:0,format=gray[a];[1]crop=260:40:270:0,format=gray[b];[a][b]vstack=inputs=2,scale=iw*3:ih*3:flags=neighbor" \
  docs/img/beam_magnified_original.png
# A spatiotemporal slice: the column x = 400 (inside the ROI) of every frame side by side, time
# to the right (75 frames, 0.5 s), magnified above the original, ×8 in time and ×4 in y.
ffmpeg -loglevel error -y -framerate 15 -i "$work/magnified/frame_%06d.png" \
  -framerate 15 -pattern_type glob -i "$work/original/*.png" -filter_complex \
  "[0]crop=1:40:400:0,format=gray,tile=75x1[a];[1]crop=1:40:400:0,format=gray,tile=75x1[b];[a][b]vstack=inputs=2,scale=iw*8:ih*4:flags=neighbor" \
  -frames:v 1 docs/img/beam_slice.png
echo "make-images: wrote docs/img/beam_p2p_vs_alpha.png, beam_modes_svd.png, beam_mode_1.png, beam_magnified_original.png (frame $peak) and beam_slice.png (α $ALPHA, Lagrangian)"
