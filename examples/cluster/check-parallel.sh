#!/usr/bin/env bash
# The GNU parallel recipe checked end to end (run by .ci/run): the small sweep once unsharded
# and once as 4 shards through parallel.sh; the merged cells.csv must equal the unsharded one
# byte for byte.
#
#   SIGHTLINE=target/release/sightline examples/cluster/check-parallel.sh
set -euo pipefail
here=$(dirname "$(realpath "$0")")
bin=${SIGHTLINE:-sightline}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
"$bin" sweep --config "$here/small.toml" --out "$tmp/one" > /dev/null
"$here/parallel.sh" "$here/small.toml" "$tmp/par" 4 2 > /dev/null
if cmp "$tmp/one/cells.csv" "$tmp/par/merged/cells.csv"; then
    echo "GNU parallel: 4 shards merged into the cells.csv of one run, byte for byte ($(wc -l < "$tmp/one/cells.csv") lines)"
else
    echo "GNU parallel: the merged cells.csv differs from the unsharded run" >&2
    diff "$tmp/one/cells.csv" "$tmp/par/merged/cells.csv" >&2 || true
    exit 1
fi
