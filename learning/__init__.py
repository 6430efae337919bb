"""The pursuit-evasion world, its pursuers, their training and evaluation (torch):
world/ -> agents/ -> training/, eval/ (training never imports evaluation)."""
