"""The pursuit-evasion world, sensing, scripted pursuers and evaluation (torch)."""
