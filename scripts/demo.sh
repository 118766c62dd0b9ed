#!/usr/bin/env bash
# The real path: the shipped opalign suitcase model predicts a shipped suitcase scan and prints
# its parts, joints and timing.
set -euo pipefail
cd "$(dirname "$0")/.."
SCAN="$(.venv/bin/python -c 'from opalign.data import sample_scan; print(sample_scan("suitcase"))')"
echo "\$ opalign predict $SCAN --model suitcase"
.venv/bin/opalign predict "$SCAN" --model suitcase
