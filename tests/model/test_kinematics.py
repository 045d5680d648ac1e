"""Robot's frame kinematics from several threads at once: every answer is the one a
lone call gives (the robot's MjData is shared, its calls are serialised)."""

import threading

import numpy as np

import chester_qp as cq


def test_frame_positions_from_two_threads_are_all_right(rng):
    robot = cq.Chester()
    qs = rng.uniform(np.maximum(robot.lower, -1.0), np.minimum(robot.upper, 1.0), (400, robot.nq))
    frames = ["front_right_toe_link", "rear_left_toe_link"]
    expected = {
        f: np.array([robot.frame_position(q, f, "world_yaw_d") for q in qs]) for f in frames
    }
    got: dict[str, list] = {f: [] for f in frames}
    barrier = threading.Barrier(len(frames))

    def work(frame):
        barrier.wait()  # both threads start together
        for _ in range(5):
            got[frame].append(np.array([robot.frame_position(q, frame, "world_yaw_d") for q in qs]))

    threads = [threading.Thread(target=work, args=(f,)) for f in frames]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for f in frames:
        for run in got[f]:
            np.testing.assert_array_equal(run, expected[f])  # bit for bit
