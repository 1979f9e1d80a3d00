"""A scorer that reads pixels is shown every state it scores, imagined ones included, rendered."""

import numpy as np

from uamcts.agent import Agent, AgentConfig
from uamcts.models.scorers.base import ScorerBackend


class PixelScorer(ScorerBackend):
    name = "pixels"
    accepts_images = True

    def __init__(self):
        super().__init__(cache_size=0)
        self.frames = []

    def _score_batch(self, observations, task, instruction):
        self.frames += [o.rgb for o in observations]
        return [(float(o.rgb.mean()) / 255.0, 0.0) for o in observations]


def test_imagined_states_are_rendered_for_a_pixel_scorer():
    agent = Agent(AgentConfig(method="wm+vlm", world="symbolic", num_simulations=4, max_steps=1))
    agent.scorer = PixelScorer()
    try:
        result = agent.run_episode("T4", 0)
    finally:
        agent.close()
    frames = agent.scorer.frames
    assert result.steps == 1
    assert len(frames) > 4  # the root and the imagined children
    assert all(f is not None and f.dtype == np.uint8 and f.shape[2] == 3 for f in frames)
