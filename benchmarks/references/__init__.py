"""Scripted and privileged references that play the runners' evaluation episodes."""
