#!/usr/bin/env bash
# Makes docs/images/operator-page.png: the operator's page during a focus change to the primary focus, taken by
# the browser test that drives it (tests/page/test_page.py, headless Chromium) on a real dishmotiond.
#   scripts/screenshot.sh [BUILD_DIR]      (default build/release; run scripts/setup.sh and build first)
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build/release}
mkdir -p docs/images
PYTHONPATH="$build/python" DISHMOTIOND="$build/daemon/dishmotiond" DISHMOTION_CLI="$build/cli/dishmotion" \
  DISHMOTION_SOURCE_DIR="$PWD" DISHMOTION_SCREENSHOT="$PWD/docs/images/operator-page.png" \
  /usr/bin/python3 -m pytest -q -p no:cacheprovider tests/page -k focus_change
echo "docs/images/operator-page.png: $(stat -c %s docs/images/operator-page.png) bytes"
