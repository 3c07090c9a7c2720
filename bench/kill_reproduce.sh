#!/usr/bin/env bash
# Kill `make reproduce` with SIGKILL mid-way, start it again, and check that only the missing runs ran and
# that every table equals an uninterrupted run's. Run from the repository root: bash bench/kill_reproduce.sh
# (PROFILE=smoke by default; it removes runs/PROFILE and data/PROFILE first). About 4 minutes in smoke.
set -u
PROFILE=${PROFILE:-smoke}
KILL_AFTER=${KILL_AFTER:-12}  # finished runs before the kill
runs=runs/$PROFILE data=data/$PROFILE saved=$(mktemp -d)
rm -rf "$runs" "$data"
setsid make reproduce PROFILE="$PROFILE" > "$saved/first.log" 2>&1 &
pid=$!
while [ "$(ls "$runs"/*/result.json 2>/dev/null | wc -l)" -lt "$KILL_AFTER" ]; do sleep 0.5; done
kill -KILL -- -"$pid"; wait "$pid" 2>/dev/null
before=$(ls "$runs"/*/result.json | wc -l)
unfinished=$(for d in "$runs"/*/; do [ -f "$d/result.json" ] || echo "$d"; done | wc -l)
stat -c '%n %Y' "$runs"/*/result.json | sort > "$saved/before.txt"
t0=$(date +%s); make reproduce PROFILE="$PROFILE" > "$saved/second.log" 2>&1; rc=$?; t1=$(date +%s)
after=$(ls "$runs"/*/result.json | wc -l)
stat -c '%n %Y' "$runs"/*/result.json | sort > "$saved/after.txt"
kept=$(comm -12 "$saved/before.txt" "$saved/after.txt" | wc -l)
echo "killed with $before runs finished and $unfinished started; restarted: rc=$rc, $((t1 - t0)) s, $after runs;" \
	"finished runs left untouched: $kept of $before"
mv "$data" "$saved/resumed" && rm -rf "$runs"
make reproduce PROFILE="$PROFILE" > "$saved/whole.log" 2>&1
same=0 total=0
for f in "$saved"/resumed/*.csv; do
	total=$((total + 1)); cmp -s "$f" "$data/$(basename "$f")" && same=$((same + 1)) || echo "differs: $(basename "$f")"
done
echo "tables equal to an uninterrupted run's: $same of $total"
