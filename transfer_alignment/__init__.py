"""Live SINS transfer alignment (see README)."""
