"""Generate a corpus of corrupt inputs, run every subcommand on them, and tabulate which behaved as promised.

Run from the repository root:

    python tools/make_corrupt_corpus.py [--out DIR] [--table FILE] [--only CATEGORY ...]

For each case the tool writes the bad input(s) into a folder of their own, runs ``usdbody`` in this
process (stderr captured at the file descriptor, so USD's C++ diagnostics count), and judges it
*correct* when:

* the exit code is the expected one (2 for bad input; validate may also say 1, "errors found");
* stderr holds exactly one line, usdbody's own (no traceback, no "Warning: in ... at line");
* nothing was written (no output, no temp file) and every input is byte-identical.

Byte-level random corruption can leave a file valid; such a case is also correct when the command
succeeds and its output passes ``usdbody validate``. The corpus is seeded: the same run gives the
same cases. The summary table (cases, correct, by category) is printed and, with --table, written
as Markdown; the README's "Reliability" section quotes it.
"""

from __future__ import annotations

import argparse
import contextlib
import gzip
import hashlib
import io
import json
import os
import random
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_assets"
EXAMPLES = SAMPLE / "examples_female.usdc"
WALK = SAMPLE / "motions" / "walk_procedural.usda"


@dataclass
class Case:
    category: str
    name: str
    argv: list
    files: dict = field(default_factory=dict)  # name -> bytes, written into the case folder
    codes: tuple = (2,)
    may_succeed: bool = False  # random corruption that may leave the input valid
    links: dict = field(default_factory=dict)  # name -> target (relative symlink)


# --- running -----------------------------------------------------------------------


def _signature(folder: Path) -> dict:
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.is_symlink():
            st = p.stat()
            digest = hashlib.sha1(p.read_bytes()).hexdigest() if st.st_size < 2_000_000 else ""
            out[p.relative_to(folder).as_posix()] = (st.st_size, st.st_mtime_ns, digest)
        elif p.is_symlink():
            out[p.relative_to(folder).as_posix()] = ("link", os.readlink(p))
    return out


@contextlib.contextmanager
def _captured_stderr():
    """Everything written to fd 2 and to sys.stderr while the block runs."""
    sink = tempfile.TemporaryFile()
    saved = os.dup(2)
    sys.stderr.flush()
    os.dup2(sink.fileno(), 2)
    buf = io.StringIO()
    result = {}
    try:
        with contextlib.redirect_stderr(buf), contextlib.redirect_stdout(io.StringIO()):
            yield result
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        sink.seek(0)
        result["text"] = buf.getvalue() + sink.read().decode("utf-8", "replace")
        sink.close()


def run_case(case: Case, base: Path, folder: Path) -> tuple:
    """(correct, exit code, stderr) for one case run in ``folder`` (cwd), with ``base`` as shared inputs."""
    from usdbody.cli import main

    folder.mkdir(parents=True)
    for name, data in case.files.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_bytes(data)
    for name, target in case.links.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        os.symlink(target, folder / name)
    before_base, before = _signature(base), _signature(folder)
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        with _captured_stderr() as err:
            try:
                rc = main([str(a) for a in case.argv])
            except BaseException as exc:  # a crash of the command itself: counted, never hidden
                rc = f"raised {type(exc).__name__}"
    finally:
        os.chdir(cwd)
    text = err["text"].strip()
    lines = text.splitlines()
    after = _signature(folder)
    clean = after == before and _signature(base) == before_base
    one_line = len(lines) == 1 and lines[0].startswith("usdbody") and "Traceback" not in text
    ok = rc in case.codes and one_line and clean
    if case.argv[0] == "validate" and rc == 1:  # findings on stdout, nothing on stderr: "errors found"
        ok = clean and not text
    if not ok and case.may_succeed and rc == 0:
        outs = [p for p in after if p not in before and p.endswith((".usda", ".usdc"))]
        with _captured_stderr():
            ok = all(main(["validate", str(folder / p)]) == 0 for p in outs) and _signature(base) == before_base
    return ok, rc, text


# --- the corpus --------------------------------------------------------------------


def _prepare(base: Path) -> dict:
    """Shared valid inputs in ``base``: template, model, a rigged body, its variants, mesh files, a BVH."""
    from usdbody.cli import main
    from usdbody.meshfiles import write_obj
    from usdbody.usdio import skel as skel_io

    base.mkdir(parents=True, exist_ok=True)
    with _captured_stderr():
        shutil.copy(SAMPLE / "template.usda", base / "template.usda")
        steps = [["fit", "--template", base / "template.usda", "--examples", EXAMPLES, "--out", base / "model.usdc"],
                 ["rig", EXAMPLES, "--body", "female_000", "--template", base / "template.usda",
                  "--out", base / "anna.usda"],
                 ["rig", EXAMPLES, "--body", "female_000", "--template", base / "template.usda",
                  "--out", base / "anna.usdc"],
                 ["modify", base / "model.usdc", base / "anna.usda", "--variant", "heavy:fat_percent=30",
                  "--out", base / "shapes.usda"]]
        for argv in steps:
            assert main([str(a) for a in argv]) == 0, argv
    t = skel_io.read_template(base / "template.usda")
    anna = skel_io.read_template(base / "anna.usda")
    write_obj(base / "anna.obj", anna.points, t.face_vertex_counts, t.face_vertex_indices)
    (base / "anna.ply").write_bytes(_ply(anna.points, t.face_vertex_counts, t.face_vertex_indices))
    (base / "walk.bvh").write_text(_bvh(["pelvis", "spine_01", "spine_02", "neck_01"]))
    return {k: (base / k).read_bytes() for k in ("anna.usda", "anna.usdc", "shapes.usda", "anna.obj", "anna.ply",
                                                 "walk.bvh")}


def _ply(points, counts, indices) -> bytes:
    head = (f"ply\nformat ascii 1.0\nelement vertex {len(points)}\nproperty float x\nproperty float y\n"
            f"property float z\nelement face {len(counts)}\nproperty list uchar int vertex_indices\nend_header\n")
    starts = np.concatenate([[0], np.cumsum(counts)])
    return (head + "".join(f"{x:.7g} {y:.7g} {z:.7g}\n" for x, y, z in points)
            + "".join(f"{c} " + " ".join(map(str, indices[a:b])) + "\n"
                      for c, a, b in zip(counts, starts, starts[1:]))).encode()


def _bvh(names, frames: int = 3) -> str:
    lines = ["HIERARCHY", f"ROOT {names[0]}", "{", "  OFFSET 0 0 0",
             "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"]
    for n in names[1:]:
        lines += [f"JOINT {n}", "{", "  OFFSET 0 10 0", "  CHANNELS 3 Zrotation Xrotation Yrotation"]
    lines += ["End Site", "{", "  OFFSET 0 10 0", "}"] + ["}"] * len(names)
    n = 6 + 3 * (len(names) - 1)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0416667"]
    lines += [" ".join(str((k * 7 + f) % 11 - 5) for k in range(n)) for f in range(frames)]
    return "\n".join(lines) + "\n"


def _corrupt(data: bytes, rng: random.Random, kind: str) -> bytes:
    b = bytearray(data)
    i = rng.randrange(len(b))
    if kind == "truncate":
        return bytes(b[:i])
    if kind == "flip":
        for _ in range(rng.randint(1, 4)):
            j = rng.randrange(len(b))
            b[j] ^= 1 << rng.randrange(8)
        return bytes(b)
    if kind == "latin1":
        return bytes(b[:i] + "caf\xe9".encode("latin-1") + b[i:])
    if kind == "delete":
        return bytes(b[:i] + b[i + rng.randint(1, 200):])
    if kind == "nul":
        return bytes(b[:i] + b"\0" * rng.randint(1, 8) + b[i:])
    raise ValueError(kind)


def _pxr_edit(src: bytes, fn, suffix=".usda") -> bytes:
    """``src`` (a rigged asset's bytes) with ``fn(stage, root)`` applied through pxr."""
    from pxr import Usd

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"in{suffix}"
        p.write_bytes(src)
        stage = Usd.Stage.Open(str(p))
        fn(stage, stage.GetDefaultPrim())
        out = Path(d) / f"out{suffix}"
        stage.GetRootLayer().Export(str(out))
        return out.read_bytes()


def _rig_edits():
    from pxr import Gf, UsdGeom, UsdSkel, Vt

    def skel(root):
        return UsdSkel.Skeleton(root.GetChild("Skeleton"))

    def mesh(root):
        return UsdGeom.Mesh(root.GetChild("Body"))

    def matrices(attr, fn):
        m = np.array(attr.Get(), dtype=np.float64)
        fn(m)
        attr.Set(Vt.Matrix4dArray.FromNumpy(m))

    def points(root, fn):
        p = np.array(mesh(root).GetPointsAttr().Get(), dtype=np.float32)
        mesh(root).GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(fn(p).astype(np.float32)))

    def ints(attr, fn):
        a = np.array(attr.Get(), dtype=np.int32)
        fn(a)
        attr.Set(Vt.IntArray.FromNumpy(a))

    def weights(root, fn):
        pv = UsdSkel.BindingAPI(mesh(root)).GetJointWeightsPrimvar()
        pv.Set(Vt.FloatArray.FromNumpy(fn(np.array(pv.Get(), dtype=np.float32)).astype(np.float32)))

    def setitem(index, value):
        return lambda m: m.__setitem__(index, value)

    return {
        "bind_singular": lambda s, r: matrices(skel(r).GetBindTransformsAttr(), setitem((5, slice(None), slice(None)), 0)),
        "bind_nan": lambda s, r: matrices(skel(r).GetBindTransformsAttr(), setitem((5, 0, 0), np.nan)),
        "rest_nan": lambda s, r: matrices(skel(r).GetRestTransformsAttr(), setitem((7, 3, 1), np.nan)),
        "rest_inf": lambda s, r: matrices(skel(r).GetRestTransformsAttr(), setitem((3, 0, 0), np.inf)),
        "points_zero": lambda s, r: points(r, lambda p: p * 0),
        "points_nan": lambda s, r: points(r, lambda p: np.where(np.arange(len(p))[:, None] == 9, np.nan, p)),
        "point_3e38": lambda s, r: points(r, lambda p: np.where(np.arange(len(p))[:, None] == 100, 3e38, p)),
        "points_flat": lambda s, r: points(r, lambda p: p * [1, 1, 0]),
        "geom_bind_zero": lambda s, r: UsdSkel.BindingAPI(mesh(r)).GetGeomBindTransformAttr().Set(Gf.Matrix4d(0.0)),
        "weights_x2": lambda s, r: weights(r, lambda w: w * 2),
        "weights_negative": lambda s, r: weights(r, lambda w: -w),
        "weights_nan": lambda s, r: weights(r, lambda w: np.where(np.arange(len(w)) == 4, np.nan, w)),
        "joint_index_999": lambda s, r: ints(UsdSkel.BindingAPI(mesh(r)).GetJointIndicesPrimvar().GetAttr(),
                                             setitem(40, 999)),
        "joint_index_negative": lambda s, r: ints(UsdSkel.BindingAPI(mesh(r)).GetJointIndicesPrimvar().GetAttr(),
                                                  setitem(40, -1)),
        "face_index_1e6": lambda s, r: ints(mesh(r).GetFaceVertexIndicesAttr(), setitem(10, 1_000_000)),
        "face_counts_short": lambda s, r: ints(mesh(r).GetFaceVertexCountsAttr(), setitem(0, 2)),
        "mpu_zero": lambda s, r: UsdGeom.SetStageMetersPerUnit(s, 0.0),
        "mpu_negative": lambda s, r: UsdGeom.SetStageMetersPerUnit(s, -1.0),
        "points_dropped": lambda s, r: points(r, lambda p: p[:-10]),
        "no_joints": lambda s, r: skel(r).GetJointsAttr().Set(Vt.TokenArray([])),
        "bind_count": lambda s, r: skel(r).GetBindTransformsAttr().Set(
            Vt.Matrix4dArray.FromNumpy(np.array(skel(r).GetBindTransformsAttr().Get())[:-2])),
    }


def build_cases(base: Path, valid: dict, seed: int = 12) -> list:
    rng = random.Random(seed)
    T, M = base / "template.usda", base / "model.usdc"
    cases = []

    def add(category, name, argv, files=None, codes=(2,), **kw):
        cases.append(Case(category, name, argv, files or {}, codes, **kw))

    # Output protection: --out is an input, a link to one, a path through '..', or a layer one pulls in.
    wrap_sub = b'#usda 1.0\n(\n    subLayers = [@./anna.usda@]\n)\n'
    wrap_ref = b'#usda 1.0\n(\n    defaultPrim = "W"\n)\ndef "W" (references = @./anna.usda@) {}\n'
    for label, wrap in (("sublayer", wrap_sub), ("reference", wrap_ref)):
        files = {"anna.usda": valid["anna.usda"], "wrap.usda": wrap, "shapes.usda": valid["shapes.usda"],
                 "wrap_shapes.usda": wrap.replace(b"anna.usda", b"shapes.usda")}
        add("output protection", f"rig over a {label}", ["rig", "wrap.usda", "--template", T, "--out", "anna.usda"], files)
        add("output protection", f"modify over a {label}", ["modify", M, "wrap.usda", "--variant", "a:fat_percent=30",
                                                             "--out", "anna.usda"], files)
        add("output protection", f"animate over a {label}", ["animate", "wrap_shapes.usda", "--animation", WALK,
                                                              "--out", "shapes.usda"], files)
        add("output protection", f"export-variant over a {label}", ["export-variant", "wrap_shapes.usda", "--variant",
                                                                     "heavy", "--out", "shapes.usda"], files)
    for how, out in (("same path", "anna.usda"), ("dot-dot", "sub/../anna.usda"), ("symlink", "link.usda")):
        files = {"anna.usda": valid["anna.usda"], "sub/keep.txt": b"", "anna.obj": valid["anna.obj"]}
        links = {"link.usda": "anna.usda"}
        add("output protection", f"rig --out input ({how})", ["rig", "anna.usda", "--template", T, "--out", out],
            files, links=links)
        add("output protection", f"modify --out input ({how})", ["modify", M, "anna.usda", "--variant",
                                                                  "a:fat_percent=30", "--out", out], files, links=links)
        add("output protection", f"animate --out input ({how})", ["animate", "anna.usda", "--animation", WALK,
                                                                   "--out", out], files, links=links)
    for out in ("template.usda", "model.usdc"):
        add("output protection", f"synthesize --out {out}", ["synthesize", M, "--set", "fat_percent=30", "--out",
                                                             base / out])
    add("output protection", "fit --out its template", ["fit", "--template", T, "--examples", EXAMPLES, "--out", T])
    add("output protection", "fit --out its examples", ["fit", "--template", T, "--examples", EXAMPLES, "--out",
                                                        EXAMPLES])
    add("output protection", "modify --out the model's template", ["modify", M, base / "anna.usda", "--variant",
                                                                   "a:fat_percent=30", "--out", T])
    add("output protection", "import-meshes --out a mesh", ["import-meshes", "anna.obj", "--template", T, "--sex", "female", "--out",
                                                            "anna.obj"], {"anna.obj": valid["anna.obj"]})

    # USD files corrupted byte by byte, each given to several commands.
    commands = {
        "measure": lambda f: ["measure", f],
        "validate": lambda f: ["validate", f],
        "rig": lambda f: ["rig", f, "--template", T, "--out", "out.usda"],
        "modify": lambda f: ["modify", M, f, "--variant", "a:fat_percent=30", "--out", "out.usda"],
        "animate": lambda f: ["animate", f, "--animation", WALK, "--out", "out.usda"],
        "preview": lambda f: ["preview", f, "--out", "out.png"],
    }
    for src in ("anna.usda", "anna.usdc"):
        kinds = ["truncate", "flip", "delete", "nul"] + (["latin1"] if src.endswith("a") else [])
        for k in range(24):
            kind = kinds[k % len(kinds)]
            data = _corrupt(valid[src], rng, kind)
            for cmd, argv in commands.items():
                add("USD bytes", f"{src} {kind} #{k} -> {cmd}", argv(src), {src: data}, codes=(1, 2) if cmd ==
                    "validate" else (2,), may_succeed=True)

    # Rigged bodies that parse but are corrupt.
    for name, fn in _rig_edits().items():
        data = _pxr_edit(valid["anna.usda"], fn)
        for cmd in ("measure", "rig", "modify", "animate"):
            add("corrupt rig", f"{name} -> {cmd}", commands[cmd]("bad.usda"), {"bad.usda": data})
        add("corrupt rig", f"{name} -> validate", ["validate", "bad.usda"], {"bad.usda": data}, codes=(1, 2))

    # Composition errors.
    arcs = {
        "missing sublayer": b'#usda 1.0\n(\n    subLayers = [@./missing.usda@]\n)\n',
        "self sublayer": b'#usda 1.0\n(\n    subLayers = [@./bad.usda@]\n)\n',
        "missing reference": b'#usda 1.0\n(\n    defaultPrim = "W"\n)\ndef "W" (references = @./missing.usda@) {}\n',
        "self reference": b'#usda 1.0\n(\n    defaultPrim = "W"\n)\ndef "W" (references = @./bad.usda@) {}\n',
        "missing payload": b'#usda 1.0\n(\n    defaultPrim = "W"\n)\ndef "W" (payload = @./missing.usda@) {}\n',
        "cycle": b'#usda 1.0\n(\n    subLayers = [@./other.usda@]\n)\n',
    }
    other = b'#usda 1.0\n(\n    subLayers = [@./bad.usda@]\n)\n'
    for name, text in arcs.items():
        for cmd, argv in commands.items():
            add("composition", f"{name} -> {cmd}", argv("bad.usda"), {"bad.usda": text, "other.usda": other})
        add("composition", f"{name} -> fit", ["fit", "--template", "bad.usda", "--examples", EXAMPLES, "--out",
                                              "out.usdc"], {"bad.usda": text, "other.usda": other})
        add("composition", f"{name} -> report", ["report", "bad.usda", "--out", "rep"],
            {"bad.usda": text, "other.usda": other})

    # OBJ and PLY bodies.
    mesh_cmds = {
        "measure": lambda f: ["measure", f, "--template", T, "--sex", "female"],
        "rig": lambda f: ["rig", f, "--template", T, "--sex", "female", "--out", "out.usda"],
        "import-meshes": lambda f: ["import-meshes", f, "--template", T, "--sex", "female", "--out", "out.usdc"],
    }
    obj_lines = valid["anna.obj"].decode().splitlines(keepends=True)
    first_v = next(i for i, ln in enumerate(obj_lines) if ln.startswith("v "))
    first_f = next(i for i, ln in enumerate(obj_lines) if ln.startswith("f "))
    obj_variants = {
        "truncated": valid["anna.obj"][: len(valid["anna.obj"]) // 2],
        "truncated mid-line": valid["anna.obj"][: len(valid["anna.obj"]) * 3 // 4 + 3],
        "vertex 1e300": "".join(obj_lines[:first_v] + ["v 1e300 1e300 1e300\n"] + obj_lines[first_v + 1:]).encode(),
        "vertex nan": "".join(obj_lines[:first_v] + ["v nan 0 0\n"] + obj_lines[first_v + 1:]).encode(),
        "face index 1e6": "".join(obj_lines[:first_f] + ["f 1 2 1000000\n"] + obj_lines[first_f + 1:]).encode(),
        "no faces": "".join(ln for ln in obj_lines if not ln.startswith("f ")).encode(),
        "empty": b"",
        "binary junk": bytes(rng.randrange(256) for _ in range(4000)),
    }
    for k in range(8):
        obj_variants[f"flipped #{k}"] = _corrupt(valid["anna.obj"], rng, "flip")
    ply_text = valid["anna.ply"].decode()
    ply_variants = {
        "no x property": ply_text.replace("property float x\n", "", 1).encode(),
        "vertex count too big": ply_text.replace("element vertex 13380", "element vertex 99999999", 1).encode(),
        "face count too big": ply_text.replace("element face ", "element face 9", 1).encode(),
        "truncated": valid["anna.ply"][: len(valid["anna.ply"]) // 3],
        "bad format": ply_text.replace("format ascii 1.0", "format weird 9.9", 1).encode(),
        "header only": ply_text.split("end_header\n")[0].encode() + b"end_header\n",
    }
    for suffix, variants in ((".obj", obj_variants), (".ply", ply_variants)):
        for name, data in variants.items():
            for cmd, argv in mesh_cmds.items():
                add("mesh files", f"{suffix} {name} -> {cmd}", argv(f"body{suffix}"), {f"body{suffix}": data},
                    # A PLY header that over-counts its faces still yields the right body from trimesh.
                    may_succeed=name.startswith("flipped") or name == "face count too big")

    # BVH motions.
    bvh = valid["walk.bvh"].decode()
    deep = _bvh([f"j{k}" for k in range(3000)], frames=1)
    bvh_variants = {"nested 3000 deep": deep.encode(), "empty": b"", "no MOTION": bvh.split("MOTION")[0].encode(),
                    "frames 0": bvh.replace("Frames: 3", "Frames: 0").encode(),
                    "frames 1e9": bvh.replace("Frames: 3", "Frames: 1000000000").encode(),
                    "frame time -1": bvh.replace("Frame Time: 0.0416667", "Frame Time: -1").encode(),
                    "offset 1e300": bvh.replace("OFFSET 0 10 0", "OFFSET 0 1e300 0", 1).encode(),
                    "channels 99": bvh.replace("CHANNELS 3", "CHANNELS 99", 1).encode(),
                    "value nan": bvh.replace("\n-5 ", "\nnan ", 1).encode(),
                    "latin-1 name": bvh.replace("neck_01", "n\xe9ck").encode("latin-1")}
    for k in range(40):
        bvh_variants[f"corrupt #{k}"] = _corrupt(valid["walk.bvh"], rng, ["truncate", "flip", "delete"][k % 3])
    for name, data in bvh_variants.items():
        add("BVH", name, ["animate", base / "shapes.usda", "--animation", "m.bvh", "--out", "out.usda"], {"m.bvh": data},
            may_succeed=name.startswith("corrupt"))

    # MakeHuman sources: one file replaced, the rest linked from the sample.
    mh = SAMPLE / "makehuman"
    groups = (mh / "mesh_metadata" / "basemesh_vertex_groups.json").read_bytes()
    target = mh / "targets" / "macrodetails" / "african-female-young.target.gz"  # the default human uses it
    mh_variants = {
        ("mesh_metadata/basemesh_vertex_groups.json", "range 999999999"): json.dumps({"body": [[0, 999999999]]}).encode(),
        ("mesh_metadata/basemesh_vertex_groups.json", "malformed"): groups[: len(groups) // 2],
        ("mesh_metadata/basemesh_vertex_groups.json", "not an object"): b"[1, 2, 3]",
        ("mesh_metadata/basemesh_vertex_groups.json", "negative range"): json.dumps({"body": [[5, -3]]}).encode(),
        ("3dobjs/base.obj", "truncated"): (mh / "3dobjs" / "base.obj").read_bytes()[:500_000],
        ("3dobjs/base.obj", "empty"): b"",
        (f"targets/macrodetails/{target.name}", "truncated gzip"): target.read_bytes()[:40],
        (f"targets/macrodetails/{target.name}", "index 1e308"): gzip.compress(b"1e308 0 0 0\n", mtime=0),
        (f"targets/macrodetails/{target.name}", "not gzip"): b"0 1 2 3\n",
    }
    for (rel, name), data in mh_variants.items():
        add("MakeHuman", f"{rel.split('/')[-1]} {name}", ["import-makehuman", "--source", "mh", "--no-regressor",
                                                          "--out", "out.usda"], {f"mh/{rel}": data},
            links=_mh_links(mh, rel))

    # Numbers on the command line.
    bad = ["nan", "inf", "-inf", "-1", "0", "1e308", "abc"]
    numeric = [
        (lambda v: ["rig", base / "anna.obj", "--template", T, "--sex", "female", "--mesh-scale", v, "--out", "o.usda"],
         "rig --mesh-scale"),
        (lambda v: ["measure", base / "anna.obj", "--template", T, "--sex", "female", "--mesh-scale", v],
         "measure --mesh-scale"),
        (lambda v: ["modify", M, base / "anna.obj", "--sex", "female", "--variant", "a:fat_percent=30",
                    "--mesh-scale", v, "--out", "o.usda"], "modify --mesh-scale"),
        (lambda v: ["import-meshes", base / "anna.obj", "--template", T, "--sex", "female", "--scale", v,
                    "--out", "o.usdc"],
         "import-meshes --scale"),
        (lambda v: ["animate", base / "shapes.usda", "--animation", base / "walk.bvh", "--bvh-scale", v,
                    "--out", "o.usda"], "animate --bvh-scale"),
        (lambda v: ["animate", base / "shapes.usda", "--animation", WALK, "--root-scale", v, "--out", "o.usda"],
         "animate --root-scale"),
        (lambda v: ["modify", M, base / "anna.usda", "--variant", f"a:fat_percent={v}", "--allow-extrapolation",
                    "--out", "o.usda"], "modify fat_percent"),
        (lambda v: ["modify", M, base / "anna.usda", "--variant", f"a:stature_cm={v}", "--allow-extrapolation",
                    "--out", "o.usda"], "modify stature_cm"),
        (lambda v: ["modify", M, base / "anna.usda", "--source", f"fat_percent={v}", "--variant", "a:fat_percent=30",
                    "--allow-extrapolation", "--out", "o.usda"], "modify --source"),
        (lambda v: ["synthesize", M, "--set", f"stature_cm={v}", "--allow-extrapolation", "--out", "o.usda"],
         "synthesize --set"),
        (lambda v: ["fit", "--template", T, "--examples", EXAMPLES, "--calibrate", f"stature_cm~fat_percent={v}e300",
                    "--out", "o.usdc"], "fit --calibrate slope"),
        (lambda v: ["preview", base / "anna.usda", "--frame", v, "--out", "o.png"], "preview --frame"),
        (lambda v: ["population", "--source", SAMPLE / "makehuman", "--count", f"{v}00000000" if v[0].isdigit() else v,
                    "--sex", "female", "--seed", "1", "--out", "o.usdc"], "population --count"),
    ]
    for make, label in numeric:
        for v in bad:
            if label == "preview --frame" and v in ("-1", "0", "1e308"):
                continue  # any finite time code is a valid frame
            if label == "fit --calibrate slope" and v == "0":
                continue  # 0e300 is the paper's own constraint
            add("numbers", f"{label} {v}", make(v))
    for v in ("-1000", "1e6", "-500", "400"):
        add("numbers", f"modify --allow-extrapolation stature_cm={v}", ["modify", M, base / "anna.usda", "--variant",
                                                                        f"a:stature_cm={v}", "--allow-extrapolation",
                                                                        "--out", "o.usda"])
    return cases


def _mh_links(mh: Path, replaced: str) -> dict:
    """mh/<file> -> the sample's file, for every file of the sample MakeHuman source but ``replaced``."""
    return {f"mh/{p.relative_to(mh).as_posix()}": str(p) for p in sorted(mh.rglob("*"))
            if p.is_file() and p.relative_to(mh).as_posix() != replaced}


def summary(results) -> str:
    cats = {}
    for case, ok, _, _ in results:
        n, c = cats.get(case.category, (0, 0))
        cats[case.category] = (n + 1, c + ok)
    lines = ["| category | cases | correct |", "|---|---|---|"]
    for cat, (n, c) in cats.items():
        lines.append(f"| {cat} | {n} | {c} |")
    total = len(results)
    good = sum(ok for _, ok, _, _ in results)
    lines.append(f"| **all** | **{total}** | **{good}** |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="keep the corpus in this folder (default: a temp folder, removed)")
    ap.add_argument("--table", help="also write the summary table (Markdown) to this file")
    ap.add_argument("--only", nargs="+", metavar="CATEGORY", help="run only these categories")
    ap.add_argument("--seed", type=int, default=12)
    args = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    work = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="usdbody_corpus_"))
    if work.exists() and any(work.iterdir()):
        shutil.rmtree(work)
    t0 = time.perf_counter()
    try:
        base = work / "base"
        valid = _prepare(base)
        cases = build_cases(base, valid, args.seed)
        if args.only:
            cases = [c for c in cases if c.category in args.only]
        results = []
        for i, case in enumerate(cases):
            ok, rc, err = run_case(case, base, work / "cases" / f"{i:04d}")
            results.append((case, ok, rc, err))
            if not ok:
                print(f"NOT OK  [{case.category}] {case.name}: exit {rc}: {err[:300]!r}", flush=True)
        table = summary(results)
        print(f"\n{len(cases)} cases in {time.perf_counter() - t0:.0f} s\n")
        print(table)
        if args.table:
            Path(args.table).write_text(table + "\n")
        return 0 if all(ok for _, ok, _, _ in results) else 1
    finally:
        if not args.out:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
