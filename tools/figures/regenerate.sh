#!/bin/sh
# Rebuilds every figure committed under docs/figures from the release binary:
#
#   cargo build --release -p sightline && tools/figures/regenerate.sh          # rewrite them
#   tools/figures/regenerate.sh --check                                        # compare only
#
# docs/figures/figure3/        sightline reproduce figure3 --quick (figure3.png, .svg, .json)
# synthetic_error_profile.png  sightline reproduce synthetic (error_profile.png)
# synthetic_tracking_default.png                            (tracking_error.png)
# synthetic_tracking_fast_circle.png  ... --config examples/reproduce/synthetic-fast-circle.toml
# scene_origin.png, scene_quarter.png, scene_origin_80x60_ss4.png   sightline render
#
# Every output is deterministic (seeded, thread-count independent), so on this machine the
# files are byte-identical to the committed ones; --check exits 1 naming any that differ.
# docs/sweeps/ are the outputs of `sightline sweep` with the configs named in their
# manifest.json files (minutes each; not rebuilt here).
set -eu
cd "$(dirname "$0")/../.."
BIN=${SIGHTLINE:-target/release/sightline}
CHECK=0
[ "${1:-}" = "--check" ] && CHECK=1
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
mkdir -p "$TMP/new/figure3"

"$BIN" reproduce figure3 --quick --out "$TMP/figure3" >/dev/null
for f in figure3.png figure3.svg figure3.json; do cp "$TMP/figure3/$f" "$TMP/new/figure3/$f"; done
"$BIN" reproduce synthetic --out "$TMP/synthetic" >/dev/null
cp "$TMP/synthetic/error_profile.png" "$TMP/new/synthetic_error_profile.png"
cp "$TMP/synthetic/tracking_error.png" "$TMP/new/synthetic_tracking_default.png"
"$BIN" reproduce synthetic --config examples/reproduce/synthetic-fast-circle.toml \
    --out "$TMP/fast" >/dev/null || true   # exit 1 is a certificate check, not a failure here
cp "$TMP/fast/tracking_error.png" "$TMP/new/synthetic_tracking_fast_circle.png"
# The loop: radius 40 m around (0, 40), from the origin heading +x, counter-clockwise.
"$BIN" render --pose 0,0,0 --out "$TMP/new/scene_origin.png" >/dev/null
"$BIN" render --pose 40,40,90 --out "$TMP/new/scene_quarter.png" >/dev/null
"$BIN" render --pose 0,0,0 --width 80 --height 60 --supersample 4 \
    --out "$TMP/new/scene_origin_80x60_ss4.png" >/dev/null

status=0
for f in $(cd "$TMP/new" && find . -type f | sort); do
    if [ $CHECK = 1 ]; then
        if ! cmp -s "$TMP/new/$f" "docs/figures/$f"; then
            echo "differs: docs/figures/${f#./}"
            status=1
        fi
    else
        mkdir -p "$(dirname "docs/figures/$f")"
        cp "$TMP/new/$f" "docs/figures/$f"
        echo "wrote docs/figures/${f#./}"
    fi
done
exit $status
