"""Recordings: MCAP files written and read back (truncated ones included), and replays built from them."""
