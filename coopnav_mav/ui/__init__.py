"""Views: the rich terminal renderings and matplotlib figures (no estimation logic here)."""
