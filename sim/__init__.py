"""The simulated kitchen: the MuJoCo scene built with robosuite's modelling API, its runtime
(facts read from physics, object states, the joint servo), rendering and the robot's cameras,
and its symbolic twin (a world with the same actions and no physics)."""
