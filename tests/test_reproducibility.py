"""Runs repeat: the same scene and seed give bitwise the same state and metrics, and the state at a
given simulated time does not depend on the frame rate or on how often it is read."""
import json

import numpy as np

import sandbox as sb

WALL_TIMES = ("wall_seconds", "timing")
STATE = ("vertex_pos", "vertex_vel", "tets", "fragment_id", "particle_pos", "particle_vel", "particle_radius",
         "impactor_pos", "impactor_vel", "tet_stress")


def wall_impact(elements=256):
    return sb.load_scene("wall_impact").build(sb.SceneParams(elements=elements, seed=0))


def without_wall_times(path) -> dict:
    data = json.loads(path.read_text())
    return {k: v for k, v in data.items() if k not in WALL_TIMES}


def test_two_runs_with_the_same_seed_write_identical_metrics(cpu, tmp_path):
    """wall_impact at 256 elements to 0.25 s: the ball has broken the wall into fragments and debris
    (whose hashing, body contacts and impulses are where parallel order used to creep in)."""
    paths = [tmp_path / f"run{k}.json" for k in range(2)]
    for path in paths:
        sb.run(wall_impact(), video=None, metrics=path, seconds=0.25, fps=10, progress=False, size=(64, 36))
    first, second = (without_wall_times(p) for p in paths)
    assert first["debris_particles"] > 0 and first["fragments"] > 1     # the part that used to differ
    assert first == second


def test_state_at_a_time_does_not_depend_on_the_frame_rate(cpu):
    """Frames at 10 and at 30 fps (three times as many snapshots and metrics) end at t = 0.2 s in the
    same state, bit for bit: substeps are always dt, checks and particle steps count substeps."""
    ends = {}
    for fps, seconds in ((10, 0.2), (30, 0.2)):
        result = sb.run(wall_impact(), video=None, metrics=None, seconds=seconds, fps=fps, progress=False,
                        size=(64, 36))
        assert result.frames == round(seconds * fps) + 1          # t = 0 .. 0.2 s, both ends
        ends[fps] = result.simulation.snapshot()
    a, b = ends[10], ends[30]
    assert a["time"] == b["time"]
    assert len(a["particle_pos"]) > 0
    for key in STATE:
        assert a[key].shape == b[key].shape and np.array_equal(a[key], b[key]), key


def test_read_outs_do_not_change_the_state(cpu):
    """Snapshots, metrics and force read-outs (each converges the rotations from the step's warm start)
    taken every 10 ms, or never, while the ball breaks the wall: the same run, bit for bit."""
    def final(read: bool):
        sim = sb.Simulation(wall_impact(64))
        for _ in range(15):
            sim.advance(0.01)
            if read:
                sim.snapshot(stress=True)
                sim.metrics()
                sim.corner_forces()
        return sim.snapshot()

    a, b = final(read=True), final(read=False)
    for key in STATE:
        assert np.array_equal(a[key], b[key]), key
