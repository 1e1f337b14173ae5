"""A point cloud and the spheres that cover it: sample 4 000 points on the surface of a cylinder
mesh (radius 5 cm, height 60 cm, centred on the origin, its axis along z), as a depth camera
would see a pillar from every side, and write them to a file; with ``--figure``, draw a side
view of the points and of their voxel cover (every point lies inside some sphere).

    python examples/make_pillar_cloud.py --out configs/scenes/pillar_cloud.npy --figure docs/examples/make_pillar_cloud.png

``configs/scenes/pillar_cloud.npy`` is this script's output; ``configs/panda_cloud.yaml`` places it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import trimesh

from collidability.obstacles.point_cloud import voxel_spheres


def pillar_points(n: int = 4000, seed: int = 7) -> np.ndarray:
    """``n`` points sampled uniformly on the cylinder mesh's surface [m], float32 (as a camera gives them)."""
    mesh = trimesh.creation.cylinder(radius=0.05, height=0.6, sections=48)
    points, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return np.asarray(points, dtype=np.float32)


def draw(points: np.ndarray, voxel: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    centres, radii = voxel_spheres(points.astype(float), voxel)
    fig, ax = plt.subplots(figsize=(4.5, 6.5))
    for c, r in zip(centres, radii):
        ax.add_patch(plt.Circle((c[0], c[2]), r, color="tab:blue", alpha=0.15))
    ax.scatter(points[:, 0], points[:, 2], s=1, color="black")
    ax.set_aspect("equal")
    ax.set_xlim(-0.15, 0.15)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"{len(points)} points, {len(centres)} spheres ({voxel * 100:.0f} cm voxels)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"drew {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("pillar_cloud.npy"), help="the .npy file to write")
    parser.add_argument("--figure", type=Path, help="draw the side view to this PNG")
    parser.add_argument("--voxel", type=float, default=0.05, help="the voxel edge of the drawn cover [m]")
    args = parser.parse_args()
    points = pillar_points()
    np.save(args.out, points)
    centres, _ = voxel_spheres(points.astype(float), args.voxel)
    print(f"wrote {len(points)} points to {args.out}: {len(centres)} spheres at {args.voxel} m voxels")
    if args.figure is not None:
        draw(points, args.voxel, args.figure)


if __name__ == "__main__":
    main()
