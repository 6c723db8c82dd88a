#!/usr/bin/env bash
# Rebuilds a held-out benchmark of docs/retrieval/heldout from the public
# repositories its list names (the data never enters this repository).
#
#   scripts/heldout.sh LIST GIT_DIR OUT
#   e.g. scripts/heldout.sh docs/retrieval/heldout/b1.tsv \
#          /path/to/Hyperspectral-Inverse-Skinning/.git b1
#
# LIST: class, repository, commit, path (tab-separated), in the order of the
# frames; GIT_DIR: a clone of that repository holding the commit. Writes
# OUT/poses/CLASS/CLASS-NN.EXT (NN in list order, so that frame 00, the
# first listed, is the class's null shape) and the benchmark OUT/bench
# (`heatseek eval --make-benchmark OUT/poses --seed 1`, strengths 1, 3, 5).
set -euo pipefail
list=$1 git_dir=$2 out=$3
heatseek=${HEATSEEK:-target/release/heatseek}
rm -rf "$out/poses"
prev="" i=0
while IFS=$'\t' read -r class _repo commit path; do
  [ "$class" = "$prev" ] || i=0
  prev=$class
  mkdir -p "$out/poses/$class"
  git --git-dir "$git_dir" show "$commit:$path" > "$out/poses/$class/$class-$(printf %02d "$i").${path##*.}"
  i=$((i + 1))
done < "$list"
"$heatseek" eval --make-benchmark "$out/poses" --out "$out/bench" --seed 1
