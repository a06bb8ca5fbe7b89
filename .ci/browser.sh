#!/usr/bin/env bash
# Installs Debian's chromium for the browser test (tests/browser.rs) when it is missing.
# The test itself skips, with a message, only when chromium cannot be installed.
set -euo pipefail
if command -v chromium >/dev/null 2>&1 || [ -x /usr/bin/chromium ]; then
    echo "chromium present: $(chromium --version 2>/dev/null || echo /usr/bin/chromium)"
    exit 0
fi
SUDO=""
if [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1; then
    SUDO="sudo"
fi
if $SUDO apt-get update && DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y chromium; then
    echo "chromium installed: $(chromium --version 2>/dev/null || true)"
else
    echo "WARNING: could not install chromium; tests/browser.rs will be SKIPPED" >&2
fi
