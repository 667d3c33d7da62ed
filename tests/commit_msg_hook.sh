#!/bin/sh
# .githooks/commit-msg accepts a short subject with a body and refuses a long subject,
# an empty one and a body without the blank line.
hook="$(dirname "$0")/../.githooks/commit-msg"
tmp=$(mktemp)
trap 'rm -f "$tmp"' EXIT
pass=0 fail=0
expect() {  # expect STATUS TEXT
  printf '%b' "$2" > "$tmp"
  sh "$hook" "$tmp" 2>/dev/null
  if [ $? -eq "$1" ]; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAIL: '$2' gave not $1"; fi
}
expect 0 'A subject of a few words\n\nWhy it was done.\n'
expect 0 'Subject only\n'
expect 0 '# a comment git adds\nSubject after a comment\n'
expect 1 "$(printf '%073d' 0)\n"
expect 1 '\n\nbody without a subject\n'
expect 1 'Subject\nbody on the next line\n'
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
