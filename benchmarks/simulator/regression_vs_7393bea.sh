#!/usr/bin/env bash
# Wall time of the windowed spring run (paper-fig3-mu0.5, N = 11025, 4 time units after the
# scene's equilibration) at engine 7393bea and at the checked-out code (--tangential-model
# cundall_strack), alternating, 2 rounds; prints wall_s, compile_s and window_fallbacks from each
# run's meta.json. Results of one run: regression_vs_7393bea.json.
#
#   bash benchmarks/simulator/regression_vs_7393bea.sh   (from the repository root; ~4 min idle)
set -euo pipefail
# every run compiles afresh, as in versions before the CLI's compilation cache (roughgas._cache)
export ROUGHGAS_COMPILATION_CACHE=off
root=$(git rev-parse --show-toplevel)
py=${PYTHON:-$root/.venv/bin/python}
cli=${ROUGHGAS:-$root/.venv/bin/roughgas}  # PYTHONPATH=src below picks each tree's code
tmp=$(mktemp -d)
old=$tmp/old
git -C "$root" worktree add -q --detach "$old" 7393bea
trap 'git -C "$root" worktree remove --force "$old"; rm -rf "$tmp"' EXIT
for round in 1 2; do
  for tree in "$old" "$root"; do
    name=$([ "$tree" = "$old" ] && echo 7393bea || echo current)
    extra=()
    [ "$name" = current ] && extra=(--tangential-model cundall_strack)
    out=$tmp/run_${round}_$name
    (cd "$tree" && PYTHONPATH=src "$cli" simulate paper-fig3-mu0.5 --duration 4 --no-progress \
        --out "$out" "${extra[@]}" > "$out.log" 2>&1)
    "$py" - "$out" "$round" "$name" <<'PY'
import json, sys
m = json.load(open(sys.argv[1] + "/meta.json"))
print(json.dumps({"round": int(sys.argv[2]), "commit": sys.argv[3], "wall_s": m.get("wall_s"),
                  "compile_s": m.get("compile_s"), "window_fallbacks": m.get("info", {}).get("window_fallbacks")}))
PY
  done
done
