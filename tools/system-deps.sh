#!/usr/bin/env bash
# Install the Debian packages the build needs (cmake, a C/C++ compiler, make), only when missing.
set -euo pipefail
missing=()
for pair in cmake:cmake gcc:gcc g++:g++ make:make; do
  command -v "${pair%%:*}" >/dev/null 2>&1 || missing+=("${pair##*:}")
done
if ((${#missing[@]})); then
  echo "setup: installing Debian packages: ${missing[*]}"
  sudo=""
  [ "$(id -u)" = 0 ] || sudo=sudo
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${missing[@]}"
fi
