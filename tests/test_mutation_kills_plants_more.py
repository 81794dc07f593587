"""plant.py and analytic_plant.py: what the first kill files left alive (issue 13, item 2).
"""
