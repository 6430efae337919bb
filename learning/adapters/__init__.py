"""Adapters for the outside: the world as a Gymnasium, PettingZoo and rsl_rl environment, one
module each; thin layers over the world and the learned agents, never a second world."""
