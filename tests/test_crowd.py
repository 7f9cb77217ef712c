"""usdbody crowd on an in-process LocalCluster of 2 workers: distinct, measured, valid, deterministic."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

pytest.importorskip("dask.distributed")


def _crowd(argv, client, capsys):
    from usdbody.cli import build_parser
    from usdbody.commands import crowd

    args = build_parser().parse_args(["crowd", *argv, "--json"])
    capsys.readouterr()
    assert crowd.run(args, client=client) == 0
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def small_crowd(tmp_path_factory, female_model_path, client):
    out = tmp_path_factory.mktemp("crowd")
    from usdbody.cli import build_parser
    from usdbody.commands import crowd

    args = build_parser().parse_args(["crowd", str(female_model_path), "--count", "8", "--set", "fat_percent=28±4",
                                      "stature_cm=163+-6", "--seed", "5", "--variant", "heavy:fat_percent=34",
                                      "--out", str(out)])
    assert crowd.run(args, client=client) == 0
    return out


def _points(path, variant="original"):
    from usdbody.usdio import skel as skel_io

    return skel_io.read_template(path).points


def test_people_are_distinct_measured_and_valid(small_crowd, female_model, sample_template):
    from usdbody.method.modifier import measure_params
    from usdbody.usdio.validate import validate_file

    rows = list(csv.DictReader(open(small_crowd / "index.csv")))
    assert [r["name"] for r in rows] == [f"person_{i:03d}" for i in range(8)]
    pts = np.stack([_points(small_crowd / r["file"]) for r in rows])
    d = pts[:, None] - pts[None]
    rms = np.sqrt((d ** 2).sum(-1).mean(-1))[np.triu_indices(8, 1)]
    assert rms.min() > 0.005, rms.min()
    tol = np.array([0.2, 0.002, 0.2])  # modify's --exact tolerances
    for r, p in zip(rows, pts):
        measured = measure_params(female_model, sample_template, p, "female")  # measured again, independently
        drawn = np.array([float(r[f"drawn_{q}"]) for q in female_model.parameter_names])
        logged = np.array([float(r[f"measured_{q}"]) for q in female_model.parameter_names])
        np.testing.assert_allclose(logged, measured, rtol=1e-5)
        assert np.all(np.abs(measured - drawn) <= tol * 1.5), (measured, drawn)
    for r in rows[:3]:
        assert not [f for f in validate_file(small_crowd / r["file"]) if f.severity == "error"], r["file"]
    from pxr import Sdf

    assert rows[0]["file"] == "person_000.usdc"  # crate files by default
    text = Sdf.Layer.OpenAsAnonymous(str(small_crowd / "person_000.usdc")).ExportToString()
    assert 'variantSet "bodyShape"' in text and '"heavy"' in text and "skel:skeleton" in text
    png = (small_crowd / "contact_sheet.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_seed_gives_the_same_people(small_crowd, female_model_path, client, capsys, tmp_path):
    doc = _crowd([str(female_model_path), "--count", "3", "--set", "fat_percent=28±4", "stature_cm=163+-6",
                  "--seed", "5", "--variant", "heavy:fat_percent=34", "--out", str(tmp_path / "a")], client, capsys)
    assert doc["count"] == 3
    other = _crowd([str(female_model_path), "--count", "3", "--set", "fat_percent=28±4", "stature_cm=163+-6",
                    "--seed", "5", "--variant", "heavy:fat_percent=34", "--out", str(tmp_path / "b")],
                   client, capsys)
    for i in range(3):
        assert (tmp_path / "a" / f"person_{i:03d}.usdc").read_bytes() == \
            (tmp_path / "b" / f"person_{i:03d}.usdc").read_bytes()
    for f in ("index.csv", "contact_sheet.png"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes()
    assert other["seed"] == 5


def test_draws_reproduce_the_distribution(female_model):
    """Many draws: means and SDs and a correlation from a survey-style table come back."""
    from usdbody.bulk.crowd import distribution, draw_people

    dist = distribution(female_model, {"fat_percent": (27.0, 4.0), "stature_cm": (162.0, 6.0)},
                        {("fat_percent", "stature_cm"): 0.3})
    x, r = draw_people(female_model, dist, 4000, 1)
    assert np.all(np.abs(x.mean(0) - dist.means) < 0.01 * dist.sds), (x.mean(0), dist.means)
    np.testing.assert_allclose(x.std(0, ddof=1), dist.sds, rtol=0.02)
    assert abs(np.corrcoef(x[:, 0], x[:, 2])[0, 1] - 0.3) < 0.05
    for seed in range(3):  # a crowd of 100, moment-matched (a redraw beyond 3 model SDs aside)
        x, _ = draw_people(female_model, dist, 100, seed)
        assert np.all(np.abs(x.mean(0) - dist.means) < 0.05 * dist.sds), seed
        assert np.all(np.abs(x.std(0, ddof=1) / dist.sds - 1) < 0.1), seed
    narrow = distribution(female_model, {"fat_percent": (27.0, 2.0), "hip_waist_ratio": (1.47, 0.02),
                                         "stature_cm": (162.0, 4.0)})
    x, _ = draw_people(female_model, narrow, 100, 3)  # nothing near the model's 3 SD: exact moments
    np.testing.assert_allclose(x.mean(0), narrow.means, rtol=1e-9)
    np.testing.assert_allclose(np.cov(x.T), narrow.covariance, rtol=1e-7, atol=1e-12)
    from usdbody.bulk.crowd import residual_covariance

    np.testing.assert_allclose(np.cov(r.T), residual_covariance(female_model), atol=0.1 * np.abs(residual_covariance(female_model)).max())


def test_distribution_file_and_bad_input(tmp_path, female_model, female_model_path, capsys):
    from conftest import assert_cli_fails
    from usdbody.bulk.crowd import parse_set, read_distribution

    f = tmp_path / "survey.csv"
    f.write_text("parameter,mean,sd,fat_percent,stature_cm\nfat_percent,27,4,1,0.3\nstature_cm,162,6,0.3,1\n")
    moments, corr = read_distribution(f, female_model.parameter_names)
    assert moments == {"fat_percent": (27.0, 4.0), "stature_cm": (162.0, 6.0)}
    assert corr[("fat_percent", "stature_cm")] == 0.3
    assert parse_set(["fat_percent=30+-5", "stature_cm = 160 ± 7"], female_model.parameter_names) == \
        {"fat_percent": (30.0, 5.0), "stature_cm": (160.0, 7.0)}
    out = tmp_path / "o"
    assert_cli_fails(["crowd", female_model_path, "--count", "2", "--set", "fat_percent=30", "--out", out], out,
                     capsys, "param=MEAN±SD")
    assert_cli_fails(["crowd", female_model_path, "--count", "2", "--set", "waist=30±2", "--out", out], out,
                     capsys, "waist", "not a parameter")
    f.write_text("parameter,mean,sd,fat_percent\nfat_percent,27,4,1\nstature_cm,162,6,1.5\n")
    assert_cli_fails(["crowd", female_model_path, "--count", "2", "--distribution", f, "--out", out], out,
                     capsys, "survey.csv line 3", "[-1, 1]")


def test_people_pass_nvidias_asset_validator(small_crowd):
    pytest.importorskip("usd_validation_nvidia")
    from test_nvidia_validate import nvidia

    failures, warnings, text = nvidia(small_crowd / "person_000.usdc")
    assert (failures, warnings) == (0, 0), text[-3000:]
