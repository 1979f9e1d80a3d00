"""The physics kitchen: vocabulary, State, symbolic domain, tasks, MuJoCo scenes and rendering."""
