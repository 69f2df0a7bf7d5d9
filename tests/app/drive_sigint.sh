#!/usr/bin/env bash
# SIGINT and SIGTERM during `ngarig drive --sim sweep`: the motor is stopped (quick stop, then
# disable voltage), the error says what the drive confirmed ("motor stopped: ..."), and the exit
# status is 1 (job failed, docs/cli.md) — never a crash or a hang.
# Usage: drive_sigint.sh <ngarig>
set -um  # job control: a background job then keeps the default SIGINT disposition
ngarig=$1
out=$(mktemp) err=$(mktemp)
trap 'rm -f "$out" "$err"' EXIT
for sig in INT TERM; do
  "$ngarig" drive --sim sweep --steps 4 >"$out" 2>"$err" &
  pid=$!
  # Wait until homing is done (the log on stderr is unbuffered; stdout is not, when it is a file).
  for _ in $(seq 100); do grep -q 'homed' "$err" && break; sleep 0.1; done
  grep -q 'homed' "$err" || { echo "the sweep never started:"; cat "$out" "$err"; kill -9 $pid; exit 1; }
  sleep 0.5
  kill -$sig $pid
  for _ in $(seq 50); do kill -0 $pid 2>/dev/null || break; sleep 0.1; done
  if kill -0 $pid 2>/dev/null; then echo "ngarig still running 5 s after SIG$sig"; kill -9 $pid; exit 1; fi
  wait $pid; rc=$?
  [ "$rc" = 1 ] || { echo "SIG$sig: exit status $rc, expected 1"; cat "$err"; exit 1; }
  grep -q 'stopping the motor' "$err" || { echo "SIG$sig: the motor was not stopped:"; cat "$err"; exit 1; }
  want="interrupted by SIG$sig"
  grep -q "$want" "$err" || { echo "SIG$sig: the error does not say '$want':"; cat "$err"; exit 1; }
  grep -q "$want.*motor stopped: the drive confirmed it" "$err" ||
    { echo "SIG$sig: the error does not say the drive confirmed the stop:"; cat "$err"; exit 1; }
  grep -q '^done:' "$out" && { echo "SIG$sig: the sweep finished although interrupted"; exit 1; }
  echo "SIG$sig stopped the motor (confirmed by the drive) and exited 1"
done
