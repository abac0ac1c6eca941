"""What the viewer draws: each defender linked to its task's place, in its task's colour."""
from __future__ import annotations

import numpy as np

from swarm.protocol.messages import TeamView, WorldState
from swarm.viz.scene import scene, task_colour


def _view() -> TeamView:
    return TeamView(step=7, time=7.0, trigger=-1, size=100.0, ids=(0, 1, 2, 3),
                    is_scout=(False, False, False, True), pose=((10.0, 10.0, 0.0),) * 4,
                    speed=(1.0,) * 4, tasks=(-1,) * 4, target_ids=(5,), target_pos=((50.0, 50.0),),
                    target_speed=0.9, region_centers=((16.5, 16.5), (50.0, 16.5)), region_half=16.5,
                    region_uncertainty=(0.5, 0.5), grid=1, cell_age=(None,), cell=100.0,
                    resources=(), cluster_means=((80.0, 80.0),), cluster_std=(1.5,),
                    cluster_weight=(1.0,), cluster_count=(0,))


def _state(tasks: tuple[int, ...]) -> WorldState:
    return WorldState(step=7, time=7.0, captures=2, taken=1, preserved=9, score=1,
                      swat_ids=(0, 1, 2),
                      swat_pose=((1.0, 2.0, 0.0), (3.0, 4.0, 0.0), (5.0, 6.0, 0.0)), scout_ids=(3,),
                      scout_pose=((7.0, 8.0, 1.0),), target_ids=(5,),
                      target_pose=((40.0, 45.0, 0.0),), resource_ids=(11,),
                      resource_pos=((81.0, 79.0),), utility=3.25, defender_ids=(0, 1, 2, 3),
                      defender_task=tasks)


def test_each_defender_is_linked_to_its_tasks_place():
    sc = scene(_state((1005, 100, -1, 1)), _view())
    links = {tuple(link[0]): tuple(link[1]) for link in sc.links}
    assert links[(1.0, 2.0)] == (40.0, 45.0)  # capture target 5: its true position
    assert links[(3.0, 4.0)] == (80.0, 80.0)  # defend cluster 0: the estimated mean
    assert (5.0, 6.0) not in links  # idle
    assert links[(7.0, 8.0)] == (50.0, 16.5)  # explore region 1: its centre
    assert sc.link_tasks == [1005, 100, 1]
    assert len(sc.rings) == 1 and np.allclose(np.hypot(*(sc.rings[0] - (80.0, 80.0)).T), 3.0)
    assert sc.scalars == {"captures": 2.0, "taken": 1.0, "score": 1.0, "utility": 3.25,
                          "resources": 9.0}


def test_without_the_teams_view_only_captures_are_placed():
    sc = scene(_state((1005, 100, -1, 1)), None)
    assert sc.link_tasks == [1005] and sc.rings == []


def test_task_colours_are_stable_and_tell_tasks_apart():
    assert task_colour(-1) == (150, 150, 150)
    assert task_colour(1005) == task_colour(1005)
    assert len({task_colour(t) for t in (0, 1, 2, 100, 101, 1000, 1001)}) == 7


def test_sensing_outlines_are_circles_of_the_range_around_each_robot():
    from swarm.viz.scene import outlines

    xy = np.array([[10.0, 20.0], [50.0, 50.0]])
    rings = outlines(xy, 4.0)
    assert len(rings) == 2
    for centre, ring in zip(xy, rings):
        assert np.allclose(np.hypot(*(ring - centre).T), 4.0)
        assert np.allclose(ring[0], ring[-1])  # closed
    assert outlines(xy, 0.0) == []


def test_region_lines_cut_the_territory_into_regions_by_regions():
    from swarm.viz.scene import region_lines

    lines = region_lines(90.0, 3)
    assert len(lines) == 4
    xs = sorted(seg[0, 0] for seg in lines if seg[0, 0] == seg[1, 0])
    ys = sorted(seg[0, 1] for seg in lines if seg[0, 1] == seg[1, 1])
    assert xs == [30.0, 60.0] and ys == [30.0, 60.0]
    assert region_lines(90.0, 1) == []


def test_the_map_is_drawn_north_up():
    from swarm.viz.bridge import north_up

    assert north_up(np.array([[10.0, 90.0], [5.0, 0.0]]), 100.0).tolist() == [[10.0, 10.0],
                                                                              [5.0, 100.0]]


def test_the_legend_says_what_every_colour_of_the_map_means():
    import rerun as rr

    from swarm.viz.bridge import GMM_COLOUR, RESOURCE_COLOUR, TEAM_COLOURS, legend, log_static

    said = {colour: label for label, colour, _ in legend()}
    for colour in (*TEAM_COLOURS.values(), RESOURCE_COLOUR, GMM_COLOUR, task_colour(-1)):
        assert colour in said
    assert {"SWAT (UGV)", "SCOUT (UAV)", "TARGET (intruder)", "idle"} <= set(said.values())
    rr.init("legend-test")
    rr.memory_recording()  # logged nowhere but memory: the calls themselves are checked
    log_static(100.0, 3)
