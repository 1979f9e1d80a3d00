"""The learned ensemble world model (issue 5)."""
