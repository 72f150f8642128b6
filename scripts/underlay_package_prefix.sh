#!/usr/bin/env bash
# Print the prefix of the sourced underlay (AMENT_PREFIX_PATH) that holds ROS package $1,
# ignoring this repository's own ros2_ws/install; exit 1 if none does.
# scripts/setup.sh uses it to skip our irobot_create_msgs subset where the released
# package is installed (ros2_ws/src/irobot_create_msgs/README.md).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
pkg="${1:?usage: underlay_package_prefix.sh PACKAGE}"
IFS=: read -r -a prefixes <<< "${AMENT_PREFIX_PATH:-}"
for prefix in "${prefixes[@]}"; do
  [ -n "$prefix" ] || continue
  case "$(cd "$prefix" 2>/dev/null && pwd)" in "$root"/ros2_ws/install*) continue ;; esac
  if [ -f "$prefix/share/ament_index/resource_index/packages/$pkg" ]; then
    echo "$prefix"
    exit 0
  fi
done
exit 1
