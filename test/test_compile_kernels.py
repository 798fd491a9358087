"""live.compile_kernels compiles (or loads) every kernel the filters call, with the types they
call it with: a kernel first compiled on a live node's first camera frame stalled it for 4 s
(image_tracks.doubtful_links), and its first registration for 1 s, while ranges went stale."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# In a fresh interpreter (this one's earlier tests compile kernels too): compile_kernels, then
# the crowd bag (image tracks on) with a registration zone over the scene's middle, and the
# kernels that gained a signature meanwhile.
SCRIPT = f"""
import importlib, pkgutil
from pathlib import Path
from numba.core.registry import CPUDispatcher
import wsn_fusion_ros.filter as package
from wsn_fusion_ros.evaluation import camera_models, load_bag, run_fusion
from wsn_fusion_ros.filter.live import compile_kernels
from wsn_fusion_ros.params import build_config, load_params_file

compile_kernels()
kernels = {{}}
for info in pkgutil.iter_modules(package.__path__):
    module = importlib.import_module(f"wsn_fusion_ros.filter.{{info.name}}")
    kernels.update({{f"{{module.__name__}}.{{name}}": k for name, k in vars(module).items()
                    if isinstance(k, CPUDispatcher) and k.__module__ == module.__name__}})
before = {{name: len(k.signatures) for name, k in kernels.items()}}
bag = Path({str(ROOT / "bags" / "crowd")!r})
flat = load_params_file(bag.with_suffix(".yaml"))
flat["registration.zones.interior"] = [4.0, 2.0, 11.0, 2.0, 11.0, 6.0, 4.0, 6.0]
config = build_config(flat)
data = load_bag(bag, config.tag_ids)
data.frames = data.frames[:100]
transitions = []
run_fusion(config, camera_models(config, data.camera_infos), data, transitions=transitions)
assert transitions, "no registration ran"
print(sorted(name for name, k in kernels.items() if len(k.signatures) > before[name]))
"""


def test_a_run_after_compile_kernels_compiles_no_kernel_of_its_own():
    done = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip().splitlines()[-1] == "[]"
