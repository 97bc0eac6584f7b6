#!/usr/bin/env bash
# Instructions per spring-step of the engine and of the step bench's reference kernel, counted
# by callgrind (repeatable whatever else the machine does), on the braced lattices of side 10
# and 32, one thread, integration included. Each kernel is run twice, for S and 2S steps, and
# the difference is divided by S steps times the springs, so building the lattice counts for
# nothing. Then what a step of the standard pipeline costs on a world of no nodes: the cost of
# a step besides the physics, which rollback pays for every tick it re-simulates. Last, the
# step by stage (each effect of the pipeline, counted inside one step alone) for the lattices,
# the empty world and the demo arena (144 nodes, collisions and destruction, the four bots
# pushing), where the arena's line is the instructions of its step.
#
#   sim/benches/callgrind.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
command -v valgrind >/dev/null || { echo "needs valgrind (apt install valgrind)" >&2; exit 1; }
bin=$(cargo bench -p springlock-sim --bench step --no-run 2>&1 \
  | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
[ -x "$bin" ] || { echo "no step bench binary" >&2; exit 1; }

# Instructions of one run: `collected KERNEL N STEPS`.
collected() {
  valgrind --tool=callgrind --callgrind-out-file=/dev/null "$bin" --count "$@" 2>&1 \
    | sed -n 's/.*Collected : \([0-9]*\).*/\1/p'
}

per_spring_step() {
  local kernel=$1 n=$2 steps=$3 springs once twice
  springs=$("$bin" --count "$kernel" "$n" 0 | sed -n 's/^springs //p')
  once=$(collected "$kernel" "$n" "$steps")
  twice=$(collected "$kernel" "$n" $((2 * steps)))
  echo $(((twice - once) / (steps * springs)))
}

arena=$(cargo bench -p client-demo --bench catch_up --no-run 2>&1 \
  | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
[ -x "$arena" ] || { echo "no catch_up bench binary" >&2; exit 1; }

# Instructions a step, in all and by effect, counted inside `counted_step` alone:
# `stages TITLE STEPS COMMAND...`.
stages() {
  local title=$1 steps=$2 out
  shift 2
  out=$(mktemp)
  valgrind --tool=callgrind --toggle-collect='*counted_step*' --callgrind-out-file="$out" \
    "$@" >/dev/null 2>&1
  callgrind_annotate --inclusive=yes "$out" | awk -v title="$title" -v steps="$steps" '
    function count(field) { gsub(",", "", field); return field / steps }
    /PROGRAM TOTALS/ { total = count($1) }
    / as springlock_sim::step::Effect<.*>::apply \[/ {
      name = $0
      sub(/.*\?\?\?:</, "", name); sub(/ as .*/, "", name)
      sub(/<.*/, "", name); sub(/.*::/, "", name)
      names[++n] = name; costs[n] = count($1); effects += costs[n]
    }
    END {
      printf "%s: %d instructions a step\n", title, total
      for (i = 1; i <= n; i++)
        printf "  %-16s %9d  %5.1f %%\n", names[i], costs[i], 100 * costs[i] / total
      printf "  %-16s %9d  %5.1f %%\n", "(rest of step)", total - effects, 100 * (total - effects) / total
    }'
  rm -f "$out"
}

for n in 32 10; do
  steps=$([ "$n" = 10 ] && echo 20 || echo 2)
  reference=$(per_spring_step reference "$n" "$steps")
  engine=$(per_spring_step engine "$n" "$steps")
  echo "reference, $n^3: $reference instructions per spring-step"
  echo "engine, $n^3: $engine instructions per spring-step"
done
once=$(collected empty 0 100)
twice=$(collected empty 0 200)
echo "empty world: $(((twice - once) / 100)) instructions per step"
stages "stages, engine 10^3" 20 "$bin" --count engine 10 20
stages "stages, engine 32^3" 2 "$bin" --count engine 32 2
stages "stages, empty world" 100 "$bin" --count empty 0 100
stages "demo arena" 600 "$arena" --count 600
