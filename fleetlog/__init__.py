"""MCAP recording, typed reading and analysis of fleet runs."""
