"""Upper bound of camera association in the crowd scene: the filter fed only the tag's own boxes.

Reads /tmp/crowd_N (bag, .yaml, .identity.csv from `simulate --scenario crowd --seed N --output
/tmp/crowd_N`), keeps each frame's boxes that the identity file gives to the tag, runs the fusion
and prints fused RMSE_2d, WSN-only RMSE_2d and their ratio per seed, then the mean ratio.
Usage: python bench/crowd_oracle.py 1,2,3 [param=value ...]   (e.g. camera.track_confirm_frames=0)
"""
import sys, math, numpy as np
from pathlib import Path
from wsn_fusion_ros.evaluation import load_bag, run_fusion, camera_models, metrics
from wsn_fusion_ros.params import build_config, load_params_file
from wsn_fusion_ros.sim.identity import read_identity
over = dict(kv.split("=") for kv in sys.argv[2:])
ratios=[]
for seed in map(int, sys.argv[1].split(",")):
    bag=Path(f"/tmp/crowd_{seed}"); flat=load_params_file(f"/tmp/crowd_{seed}.yaml")
    for k,v in over.items(): flat[k]=type(flat.get(k, 0.0))(v) if k in flat else float(v) if v.replace('.','',1).isdigit() else v
    config=build_config(flat, require_camera=False)
    data=load_bag(bag, config.tag_ids); ident=read_identity(Path(f"/tmp/crowd_{seed}.identity.csv"))
    tag=config.tag_ids[0]
    data.frames=[(st,[b for b in boxes if ident.get((st,fid,b.u,b.v))==tag],fid) for st,boxes,fid in data.frames]
    series,_=run_fusion(config, camera_models(config,data.camera_infos), data)
    f=metrics(series[tag]["fused"], data.truth[tag])["rmse_2d"]; w=metrics(series[tag]["wsn"], data.truth[tag])["rmse_2d"]
    cams=sum(e.box is not None for e in series[tag]["fused"])
    ratios.append(f/w); print(seed, round(f,3), round(w,3), round(f/w,3), "camera updates", cams, flush=True)
print("mean", round(np.mean(ratios),3))
