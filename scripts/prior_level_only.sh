#!/bin/bash
# The level-only flight with a prior (docs/logs.md, "The calibration as a prior", the CLI row): per seed,
# the full procedure as DataFlash is calibrated and exported as the ArduPilot prior P; four priors (P,
# DIA_Z x1.1, offsets +(150,-120,100) mG, OFS_Z -200 mG) go into a level-only flight, which is calibrated
# with the WMM at a location and scored against the truth.
# Usage: scripts/prior_level_only.sh BINARY OUT_DIR SEEDS...   prints: seed prior rc, predicted, real and
# the prior's heading-test RMS at tilt 0/30/60 (deg)
B=$1; O=$2; shift 2; mkdir -p $O; cd $O
for s in "$@"; do
  [ -f P$s.param ] || { $B simulate --seed $s --format bin -o full$s.bin --truth full$s.json >/dev/null 2>&1; $B calibrate full$s.bin -o fc$s.json >/dev/null 2>&1; $B export fc$s.json --format ardupilot --no-custom-rotation -o P$s.param 2>/dev/null; }
  python3 - $s <<'PY'
import sys
s=sys.argv[1]; L=[l.strip() for l in open(f'P{s}.param') if ',' in l and not l.startswith('#')]
d=dict(l.split(',') for l in L)
def w(name, dd):
    open(f'P{s}_{name}.param','w').write(''.join(f'{k},{v}\n' for k,v in dd.items()))
w('good', d)
e=dict(d); e['COMPASS_DIA_Z']=str(float(d['COMPASS_DIA_Z'])*1.1); w('diaz', e)
e=dict(d); e['COMPASS_OFS_X']=str(float(d['COMPASS_OFS_X'])+150); e['COMPASS_OFS_Y']=str(float(d['COMPASS_OFS_Y'])-120); e['COMPASS_OFS_Z']=str(float(d['COMPASS_OFS_Z'])+100); w('ofs', e)
e=dict(d); e['COMPASS_OFS_Z']=str(float(d['COMPASS_OFS_Z'])-200); w('ofsz', e)
PY
  for v in good diaz ofs ofsz; do
    $B simulate --seed $s --tilt 0 --format bin --prior-cal P${s}_$v.param -o l${s}_$v.bin --truth l$s.json >/dev/null 2>&1
    $B calibrate l${s}_$v.bin --location 37,109,1000 --date 2026-01-01 -o c${s}_$v.json >/dev/null 2>e${s}_$v.txt; rc=$?
    $B calibrate l${s}_$v.bin --location 37,109,1000 --date 2026-01-01 --accept-poor -o a${s}_$v.json >/dev/null 2>&1
    python3 - $s $v <<'PY'
import json,sys
s,v=sys.argv[1:]
d=dict(l.strip().split(',') for l in open(f'P{s}_{v}.param'))
g=lambda k: float(d[k])
I=[[g('COMPASS_DIA_X'),g('COMPASS_ODI_X'),g('COMPASS_ODI_Y')],[g('COMPASS_ODI_X'),g('COMPASS_DIA_Y'),g('COMPASS_ODI_Z')],[g('COMPASS_ODI_Y'),g('COMPASS_ODI_Z'),g('COMPASS_DIA_Z')]]
o=[g('COMPASS_OFS_X'),g('COMPASS_OFS_Y'),g('COMPASS_OFS_Z')]
S=[[sum(I[r][c]*o[c] for c in range(3))]+I[r] for r in range(3)]
j=json.load(open(f'a{s}_{v}.json')); j['S']=S; json.dump(j,open(f'prior{s}_{v}.json','w'))
PY
    ev() { $B evaluate $1 --truth l$s.json 2>/dev/null | awk '$1=="0"||$1=="30"||$1=="60"{printf "%s/", sprintf("%.2f",$6)}'; }
    pred=$(python3 -c "import json;p=json.load(open('a${s}_$v.json'))['predicted_heading_error_deg'];print('/'.join('%.2f'%p[k] for k in ('0','30','60')))")
    echo "seed $s $v rc=$rc pred $pred real $(ev a${s}_$v.json) prior $(ev prior${s}_$v.json)"
  done
done
