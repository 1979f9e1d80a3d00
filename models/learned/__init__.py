"""The learned progress scorer's and action prior's shared home: their networks, training and
checkpoints (``network``), their inputs (``features``) and their training data (``data``). The
backends that serve them are :class:`uamcts.models.scorers.learned.LearnedScorer` and
:class:`uamcts.models.priors.learned.LearnedPrior`."""
