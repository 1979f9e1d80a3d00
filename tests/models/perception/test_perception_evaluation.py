"""The figures of eval-perception on synthetic episodes, and the VOC helper."""

from __future__ import annotations

import numpy as np

from uamcts.models.perception.evaluation import summarise, voc
from uamcts.domain.vocabulary import FACT_INDEX, NUM_FACTS


def test_voc_ranks_progress_against_time():
    assert voc([0.1, 0.2, 0.5, 0.9], [0, 1, 2, 3]) == 1.0
    assert voc([0.9, 0.5, 0.2, 0.1], [0, 1, 2, 3]) == -1.0
    assert voc([0.5, 0.5, 0.5], [0, 1, 2]) == 0.0  # a constant says nothing
    assert voc([0.1, 0.2], [0, 1]) == 0.0  # too few frames


def test_summarise_counts_facts_steps_and_the_tasks_facts():
    right = np.ones((4, NUM_FACTS), dtype=bool)
    goal = [FACT_INDEX["in(mug,microwave)"]]
    right[1, goal[0]] = False  # one step gets the task's fact wrong
    right[2, FACT_INDEX["hot(apple)"]] = False  # another a fact the task does not name
    ep = {"task": "T1", "seed": 0, "layout": "galley", "right": right, "goal": goal,
          "pos_err": [0.1, 0.3], "joint_err": [0.0], "perceive_s": [0.02, 0.04], "update_s": [0.03],
          "survey_s": 0.3, "voc": {"frames": 0.5, "facts": 1.0}}
    s = summarise([ep])
    assert s["steps"] == 4 and s["exact_match"] == 0.5 and s["task_facts_exact_match"] == 0.75
    assert s["fact_accuracy"] == 1 - 2 / (4 * NUM_FACTS)
    assert s["position_error_m"] == 0.2 and s["latency_ms"]["perceive_median"] == 30.0
    assert s["most_wrong_facts"] == {"in(mug,microwave)": 1, "hot(apple)": 1}
    assert s["voc"] == {"frames_scorer": 0.5, "learned_scorer_on_true_facts": 1.0}
