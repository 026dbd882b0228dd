#!/usr/bin/env bash
# Re-pin the bytes that tests/suite/pins.rs holds: the default run file
# (JSON and packed), a process-mode run file and the default report, as
# the command line writes them. Run it only for a change meant to move
# them, and say in the commit why they moved.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
bin=$PWD/target/release/elevib
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(
  cd "$work"
  "$bin" simulate -o run.mcap --report report.json --quiet >/dev/null
  "$bin" simulate -o packed.mcap --encoding packed --quiet >/dev/null
  "$bin" simulate -o process.mcap --set stats.mode=process --quiet >/dev/null
)
{
  echo "# sha256 of what tests/suite/pins.rs writes; scripts/update-pins.sh re-pins them"
  for f in run.mcap packed.mcap process.mcap report.json; do
    echo "$f $(sha256sum "$work/$f" | cut -d' ' -f1)"
  done
} > tests/pins.txt
cat tests/pins.txt
