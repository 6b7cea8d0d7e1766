#!/usr/bin/env bash
# Mutation testing (mutmut 3), one module at a time, niced (15: the machine is shared): see docs/testing.md.
#   bash scripts/mutation.sh controllers/ntd.py envs/oned.py   # run these modules
#   bash scripts/mutation.sh --table                           # the table of docs/testing.md
#   bash scripts/mutation.sh --survivors controllers/ntd.py    # what survived, as diffs
# Needs the `mutation` extra: pip install -c constraints.txt -e ".[dev,mutation]"
set -euo pipefail
cd "$(dirname "$0")/.."
exec nice -n 15 python scripts/mutation.py "$@"
