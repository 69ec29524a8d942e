#!/bin/bash
# bench/mesh_entries/count.sh TREE OUT [plan options...]: one `bestview plan scenes/demo.yaml` of TREE, every call
# into bestview_drake.io.meshes from outside it written to OUT/calls.txt ("pid caller function"), the wall time to OUT/log.
# The cache is $CACHE (default /tmp/mesh_entries_cache): run once to warm it, then measure.
set -u
T=$(realpath "$1"); O=$2; shift 2
HERE=$(dirname "$(realpath "$0")")
rm -rf "$O"; mkdir -p "$O"
cd "$T"
BESTVIEW_CACHE=${CACHE:-/tmp/mesh_entries_cache} MESH_COUNT_FILE=$O/calls.txt PYTHONPATH=$HERE:$T \
  /usr/bin/time -f "wall %e s" ${PYTHON:-python} -m bestview_drake.cli plan scenes/demo.yaml --out "$O/plan" "$@" > "$O/log" 2>&1
echo "rc=$?" >> "$O/log"
awk '{print $2, $3}' "$O/calls.txt" | sort | uniq -c | sort -rn
echo "per process:"; awk '{print $1}' "$O/calls.txt" | sort | uniq -c
grep "^wall" "$O/log"
