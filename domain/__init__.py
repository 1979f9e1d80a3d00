"""The symbolic domain: the vocabulary, the State, the rules of every primitive, A*, tasks,
goals, suites and initial conditions. Nothing here touches physics."""
