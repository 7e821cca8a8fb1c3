#!/usr/bin/env bash
# Import the real MOTIVES-LAB trips (data/motives/*.csv) into the trip bags of bags/,
# one folder per route and direction. Run by `make bags` with the workspace sourced.
# Usage: bags/import_motives.sh [--force] [--out DIR] [TRIP_NUMBER ...]
#   --force   re-import existing bags (default: keep them)
#   --out     root folder for the route folders (default: bags/)
#   numbers   only these trips, e.g. 021 059 (default: all sixteen)
set -euo pipefail
cd "$(dirname "$0")/.."
force=()
out=bags
numbers=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --force) force=(--force); shift ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n 2,8p "$0"; exit 0 ;;
    *) numbers+=("$1"); shift ;;
  esac
done

import_trip() { python tools/ros2run.py phev_core import_trip "$@"; }

declare -A ROUTE=(
  [026]=expressway_ab [027]=expressway_ab [028]=expressway_ab [029]=expressway_ab [064]=expressway_ab
  [030]=expressway_ba [065]=expressway_ba
  [021]=hilly_cd [022]=hilly_cd [023]=hilly_cd [024]=hilly_cd [059]=hilly_cd
  [025]=hilly_dc [099]=hilly_dc [100]=hilly_dc [101]=hilly_dc
)
# These three logs carry only a minutes:seconds fragment of their start time in the
# first line (e.g. "57:55.8"): the date and hour are lost, so their stamps start at 0.
declare -A START=([026]=none [027]=none [028]=none)

[[ ${#numbers[@]} -gt 0 ]] || mapfile -t numbers < <(printf '%s\n' "${!ROUTE[@]}" | sort)
for number in "${numbers[@]}"; do
  if [[ -z "${ROUTE[$number]:-}" ]]; then
    echo "import_motives: error: no MOTIVES trip '$number' (known: $(printf '%s\n' "${!ROUTE[@]}" | sort | tr '\n' ' '))" >&2
    exit 2
  fi
  bag="$out/${ROUTE[$number]}/trip_$number"
  if [[ -e "$bag" && ${#force[@]} -eq 0 ]]; then
    echo "$bag: exists, kept"
    continue
  fi
  import_trip "data/motives/trip_$number.csv" -o "$bag" "${force[@]}" \
    --start-time "${START[$number]:-auto}" \
    --provenance "source=MOTIVES-LAB real-world trip $number (data/motives/trip_$number.csv), MIT license" \
    --provenance "citation=Yuan et al., Patterns 5(4), 2024" \
    --provenance "synthetic=false"
done
