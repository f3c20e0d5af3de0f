#!/bin/sh
# Seed each target's corpus (fuzz/corpus/TARGET/) from the shipped examples. Needs a release
# `sightline` on PATH or in ../target/release for the controller files.
set -eu
cd "$(dirname "$0")"
ex=../examples
bin=${SIGHTLINE:-../target/release/sightline}
c=corpus
mkdir -p $c/controller_json $c/training_npz $c/synth_toml $c/synthetic_toml $c/dashboard_toml \
    $c/sweep_toml $c/design_system_toml $c/design_train_npz $c/design_reference_csv \
    $c/recording $c/serve_line
cp $ex/*.toml $c/synth_toml/
cp $ex/design/SYSTEM.toml $c/synth_toml/design-SYSTEM.toml
cp $ex/reproduce/*.toml $c/synthetic_toml/
cp $ex/design/synthetic.toml $c/synthetic_toml/design-synthetic.toml
cp $ex/dashboard/*.toml $c/dashboard_toml/
printf '' > $c/dashboard_toml/empty.toml
# Sweep files name their base relative to themselves; the target writes the file into its
# scratch directory, so the base is given by an absolute path here.
for f in $ex/sweeps/*.toml; do
    sed "s|^base = \"\(.*\)\"|base = \"$(cd $ex/sweeps && pwd)/\1\"|" "$f" > $c/sweep_toml/$(basename "$f")
done
cp $ex/design/SYSTEM.toml $c/design_system_toml/
cp $ex/design/TRAIN.npz $c/design_train_npz/
cp $ex/design/SAMPLES.npz $c/design_train_npz/
cp $ex/design/TRAIN.npz $c/training_npz/
# First byte: the column count - 1 (REF.csv of the example has 2 columns).
{ printf '\001'; cat $ex/design/REF.csv; } > $c/design_reference_csv/REF.csv
printf '{"y": [0.1, 0.2]}\n{"state": true}\n{"reset": true}\n{"restore": {"k": 3, "xi": [0.5, -1.0]}}\n{"y": [1e308, -1e308]}\n' \
    > $c/serve_line/session.jsonl
if [ -x "$bin" ]; then
    tmp=$(mktemp -d)
    "$bin" synth $ex/double-integrator-h2.toml --save "$tmp/fir.json" >/dev/null
    "$bin" reduce "$tmp/fir.json" --order 4 --out "$tmp/ss.json" >/dev/null
    cp "$tmp"/*.json $c/controller_json/
    # A recording of one frame rendered by the project (32 x 24).
    printf 'x,y,yaw\n0,0,0\n' > "$tmp/traj.csv"
    "$bin" render --trajectory "$tmp/traj.csv" --width 32 --height 24 --out "$tmp/rec" >/dev/null
    { cat "$tmp/rec/intrinsics.json"; printf '\n----\n'; cat "$tmp/rec/poses.csv";
      printf '\n----\n'; cat "$tmp/rec/frame_00000.png"; } > $c/recording/rendered
    rm -rf "$tmp"
fi
ls $c | while read t; do echo "$t: $(ls $c/$t | wc -l) seeds"; done
