"""MJCF package data: the SCARA + object model (scara.xml); numbers in README.md."""
