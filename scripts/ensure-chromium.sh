#!/usr/bin/env bash
# The browser tests drive Debian's Chromium through Playwright (browsers cannot be
# downloaded by Playwright itself here). Install it when it is missing.
set -euo pipefail
CHROMIUM=${ERRAND_CHROMIUM:-/usr/bin/chromium}
if [ -x "$CHROMIUM" ]; then
  exit 0
fi
if [ "$(id -u)" -ne 0 ] || ! command -v apt-get >/dev/null 2>&1; then
  echo "ensure-chromium: $CHROMIUM is missing; install Debian's 'chromium' package (needs root)" >&2
  exit 1
fi
echo "ensure-chromium: installing Debian's chromium for the browser tests"
export DEBIAN_FRONTEND=noninteractive
apt-get update -qq
apt-get install -y -qq chromium >/dev/null
"$CHROMIUM" --version
