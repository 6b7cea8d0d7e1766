#!/usr/bin/env bash
# Static checks on the package as it installs: import-linter's contracts
# ([tool.importlinter] in pyproject.toml) and mypy ([tool.mypy]).
#
# An editable install maps the top-level folders into `avic` through an import hook that
# neither tool follows, so the package is first installed (without dependencies) into a
# temporary folder; mypy's paths are mapped back to the source folders.
#   bash scripts/check-static.sh            # both
#   bash scripts/check-static.sh imports    # only import-linter
#   bash scripts/check-static.sh types      # only mypy
set -euo pipefail
cd "$(dirname "$0")/.."
what=${1:-all}
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python -m pip install --quiet --no-deps --target "$tmp" . 2>/dev/null
status=0
if [ "$what" = all ] || [ "$what" = imports ]; then
  PYTHONPATH="$tmp" lint-imports pyproject.toml | sed -n '/^Contracts/,$p' || status=1
fi
if [ "$what" = all ] || [ "$what" = types ]; then
  a="$tmp/avic"
  (cd "$tmp" && MYPYPATH="$tmp" mypy --config-file "$OLDPWD/pyproject.toml" -p avic) 2>&1 \
    | sed -E -e "s#^avic/(core|anfis|controllers|robot_assets|geometry|envs)/#\1/#" \
             -e "s#^avic/#workbench/#" || status=1
  [ "${PIPESTATUS[0]:-0}" = 0 ] || status=1
fi
exit $status
