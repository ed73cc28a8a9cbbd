#!/usr/bin/env bash
# Several long sweeps, one after another, within one session's time (docs/sweeps.md, "A queue of sweeps").
#
#     bash scripts/sweep_queue.sh SECONDS KEEP_ROOT CONFIG [CONFIG ...]
#     bash scripts/sweep_queue.sh 8000 ../main/docs/evidence leaderboard/sweeps/v2.yaml leaderboard/sweeps/v2-remedies.yaml
#
# Each config gets its share from scripts/sweep_session.sh (KEEP: KEEP_ROOT/<config name>-sweep) with the seconds
# left; the next config starts only once the one before has finished every unit (its sweep exited 0), so a
# session that finishes v2 goes straight on to the next sweep instead of idling. A config that stops for any
# other reason (the time limit, a failed unit) ends the queue there: the next session starts it again. Commit
# the KEEP folders afterwards. SWEEP_SESSION names another session script (the tests use a stand-in).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 3 ]; then
  echo "usage: bash scripts/sweep_queue.sh SECONDS KEEP_ROOT CONFIG [CONFIG ...]" >&2
  exit 2
fi
limit=$1
root=$2
shift 2
case $limit in '' | *[!0-9]*)
  echo "SECONDS must be a whole number of seconds, not '$limit'" >&2
  exit 2 ;;
esac
for config in "$@"; do
  [ -f "$config" ] || { echo "no sweep config '$config'" >&2; exit 2; }
done
session=${SWEEP_SESSION:-scripts/sweep_session.sh}
end=$((SECONDS + limit))
for config in "$@"; do
  left=$((end - SECONDS))
  if [ "$left" -lt 300 ]; then
    echo "queue: under 5 minutes left, $config not started"
    break
  fi
  name=$(basename "$config" .yaml)
  log=$(mktemp)
  echo "queue: $config, up to $left s"
  bash "$session" "$config" "$left" "$root/$name-sweep" | tee "$log"
  status=$(sed -n 's/.*(sweep exit status \([0-9]*\);.*/\1/p' "$log" | tail -n 1)
  rm -f "$log"
  if [ "$status" != "0" ]; then
    echo "queue: $config did not finish (sweep exit status ${status:-unknown}); the queue stops here"
    break
  fi
  echo "queue: $config is whole"
done
