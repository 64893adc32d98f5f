"""Data files shipped with regq: car specs, track files and reference actors (see README.md)."""
