"""Synthetic scans of known bodies for checking registration: remeshed, noisy, holed, shuffled, placed."""

from __future__ import annotations

import numpy as np

from ..meshfiles import fan_triangles


def remesh(points: np.ndarray, triangles: np.ndarray, pitch: float = 0.004, smooth: int = 6):
    """A new topology for a body: voxelise at ``pitch`` metres, fill, marching cubes, Taubin smoothing.

    points : (n, 3) float64 ; triangles : (m, 3) int
    Returns (vertices (k, 3) float64, faces (f, 3) int64). Needs scikit-image (marching cubes).
    """
    import trimesh
    from trimesh.smoothing import filter_taubin

    mesh = trimesh.Trimesh(points, triangles, process=False)
    vox = mesh.voxelized(pitch).fill()
    out = vox.marching_cubes  # in voxel index coordinates
    out.apply_transform(vox.transform)
    # Marching cubes on occupancy puts the surface up to half a voxel outside the body; a level-set
    # remesher (an SDF's zero crossing) does not. Snap to the true surface, then smooth the facets.
    from .surface import Surface

    verts = Surface(points, triangles).closest_points(np.asarray(out.vertices, dtype=np.float64))
    out = trimesh.Trimesh(verts, out.faces, process=False)
    if smooth:
        filter_taubin(out, iterations=smooth)
    return np.asarray(out.vertices, dtype=np.float64), np.asarray(out.faces, dtype=np.int64)


def drop_region(vertices, faces, keep_vertex):
    """Faces whose three corners are kept, with unused vertices removed.

    keep_vertex : (k,) bool. Returns (vertices, faces) reindexed.
    """
    keep_face = keep_vertex[faces].all(axis=1)
    faces = faces[keep_face]
    used = np.zeros(len(vertices), bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return vertices[used], remap[faces]


def make_scan(points, counts, indices, rng: np.random.Generator, *, pitch: float = 0.004, noise: float = 0.0007,
              hole_radius: float = 0.0175, sole_height: float = 0.012, heading: float | None = None,
              place: float = 1.0, head_hole: float = 0.0):
    """A scan-like mesh of a body given in template order (metres, Y up, dress pose).

    The body is remeshed at ``pitch``, gets Gaussian noise of ``noise`` m per coordinate along
    the normals, loses the soles (everything below ``sole_height`` above its lowest point whose
    normal points down) and a round patch of ``hole_radius`` on the torso, has its vertex
    order shuffled, is turned to ``heading`` radians about Y (random when None) and placed at a
    random spot within ``place`` m of the origin, standing on y = 0. ``head_hole`` > 0 also removes
    the top of the head within that radius (m) of its highest point.
    Returns (vertices (k, 3), faces (f, 3), rotation (3, 3), translation (3,)) with
    ``scan = body @ rotation.T + translation`` for points of the body's surface.
    """
    import trimesh

    tris = fan_triangles(counts, indices)
    v, f = remesh(np.asarray(points, dtype=np.float64), tris, pitch=pitch)
    mesh = trimesh.Trimesh(v, f, process=False)
    normals = np.asarray(mesh.vertex_normals)
    v = v + normals * rng.normal(0.0, noise, (len(v), 1))
    low = v[:, 1].min()
    soles = (v[:, 1] < low + sole_height) & (normals[:, 1] < -0.5)
    # A patch on the back or belly: pick a torso vertex at mid height.
    torso = np.flatnonzero((np.abs(v[:, 1] - np.median(v[:, 1])) < 0.05) & (np.abs(v[:, 0]) < 0.08))
    centre = v[rng.choice(torso)]
    patch = np.linalg.norm(v - centre, axis=1) < hole_radius
    drop = soles | patch
    if head_hole > 0:
        drop |= np.linalg.norm(v - v[np.argmax(v[:, 1])], axis=1) < head_hole
    v, f = drop_region(v, f, ~drop)
    order = rng.permutation(len(v))
    inverse = np.empty_like(order)
    inverse[order] = np.arange(len(order))
    v = v[order]
    f = inverse[f]
    f = f[rng.permutation(len(f))]
    theta = rng.uniform(0, 2 * np.pi) if heading is None else float(heading)
    c, s = np.cos(theta), np.sin(theta)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    base = v @ rot.T
    xz = rng.uniform(-place, place, 2)
    trans = np.array([xz[0], -base[:, 1].min() - 0.0, xz[1]])
    # The floor is where the soles were, not the lowest remaining point.
    trans[1] = -(np.asarray(points)[:, 1].min())
    return base + trans, f, rot, trans


def raise_arms(template, points: np.ndarray, degrees: float) -> np.ndarray:
    """The body (template order, dress pose) with both upper arms raised by ``degrees`` in the frontal plane.

    Rigged with usdbody's own rig_body and posed with UsdSkel-convention skinning
    (usdbody.method.skinning), independently of the registration's posing code.
    Returns (n, 3) float64.
    """
    from ..method.bodyvector import rig_body
    from ..method.skinning import forward_kinematics, local_from_world, skin_pose

    rig = rig_body(template, points)
    world = forward_kinematics(rig.rig.rest_transforms, rig.rig.parents)
    names = rig.rig.joint_names
    for side in ("l", "r"):
        j = names.index(f"upperarm_{side}")
        hand = world[names.index(f"hand_{side}"), 3, :3]
        pivot = world[j, 3, :3]
        # About the forward (Z) axis, in the direction that lifts the hand.
        theta = np.radians(degrees) * (1.0 if hand[0] > pivot[0] else -1.0)
        c, s = np.cos(theta), np.sin(theta)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # column-vector rotation
        about = np.eye(4)
        about[:3, :3] = rot.T  # row-vector form
        about[3, :3] = pivot - pivot @ rot.T
        # Rotate the arm's subtree in world space: world'[k] = world[k] @ about for k in it.
        sub = np.zeros(len(names), bool)
        sub[j] = True
        for k in range(j + 1, len(names)):
            sub[k] = rig.rig.parents[k] >= 0 and sub[rig.rig.parents[k]]
        world[sub] = world[sub] @ about
    local = local_from_world(world, rig.rig.parents)
    return skin_pose(rig, local)
