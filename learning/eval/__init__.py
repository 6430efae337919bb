"""Evaluation over fixed initial conditions (evaluate), the clairvoyant oracle (clairvoyant)
and the episode viewer (replay)."""
