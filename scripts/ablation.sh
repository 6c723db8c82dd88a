#!/usr/bin/env bash
# Descriptor-level ablations without new eigen solves: each configuration
# retrains the vocabulary from the stored summaries (HEATSEEK_… overrides)
# and evaluates both halves of the benchmark.
#
#   scripts/ablation.sh BENCH STORE OUT NAME [HEATSEEK_KEY=VALUE …]
#   e.g. scripts/ablation.sh bench bench/report/store ablation paper HEATSEEK_VOCABULARY__SIGMA_RULE=center_distance
#   then: python3 scripts/ablation_summary.py OUT
set -euo pipefail
bench=$1 store=$2 out=$3 name=$4
shift 4
heatseek=${HEATSEEK:-target/release/heatseek}
for h in 1 2; do
  extra=()
  # The first half retrains on its own shapes; the second is ranked under
  # that vocabulary, which has never seen it.
  [ "$h" = 1 ] && extra=(--retrain)
  env "$@" "$heatseek" eval "$bench" --out "$out/$name-h$h" --data "$store" --half "$h" "${extra[@]}" \
    > "$out/$name-h$h.log" 2>&1 || { echo "failed: $name half $h (see $out/$name-h$h.log)"; exit 1; }
done
