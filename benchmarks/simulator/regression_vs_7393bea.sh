# Wall time of the windowed spring run (paper-fig3-mu0.5, N = 11025, 4 time units + equilibration)
# at engine 7393bea (a worktree at /tmp/old7393: git worktree add --detach /tmp/old7393 7393bea) and at
# main (--tangential-model cundall_strack), alternating, 2 rounds; prints wall_s and compile_s from
# each meta.json. Results: regression_vs_7393bea.json.
set -e
for round in 1 2; do
for tree in /tmp/old7393 /work/main; do
  rm -rf /tmp/wt_out_$round_$(basename $tree)
  out=/tmp/wt_out_${round}_$(basename $tree)
  extra=""
  if [ $tree = /work/main ]; then extra="--tangential-model cundall_strack"; fi
  (cd $tree && PYTHONPATH=src /work/main/.venv/bin/roughgas simulate paper-fig3-mu0.5 --duration 4 --no-progress --out $out $extra > /dev/null 2>&1)
  python3 - "$out" "$tree" <<'PY'
import json,sys
m=json.load(open(sys.argv[1]+"/meta.json"))
def find(d,keys,path=""):
    if isinstance(d,dict):
        for k,v in d.items():
            if any(s in k for s in keys) and not isinstance(v,(dict,list)): print(sys.argv[2][-8:], path+k, v)
            find(v,keys,path+k+".")
    elif isinstance(d,list):
        for i,v in enumerate(d): find(v,keys,path+str(i)+".")
find(m,("wall","per_time","compile","fallback","collisions_per"))
PY
done; done
