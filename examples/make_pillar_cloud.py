"""Write configs/scenes/pillar_cloud.npy: 4 000 points sampled uniformly on the surface of a
cylinder mesh (radius 5 cm, height 60 cm, centred on the origin, its axis along z), as a depth
camera would see a pillar from every side. configs/panda_cloud.yaml places it.

    python examples/make_pillar_cloud.py
"""

from pathlib import Path

import numpy as np
import trimesh

mesh = trimesh.creation.cylinder(radius=0.05, height=0.6, sections=48)
points, _ = trimesh.sample.sample_surface(mesh, 4000, seed=7)
out = Path(__file__).resolve().parents[1] / "configs" / "scenes" / "pillar_cloud.npy"
np.save(out, np.asarray(points, dtype=np.float32))
print(f"wrote {len(points)} points to {out}")
