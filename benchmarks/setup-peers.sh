#!/usr/bin/env bash
# Install the native peers that `hexotica bench jitter` compares against, when they are missing:
# cyclictest (Debian's rt-tests), the C reference for this machine's wake-up latency.
# uvloop comes with the Python `bench` extra (pip install -e '.[bench]').
# Needs root (apt-get); safe to run twice.
set -euo pipefail
if command -v cyclictest >/dev/null 2>&1; then
    echo "cyclictest: already installed ($(command -v cyclictest))"
    exit 0
fi
export DEBIAN_FRONTEND=noninteractive
apt-get update -q
apt-get install -y -q --no-install-recommends rt-tests
command -v cyclictest
