"""Perception: the robot's camera frames to the state the agent plans from.

* :mod:`.collect`: frames and their labels from physics episodes (the training data);
* :mod:`.labels`: what a camera can tell about each fact, and when a frame shows it;
* :mod:`.network`: the perception network (and the frames scorer's network);
* :mod:`.train`: training and the checkpoint;
* :mod:`.model`: the trained network, loaded and checked;
* :mod:`.estimator`: the belief from the cameras, the odometry and the memory;
* :mod:`.evaluation`: the figures of ``uamcts eval-perception``.

See docs/perception.md. Nothing here is imported by ``uamcts.models``: torch and the physics
stack load only when perception is asked for.
"""
