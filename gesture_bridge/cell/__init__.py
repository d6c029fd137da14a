"""A cell of several robots: reach to select, point to send (issue 13).

:mod:`.geometry` is the pure reach/point geometry each robot applies in its own
sensor frame; the rest of the package (the fabric, the election, the agents)
builds on it.
"""
