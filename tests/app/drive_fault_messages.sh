#!/usr/bin/env bash
# Exit 3's message says "motor stopped" only when the drive confirmed it (issue #20):
#   - a fault mid-move (EMCY 0x2310): the drive is in Fault, the halt confirms the power stage off;
#   - SDO-only mode with an SDO server that goes silent after the 3rd set-point: nothing the
#     master sends is answered, so the stop cannot be confirmed: "could not confirm the stop — cut
#     the power".
# Usage: drive_fault_messages.sh <ngarig>
set -u
ngarig=$1
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
echo '{"fault_at_position_counts": 60000}' > "$dir/fault.json"
echo '{"sdo_silent_after_setpoint": 3}' > "$dir/silent.json"

"$ngarig" drive --sim --sim-faults "$dir/fault.json" sweep --steps 4 >"$dir/out" 2>"$dir/err"; rc=$?
[ "$rc" = 3 ] || { echo "fault mid-move: exit $rc, expected 3"; cat "$dir/err"; exit 1; }
grep -q 'hardware fault: .*motor stopped: the drive confirmed it' "$dir/err" ||
  { echo "fault mid-move: no 'motor stopped: the drive confirmed it' in the message:"; cat "$dir/err"; exit 1; }
grep -q 'could not confirm' "$dir/err" && { echo "fault mid-move: an unconfirmed stop reported"; cat "$dir/err"; exit 1; }
echo "fault mid-move: exit 3, motor stopped (confirmed)"

"$ngarig" drive --sim --sdo-only --sim-faults "$dir/silent.json" sweep --steps 4 >"$dir/out" 2>"$dir/err"; rc=$?
[ "$rc" = 3 ] || { echo "silent SDO: exit $rc, expected 3"; cat "$dir/err"; exit 1; }
grep -q 'hardware fault: .*could not confirm the stop — cut the power' "$dir/err" ||
  { echo "silent SDO: no 'could not confirm the stop — cut the power' in the message:"; cat "$dir/err"; exit 1; }
grep -q 'hardware fault: .*motor stopped' "$dir/err" && { echo "silent SDO: 'motor stopped' claimed"; cat "$dir/err"; exit 1; }
echo "silent SDO (SDO-only): exit 3, could not confirm the stop — cut the power"

"$ngarig" drive --sim --sim-profile nonsense status >"$dir/out" 2>"$dir/err"; rc=$?
[ "$rc" = 2 ] || { echo "unknown profile: exit $rc, expected 2"; cat "$dir/err"; exit 1; }
grep -q "unknown drive profile 'nonsense'" "$dir/err" || { echo "unknown profile not named"; cat "$dir/err"; exit 1; }
echo "unknown --sim-profile: exit 2"
