"""coopnav: cooperative UAV/UGV navigation (Sivaneri & Gross) as a companion-computer app."""

__version__ = "0.1.0"
