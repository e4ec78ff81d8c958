"""What the figures share: their width."""

_WIDTH = 6.4  # inches: one figure per printed column pair, readable at 100 dpi
