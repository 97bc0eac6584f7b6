#!/usr/bin/env bash
# User-space instructions per player-tick of springlock-server, beside the plain relay and
# the floor of server/benches/relay_cpu.rs, counted by callgrind (repeatable whatever else
# the machine does). Each relay, on one worker thread, serves springlock-load in another
# process (MATCHES matches x 4 players at 30 Hz) twice: for SECONDS and for twice as long.
# The difference in the relay's instructions, all its threads, over the difference in frames
# the players received (one frame is one player-tick) leaves start-up, joining and leaving
# out. The last line is springlock-server's.
#
#   server/benches/callgrind.sh [MATCHES] [SECONDS]     (default 20 matches, 6 s)
set -euo pipefail
cd "$(dirname "$0")/../.."
matches=${1:-20}
seconds=${2:-6}
for tool in valgrind callgrind_control; do
  command -v "$tool" >/dev/null || { echo "needs $tool (apt install valgrind)" >&2; exit 1; }
done
cargo build --release -q -p springlock-server --bin springlock-server --bin springlock-load
bench=$(cargo bench -p springlock-server --bench relay_cpu --no-run 2>&1 \
  | sed -n 's/.*Executable .*(\(.*\)).*/\1/p' | tail -1)
[ -x "$bench" ] || { echo "no relay_cpu bench binary" >&2; exit 1; }
secret=callgrind-bench-secret-0123456789abcdef
work=$(mktemp -d)
trap 'kill -9 $(jobs -p) 2>/dev/null; rm -rf "$work"' EXIT

# The command line of relay NAME listening on ADDR.
relay() {
  case $1 in
    springlock) echo target/release/springlock-server --bind "$2" --threads 1 \
      --stats-every 0 --tick-rate 30 --start-players 4 --max-players 4 \
      --max-connections 100000 --input-delay 3 --handshakes-per-address 0 ;;
    plain) echo "$bench" --plain-relay "$2" ;;
    floor) echo "$bench" --floor-relay "$2" ;;
  esac
}

# `run NAME SECONDS`: the relay's instructions and the frames received, as "I F".
run() {
  local name=$1 secs=$2 port=$((20000 + RANDOM % 20000)) pid frames
  # shellcheck disable=SC2046
  SPRINGLOCK_SECRET=$secret valgrind --tool=callgrind --callgrind-out-file="$work/$name.out" \
    $(relay "$name" "127.0.0.1:$port") >/dev/null 2>&1 &
  pid=$!
  for _ in $(seq 600); do
    (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null && break
    sleep 0.1
  done
  frames=$(target/release/springlock-load --server "127.0.0.1:$port" --secret "$secret" \
    --players 4 --rate 30 --matches "$matches" --seconds "$secs" --json \
    | sed -n 's/^json: .*"frames":\([0-9]*\).*/\1/p')
  callgrind_control --dump "$pid" >/dev/null 2>&1
  kill -9 "$pid"
  wait "$pid" 2>/dev/null || true
  echo "$(sed -n 's/^\(summary\|totals\): *//p' "$work/$name.out".* | head -1) $frames"
  rm -f "$work/$name.out"*
}

for name in floor plain springlock; do
  read -r i1 f1 <<<"$(run "$name" "$seconds")"
  read -r i2 f2 <<<"$(run "$name" $((2 * seconds)))"
  per=$(((i2 - i1) / (f2 - f1)))
  if [ "$name" = springlock ]; then
    echo "springlock-server, $matches x 4 at 30 Hz, one worker ($((f2 - f1)) player-ticks)"
    echo "instructions per player-tick: $per"
  else
    echo "$name relay, $matches x 4 at 30 Hz: $per instructions per player-tick"
  fi
done
