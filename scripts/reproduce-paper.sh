#!/usr/bin/env bash
# Regenerates docs/paper/: the paper's studies (the paper's Figs. 11–14 and Table 1) as one campaign,
# its summary (findings next to the paper's) and plots.
set -euo pipefail
cd "$(dirname "$0")/.."
out=target/paper-studies
rm -rf "$out" # a fresh archive: no run resumed from an earlier build
cargo run --release --quiet -- campaign samples/paper-studies.json -o "$out" --quiet
mkdir -p docs/paper
cp "$out/summary.md" "$out/compare-mean.svg" "$out/compare-sd.svg" docs/paper/
# Fig. 11 in detail: mean ± SD band with the 10 000-sample Monte Carlo overlaid,
# the rail profile and the shoe laws
cargo run --release --quiet -- analyse "$out/base.mcap" -o target/paper-base.analysis.mcap \
    --force --quiet --plot docs/paper/fig11 > /dev/null
cargo run --release --quiet -- analyse "$out/process.mcap" -o target/paper-process.analysis.mcap \
    --force --quiet --plot docs/paper/process > /dev/null
echo "docs/paper/ regenerated"
