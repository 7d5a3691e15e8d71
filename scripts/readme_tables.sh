#!/usr/bin/env bash
# The README's results tables are the output of `cwp tables` on committed result
# files. Each table block in README.md sits between
#   <!-- cwp tables FILE... -->   and   <!-- end tables -->
# (FILE paths relative to the repository, shell globs allowed). This script
# regenerates every block; with --check it writes nothing and exits 1 naming the
# first stale block instead.
# Usage: scripts/readme_tables.sh [--check] [--cwp PATH_TO_CWP] [--readme FILE]
set -euo pipefail
cd "$(dirname "$0")/.."
check=0
cwp=./build/cwp
readme=README.md
while [ $# -gt 0 ]; do
  case "$1" in
    --check) check=1 ;;
    --cwp) cwp=$2; shift ;;
    --readme) readme=$2; shift ;;
    *) echo "readme_tables.sh: error: unknown argument '$1'" >&2; exit 2 ;;
  esac
  shift
done
[ -x "$cwp" ] || { echo "readme_tables.sh: error: $cwp is not an executable (build cwp first)" >&2; exit 2; }
[ -f "$readme" ] || { echo "readme_tables.sh: error: $readme not found" >&2; exit 2; }

tmp=$(mktemp)
trap 'rm -f "$tmp" "$tmp.block"' EXIT
in_block=0
blocks=0
while IFS= read -r line || [ -n "$line" ]; do
  if [ "$in_block" -eq 0 ] && [[ "$line" =~ ^'<!-- cwp tables '(.*)' -->'$ ]]; then
    printf '%s\n' "$line" >>"$tmp"
    # shellcheck disable=SC2086  # the file list is meant to be split and globbed
    "$cwp" tables ${BASH_REMATCH[1]} >"$tmp.block" || {
      echo "readme_tables.sh: error: $readme: 'cwp tables ${BASH_REMATCH[1]}' failed" >&2
      exit 1
    }
    cat "$tmp.block" >>"$tmp"
    in_block=1
    blocks=$((blocks + 1))
  elif [ "$in_block" -eq 1 ]; then
    if [ "$line" = "<!-- end tables -->" ]; then
      printf '%s\n' "$line" >>"$tmp"
      in_block=0
    fi
  else
    printf '%s\n' "$line" >>"$tmp"
  fi
done <"$readme"
[ "$in_block" -eq 0 ] || { echo "readme_tables.sh: error: $readme: a table block has no '<!-- end tables -->'" >&2; exit 1; }
if [ "$check" -eq 1 ]; then
  if ! diff -u "$readme" "$tmp" >"$tmp.block"; then
    echo "readme_tables.sh: error: $readme: the results tables differ from 'cwp tables' on the committed files; run scripts/readme_tables.sh" >&2
    head -40 "$tmp.block" >&2
    exit 1
  fi
  echo "readme_tables.sh: $blocks table blocks in $readme are current"
else
  cp "$tmp" "$readme"
  echo "readme_tables.sh: regenerated $blocks table blocks in $readme"
fi
