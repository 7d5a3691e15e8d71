#!/usr/bin/env bash
# Fails (exit 1) when a C or C++ file of the repository differs from what the
# committed .clang-format makes of it, listing each such file; `clang-format -i
# FILE` fixes it. Run by scripts/test.sh (the CI) before the build.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang-format >/dev/null ||
  { echo "check-format.sh: clang-format not found (apt-get install clang-format)" >&2; exit 2; }
if git rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  mapfile -t files < <(git ls-files '*.cc' '*.h' '*.c')
else
  mapfile -t files < <(find src bench fuzz cmake python -name '*.cc' -o -name '*.h' -o -name '*.c')
fi
bad=()
for f in "${files[@]}"; do
  clang-format --dry-run --Werror "$f" >/dev/null 2>&1 || bad+=("$f")
done
if [ ${#bad[@]} -gt 0 ]; then
  printf 'check-format.sh: not formatted by .clang-format (fix: clang-format -i FILE):\n' >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "check-format.sh: ${#files[@]} files formatted"
