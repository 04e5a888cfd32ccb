"""``st3m bench sim``'s batched-task figure measures the task as training runs it."""

import numpy as np

from st3m.sim.bench import bench_sim, training_step


def test_a_training_step_resets_crashed_and_timed_out_vehicles():
    from st3m.envs.task import HoverTask, TaskConfig
    from st3m.sim.params import load_vehicle

    task = HoverTask(load_vehicle(), 3, TaskConfig(randomize=True, max_steps=5), seed=0)
    task.reset()
    act = np.zeros((3, 5))
    for _ in range(2):
        assert training_step(task, act).size == 0
    task.plant.state[1, 2] = -0.1  # 10 cm up: below the crash altitude
    assert training_step(task, act).tolist() == [1]
    assert task.steps.tolist() == [3, 0, 3] and -task.state[1, 2] > 7.0  # back at the start, ~10 m up
    training_step(task, act)
    assert training_step(task, act).tolist() == [0, 2]  # their 5 steps are up


def test_bench_sim_times_the_randomised_task(spy):
    import st3m.envs.task as task_mod

    made = spy(task_mod, "HoverTask")
    res = bench_sim(n=4, min_time=1e-3)
    assert res["batched_task_steps_per_s"] > 0 and res["batched_track_task_steps_per_s"] > 0
    assert res["physics_paper_vs_reference"] > 0 and res["single_env_steps_per_s"] > 0
    batched = [t for t in made if t.n == 4]
    assert len(batched) == 1 and batched[0].randomize  # as in training (before: randomisation off)
