#!/usr/bin/env bash
# The vendored packages (src/vendor/*) that an installed ROS 2 already provides, one name a line:
# `make build` skips them (colcon --packages-skip) and uses the installed ones. Looks in the
# AMENT_PREFIX_PATH of the calling environment and in the virtual environment's prefix, not in this
# workspace's own install/.
set -euo pipefail
ws="$(cd "$(dirname "$0")/.." && pwd)"
for pkg_dir in "$ws"/src/vendor/*/; do
  [ -f "$pkg_dir/package.xml" ] || continue
  name="$(basename "$pkg_dir")"
  IFS=: read -r -a prefixes <<< "${AMENT_PREFIX_PATH:-}:$ws/.venv"
  for prefix in "${prefixes[@]}"; do
    [ -n "$prefix" ] || continue
    case "$prefix" in "$ws/install"*) continue ;; esac
    if [ -e "$prefix/share/ament_index/resource_index/packages/$name" ]; then
      echo "$name"
      break
    fi
  done
done
