#!/usr/bin/env bash
# Copy each finished probe folder's files here and write the report over them.
set -eu
cd "$(dirname "$0")/../.."
OUT=${OUT:-runs/probes}
for d in "$OUT"/*/; do
  name=$(basename "$d")
  [ -f "$d/summary.json" ] || continue
  mkdir -p "results/probes/$name"
  cp "$d"/summary.json "$d"/probe.md "$d"/probe.csv "$d"/config.json "results/probes/$name/"
done
rm -rf results/probes/report
.venv/bin/geopeg report --results results/probes --out results/probes/report --html > /dev/null
echo "wrote results/probes/report/ (report.md, report.html)"
