"""`sandbox compare`: every run's outputs, the tiled video, JSON, CSV and plots; failures reported."""
import csv
import json

import cv2
import pytest

from sandbox import runtime
from sandbox.compare import compare
from sandbox.errors import BadInput


def test_a_small_compare_writes_every_output_and_reports_a_failed_run(tmp_path):
    lines = []
    # 3 elements is impossible (SceneParams wants >= 5): that run fails, the others finish.
    # Three variants: cohesive (fixed strength only), brittle at both scalings.
    report = compare("heavy_drop", elements=(64, 128, 3), scalings=("none", "crack_band"), seeds=(0,),
                     fractures=("cohesive", "brittle"), seconds=0.1, size=(96, 54), fps=20, out=tmp_path, jobs=2,
                     echo=lines.append)
    runs = report["runs"]
    assert len(runs) == 9 and (report["runs_ok"], report["runs_not_ok"]) == (6, 3)
    # Two workers share the cores: each run steps on its share of the threads.
    share = max(1, runtime.default_threads() // 2)
    assert report["threads_per_run"] == share
    assert all(r["threads"] == share for r in runs if r["status"] == "ok")
    assert "6 of 9 runs ok; 3 failed, unstable or interrupted (see their status above)" in lines
    assert {r["variant"] for r in runs} == {"cohesive/none", "brittle/none", "brittle/crack_band"}
    failed = [r for r in runs if r["status"] == "failed"]
    assert {r["elements_requested"] for r in failed} == {3} and len(failed) == 3
    assert all("elements" in r["error"] for r in failed)
    assert all(r["status"] == "ok" for r in runs if r["elements_requested"] != 3)
    # Each good run left its own video and metrics.
    for r in runs:
        if r["status"] == "ok":
            assert (tmp_path / f"{r['run']}.mp4").is_file() and (tmp_path / f"{r['run']}.json").is_file()
    # The tiled video: every run side by side (4 columns, 3 rows), frames at t = 0, 0.05, 0.1 s.
    cap = cv2.VideoCapture(str(tmp_path / "compare.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 3
    assert (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))) == (4 * 96, 3 * 54)
    cap.release()
    data = json.loads((tmp_path / "compare.json").read_text())
    assert len(data["runs"]) == 9
    assert [v["variant"] for v in data["verdicts"]] == ["cohesive/none", "brittle/none", "brittle/crack_band"]
    assert all(r["fracture_energy"] is not None for r in data["runs"] if r["status"] == "ok")
    with open(tmp_path / "compare.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 9 and {row["status"] for row in rows} == {"ok", "failed"}
    assert {"fracture", "variant", "fracture_energy", "crushing_energy"} <= set(rows[0])
    for name in ("fragments_vs_elements", "largest_fragment_vs_elements", "gs_m_vs_elements", "fragment_mass_cdf",
                 "crack_area_vs_elements", "first_fracture_vs_elements", "kinetic_energy",
                 "fracture_energy_vs_elements", "crushing_energy_vs_elements"):
        assert (tmp_path / f"{name}.png").stat().st_size > 1000
    assert any(line.startswith("verdict, cohesive:") for line in lines)
    assert any(line.startswith("verdict, brittle, fixed:") for line in lines)
    assert any("FAILED" in line for line in lines)


def test_compare_cli_rejects_bad_input_with_exit_2(capsys):
    from sandbox.cli import main

    assert main(["compare", "no_such_scene", "--seconds", "0.1"]) == 2
    assert "unknown scene" in capsys.readouterr().err
    assert main(["compare", "heavy_drop", "--scaling", "sideways", "--seconds", "0.1"]) == 2
    assert "scaling must be among none, crack_band" in capsys.readouterr().err
    assert main(["compare", "heavy_drop", "--fracture", "plastic", "--seconds", "0.1"]) == 2
    assert "fracture must be among cohesive, brittle" in capsys.readouterr().err


def test_the_integrator_is_an_axis(tmp_path):
    """Each fracture variant runs with each integrator, the implicit one with cohesive faces too."""
    lines = []
    report = compare("heavy_drop", elements=(64,), scalings=("none",), fractures=("cohesive", "brittle"),
                     integrators=("explicit", "implicit"), seconds=0.1, size=(96, 54), fps=20, out=tmp_path,
                     jobs=2, echo=lines.append)
    runs = {r["variant"]: r for r in report["runs"]}
    assert set(runs) == {"cohesive/none", "cohesive/none/implicit", "brittle/none", "brittle/none/implicit"}
    assert all(r["status"] == "ok" for r in runs.values())
    assert runs["brittle/none/implicit"]["run"].endswith("_implicit")
    for variant, r in runs.items():
        m = json.loads((tmp_path / f"{r['run']}.json").read_text())
        assert m["integrator"] == r["integrator"] == ("implicit" if variant.endswith("implicit") else "explicit")
        # 0.1 s at implicit_dt = 1/120 s: 12 implicit steps; the explicit runs take none.
        assert m.get("implicit_steps", 0) == (12 if m["integrator"] == "implicit" else 0)
    assert [v["variant"] for v in report["verdicts"]] == ["cohesive/none", "cohesive/none/implicit", "brittle/none",
                                                          "brittle/none/implicit"]
    assert [v["integrator"] for v in report["verdicts"]] == ["explicit", "implicit", "explicit", "implicit"]
    assert any(line.startswith("verdict, brittle, fixed, implicit:") for line in lines)
    with pytest.raises(BadInput, match="integrator must be among explicit, implicit, hybrid"):
        compare("heavy_drop", elements=(64,), integrators=("leapfrog",), out=tmp_path)


def test_pieces_are_an_axis_that_changes_the_picture_not_the_physics(tmp_path):
    """`compare --pieces 0,300`: one run per count, keyed and labelled by it; pieces are drawn only, so
    both runs report the same fragments, crack area and energies (bitwise), and the JSON says how many
    pieces each drew."""
    report = compare("heavy_drop", elements=(64,), fractures=("cohesive",), scalings=("none",), seconds=0.1,
                     size=(96, 54), fps=20, out=tmp_path, jobs=2, echo=lambda s: None, pieces=(0, 300))
    runs = {r["pieces"]: r for r in report["runs"]}
    assert set(runs) == {0, 300} and all(r["status"] == "ok" for r in runs.values())
    assert runs[0]["run"].endswith("_p0") and runs[300]["run"].endswith("_p300")
    assert runs[0]["drawn_pieces"] == 0 and 250 <= runs[300]["drawn_pieces"] <= 300
    for key in ("fragments", "crack_area", "broken_faces", "fracture_energy", "debris_particles"):
        assert runs[0][key] == runs[300][key], key
    with pytest.raises(BadInput, match="pieces must be integers in"):
        compare("heavy_drop", elements=(64,), pieces=(-1,), out=tmp_path / "x", echo=lambda s: None)


def test_a_parameter_sweep_runs_every_value_with_a_column_and_a_verdict_each(tmp_path):
    lines = []
    report = compare("heavy_drop", elements=(64, 96), fractures=("cohesive",), scalings=("none",), seconds=0.05,
                     size=(64, 36), fps=20, out=tmp_path, jobs=2, echo=lines.append, params={"speed": ["4", "8"]})
    runs = report["runs"]
    assert len(runs) == 4 and all(r["status"] == "ok" for r in runs)
    assert sorted((r["elements_requested"], r["param_speed"]) for r in runs) == [(64, "4"), (64, "8"), (96, "4"), (96, "8")]
    assert {r["run"].split("_")[-1] for r in runs} == {"speed4", "speed8"}
    with open(tmp_path / "compare.csv") as f:
        assert {row["param_speed"] for row in csv.DictReader(f)} == {"4", "8"}
    assert [v["setting"] for v in report["verdicts"]] == ["speed=4", "speed=8"]
    assert any(line.startswith("verdict, cohesive at speed=8:") for line in lines)
    # The value in effect is recorded in each run's metrics.
    speeds = sorted(json.loads((tmp_path / f"{r['run']}.json").read_text())["params"]["speed"] for r in runs)
    assert speeds == [4.0, 4.0, 8.0, 8.0]
    with pytest.raises(BadInput, match="no parameter 'sped'"):
        compare("heavy_drop", elements=(64,), out=tmp_path / "x", echo=lambda s: None, params={"sped": ["1"]})


def _comparable(report: dict) -> dict:
    """A compare report without what depends on the machine or the folder: wall times and paths."""
    drop = {"wall_s", "metrics_file", "video"}
    return {"runs": [{k: v for k, v in r.items() if k not in drop} for r in report["runs"]],
            "verdicts": report["verdicts"], "tiled_frames": report["tiled_frames"]}


def test_a_cluster_compare_equals_the_local_one_and_resume_keeps_finished_runs(tmp_path):
    """4 runs on a local Dask cluster of 2 single-threaded worker processes give the same compare.json
    (wall times and paths aside) as the local pool; the runs' files come back to the client's folder.
    Run again with resume, the local compare reruns nothing and reports the same."""
    distributed = pytest.importorskip("distributed")

    kw = dict(elements=(64, 96), fractures=("cohesive",), scalings=("none",), seeds=(0, 1), seconds=0.05,
              size=(64, 36), fps=20, echo=lambda s: None, progress=False)
    local = compare("heavy_drop", out=tmp_path / "local", jobs=2, **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        remote = compare("heavy_drop", out=tmp_path / "cluster", cluster=cluster.scheduler_address, **kw)
    assert len(remote["runs"]) == 4 and all(r["status"] == "ok" for r in remote["runs"])
    assert _comparable(remote) == _comparable(local)
    for r in remote["runs"]:
        assert (tmp_path / "cluster" / f"{r['run']}.mp4").is_file() and (tmp_path / "cluster" / f"{r['run']}.json").is_file()
    lines = []
    again = compare("heavy_drop", out=tmp_path / "local", jobs=2, resume=True, **dict(kw, echo=lines.append))
    assert "resuming: 4 of 4 runs already ok" in lines[1]
    assert _comparable(again) == _comparable(local)


def test_an_unreachable_cluster_is_bad_input(tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    import sandbox.compare

    monkeypatch.setattr(sandbox.compare, "CLUSTER_TIMEOUT", 2.0)
    with pytest.raises(BadInput, match="no Dask scheduler answers there"):
        compare("heavy_drop", elements=(64,), fractures=("cohesive",), scalings=("none",), seconds=0.05,
                out=tmp_path, echo=lambda s: None, cluster="tcp://127.0.0.1:9", progress=False)


def test_the_compare_command_exits_1_unless_every_run_is_ok(monkeypatch):
    import sandbox.compare
    from sandbox.cli import main

    for not_ok, code in ((0, 0), (1, 1)):
        monkeypatch.setattr(sandbox.compare, "compare", lambda *a, **k: {"runs_not_ok": not_ok})
        assert main(["compare", "heavy_drop"]) == code
