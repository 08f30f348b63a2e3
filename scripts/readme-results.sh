#!/usr/bin/env bash
# Writes the benchmark's table into README.md's results block (between the results:begin and
# results:end markers) from the merged report of the committed results, so the README's table is
# generated, never copied by hand. Run after `fbsafe report results/benchmark --out
# results/benchmark/report` (the grid's report job writes it there too).
#   bash scripts/readme-results.sh [REPORT.md]   (default results/benchmark/report/report.md)
set -euo pipefail
cd "$(dirname "$0")/.."
report="${1:-results/benchmark/report/report.md}"
[ -f "$report" ] || { echo "error: $report: no such report (run the benchmark grid first)" >&2; exit 1; }
# The report's first block: from "Each cell" to the line before the first "## " heading.
table="$(awk '/^## /{exit} seen||/^Each cell/{seen=1; print}' "$report")"
[ -n "$table" ] || { echo "error: $report has no benchmark table" >&2; exit 1; }
tmp="$(mktemp README.md.XXXXXX)"
awk -v table="$table" '
  /<!-- results:begin -->/ { print; print table; skip=1; next }
  /<!-- results:end -->/ { skip=0 }
  !skip { print }
' README.md > "$tmp"
mv "$tmp" README.md
echo "README.md: the results block now holds $report's table"
