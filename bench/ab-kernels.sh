#!/bin/bash
# Times two versions of the DEM kernel against each other in one process: bench/ab/driver.cpp alternates them
# on the same warmed-up states of the reference scene and prints, per box, both versions' ns per particle-step
# (CPU time; minimum and median over the rounds), the median ratio b / a of the rounds, and whether both
# versions ended every round in the same state bit for bit.
#
#   bench/ab-kernels.sh [--rounds N] [--boxes "10:2000 20:300 40:100"] A B
#
# A and B are git revisions (anything `git archive` takes) or WORKTREE for the working tree's sim/. Each box is
# SIDE:STEPS, the steps timed per round. States are made once by version A and kept in build/ab-states (delete
# the directory when the checkpoint format changes). Both versions are compiled with the flags of the normal
# build (its -march from build/, else x86-64-v3). Run it pinned to an idle core, as the script does when
# taskset is there. Needs only g++ and the build's packages (tools/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=8
boxes="10:2000 20:300 40:100"
while [ $# -gt 2 ]; do
  case "$1" in
    --rounds) rounds=$2; shift 2 ;;
    --boxes) boxes=$2; shift 2 ;;
    *) echo "ab-kernels.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
if [ $# -ne 2 ]; then
  echo "usage: bench/ab-kernels.sh [--rounds N] [--boxes \"10:2000 40:100\"] REVISION_A REVISION_B" >&2
  exit 2
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
arch=x86-64-v3
if [ -f build/CMakeCache.txt ]; then
  flags=$(grep -ho -- '-march=[^ ]*' build/CMakeFiles/shearstudy_sim.dir/flags.make 2>/dev/null | head -1 || true)
  [ -n "$flags" ] && arch=${flags#-march=}
fi
cxxflags="-O3 -DNDEBUG -march=$arch -fno-math-errno -fno-trapping-math -std=c++20 -DFMT_SHARED"

compiles=()
for version in a b; do
  revision=$1; [ $version = b ] && revision=$2
  mkdir -p "$work/$version/src" "$work/$version/obj"
  if [ "$revision" = WORKTREE ]; then
    cp -r sim "$work/$version/src/"
  else
    git archive "$revision" sim | tar -x -C "$work/$version/src"
  fi
  for source in "$work/$version"/src/sim/*.cpp bench/ab/timing.cpp; do
    g++ $cxxflags -I"$work/$version/src" -Dshearstudy=shearstudy_$version -DAB_TIME=time_$version \
      -DAB_STATE=state_$version -c "$source" -o "$work/$version/obj/$(basename "$source" .cpp).o" &
    compiles+=($!)
  done
done
for pid in "${compiles[@]}"; do wait "$pid"; done
g++ -O2 -std=c++20 bench/ab/driver.cpp "$work"/a/obj/*.o "$work"/b/obj/*.o -lfmt -o "$work/ab_driver"

echo "a = $1, b = $2; -march=$arch; $rounds rounds, alternating; ns per particle-step (CPU time)"
pin=()
if command -v taskset > /dev/null; then pin=(taskset -c "$(($(nproc) - 1))"); fi
# shellcheck disable=SC2086
"${pin[@]}" "$work/ab_driver" "$rounds" build/ab-states $boxes
