"""How do parameter scans use the cores of one machine and a cluster?"""
