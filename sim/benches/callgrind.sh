#!/usr/bin/env bash
# Instructions per spring-step of the engine and of the step bench's reference kernel, counted
# by callgrind (repeatable whatever else the machine does), on the braced lattices of side 10
# and 32, one thread, integration included. Each kernel is run twice, for S and 2S steps, and
# the difference is divided by S steps times the springs, so building the lattice counts for
# nothing. Then what a step of the standard pipeline costs on a world of no nodes: the cost of
# a step besides the physics, which rollback pays for every tick it re-simulates. The engine's
# figure at 10^3 is the line before the last.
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
