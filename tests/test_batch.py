"""usdbody batch on an in-process LocalCluster of 2 workers: outputs, failures, resume, broadcast."""

from __future__ import annotations

import json
import os

import pytest

from conftest import SAMPLE

pytest.importorskip("dask.distributed")


def _batch(argv, client, capsys):
    from usdbody.cli import build_parser
    from usdbody.commands import batch

    args = build_parser().parse_args(["batch", *argv, "--json"])
    capsys.readouterr()
    rc = batch.run(args, client=client)
    return rc, json.loads(capsys.readouterr().out)


def _manifest(path, rows):
    cols = ["command", "model", "body", "name", "variants", "exact", "set", "template"]
    path.write_text("\n".join([",".join(cols)] + [",".join(r.get(c, "") for c in cols) for r in rows]) + "\n")
    return path


def _rows(model):
    ex = str(SAMPLE / "examples_female.usdc")
    return [
        {"command": "modify", "model": model, "body": ex, "name": "female_003",
         "variants": "heavy:fat_percent=32;tall:stature_cm=168"},
        {"command": "modify", "model": model, "body": "examples_female", "name": "female_005",
         "variants": "slim:fat_percent=20", "exact": "true"},
        {"command": "modify", "model": model, "body": ex, "name": "female_999", "variants": "slim:fat_percent=20"},
        {"command": "synthesize", "model": model, "name": "average30", "set": "fat_percent=30;stature_cm=165"},
        {"command": "register", "body": "scan.obj", "template": "template"},
    ]


def _unstamped(path) -> str:
    """The file's layer as text without its customLayerData (the batch provenance stamp)."""
    from pxr import Sdf

    layer = Sdf.Layer.OpenAsAnonymous(str(path))
    assert "usdbody:provenance" in layer.customLayerData
    layer.ClearCustomLayerData()
    return layer.ExportToString()


def test_batch_outputs_failures_and_stamp(tmp_path, female_model_path, client, capsys):
    from usdbody.cli import main
    from usdbody.usdio.provenance import read_stamp
    from usdbody.usdio.validate import validate_file

    manifest = _manifest(tmp_path / "jobs.csv", _rows(str(female_model_path)))
    out = tmp_path / "out"
    rc, doc = _batch([str(manifest), "--format", "usda", "--out", str(out)], client, capsys)  # text, on request
    assert rc == 1 and doc["schema"] == "usdbody.batch/1"
    status = {j["name"]: j for j in doc["jobs"]}
    assert [status[n]["status"] for n in ("female_003", "female_005", "average30")] == ["ok"] * 3, status["female_005"]["message"]
    bad = status["female_999"]
    assert bad["status"] == "failed" and bad["row"] == 3 and "female_999" in bad["message"]
    assert bad["file"] == str(manifest) and not (out / "female_999.usda").exists()
    assert status["scan"]["status"] == "failed" and "scan.obj" in status["scan"]["message"]
    assert (doc["ok"], doc["failed"], doc["skipped"]) == (3, 2, 0)
    # The same job run by the command itself writes the same file, apart from the stamp.
    (tmp_path / "ref").mkdir()
    direct = tmp_path / "ref" / "female_005.usda"  # as deep as out/, so the model's relative path matches
    assert main(["modify", str(female_model_path), str(SAMPLE / "examples_female.usdc"), "--body", "female_005",
                 "--variant", "slim:fat_percent=20", "--exact", "--out", str(direct)]) == 0
    from pxr import Sdf

    assert _unstamped(out / "female_005.usda") == Sdf.Layer.OpenAsAnonymous(str(direct)).ExportToString()
    assert read_stamp(out / "female_005.usda")["hash"] == status["female_005"]["hash"]
    assert not [f for f in validate_file(out / "female_003.usda") if f.severity == "error"]
    assert sorted(os.listdir(out)) == ["average30.usda", "female_003.usda", "female_005.usda"]  # no temp files


def test_a_pending_stamp_is_written_with_the_layer_it_names(tmp_path):
    """stamping(path) puts the stamp into the layer save_layer writes to that path (one write, no
    read back), and into no other; the file equals stamp() applied afterwards."""
    from pxr import Sdf

    from usdbody.usdio.provenance import read_stamp, stamp, stamping
    from usdbody.usdio.stage import save_layer

    def layer():
        made = Sdf.Layer.CreateAnonymous(".usda")
        Sdf.CreatePrimInLayer(made, "/Body").specifier = Sdf.SpecifierDef
        return made

    fields = {"hash": "abc", "row": 7}
    with stamping(tmp_path / "a.usdc", fields) as state:
        save_layer(layer(), tmp_path / "other.usdc")
        assert not state["done"]
        save_layer(layer(), tmp_path / "a.usdc")
        assert state["done"]
    save_layer(layer(), tmp_path / "b.usdc")  # after the block: unstamped
    assert read_stamp(tmp_path / "other.usdc") is None and read_stamp(tmp_path / "b.usdc") is None
    assert read_stamp(tmp_path / "a.usdc") == {"hash": "abc", "row": "7"}
    stamp(tmp_path / "b.usdc", fields)
    assert (tmp_path / "a.usdc").read_bytes() == (tmp_path / "b.usdc").read_bytes()


def test_resume_after_interrupted_run(tmp_path, female_model_path, client, capsys):
    manifest = _manifest(tmp_path / "jobs.csv", _rows(str(female_model_path))[:2] + _rows(str(female_model_path))[3:4])
    out = tmp_path / "out"  # the default format, crate files
    rc, first = _batch([str(manifest), "--out", str(out)], client, capsys)
    assert rc == 0 and first["ok"] == 3
    kept = (out / "female_003.usdc").stat().st_mtime_ns
    # What a killed run leaves: one output missing with its temp file behind, one torn file.
    os.replace(out / "female_005.usdc", out / ".female_005.abc123.usdc")
    text = (out / "average30.usdc").read_bytes()
    (out / "average30.usdc").write_bytes(text[: len(text) // 3])
    rc, doc = _batch([str(manifest), "--resume", "--out", str(out)], client, capsys)
    assert rc == 0
    assert {j["name"]: j["status"] for j in doc["jobs"]} == {"female_003": "skipped", "female_005": "ok",
                                                             "average30": "ok"}
    assert (out / "female_003.usdc").stat().st_mtime_ns == kept
    assert (out / "average30.usdc").read_bytes() == text  # rewritten whole, byte for byte
    try:
        from test_nvidia_validate import nvidia
    except pytest.skip.Exception:
        nvidia = None  # the validate extra is not installed
    for name in ("female_003.usdc", "average30.usdc") if nvidia else ():
        failures, warnings, report = nvidia(out / name)
        assert (failures, warnings) == (0, 0), report[-3000:]
    # A changed row (another target) has another hash: resume runs it again.
    manifest.write_text(manifest.read_text().replace("fat_percent=20", "fat_percent=21"))
    rc, doc = _batch([str(manifest), "--resume", "--out", str(out)], client, capsys)
    assert {j["name"]: j["status"] for j in doc["jobs"]}["female_005"] == "ok" and doc["skipped"] == 2


def test_json_manifest_and_model_sent_once(tmp_path, female_model_path, client, capsys, monkeypatch):
    import usdbody.usdio.model as model_io

    calls = []
    real = model_io.read_model
    monkeypatch.setattr(model_io, "read_model", lambda p: calls.append(p) or real(p))
    rows = [{"command": "modify", "model": str(female_model_path), "body": str(SAMPLE / "examples_female.usdc"),
             "name": f"female_0{i:02d}", "variants": [f"v:fat_percent={20 + i}"], "exact": False} for i in range(4)]
    manifest = tmp_path / "jobs.json"
    manifest.write_text(json.dumps(rows))
    rc, doc = _batch([str(manifest), "--out", str(tmp_path / "o")], client, capsys)
    assert rc == 0 and doc["ok"] == 4
    assert len(calls) <= 2  # the client's plan and broadcast, never once per job


def test_a_later_batch_reuses_the_workers_first_copy_of_the_model(tmp_path, female_model_path, client, capsys,
                                                                  monkeypatch):
    """Each batch reads and sends the model afresh; a worker that has the same bytes' model already
    keeps that object (and the caches built on it), and the outputs do not change."""
    from usdbody.bulk import batch as batch_mod
    from usdbody.bulk import cache

    loaded = []  # what the client read and sent, batch by batch
    real = batch_mod.load_shared
    monkeypatch.setattr(batch_mod, "load_shared", lambda models: loaded.append(real(models)) or loaded[-1])
    monkeypatch.setattr(cache, "_INTERNED", {})
    rows = [{"command": "modify", "model": str(female_model_path), "body": str(SAMPLE / "examples_female.usdc"),
             "name": f"female_0{i:02d}", "variants": f"v:fat_percent={24 + i}"} for i in range(3)]
    manifest = _manifest(tmp_path / "jobs.csv", rows)
    outs, kept = [], []
    for k in range(2):
        rc, doc = _batch([str(manifest), "--out", str(tmp_path / f"o{k}")], client, capsys)
        assert rc == 0 and doc["ok"] == 3
        outs.append([_unstamped(tmp_path / f"o{k}" / f"female_0{i:02d}.usdc") for i in range(3)])
        assert len(cache._INTERNED) == 1
        kept.append(next(iter(cache._INTERNED.values())))
    first, second = (next(iter(shared.values())) for shared in loaded)
    assert second[1] is not first[1]  # the second batch read and sent a new template object ...
    assert kept[1] is kept[0] and kept[0][1] is first[1]  # ... and the workers kept the first
    assert outs[0] == outs[1]


def _tagged(job, shared):
    if job["i"] == 5:
        raise RuntimeError("a fault outside guarded: the whole task is lost")
    return {"status": "ok", "i": job["i"], "shared": shared}


def test_jobs_go_in_chunks_that_keep_each_jobs_result_and_object(client):
    """run_jobs groups consecutive jobs on one shared object into tasks of chunk_sizes jobs, which
    shrink to single jobs at the end; every job gets its own result in order, with its own shared
    object, and a task that dies fails only its own jobs."""
    from usdbody.bulk.runner import chunk_sizes, run_jobs

    assert chunk_sizes(40, 2) == [8, 8, 6, 5, 4, 3, 2, 1, 1, 1, 1]
    for n, threads in [(1, 2), (12, 2), (1000, 50), (10_000, 2), (5, 0)]:
        sizes = chunk_sizes(n, threads)
        assert sum(sizes) == n and max(sizes) <= 8 and sizes[-1] == 1 and sizes == sorted(sizes, reverse=True)
    keys = ["a"] * 7 + ["b"] * 3 + ["a"] * 2
    jobs = [{"i": i, "shared": k} for i, k in enumerate(keys)]
    results = run_jobs(client, _tagged, jobs, {"a": "object A", "b": "object B"}, progress=False)
    lost = [i for i, r in enumerate(results) if r["status"] != "ok"]  # job 5 kills its task
    assert 5 in lost and lost == list(range(lost[0], lost[-1] + 1)) and len(lost) <= chunk_sizes(12, 2)[0]
    assert len(lost) > 1 and {keys[i] for i in lost} == {"a"}  # more than the job itself: a whole task
    for i, (k, r) in enumerate(zip(keys, results)):
        if i in lost:
            assert r["status"] == "failed" and "worker error" in r["message"] and "whole task" in r["message"], r
        else:
            assert r == {"status": "ok", "i": i, "shared": f"object {k.upper()}"}, r


def test_interned_keeps_the_first_object_of_a_few_ids():
    from usdbody.bulk.cache import _INTERNED, interned

    first, again = object(), object()
    assert interned("test-a", first) is first and interned("test-a", again) is first
    for k in range(4):
        interned(f"test-other-{k}", object())
    assert interned("test-a", again) is again  # the oldest id went first
    assert len(_INTERNED) <= 4


def test_register_rows(tmp_path, client, capsys):
    from usdbody.usdio import examples as examples_io

    manifest = _manifest(tmp_path / "scans.csv", [{"command": "register", "body": "scan_anna", "template": "template"}])
    rc, doc = _batch([str(manifest), "--out", str(tmp_path / "o")], client, capsys)
    assert rc == 0 and doc["jobs"][0]["status"] == "ok", doc["jobs"][0]["message"]
    bodies = examples_io.read_examples(tmp_path / "o" / "scan_anna.usdc")  # the body column's stem
    assert list(bodies.names) == ["anna"] and bodies.provenance[0]["source_file"].endswith("anna.ply")


@pytest.mark.parametrize("rows, needle", [
    ([{"command": "modify", "model": "m.usdc", "body": "b.usda", "variants": "a:fat_percent=1", "colour": "red"}],
     "column 'colour' is not an option"),
    ([{"command": "modify", "model": "m.usdc", "body": "b.usda", "variants": "a:fat_percent=1", "exact": "maybe"}],
     "expected true or false"),
    ([{"command": "explode", "model": "m.usdc"}], "command 'explode'"),
])
def test_bad_rows_are_reported(tmp_path, rows, needle):
    from usdbody.bulk.manifest import job_of

    job = job_of({"name": "", "set": "", **rows[0]}, 1, tmp_path)
    assert job.error and needle in job.error


def test_bad_manifest_is_a_usage_error(tmp_path, capsys):
    from conftest import assert_cli_fails

    bad = tmp_path / "jobs.json"
    bad.write_text('{"command": "modify"}')
    assert_cli_fails(["batch", str(bad), "--out", str(tmp_path / "o")], tmp_path / "o", capsys, "list of objects")


def _usd_thread_limit():
    from pxr import Work

    return Work.GetConcurrencyLimit()


def test_local_workers_run_without_dasks_slow_defaults(monkeypatch):
    """The worker processes that dask_client starts have neither Dask's MALLOC_TRIM_THRESHOLD_ nor
    its statistical profiler, and hold USD's pool to one thread; a cluster whose workers lack that
    (as a farm with the defaults) is told so on stderr when usdbody connects to it with --scheduler."""
    import dask
    import distributed

    from usdbody.bulk.runner import dask_client, slow_settings

    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    said = []
    with dask_client(workers=1, dashboard=False, say=said.append) as c:
        assert list(c.run(slow_settings).values()) == [[]]
        assert list(c.run(_usd_thread_limit).values()) == [1]
        assert list(c.run(os.getpid).values())[0] != os.getpid()  # a process of its own, spawned
    with dask.config.set({"distributed.worker.profile.enabled": True}):
        cluster = distributed.LocalCluster(n_workers=1, threads_per_worker=1, host="127.0.0.1",
                                           dashboard_address="127.0.0.1:0")
        try:
            with dask_client(scheduler=cluster.scheduler_address, say=said.append) as c:
                found = list(c.run(slow_settings).values())[0]
        finally:
            cluster.close()
            os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)  # Dask's nanny sets it in this process too
    assert "MALLOC_TRIM_THRESHOLD_=65536" in found and "distributed.worker.profile.enabled" in found
    assert ("PXR_WORK_THREAD_LIMIT unset" in found) == (os.environ.get("PXR_WORK_THREAD_LIMIT") is None), found
    assert "MALLOC_TRIM_THRESHOLD_=65536" in said[-1] and "slow each job" in said[-1], said
