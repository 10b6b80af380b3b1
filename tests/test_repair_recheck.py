"""The repair rounds re-check only what a round changed, with the full check's answers."""

from __future__ import annotations

import numpy as np


def test_recheck_of_changed_frames_equals_full_check(model, collision):
    from retarget.mapping.optimised.constraints import CollisionChecker
    from retarget.mapping.optimised.streaming import recheck_changed
    from retarget.mapping.optimised.synthetic import random_joint_path

    checker = CollisionChecker(collision, tuple(model.joint_names), model.pinocchio_model)
    rng = np.random.default_rng(3)
    Q = random_joint_path(model, collision, 80, seed=4, speed=2.0, min_clearance_m=0.0)
    c0 = checker.clearances(Q, exact=True)[0]
    s0 = checker.segments_clearance(Q)[0]
    found = 0
    for trial in range(6):
        changed = np.zeros(Q.shape[0], dtype=bool)
        for start in rng.integers(0, Q.shape[0], 3):  # runs of replaced frames, ends included
            changed[start:start + int(rng.integers(1, 6))] = True
        changed[0] |= trial == 0
        changed[-1] |= trial == 1
        Q2 = Q.copy()
        # moved toward and into the body: some replaced frames and segments now collide
        Q2[changed] = np.clip(Q[changed] + rng.normal(0.0, 0.6, (int(changed.sum()), Q.shape[1])),
                              model.lower, model.upper)
        c, seg = recheck_changed(checker, Q2, c0, s0, changed)
        np.testing.assert_allclose(c, checker.clearances(Q2, exact=True)[0], atol=1e-12)
        full = checker.segments_clearance(Q2)[0]
        np.testing.assert_array_equal(np.isinf(seg), np.isinf(full))
        np.testing.assert_allclose(seg[np.isfinite(full)], full[np.isfinite(full)], atol=1e-12)
        found += int(np.sum(np.isfinite(seg)) + np.sum(c < 0))
    assert found > 0  # the checks had violations to find
