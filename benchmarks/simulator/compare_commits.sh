#!/usr/bin/env bash
# Wall time of one CLI simulate run at two code versions, alternating (A B A B ...), so that a
# shared host's changing load hits both alike: take the medians of the per-round ratios.
#
#   bash benchmarks/simulator/compare_commits.sh A B [SCENE]   (from the repository root)
#
# A, B: commits (a temporary worktree each, removed on exit), or "." for the checked-out tree.
# SCENE: a packaged scene name or a .toml path (default paper-fig3-mu0.5). Environment: ROUNDS
# (default 3), DURATION (default 4: time units after the scene's equilibration), MODEL (default
# cundall_strack: passed as --tangential-model where that version's CLI has the option; versions
# without it only had the spring), STEPPING (windowed or uniform, where the CLI has --stepping),
# PYTHON/ROUGHGAS (default the repository's .venv). Prints one JSON line per run: wall_s,
# compile_s, run_s (wall - compile: the compiled chunks plus the host loop), particle_steps_per_s
# (the compiled chunks only), window_fallbacks, the collision count at the end (equal counts:
# the same trajectory) and the 1-minute load average before the run.
set -euo pipefail
# every run compiles afresh, as in versions before the CLI's compilation cache (roughgas._cache)
export ROUGHGAS_COMPILATION_CACHE=off
[ $# -ge 2 ] || { echo "usage: $0 A B [SCENE]" >&2; exit 2; }
root=$(git rev-parse --show-toplevel)
py=${PYTHON:-$root/.venv/bin/python}
cli=${ROUGHGAS:-$root/.venv/bin/roughgas}  # PYTHONPATH=src below picks each tree's code
scene=${3:-paper-fig3-mu0.5}
case $scene in *.toml) scene=$(realpath "$scene") ;; esac
tmp=$(mktemp -d)
trees=()
cleanup() {
  for t in "${trees[@]}"; do [ "$t" = "$root" ] || git -C "$root" worktree remove --force "$t"; done
  rm -rf "$tmp"
}
trap cleanup EXIT
for rev in "$1" "$2"; do
  if [ "$rev" = . ]; then
    trees+=("$root")
  else
    t=$tmp/tree_$(git -C "$root" rev-parse --short "$rev")
    [ -d "$t" ] || git -C "$root" worktree add -q --detach "$t" "$rev"
    trees+=("$t")
  fi
done
labels=("$1" "$2")
for round in $(seq 1 "${ROUNDS:-3}"); do
  for k in 0 1; do
    tree=${trees[$k]}
    help=$(cd "$tree" && PYTHONPATH=src "$cli" simulate --help 2>&1 || true)
    extra=(--duration "${DURATION:-4}")
    [[ $help == *--tangential-model* ]] && extra+=(--tangential-model "${MODEL:-cundall_strack}")
    [[ -n ${STEPPING:-} && $help == *--stepping* ]] && extra+=(--stepping "$STEPPING")
    out=$tmp/run_${round}_$k
    load=$("$py" -c 'import os; print(os.getloadavg()[0])')
    (cd "$tree" && PYTHONPATH=src "$cli" simulate "$scene" --no-progress --out "$out" "${extra[@]}" > "$out.log" 2>&1)
    "$py" - "$out" "$round" "${labels[$k]}" "$(git -C "$tree" rev-parse --short HEAD)" "$load" <<'PY'
import csv, json, sys
m = json.load(open(sys.argv[1] + "/meta.json"))
info = m.get("info", {})
wall, comp = m.get("wall_s"), m.get("compile_s")
rows = list(csv.DictReader(open(sys.argv[1] + "/temperatures.csv")))
print(json.dumps({"round": int(sys.argv[2]), "rev": sys.argv[3], "commit": sys.argv[4], "load1": float(sys.argv[5]),
                  "wall_s": wall, "compile_s": comp,
                  "run_s": round(wall - comp, 3) if wall is not None and comp is not None else None,
                  "particle_steps_per_s": m.get("particle_steps_per_s", info.get("particle_steps_per_s")),
                  "window_fallbacks": info.get("window_fallbacks"),
                  "collisions": float(rows[-1]["collisions"]) if rows and "collisions" in rows[-1] else None}))
PY
  done
done
