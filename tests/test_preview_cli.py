"""`usdbody preview`: rigged, variant and correspondence-set inputs, --frame, --joints, PNG output and errors."""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import pytest
from PIL import Image

from conftest import SAMPLE, rot
from usdbody.render import preview as pv
from usdbody.cli import main

BG = np.round(pv.BACKGROUND * 255).astype(np.uint8)
VARIANTS = ("original", "wide", "narrow", "tall")
PARAMS = ("fat_percent", "hip_waist_ratio", "stature_cm")


def _widened(template, sx: float, sy: float = 1.0):
    """The template with its mesh scaled by (sx, sy, sx) about the origin (rig unchanged)."""
    return dataclasses.replace(template, points=template.points * np.array([sx, sy, sx]))


@pytest.fixture(scope="session")
def assets(tiny_template, tmp_path_factory):
    """Paths: a rigged asset, a variant asset, the same with a joint animation, a correspondence set of 14."""
    from pxr import Usd

    from usdbody.types import BodySet
    from usdbody.usdio import examples as examples_io
    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.animation import author_animation, bind_animation
    from usdbody.usdio.variants import ShapeVariant, write_variant_asset

    d = tmp_path_factory.mktemp("preview_assets")
    t = tiny_template
    out = {"rigged": skel_io.write_template(t, d / "rigged.usda")}
    shapes = [t, _widened(t, 1.8), _widened(t, 0.6), _widened(t, 1.0, 1.4)]
    variants = [ShapeVariant(n, s, PARAMS, (20.0 + i, 1.4, 160.0 + i), (20.0, 1.4, 160.0), (20.0 + i, 1.45, 160.0 + i))
                for i, (n, s) in enumerate(zip(VARIANTS, shapes))]
    out["variants"] = write_variant_asset(d / "variants.usda", t, variants, default="original")
    # A joint animation: frame 0 is the rest pose, frame 10 bends "mid" by 0.8 rad about Z.
    stage = Usd.Stage.Open(str(out["variants"]))
    skel = stage.GetDefaultPrim().GetPath().AppendChild("Skeleton")
    mid = t.rig.joint_paths.index("root/mid")
    frames = np.repeat(t.rig.rest_transforms[None], 11, axis=0)
    for f in range(11):
        frames[f, mid] = rot("z", 0.08 * f) @ frames[f, mid]
    author_animation(stage, str(skel.AppendChild("Bend")), t.rig.joint_paths, frames)
    bind_animation(stage.GetPrimAtPath(skel), skel.AppendChild("Bend"))
    out["animated"] = d / "animated.usda"
    stage.GetRootLayer().Export(str(out["animated"]))
    out["bend_frames"] = frames
    n = 14
    scale = np.linspace(0.7, 1.6, n)
    bodies = BodySet(names=tuple(f"b{i:02d}" for i in range(n)), sexes=("female",) * n,
                     points=np.stack([t.points * np.array([s, 1.0, s]) for s in scale]))
    out["set"] = examples_io.write_examples(t, bodies, d / "set.usdc")
    return out


def _run(*argv) -> int:
    return main(["preview", *map(str, argv)])


def _image(path) -> np.ndarray:
    with Image.open(path) as im:
        assert im.format == "PNG" and im.mode == "RGB"
        return np.asarray(im)


def _ground_rows(img) -> np.ndarray:
    """Rows of the ground lines: ground-coloured across (joints drawn on top may cover a few pixels)."""
    return np.flatnonzero((img == pv.GROUND_COLOUR).all(axis=2).mean(axis=1) > 0.9)


def _columns(img, row: int = 0) -> int:
    """Distinct runs of image columns holding body pixels in view row ``row`` (title band and labels excluded)."""
    g = _ground_rows(img)
    grounds = g[np.concatenate([[True], np.diff(g) > 1])]  # first row of each 2-px ground line
    row_h = img.shape[0] // len(grounds)
    band = img[row * row_h + pv._TOP:grounds[row]]
    used = (band != BG).any(axis=2).any(axis=0)
    return int(np.sum(used[1:] & ~used[:-1]) + used[0])


def test_rigged_asset(assets, tmp_path, capsys):
    out = tmp_path / "r.png"
    assert _run(assets["rigged"], "--out", out) == 0
    img = _image(out)
    assert len(_ground_rows(img)) == 4  # two views, a 2-px ground line each
    assert _columns(img, 0) == 1 and _columns(img, 1) == 1
    assert f"{out}: 1 body x 2 views" in capsys.readouterr().out
    assert [p.name for p in tmp_path.iterdir()] == ["r.png"]  # no temp file left


def test_variant_asset_defaults_to_every_variant(assets, tmp_path):
    for extra, n in (((), len(VARIANTS)), (("--all-variants",), len(VARIANTS)), (("--variant", "wide"), 1)):
        out = tmp_path / f"v{n}{len(extra)}.png"
        assert _run(assets["variants"], *extra, "--out", out) == 0
        img = _image(out)
        assert _columns(img, 0) == n and _columns(img, 1) == n, extra


def test_variants_share_one_scale(assets, tmp_path):
    """The wide variant's column is 1.8/0.6 = 3 times as wide as the narrow one's body, front view."""
    widths = {}
    for v in ("wide", "narrow"):
        out = tmp_path / f"{v}.png"
        assert _run(assets["variants"], "--variant", v, "--view", "front", "--out", out) == 0
        img = _image(out)
        g = _ground_rows(img)[0]
        cols = np.flatnonzero((img[pv._TOP:g] != BG).any(axis=2).any(axis=0))
        widths[v] = cols[-1] - cols[0] + 1
    assert widths["wide"] / widths["narrow"] == pytest.approx(3.0, rel=0.05)


def test_labels_hold_the_measured_values(assets):
    from usdbody.commands.preview import load_preview_bodies, value_label

    assert value_label(PARAMS, (38.04, 1.4549, 175.0)) == "fat 38.0 %  hwr 1.45  175.0 cm"
    assert value_label(("waist_cm", "neck_cm"), (80.0, 33.333)) == "waist 80.0 cm  neck 33.3 cm"
    bodies, _, _ = load_preview_bodies(_args(assets["variants"]))
    assert [b.label for b in bodies] == [  # in the order they were made (usdBody:variantOrder)
        "original\nfat 20.0 %  hwr 1.45  160.0 cm", "wide\nfat 21.0 %  hwr 1.45  161.0 cm",
        "narrow\nfat 22.0 %  hwr 1.45  162.0 cm", "tall\nfat 23.0 %  hwr 1.45  163.0 cm"]


def test_joints_change_pixels(assets, tmp_path):
    plain, joints = tmp_path / "p.png", tmp_path / "j.png"
    assert _run(assets["variants"], "--variant", "original", "--out", plain) == 0
    assert _run(assets["variants"], "--variant", "original", "--joints", "--out", joints) == 0
    a, b = _image(plain), _image(joints)
    assert a.shape == b.shape
    changed = (a != b).any(axis=2)
    assert changed.sum() > 50
    assert (b[changed] == pv.JOINT_COLOUR).all(axis=1).any()


def _args(path, **kw):
    base = dict(file=str(path), body=None, prim=None, variant=None, all_variants=False, variant_set="bodyShape",
                frame=None, joints=False, view="both", pixels_per_metre=250.0, out="x.png")
    base.update(kw)
    return argparse.Namespace(**base)


def _world(local, parents):
    """(n, 4, 4) parent-local row-vector matrices -> skeleton-space joint positions (n, 3)."""
    world = np.empty_like(local)
    for j, p in enumerate(parents):
        world[j] = local[j] if p < 0 else local[j] @ world[p]
    return world[:, 3, :3]


def test_frame_poses_with_usdskel(assets, tiny_template):
    from usdbody.commands.preview import load_preview_bodies

    rest = load_preview_bodies(_args(assets["animated"], variant="original", joints=True))[0][0]
    f0 = load_preview_bodies(_args(assets["animated"], variant="original", joints=True, frame=0))[0][0]
    f10 = load_preview_bodies(_args(assets["animated"], variant="original", joints=True, frame=10))[0][0]
    # Frame 0 animates the rest pose: UsdSkel's skinning gives the rest shape back (float32 points).
    np.testing.assert_allclose(f0.points, rest.points, atol=1e-5)
    np.testing.assert_allclose(f0.joints, rest.joints, atol=1e-6)
    parents = tiny_template.rig.parents
    np.testing.assert_allclose(f10.joints, _world(assets["bend_frames"][10], parents), atol=1e-5)
    moved = np.linalg.norm(f10.points - rest.points, axis=1)
    assert moved.max() > 0.1  # the top of the 1.2 m tube swings by tens of centimetres
    assert np.array_equal(f10.joint_parents, parents)
    assert f10.label.startswith("original  t=10\n")


def test_frame_on_every_variant_uses_each_variants_mesh(assets, tiny_template, tmp_path):
    """Each variant posed by UsdSkel equals usdbody's own linear blend skinning of that variant's mesh."""
    from usdbody.commands.preview import load_preview_bodies
    from usdbody.method.skinning import skin_pose

    bodies = load_preview_bodies(_args(assets["animated"], frame=5))[0]
    scales = {"original": (1.0, 1.0), "wide": (1.8, 1.0), "narrow": (0.6, 1.0), "tall": (1.0, 1.4)}
    assert [b.label.split()[0] for b in bodies] == list(VARIANTS)  # the order they were made
    for b in bodies:
        mesh = _widened(tiny_template, *scales[b.label.split()[0]]).points
        expected = skin_pose(tiny_template, assets["bend_frames"][5], mesh)
        np.testing.assert_allclose(b.points, expected, atol=2e-5)
    out = tmp_path / "f.png"
    assert _run(assets["animated"], "--frame", 5, "--joints", "--out", out) == 0
    assert _columns(_image(out)) == len(VARIANTS)


def test_frame_outside_the_samples_warns(assets, tmp_path, capsys):
    assert _run(assets["animated"], "--variant", "wide", "--frame", 25, "--out", tmp_path / "w.png") == 0
    assert "outside the animation's time samples [0, 10]" in capsys.readouterr().err


def test_correspondence_set(assets, tmp_path, capsys):
    from usdbody.commands.preview import MAX_SET_BODIES

    out = tmp_path / "s.png"
    assert _run(assets["set"], "--out", out) == 0
    assert f"showing the first {MAX_SET_BODIES} of 14 bodies" in capsys.readouterr().err
    assert _columns(_image(out)) == MAX_SET_BODIES
    one = tmp_path / "one.png"
    assert _run(assets["set"], "--body", "b03", "--out", one) == 0
    assert _columns(_image(one)) == 1


def test_rerun_is_byte_identical(assets, tmp_path):
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    for p in (a, b):
        assert _run(assets["animated"], "--frame", 7, "--joints", "--out", p) == 0
    assert a.read_bytes() == b.read_bytes()


def _error(capsys, *needles):
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("usdbody preview: error:"), err
    for n in needles:
        assert n in err, err


def test_errors(assets, tmp_path, capsys):
    out = tmp_path / "o.png"
    out.write_bytes(b"previous")
    missing = tmp_path / "missing.usda"
    assert _run(missing, "--out", out) == 2
    _error(capsys, str(missing), "no such file")
    assert _run(assets["variants"], "--variant", "huge", "--out", out) == 2
    _error(capsys, "no variant 'huge'", "original")
    assert _run(assets["rigged"], "--variant", "wide", "--out", out) == 2
    _error(capsys, "no variant set 'bodyShape'")
    assert _run(assets["variants"], "--out", tmp_path / "o.jpg") == 2
    _error(capsys, "o.jpg", "must end in .png")
    assert _run(assets["variants"], "--out", tmp_path / "nowhere" / "o.png") == 2
    _error(capsys, "does not exist")
    assert _run(assets["variants"], "--frame", 3, "--out", out) == 2
    _error(capsys, "has no joint animation", "--frame")
    assert _run(assets["set"], "--variant", "wide", "--out", out) == 2
    _error(capsys, "correspondence set has no variants")
    assert _run(assets["set"], "--body", "nobody", "--out", out) == 2
    _error(capsys, "no body named 'nobody'")
    assert _run(assets["set"], "--joints", "--out", out) == 2
    _error(capsys, "records no joints")
    assert _run(assets["rigged"], "--body", "b01", "--out", out) == 2
    _error(capsys, "--body names a body of a correspondence set")
    assert out.read_bytes() == b"previous"  # nothing written by a failed run
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.png"]


@pytest.mark.skipif(not (SAMPLE / "template.usda").is_file(), reason="sample_assets/template.usda not built")
def test_six_real_variants_side_by_side(tmp_path):
    # The 5 s speed target is checked by benchmarks/bench_preview.py, never by a timing assert.
    from usdbody.usdio import skel as skel_io
    from usdbody.usdio.variants import ShapeVariant, write_variant_asset

    t = skel_io.read_template(SAMPLE / "template.usda")
    shapes = [_widened(t, s) for s in (0.85, 0.95, 1.0, 1.1, 1.2, 1.3)]
    path = write_variant_asset(tmp_path / "six.usdc", t, [ShapeVariant(f"v{i}", s) for i, s in enumerate(shapes)])
    out = tmp_path / "six.png"
    assert _run(path, "--joints", "--out", out) == 0
    assert _columns(_image(out)) == 6


def test_unweighted_root_joint_is_not_drawn(tmp_path):
    """MakeHuman's Root (at the floor, no skin weight) gets no dot and no bone up to the pelvis."""
    from types import SimpleNamespace

    from conftest import SAMPLE
    from usdbody.commands.preview import load_preview_bodies
    from usdbody.render.preview import draw_skeleton

    args = SimpleNamespace(file=str(SAMPLE / "template.usda"), body=None, prim=None, variant=None,
                           all_variants=False, variant_set="bodyShape", frame=None, joints=True)
    body = load_preview_bodies(args)[0][0]
    hidden = [i for i, d in enumerate(body.joint_drawn) if not d]
    assert len(hidden) == 1 and body.joints[hidden[0], 1] < body.points[:, 1].min() + 0.05  # the floor joint
    # drawing: a bone between a drawn child and a hidden parent leaves its midpoint untouched
    img = np.zeros((40, 40, 3), dtype=np.uint8)
    uv = np.array([[5.0, 5.0], [35.0, 35.0]])
    draw_skeleton(img, uv, np.array([-1, 0]), np.array([False, True]))
    assert not img[20, 20].any() and not img[5, 5].any() and img[35, 35].any()
    draw_skeleton(img, uv, np.array([-1, 0]))
    assert img[20, 20].any()
